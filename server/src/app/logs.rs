//! Log calls: upload (content-addressed, hash- and size-checked), get, list, channels,
//! channel data, delete.
//!
//! An upload is stored in three steps, each safe to interrupt: the bytes go to the blob store
//! (verified against the declared size and SHA-256 before they get their final name), a
//! `blobs` row records the whole file, then the decoded log's `logs` row is written. A file
//! no decoder reads is refused and its blob removed unless another log uses the same bytes.
//! Bytes are stored once however many fleets upload them; each fleet sees only its own `logs`
//! rows, and another fleet's log id is simply not found.
//!
//! Decoding overlaps the stream: while the blob store hashes and writes the chunks, the same
//! chunks (reference-counted, not copied) go through a bounded channel to a decoder on a
//! blocking thread of its own, so an upload costs about the longer of receiving and decoding
//! instead of their sum. The decoder's verdict is used only after the store has verified the
//! size and digest, so the call still answers once the bytes are stored, verified and
//! decoded, and a bad file still gets the decoder's error naming format and offset. The
//! decoder waits on the network, so it runs on the blocking pool rather than the CPU pool
//! (a slow client would otherwise hold a pool thread that fits need); at most as many such
//! decodes run as the machine has cores, and an upload beyond that decodes the stored file
//! on the CPU pool afterwards, as before.

#[path = "logcache.rs"]
mod logcache;

use std::io::Read;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, LazyLock};

use bytes::{Buf, Bytes};
use futures::{Stream, StreamExt};
use time::OffsetDateTime;
use time::format_description::well_known::Rfc3339;

use super::{App, new_id, now_rfc3339, pb};
use crate::auth::{Principal, Role};
use crate::blobs::is_sha256_hex;
use crate::error::{ApiError, ApiResult, Code};
use sysid_core::{DecodeOptions, FlightLog};

/// Logs per page when the request gives no limit.
const DEFAULT_PAGE: u32 = 50;
/// Most logs per page.
const MAX_PAGE: u32 = 1000;
/// Points of channel data when the request gives no `max_points`.
const DEFAULT_POINTS: u32 = 2000;
/// Most points of channel data per request.
const MAX_POINTS: u32 = 100_000;
/// Longest file name kept with a log, in bytes.
const MAX_FILE_NAME: usize = 255;
/// Windows with more samples than this are decimated on the blocking pool, not inline.
const INLINE_DECIMATION: usize = 200_000;

#[derive(sqlx::FromRow)]
struct LogRow {
    id: String,
    vehicle: String,
    file_name: String,
    format: String,
    sha256: String,
    bytes: i64,
    uploaded_at: String,
    start_s: f64,
    end_s: f64,
    channel_count: i64,
    warnings_json: String,
    metadata_json: String,
}

impl LogRow {
    fn into_pb(self) -> pb::Log {
        pb::Log {
            log_id: self.id,
            vehicle: self.vehicle,
            file_name: self.file_name,
            format: self.format,
            sha256: self.sha256,
            bytes: u64::try_from(self.bytes).unwrap_or_default(),
            uploaded_at: self.uploaded_at,
            start: self.start_s,
            end: self.end_s,
            channel_count: u32::try_from(self.channel_count).unwrap_or(u32::MAX),
            warnings: serde_json::from_str(&self.warnings_json).unwrap_or_default(),
            metadata_json: self.metadata_json,
        }
    }
}

/// The log columns with the vehicle's name, as a literal so queries stay static strings.
macro_rules! select_logs {
    () => {
        "SELECT l.id, v.name AS vehicle, l.file_name, l.format, l.sha256, l.bytes, \
         l.uploaded_at, l.start_s, l.end_s, l.channel_count, l.warnings_json, l.metadata_json \
         FROM logs l JOIN vehicles v ON v.id = l.vehicle_id"
    };
}

/// Upload metadata after checking.
struct Upload {
    vehicle: String,
    file_name: String,
    size: u64,
    sha256: String,
    format: Option<String>,
}

/// Checks every metadata field before a byte is read, naming the field at fault.
fn check_metadata(meta: pb::UploadMetadata, max_bytes: u64) -> ApiResult<Upload> {
    let vehicle = meta.vehicle.trim().to_string();
    if vehicle.is_empty() {
        return Err(ApiError::invalid(
            "metadata.vehicle",
            "give the name of the vehicle that flew this log (it is created if new)",
        ));
    }
    super::fleet::check_vehicle_name(&vehicle).map_err(|e| e.with_field("metadata.vehicle"))?;
    if meta.file_name.len() > MAX_FILE_NAME || meta.file_name.chars().any(char::is_control) {
        return Err(ApiError::invalid(
            "metadata.file_name",
            format!("a file name is at most {MAX_FILE_NAME} bytes without control characters"),
        ));
    }
    if meta.size == 0 {
        return Err(ApiError::invalid(
            "metadata.size",
            "declare the file's size in bytes; an empty file is not a log",
        ));
    }
    if meta.size > max_bytes {
        return Err(ApiError {
            code: Code::ResourceExhausted,
            message: format!(
                "the file is {} bytes, more than this server's limit of {max_bytes} bytes \
                 (max_upload_bytes); split the log or ask the operator to raise the limit",
                meta.size
            ),
            field: Some("metadata.size".into()),
        });
    }
    let sha256 = meta.sha256.trim().to_string();
    if !is_sha256_hex(&sha256) {
        return Err(ApiError::invalid(
            "metadata.sha256",
            "declare the file's SHA-256 as 64 lowercase hex digits (e.g. from `sha256sum FILE`)",
        ));
    }
    let format = match meta.format.trim() {
        "" => None,
        id => {
            let known: Vec<&'static str> =
                sysid_plugins::decoders().iter().map(|d| d.id()).collect();
            if !known.contains(&id) {
                return Err(ApiError::invalid(
                    "metadata.format",
                    format!(
                        "unknown format `{id}`; known: {} (or leave it empty to detect it)",
                        known.join(", ")
                    ),
                ));
            }
            Some(id.to_string())
        }
    };
    Ok(Upload {
        vehicle,
        file_name: meta.file_name,
        size: meta.size,
        sha256,
        format,
    })
}

/// An RFC 3339 filter bound as Unix seconds, naming `field` when it does not parse.
fn parse_instant(field: &str, s: &str) -> ApiResult<Option<f64>> {
    let s = s.trim();
    if s.is_empty() {
        return Ok(None);
    }
    let t = OffsetDateTime::parse(s, &Rfc3339).map_err(|e| {
        ApiError::invalid(
            field,
            format!("`{s}` is not an RFC 3339 time ({e}); write e.g. 2026-12-13T08:00:00Z"),
        )
    })?;
    Ok(Some(t.unix_timestamp_nanos() as f64 / 1e9))
}

/// A window's `(start, end)` clipped to the channel's span `(lo, hi)`; the window must be
/// ordered and overlap the span.
fn check_window(window: Option<&pb::Window>, lo: f64, hi: f64) -> ApiResult<(f64, f64)> {
    let start = window.and_then(|w| w.start).unwrap_or(lo);
    let end = window.and_then(|w| w.end).unwrap_or(hi);
    if !start.is_finite() || !end.is_finite() {
        return Err(ApiError::invalid(
            "window",
            "start and end must be finite numbers",
        ));
    }
    if start > end {
        return Err(ApiError::invalid(
            "window",
            format!("start {start} s is after end {end} s; give start <= end"),
        ));
    }
    if end < lo || start > hi {
        return Err(ApiError::invalid(
            "window",
            format!(
                "the window {start}..{end} s lies outside the channel's data, {lo}..{hi} s; \
                 choose a window that overlaps it"
            ),
        ));
    }
    Ok((start.max(lo), end.min(hi)))
}

/// Min/max decimation to at most `max_points` points (at least 2): the window's time span is
/// cut into `max_points / 2` equal buckets and each keeps its lowest and highest sample, in
/// time order, so spikes survive however long the window. NaN values are ignored unless a
/// bucket holds nothing else. Returns the input when it already fits.
pub fn decimate(time: &[f64], values: &[f64], max_points: usize) -> (Vec<f64>, Vec<f64>, bool) {
    let n = time.len().min(values.len());
    if n <= max_points {
        return (time[..n].to_vec(), values[..n].to_vec(), false);
    }
    let buckets = (max_points / 2).max(1);
    let (t0, t1) = (time[0], time[n - 1]);
    let width = (t1 - t0) / buckets as f64;
    // Channel times strictly increase, so buckets are consecutive runs of samples; a channel
    // with no time span (never produced by a decoder) falls back to equal sample counts.
    let bucket_of = |k: usize| -> usize {
        if width > 0.0 && width.is_finite() {
            (((time[k] - t0) / width) as usize).min(buckets - 1)
        } else {
            k * buckets / n
        }
    };
    let mut out_t = Vec::with_capacity(2 * buckets);
    let mut out_v = Vec::with_capacity(2 * buckets);
    let mut i = 0;
    while i < n {
        let b = bucket_of(i);
        let (mut lo, mut hi) = (i, i);
        let mut j = i + 1;
        while j < n && bucket_of(j) == b {
            let v = values[j];
            if !v.is_nan() {
                if values[lo].is_nan() || v < values[lo] {
                    lo = j;
                }
                if values[hi].is_nan() || v > values[hi] {
                    hi = j;
                }
            }
            j += 1;
        }
        let (first, second) = (lo.min(hi), lo.max(hi));
        out_t.push(time[first]);
        out_v.push(values[first]);
        if second != first {
            out_t.push(time[second]);
            out_v.push(values[second]);
        }
        i = j;
    }
    (out_t, out_v, true)
}

/// What a decoder said of a blob: its log, or why it is not one.
type Decoded = Result<FlightLog, sysid_core::Error>;

/// Chunks queued for a streaming decode; when the decoder lags, the upload waits for it.
const DECODE_CHUNKS_IN_FLIGHT: usize = 4;

/// Streaming decodes allowed at once: one per core (see the module documentation).
static STREAM_DECODES: LazyLock<Arc<tokio::sync::Semaphore>> =
    LazyLock::new(|| Arc::new(tokio::sync::Semaphore::new(stream_slots())));

/// How many streaming decodes may run at once: the number of cores.
fn stream_slots() -> usize {
    std::thread::available_parallelism().map_or(2, std::num::NonZeroUsize::get)
}

/// A decode of an upload's bytes running while they arrive (see the module documentation).
struct StreamDecode {
    /// Set when the upload failed, so the decoder stops at its next read.
    aborted: Arc<AtomicBool>,
    task: tokio::task::JoinHandle<std::thread::Result<Decoded>>,
}

impl StreamDecode {
    /// Starts decoding the chunks `chunks` yields (as `format`, or detected) when a streaming
    /// slot is free; returns the stream to hand to the blob store, which passes every chunk
    /// on to the decoder as it goes by. `None` (and `chunks` back) when every slot is busy.
    fn start<'a, S>(
        chunks: S,
        format: Option<String>,
    ) -> (
        futures::stream::BoxStream<'a, ApiResult<Bytes>>,
        Option<StreamDecode>,
    )
    where
        S: Stream<Item = ApiResult<Bytes>> + Send + Unpin + 'a,
    {
        let Ok(permit) = Arc::clone(&STREAM_DECODES).try_acquire_owned() else {
            return (chunks.boxed(), None);
        };
        let (tx, rx) = tokio::sync::mpsc::channel::<Bytes>(DECODE_CHUNKS_IN_FLIGHT);
        let aborted = Arc::new(AtomicBool::new(false));
        let mut reader = ChunkReader {
            rx,
            current: Bytes::new(),
            aborted: Arc::clone(&aborted),
        };
        let task = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            std::panic::catch_unwind(AssertUnwindSafe(|| {
                decode_reader(&mut reader, format.as_deref())
            }))
        });
        let stop = Arc::clone(&aborted);
        let tee = chunks
            .then(move |item| {
                let tx = tx.clone();
                let stop = Arc::clone(&stop);
                async move {
                    match &item {
                        // A decoder that stopped early (it refused the bytes) just drops its
                        // end; the upload goes on so size and digest are still checked.
                        Ok(chunk) => {
                            let _ = tx.send(chunk.clone()).await;
                        }
                        Err(_) => stop.store(true, Ordering::Relaxed),
                    }
                    item
                }
            })
            .boxed();
        (tee, Some(StreamDecode { aborted, task }))
    }

    /// Stops the decoder (the upload failed; its verdict is not wanted).
    fn abort(self) {
        self.aborted.store(true, Ordering::Relaxed);
    }

    /// The decoder's verdict on the whole upload; call once the stream has ended.
    async fn finish(self) -> ApiResult<Decoded> {
        match self.task.await {
            Ok(Ok(decoded)) => Ok(decoded),
            Ok(Err(_)) => Err(ApiError::internal(
                "a decoder panicked on an upload; this is a bug, please report it",
            )),
            Err(_) => Err(ApiError::new(
                Code::Unavailable,
                "the server stopped before decoding finished; try again",
            )),
        }
    }
}

/// The upload's bytes as a `Read` for a decoder on a blocking thread: end of file when the
/// stream ends, an error when the upload was aborted.
struct ChunkReader {
    rx: tokio::sync::mpsc::Receiver<Bytes>,
    current: Bytes,
    aborted: Arc<AtomicBool>,
}

impl Read for ChunkReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        while self.current.is_empty() {
            if self.aborted.load(Ordering::Relaxed) {
                return Err(std::io::Error::other("the upload was aborted"));
            }
            match self.rx.blocking_recv() {
                Some(chunk) => self.current = chunk,
                None if self.aborted.load(Ordering::Relaxed) => {
                    return Err(std::io::Error::other("the upload was aborted"));
                }
                None => return Ok(0),
            }
        }
        let n = buf.len().min(self.current.len());
        buf[..n].copy_from_slice(&self.current[..n]);
        self.current.advance(n);
        Ok(n)
    }
}

/// Decodes `reader` as `format`, or as the first decoder whose `sniff` accepts its first
/// [`sysid_plugins::SNIFF_BYTES`], with the registry's messages (`sysid_plugins::decode_file`
/// on a stream).
fn decode_reader(reader: &mut dyn Read, format: Option<&str>) -> Decoded {
    let mut head = Vec::with_capacity(sysid_plugins::SNIFF_BYTES);
    reader
        .take(sysid_plugins::SNIFF_BYTES as u64)
        .read_to_end(&mut head)?;
    let decoders = sysid_plugins::decoders();
    let known = || {
        decoders
            .iter()
            .map(|d| d.id())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let decoder = match format {
        // The id was checked against the registry with the metadata.
        Some(id) => decoders
            .iter()
            .find(|d| d.id() == id)
            .map(|d| d.as_ref())
            .ok_or_else(|| {
                sysid_core::Error::Internal(format!("unknown format `{id}`; known: {}", known()))
            })?,
        None => sysid_core::log::detect(&decoders, &head).ok_or_else(|| {
            sysid_core::Error::decode(
                "log",
                Some(0),
                format!(
                    "the file is in no format sysid reads (tried {}); check the file, or name \
                     its format (`--format` in the CLI, `format` in the API and the upload \
                     form)",
                    known()
                ),
            )
        })?,
    };
    let mut whole = Read::chain(std::io::Cursor::new(head), reader);
    decoder.decode(&mut whole, &DecodeOptions::default())
}

impl App {
    /// Stores an uploaded log: `meta` first, then the byte chunks in order. Needs a write
    /// token. The same bytes uploaded again by the same fleet return the existing log with
    /// `already_stored`. Errors name the field: `metadata.*` for the declaration (size above
    /// the limit is `ResourceExhausted` and is refused before any byte is read), `chunk` for a
    /// broken stream or bytes no decoder reads; after any error nothing of the upload remains.
    pub async fn upload_log<S>(
        &self,
        p: &Principal,
        meta: pb::UploadMetadata,
        chunks: S,
    ) -> ApiResult<pb::UploadLogResponse>
    where
        S: Stream<Item = ApiResult<Bytes>> + Send + Unpin,
    {
        p.require(Role::Write)?;
        let up = check_metadata(meta, self.inner.config.max_upload_bytes)?;
        let dir = self.inner.config.blob_dir();
        // Held until the rows are written (or the blob is released), so a concurrent delete
        // of the same bytes cannot remove the file between our check and our rows.
        let lock = logcache::blob_lock(&dir, &up.sha256);
        let _held = lock.lock().await;

        let started = std::time::Instant::now();
        // Bytes this fleet already has are only verified, not decoded again.
        let known = self.log_id_of(p.fleet_id, &up.sha256).await?;
        let (chunks, early) = match known {
            None => StreamDecode::start(chunks, up.format.clone()),
            Some(_) => (chunks.boxed(), None),
        };
        let stored = match self
            .inner
            .blobs
            .put_stream(&up.sha256, up.size, chunks)
            .await
        {
            Ok(stored) => stored,
            Err(e) => {
                if let Some(d) = early {
                    d.abort();
                }
                return Err(e);
            }
        };
        sqlx::query(
            "INSERT INTO blobs (sha256, bytes, created_at) VALUES (?, ?, ?) \
             ON CONFLICT (sha256) DO NOTHING",
        )
        .bind(&up.sha256)
        .bind(stored.bytes as i64)
        .bind(now_rfc3339())
        .execute(&self.inner.db)
        .await?;

        if let Some(id) = self.log_id_of(p.fleet_id, &up.sha256).await? {
            // Stored by a concurrent upload of this fleet meanwhile.
            if let Some(d) = early {
                d.abort();
            }
            return Ok(pb::UploadLogResponse {
                log_id: id,
                sha256: up.sha256,
                bytes: stored.bytes,
                already_stored: true,
            });
        }

        let stored_after = started.elapsed();
        let early_used = early.is_some();
        let decoded = match early {
            Some(d) => d.finish().await,
            None => self.decode_blob(&up.sha256, up.format.clone()).await,
        };
        let log = match decoded {
            Ok(Ok(log)) => log,
            Ok(Err(e)) => {
                self.release_blob(&up.sha256).await?;
                return Err(not_a_log(e, up.format.as_deref()));
            }
            Err(e) => {
                self.release_blob(&up.sha256).await?;
                return Err(e);
            }
        };
        let Some((start, end)) = log.span() else {
            self.release_blob(&up.sha256).await?;
            return Err(ApiError::invalid(
                "file",
                format!(
                    "the file decodes as {} but holds no samples; upload a log with data",
                    log.format
                ),
            ));
        };
        let vehicle_id = self.ensure_vehicle(p.fleet_id, &up.vehicle).await?;
        let id = new_id();
        let warnings = serde_json::to_string(&log.warnings)
            .map_err(|e| ApiError::internal(format!("cannot encode warnings: {e}")))?;
        let metadata = serde_json::to_string(&log.metadata)
            .map_err(|e| ApiError::internal(format!("cannot encode metadata: {e}")))?;
        let inserted = sqlx::query(
            "INSERT INTO logs (id, fleet_id, vehicle_id, sha256, file_name, format, bytes, \
             uploaded_at, start_s, end_s, channel_count, warnings_json, metadata_json) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) \
             ON CONFLICT (fleet_id, sha256) DO NOTHING",
        )
        .bind(&id)
        .bind(p.fleet_id)
        .bind(vehicle_id)
        .bind(&up.sha256)
        .bind(&up.file_name)
        .bind(&log.format)
        .bind(stored.bytes as i64)
        .bind(now_rfc3339())
        .bind(start)
        .bind(end)
        .bind(log.channels.len() as i64)
        .bind(warnings)
        .bind(metadata)
        .execute(&self.inner.db)
        .await?
        .rows_affected();
        let format = log.format.clone();
        logcache::put(&dir, &up.sha256, &format, Arc::new(log));
        if inserted == 0 {
            // Another process stored the same bytes for this fleet meanwhile.
            if let Some(existing) = self.log_id_of(p.fleet_id, &up.sha256).await? {
                return Ok(pb::UploadLogResponse {
                    log_id: existing,
                    sha256: up.sha256,
                    bytes: stored.bytes,
                    already_stored: true,
                });
            }
        }
        tracing::info!(
            log_id = %id, fleet = %p.fleet, sha256 = %up.sha256, bytes = stored.bytes, %format,
            streamed_decode = early_used,
            stored_ms = stored_after.as_millis() as u64,
            total_ms = started.elapsed().as_millis() as u64,
            "log stored"
        );
        Ok(pb::UploadLogResponse {
            log_id: id,
            sha256: up.sha256,
            bytes: stored.bytes,
            already_stored: false,
        })
    }

    /// One log of the caller's fleet.
    pub async fn get_log(&self, p: &Principal, req: pb::GetLogRequest) -> ApiResult<pb::Log> {
        p.require(Role::Read)?;
        let row = sqlx::query_as::<_, LogRow>(concat!(
            select_logs!(),
            " WHERE l.fleet_id = ? AND l.id = ?"
        ))
        .bind(p.fleet_id)
        .bind(req.log_id.trim())
        .fetch_optional(&self.inner.db)
        .await?;
        row.map(LogRow::into_pb)
            .ok_or_else(|| ApiError::not_found("log_id", "log", req.log_id.trim()))
    }

    /// Logs of the caller's fleet, filtered, newest first, paged: `page.limit` logs (default
    /// 50, at most 1000) after `page.cursor`, the `next_cursor` of the previous page (empty
    /// when there are no more). Empty filters match everything; `uploaded_after` and
    /// `uploaded_before` are RFC 3339 instants, both exclusive.
    pub async fn list_logs(
        &self,
        p: &Principal,
        req: pb::ListLogsRequest,
    ) -> ApiResult<pb::ListLogsResponse> {
        p.require(Role::Read)?;
        let vehicle = Some(req.vehicle.trim()).filter(|v| !v.is_empty());
        let format = Some(req.format.trim()).filter(|v| !v.is_empty());
        if let Some(f) = format {
            let known: Vec<&'static str> =
                sysid_plugins::decoders().iter().map(|d| d.id()).collect();
            if !known.contains(&f) {
                return Err(ApiError::invalid(
                    "format",
                    format!("unknown format `{f}`; known: {}", known.join(", ")),
                ));
            }
        }
        let after = parse_instant("uploaded_after", &req.uploaded_after)?;
        let before = parse_instant("uploaded_before", &req.uploaded_before)?;
        let page = req.page.unwrap_or_default();
        let limit = match page.limit {
            0 => DEFAULT_PAGE,
            n if n <= MAX_PAGE => n,
            n => {
                return Err(ApiError::invalid(
                    "page.limit",
                    format!("{n} is more than the {MAX_PAGE} logs a page may hold"),
                ));
            }
        };
        let cursor = Some(page.cursor.trim()).filter(|c| !c.is_empty());
        if let Some(c) = cursor
            && !(c.len() == 32 && c.bytes().all(|b| b.is_ascii_hexdigit()))
        {
            return Err(ApiError::invalid(
                "page.cursor",
                "not a cursor this server gave out; pass `next_cursor` of the previous page \
                 unchanged, or nothing for the first page",
            ));
        }
        // Ids are UUID v7, so descending id is newest first and the last id is the cursor.
        let mut rows = sqlx::query_as::<_, LogRow>(concat!(
            select_logs!(),
            " WHERE l.fleet_id = ? \
              AND (? IS NULL OR v.name = ?) \
              AND (? IS NULL OR l.format = ?) \
              AND (? IS NULL OR unixepoch(l.uploaded_at, 'subsec') > ?) \
              AND (? IS NULL OR unixepoch(l.uploaded_at, 'subsec') < ?) \
              AND (? IS NULL OR l.id < ?) \
              ORDER BY l.id DESC LIMIT ?"
        ))
        .bind(p.fleet_id)
        .bind(vehicle)
        .bind(vehicle)
        .bind(format)
        .bind(format)
        .bind(after)
        .bind(after)
        .bind(before)
        .bind(before)
        .bind(cursor)
        .bind(cursor)
        .bind(i64::from(limit) + 1)
        .fetch_all(&self.inner.db)
        .await?;
        let more = rows.len() > limit as usize;
        rows.truncate(limit as usize);
        let next_cursor = if more {
            rows.last().map(|r| r.id.clone()).unwrap_or_default()
        } else {
            String::new()
        };
        Ok(pb::ListLogsResponse {
            logs: rows.into_iter().map(LogRow::into_pb).collect(),
            next_cursor,
        })
    }

    /// The channels of a stored log, as `sysid channels` lists them.
    pub async fn list_channels(
        &self,
        p: &Principal,
        req: pb::ListChannelsRequest,
    ) -> ApiResult<pb::ListChannelsResponse> {
        p.require(Role::Read)?;
        let log = self.load_log(p.fleet_id, req.log_id.trim()).await?;
        let channels = log
            .channels
            .iter()
            .map(|c| pb::ChannelInfo {
                name: c.name.clone(),
                samples: c.len() as u64,
                rate_hz: c.rate_hz(),
                unit: c.unit.clone().unwrap_or_default(),
                start: c.time.first().copied().unwrap_or_default(),
                end: c.time.last().copied().unwrap_or_default(),
            })
            .collect();
        Ok(pb::ListChannelsResponse { channels })
    }

    /// A window of one channel, decimated for plotting: at most `max_points` (default 2000,
    /// 2 to 100000) points by min/max bucketing, so spikes survive. The window defaults to the
    /// channel's span and is clipped to it; one entirely outside is refused naming `window`.
    pub async fn get_channel_data(
        &self,
        p: &Principal,
        req: pb::GetChannelDataRequest,
    ) -> ApiResult<pb::ChannelData> {
        p.require(Role::Read)?;
        let max_points = match req.max_points {
            0 => DEFAULT_POINTS,
            n if (2..=MAX_POINTS).contains(&n) => n,
            n => {
                return Err(ApiError::invalid(
                    "max_points",
                    format!(
                        "{n} points asked; ask for 2 to {MAX_POINTS} (0 means {DEFAULT_POINTS})"
                    ),
                ));
            }
        } as usize;
        let log = self.load_log(p.fleet_id, req.log_id.trim()).await?;
        let channel = log
            .require(&req.channel)
            .map_err(|e| ApiError::from(e).with_field("channel"))?;
        let name = channel.name.clone();
        let unit = channel.unit.clone().unwrap_or_default();
        let (Some(&lo), Some(&hi)) = (channel.time.first(), channel.time.last()) else {
            return Ok(pb::ChannelData {
                channel: name,
                unit,
                ..pb::ChannelData::default()
            });
        };
        let (start, end) = check_window(req.window.as_ref(), lo, hi)?;
        let a = channel.time.partition_point(|&t| t < start);
        let z = channel.time.partition_point(|&t| t <= end);
        let (time, values, decimated) = if z - a > INLINE_DECIMATION {
            let log = Arc::clone(&log);
            let channel_name = name.clone();
            tokio::task::spawn_blocking(move || match log.channel(&channel_name) {
                Some(c) => decimate(&c.time[a..z], &c.values[a..z], max_points),
                None => (Vec::new(), Vec::new(), false),
            })
            .await
            .map_err(|e| ApiError::internal(format!("decimation stopped: {e}")))?
        } else {
            decimate(&channel.time[a..z], &channel.values[a..z], max_points)
        };
        Ok(pb::ChannelData {
            channel: name,
            unit,
            time,
            values,
            decimated,
        })
    }

    /// Deletes a log record (needs a write token). The blob goes when no log of any fleet
    /// refers to it; jobs and models keep the log id as provenance.
    pub async fn delete_log(
        &self,
        p: &Principal,
        req: pb::DeleteLogRequest,
    ) -> ApiResult<pb::DeleteLogResponse> {
        p.require(Role::Write)?;
        let id = req.log_id.trim();
        let sha: Option<String> =
            sqlx::query_scalar("SELECT sha256 FROM logs WHERE fleet_id = ? AND id = ?")
                .bind(p.fleet_id)
                .bind(id)
                .fetch_optional(&self.inner.db)
                .await?;
        let Some(sha) = sha else {
            return Err(ApiError::not_found("log_id", "log", id));
        };
        let lock = logcache::blob_lock(&self.inner.config.blob_dir(), &sha);
        let _held = lock.lock().await;
        let deleted = sqlx::query("DELETE FROM logs WHERE fleet_id = ? AND id = ?")
            .bind(p.fleet_id)
            .bind(id)
            .execute(&self.inner.db)
            .await?
            .rows_affected();
        if deleted == 0 {
            return Err(ApiError::not_found("log_id", "log", id));
        }
        self.release_blob(&sha).await?;
        tracing::info!(log_id = %id, fleet = %p.fleet, "log deleted");
        Ok(pb::DeleteLogResponse {})
    }

    /// The decoded log `log_id` of fleet `fleet_id` (from a cache when recently used), for
    /// job validation, fits and channel data. `NotFound` naming `log_id` when absent.
    /// Decoding runs on the CPU pool.
    pub async fn load_log(&self, fleet_id: i64, log_id: &str) -> ApiResult<Arc<FlightLog>> {
        let row: Option<(String, String)> =
            sqlx::query_as("SELECT sha256, format FROM logs WHERE fleet_id = ? AND id = ?")
                .bind(fleet_id)
                .bind(log_id)
                .fetch_optional(&self.inner.db)
                .await?;
        let Some((sha, format)) = row else {
            return Err(ApiError::not_found("log_id", "log", log_id));
        };
        let dir = self.inner.config.blob_dir();
        if let Some(log) = logcache::get(&dir, &sha, &format) {
            return Ok(log);
        }
        let log = match self.decode_blob(&sha, Some(format.clone())).await? {
            Ok(log) => Arc::new(log),
            Err(e) => {
                return Err(ApiError {
                    code: Code::FailedPrecondition,
                    message: format!(
                        "stored log `{log_id}` no longer decodes as {format}: {e}; upload it \
                         again or report this"
                    ),
                    field: Some("log_id".into()),
                });
            }
        };
        logcache::put(&dir, &sha, &format, Arc::clone(&log));
        Ok(log)
    }

    /// The file of the blob behind log `log_id` of fleet `fleet_id` when blobs are in a local
    /// directory (`None` for remote stores). `NotFound` naming `log_id` when absent.
    pub async fn log_blob_path(
        &self,
        fleet_id: i64,
        log_id: &str,
    ) -> ApiResult<Option<std::path::PathBuf>> {
        let sha = self
            .log_sha(fleet_id, log_id)
            .await?
            .ok_or_else(|| ApiError::not_found("log_id", "log", log_id))?;
        Ok(self.inner.blobs.local_path(&sha))
    }

    async fn log_sha(&self, fleet_id: i64, log_id: &str) -> ApiResult<Option<String>> {
        Ok(
            sqlx::query_scalar("SELECT sha256 FROM logs WHERE fleet_id = ? AND id = ?")
                .bind(fleet_id)
                .bind(log_id)
                .fetch_optional(&self.inner.db)
                .await?,
        )
    }

    async fn log_id_of(&self, fleet_id: i64, sha256: &str) -> ApiResult<Option<String>> {
        Ok(
            sqlx::query_scalar("SELECT id FROM logs WHERE fleet_id = ? AND sha256 = ?")
                .bind(fleet_id)
                .bind(sha256)
                .fetch_optional(&self.inner.db)
                .await?,
        )
    }

    /// Removes blob `sha256` (row, file and cached decodes) when no log refers to it. The
    /// caller holds the blob's lock.
    async fn release_blob(&self, sha256: &str) -> ApiResult<()> {
        let removed = sqlx::query(
            "DELETE FROM blobs WHERE sha256 = ? \
             AND NOT EXISTS (SELECT 1 FROM logs WHERE sha256 = ?)",
        )
        .bind(sha256)
        .bind(sha256)
        .execute(&self.inner.db)
        .await?
        .rows_affected();
        if removed > 0 {
            self.inner.blobs.delete(sha256).await?;
            logcache::evict(&self.inner.config.blob_dir(), sha256);
        }
        Ok(())
    }

    /// Decodes blob `sha256` on the CPU pool. The outer error is the server's (blob missing,
    /// pool gone, decoder panic); the inner one is the decoder's verdict on the bytes.
    async fn decode_blob(&self, sha256: &str, format: Option<String>) -> ApiResult<Decoded> {
        let path = self.inner.blobs.local_path(sha256);
        let bytes = match &path {
            Some(path) => {
                if !tokio::fs::try_exists(path).await.unwrap_or(false) {
                    return Err(ApiError::internal(format!(
                        "the blob {sha256} is missing from the blob store"
                    )));
                }
                None
            }
            None => Some(self.inner.blobs.get(sha256).await?),
        };
        let (tx, rx) = tokio::sync::oneshot::channel();
        self.inner.cpu.spawn(move || {
            let options = DecodeOptions::default();
            let result = std::panic::catch_unwind(AssertUnwindSafe(|| match (&path, &bytes) {
                (Some(path), _) => sysid_plugins::decode_file(path, format.as_deref(), &options),
                (None, Some(bytes)) => {
                    sysid_plugins::decode_bytes(bytes, format.as_deref(), &options)
                }
                (None, None) => Err(sysid_core::Error::Internal("no blob to decode".into())),
            }));
            let _ = tx.send(result);
        });
        match rx.await {
            Ok(Ok(decoded)) => Ok(decoded),
            Ok(Err(_)) => Err(ApiError::internal(format!(
                "a decoder panicked on blob {sha256}; this is a bug, please report it"
            ))),
            Err(_) => Err(ApiError::new(
                Code::Unavailable,
                "the CPU pool stopped before decoding finished; try again",
            )),
        }
    }
}

/// The refusal of an upload that no decoder reads, naming `metadata.format` when the client
/// chose the decoder and `chunk` (the bytes) otherwise.
fn not_a_log(e: sysid_core::Error, format: Option<&str>) -> ApiError {
    let api = ApiError::from(e);
    match api.code {
        Code::InvalidArgument | Code::FailedPrecondition => {
            let field = if format.is_some() {
                "metadata.format"
            } else {
                "file"
            };
            ApiError::invalid(
                field,
                format!("the file is not a log sysid can read: {}", api.message),
            )
        }
        _ => api,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use std::path::{Path, PathBuf};

    use futures::StreamExt;
    use sha2::{Digest, Sha256};

    use super::*;
    use crate::config::Config;

    const DRYER: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/fixtures/datasets/daisy/dryer.dat"
    );

    struct Fixture {
        _dir: tempfile::TempDir,
        app: App,
        writer: Principal,
        reader: Principal,
        other: Principal,
    }

    async fn fixture_with(config: impl FnOnce(Config) -> Config) -> Fixture {
        let dir = tempfile::tempdir().unwrap();
        let app = App::open(config(Config {
            data_dir: dir.path().into(),
            workers: 1,
            ..Config::default()
        }))
        .await
        .unwrap();
        let mut principals = Vec::new();
        for (fleet, role) in [
            ("alpha", Role::Write),
            ("alpha", Role::Read),
            ("bravo", Role::Write),
        ] {
            let t = app.bootstrap_token(fleet, role, "").await.unwrap();
            principals.push(app.authenticate(Some(&t.token)).await.unwrap());
        }
        let other = principals.pop().unwrap();
        let reader = principals.pop().unwrap();
        let writer = principals.pop().unwrap();
        Fixture {
            _dir: dir,
            app,
            writer,
            reader,
            other,
        }
    }

    async fn fixture() -> Fixture {
        fixture_with(|c| c).await
    }

    fn sha(bytes: &[u8]) -> String {
        hex::encode(Sha256::digest(bytes))
    }

    fn meta(vehicle: &str, bytes: &[u8]) -> pb::UploadMetadata {
        pb::UploadMetadata {
            vehicle: vehicle.into(),
            file_name: "flight.csv".into(),
            size: bytes.len() as u64,
            sha256: sha(bytes),
            format: String::new(),
        }
    }

    /// The bytes in chunks of `chunk` bytes, as a client would stream them.
    fn stream(
        bytes: &[u8],
        chunk: usize,
    ) -> futures::stream::Iter<std::vec::IntoIter<ApiResult<Bytes>>> {
        let parts: Vec<ApiResult<Bytes>> = bytes
            .chunks(chunk)
            .map(|c| Ok(Bytes::copy_from_slice(c)))
            .collect();
        futures::stream::iter(parts)
    }

    async fn upload(
        f: &Fixture,
        p: &Principal,
        vehicle: &str,
        bytes: &[u8],
    ) -> ApiResult<pb::UploadLogResponse> {
        f.app
            .upload_log(p, meta(vehicle, bytes), stream(bytes, 1000))
            .await
    }

    /// A CSV log `t,x` of `n` samples at 100 Hz with `x = f(k)`.
    fn csv(n: usize, f: impl Fn(usize) -> f64) -> Vec<u8> {
        let mut s = String::from("t,x\n");
        for k in 0..n {
            s.push_str(&format!("{},{}\n", k as f64 * 0.01, f(k)));
        }
        s.into_bytes()
    }

    fn files_under(dir: &Path) -> Vec<PathBuf> {
        let mut out = Vec::new();
        let mut todo = vec![dir.to_path_buf()];
        while let Some(d) = todo.pop() {
            for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
                if e.path().is_dir() {
                    todo.push(e.path());
                } else {
                    out.push(e.path());
                }
            }
        }
        out
    }

    async fn count(app: &App, table: &str) -> i64 {
        let sql = match table {
            "logs" => "SELECT COUNT(*) FROM logs",
            "blobs" => "SELECT COUNT(*) FROM blobs",
            "vehicles" => "SELECT COUNT(*) FROM vehicles",
            _ => unreachable!(),
        };
        sqlx::query_scalar(sql).fetch_one(app.db()).await.unwrap()
    }

    /// Nothing of a refused upload remains: no log, no blob row, no file (staging or final).
    async fn assert_nothing_stored(f: &Fixture) {
        assert_eq!(count(&f.app, "logs").await, 0);
        assert_eq!(count(&f.app, "blobs").await, 0);
        assert_eq!(count(&f.app, "vehicles").await, 0);
        let files = files_under(&f.app.config().blob_dir());
        assert!(files.is_empty(), "left behind: {files:?}");
    }

    fn field<T: std::fmt::Debug>(r: ApiResult<T>) -> (Code, String) {
        let e = r.unwrap_err();
        (e.code, e.field.clone().unwrap_or_default())
    }

    #[tokio::test]
    async fn a_real_dryer_log_is_stored_under_its_digest_and_described() {
        let f = fixture().await;
        let bytes = std::fs::read(DRYER).unwrap();
        let up = upload(&f, &f.writer, "dryer-1", &bytes).await.unwrap();
        // `sha256sum tests/fixtures/datasets/daisy/dryer.dat` (also in tests/fixtures/README.md).
        assert_eq!(
            up.sha256,
            "adcb2f5a1d9e174d08dd49f7f037626745b5e69cbda0bc1e8dca2a7c687d4538"
        );
        assert_eq!((up.bytes, up.already_stored), (35_000, false));
        let blob = f.app.config().blob_dir().join("sha256").join(&up.sha256);
        assert_eq!(std::fs::read(&blob).unwrap(), bytes);
        assert_eq!(files_under(&f.app.config().blob_dir()), vec![blob]);

        let log = f
            .app
            .get_log(
                &f.reader,
                pb::GetLogRequest {
                    log_id: up.log_id.clone(),
                },
            )
            .await
            .unwrap();
        assert_eq!(log.vehicle, "dryer-1");
        assert_eq!(log.format, "csv");
        assert_eq!(log.file_name, "flight.csv");
        assert_eq!(log.channel_count, 2);
        // Headerless, no time column: 1000 rows at the assumed Ts = 1 s, with a warning.
        assert_eq!((log.start, log.end), (0.0, 999.0));
        assert!(
            log.warnings.iter().any(|w| w.contains("--ts")),
            "{:?}",
            log.warnings
        );
        let meta: serde_json::Value = serde_json::from_str(&log.metadata_json).unwrap();
        assert!(meta.is_object());

        let channels = f
            .app
            .list_channels(
                &f.reader,
                pb::ListChannelsRequest {
                    log_id: up.log_id.clone(),
                },
            )
            .await
            .unwrap()
            .channels;
        let names: Vec<&str> = channels.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["c1", "c2"]);
        assert_eq!(channels[0].samples, 1000);
        assert_eq!(channels[0].rate_hz, Some(1.0));
        assert_eq!((channels[1].start, channels[1].end), (0.0, 999.0));

        let loaded = f.app.load_log(f.writer.fleet_id, &up.log_id).await.unwrap();
        // First row of dryer.dat: `6.4100000e+00 4.7660989e+00`.
        assert_eq!(loaded.channels[0].values[0], 6.41);
        assert_eq!(loaded.channels[1].values[0], 4.7660989);
    }

    #[tokio::test]
    async fn the_same_bytes_are_stored_once_per_fleet_and_once_on_disk() {
        let f = fixture().await;
        let bytes = csv(50, |k| k as f64);
        let first = upload(&f, &f.writer, "a1", &bytes).await.unwrap();
        let again = upload(&f, &f.writer, "a2", &bytes).await.unwrap();
        assert!(again.already_stored);
        assert_eq!(again.log_id, first.log_id);
        let other = upload(&f, &f.other, "b1", &bytes).await.unwrap();
        assert!(!other.already_stored);
        assert_ne!(other.log_id, first.log_id);
        assert_eq!(count(&f.app, "logs").await, 2);
        assert_eq!(count(&f.app, "blobs").await, 1);
        assert_eq!(files_under(&f.app.config().blob_dir()).len(), 1);
        // The repeat did not register its vehicle: nothing but the answer changed.
        assert_eq!(count(&f.app, "vehicles").await, 2);
    }

    #[tokio::test]
    async fn a_wrong_digest_is_refused_naming_metadata_sha256_and_nothing_is_stored() {
        let f = fixture().await;
        let bytes = csv(20, |k| k as f64);
        let mut m = meta("a1", &bytes);
        m.sha256 = sha(b"something else");
        let r = f.app.upload_log(&f.writer, m, stream(&bytes, 7)).await;
        assert_eq!(field(r), (Code::InvalidArgument, "metadata.sha256".into()));
        assert_nothing_stored(&f).await;
    }

    #[tokio::test]
    async fn fewer_or_more_bytes_than_declared_are_refused_naming_metadata_size() {
        let f = fixture().await;
        let bytes = csv(20, |k| k as f64);
        for declared in [bytes.len() as u64 - 1, bytes.len() as u64 + 1] {
            let mut m = meta("a1", &bytes);
            m.size = declared;
            let r = f.app.upload_log(&f.writer, m, stream(&bytes, 64)).await;
            assert_eq!(field(r), (Code::InvalidArgument, "metadata.size".into()));
            assert_nothing_stored(&f).await;
        }
    }

    #[tokio::test]
    async fn an_oversize_declaration_is_refused_before_a_byte_is_read() {
        let f = fixture_with(|c| Config {
            max_upload_bytes: 100,
            ..c
        })
        .await;
        let bytes = csv(20, |k| k as f64);
        let never_polled =
            futures::stream::poll_fn(|_| -> std::task::Poll<Option<ApiResult<Bytes>>> {
                panic!("the upload read a byte of an oversize file")
            });
        let e = f
            .app
            .upload_log(&f.writer, meta("a1", &bytes), never_polled)
            .await
            .unwrap_err();
        assert_eq!(e.code, Code::ResourceExhausted);
        assert_eq!(e.field.as_deref(), Some("metadata.size"));
        assert!(e.message.contains("100"), "{e}");
        assert_nothing_stored(&f).await;
        // A lying declaration is caught while streaming, before the limit is passed.
        let mut m = meta("a1", &bytes);
        m.size = 100;
        let r = f.app.upload_log(&f.writer, m, stream(&bytes, 30)).await;
        assert_eq!(field(r), (Code::InvalidArgument, "metadata.size".into()));
        assert_nothing_stored(&f).await;
    }

    #[tokio::test]
    async fn an_interrupted_stream_leaves_no_row_no_blob_and_no_staging_file() {
        let f = fixture().await;
        // Larger than one object-store part, so a staging file exists when the stream breaks.
        let bytes = csv(1_000_000, |k| k as f64);
        assert!(bytes.len() > 9 << 20);
        let broken = stream(&bytes[..(9 << 20)], 1 << 16).chain(futures::stream::iter(vec![Err(
            ApiError::new(Code::Cancelled, "client went away"),
        )]));
        let e = f
            .app
            .upload_log(&f.writer, meta("a1", &bytes), broken)
            .await
            .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("chunk"));
        assert!(e.message.contains("nothing was stored"), "{e}");
        assert_nothing_stored(&f).await;
    }

    #[tokio::test]
    async fn with_every_streaming_slot_busy_the_stored_file_is_decoded_the_same() {
        let f = fixture().await;
        let bytes = csv(5000, |k| (k as f64 * 0.1).sin());
        let streamed = upload(&f, &f.writer, "a1", &bytes).await.unwrap();
        let mut other = bytes.clone();
        other.extend_from_slice(b"5000,0.5\n");
        // Other tests may hold slots meanwhile: this waits for all of them.
        let held = Arc::clone(&STREAM_DECODES)
            .acquire_many_owned(stream_slots() as u32)
            .await
            .unwrap();
        assert_eq!(STREAM_DECODES.available_permits(), 0);
        let after = upload(&f, &f.writer, "a1", &other).await.unwrap();
        drop(held);
        let a = f
            .app
            .load_log(f.writer.fleet_id, &streamed.log_id)
            .await
            .unwrap();
        let b = f
            .app
            .load_log(f.writer.fleet_id, &after.log_id)
            .await
            .unwrap();
        assert_eq!(a.channels[0].values[..], b.channels[0].values[..5000]);
        assert_eq!(b.channels[0].len(), 5001);
    }

    #[tokio::test]
    async fn a_truncated_file_gets_the_decoders_error_with_its_offset() {
        let f = fixture().await;
        let mut bytes = csv(1000, |k| k as f64);
        // Cut in the middle of a row's last cell: `999,9` then a row with one field.
        bytes.extend_from_slice(b"1000");
        let e = upload(&f, &f.writer, "a1", &bytes).await.unwrap_err();
        assert_eq!(e.field.as_deref(), Some("file"), "{e}");
        assert!(e.message.contains("csv"), "{e}");
        assert!(e.message.contains("line 1002 has 1 fields"), "{e}");
        let offset = (bytes.len() - 4).to_string();
        assert!(e.message.contains(&offset), "no offset {offset} in: {e}");
        assert_nothing_stored(&f).await;
    }

    #[tokio::test]
    async fn a_file_no_decoder_reads_with_a_wrong_digest_is_refused_for_the_digest() {
        // The streaming decoder refuses the bytes long before the stream ends; the answer
        // still waits for the size and digest checks, which come first.
        let f = fixture().await;
        let junk = vec![0u8; 3 << 20];
        let mut m = meta("a1", &junk);
        m.sha256 = sha(b"something else");
        let r = f.app.upload_log(&f.writer, m, stream(&junk, 1 << 16)).await;
        assert_eq!(field(r), (Code::InvalidArgument, "metadata.sha256".into()));
        assert_nothing_stored(&f).await;
    }

    #[tokio::test]
    async fn bytes_no_decoder_reads_are_refused_and_not_kept() {
        let f = fixture().await;
        let junk: Vec<u8> = (0..5000u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8 | 1)
            .chain([0u8])
            .collect();
        let r = upload(&f, &f.writer, "a1", &junk).await;
        let e = r.unwrap_err();
        assert_eq!(
            (e.code, e.field.as_deref()),
            (Code::InvalidArgument, Some("file")),
            "{e}"
        );
        assert!(e.message.contains("no format sysid reads"), "{e}");
        assert_nothing_stored(&f).await;

        // Naming a decoder that refuses the bytes blames the format.
        let bytes = csv(20, |k| k as f64);
        let mut m = meta("a1", &bytes);
        m.format = "ulog".into();
        let r = f.app.upload_log(&f.writer, m, stream(&bytes, 64)).await;
        assert_eq!(field(r), (Code::InvalidArgument, "metadata.format".into()));
        assert_nothing_stored(&f).await;
    }

    #[tokio::test]
    async fn a_refused_decode_keeps_a_blob_that_another_fleet_uses() {
        let f = fixture().await;
        let bytes = csv(20, |k| k as f64);
        upload(&f, &f.other, "b1", &bytes).await.unwrap();
        let mut m = meta("a1", &bytes);
        m.format = "ulog".into();
        assert!(
            f.app
                .upload_log(&f.writer, m, stream(&bytes, 64))
                .await
                .is_err()
        );
        assert_eq!(count(&f.app, "blobs").await, 1);
        assert_eq!(files_under(&f.app.config().blob_dir()).len(), 1);
    }

    #[tokio::test]
    async fn metadata_is_checked_before_reading_and_names_the_field() {
        let f = fixture().await;
        let bytes = csv(20, |k| k as f64);
        type Change = fn(&mut pb::UploadMetadata);
        let cases: Vec<(Change, &str)> = vec![
            (|m| m.vehicle.clear(), "metadata.vehicle"),
            (|m| m.vehicle = "a/b".into(), "metadata.vehicle"),
            (|m| m.sha256 = m.sha256.to_uppercase(), "metadata.sha256"),
            (|m| m.sha256.clear(), "metadata.sha256"),
            (|m| m.size = 0, "metadata.size"),
            (|m| m.format = "xlsx".into(), "metadata.format"),
            (|m| m.file_name = "a\nb".into(), "metadata.file_name"),
        ];
        for (change, want) in cases {
            let mut m = meta("a1", &bytes);
            change(&mut m);
            let r = f.app.upload_log(&f.writer, m, stream(&bytes, 64)).await;
            assert_eq!(field(r), (Code::InvalidArgument, want.into()));
        }
        assert_nothing_stored(&f).await;
    }

    #[tokio::test]
    async fn read_tokens_cannot_upload_or_delete() {
        let f = fixture().await;
        let bytes = csv(20, |k| k as f64);
        let r = upload(&f, &f.reader, "a1", &bytes).await;
        assert_eq!(r.unwrap_err().code, Code::PermissionDenied);
        assert_nothing_stored(&f).await;
        let up = upload(&f, &f.writer, "a1", &bytes).await.unwrap();
        let r = f
            .app
            .delete_log(
                &f.reader,
                pb::DeleteLogRequest {
                    log_id: up.log_id.clone(),
                },
            )
            .await;
        assert_eq!(r.unwrap_err().code, Code::PermissionDenied);
        assert_eq!(count(&f.app, "logs").await, 1);
    }

    #[tokio::test]
    async fn another_fleets_log_is_not_found_by_every_call() {
        let f = fixture().await;
        let bytes = csv(20, |k| k as f64);
        let id = upload(&f, &f.writer, "a1", &bytes).await.unwrap().log_id;
        let o = &f.other;
        let nf = (Code::NotFound, "log_id".to_string());
        assert_eq!(
            field(
                f.app
                    .get_log(o, pb::GetLogRequest { log_id: id.clone() })
                    .await
            ),
            nf
        );
        assert_eq!(
            field(
                f.app
                    .list_channels(o, pb::ListChannelsRequest { log_id: id.clone() })
                    .await
            ),
            nf
        );
        let data = pb::GetChannelDataRequest {
            log_id: id.clone(),
            channel: "x".into(),
            ..Default::default()
        };
        assert_eq!(field(f.app.get_channel_data(o, data).await), nf);
        assert_eq!(
            field(
                f.app
                    .delete_log(o, pb::DeleteLogRequest { log_id: id.clone() })
                    .await
            ),
            nf
        );
        assert_eq!(field(f.app.load_log(o.fleet_id, &id).await), nf);
        assert!(
            f.app
                .list_logs(o, pb::ListLogsRequest::default())
                .await
                .unwrap()
                .logs
                .is_empty()
        );
        assert_eq!(count(&f.app, "logs").await, 1);
    }

    #[tokio::test]
    async fn logs_are_listed_newest_first_by_vehicle_format_and_time_in_pages() {
        let f = fixture().await;
        let mut ids = Vec::new();
        for i in 0..5 {
            let vehicle = if i % 2 == 0 { "even" } else { "odd" };
            let up = upload(&f, &f.writer, vehicle, &csv(10 + i, |k| k as f64))
                .await
                .unwrap();
            sqlx::query("UPDATE logs SET uploaded_at = ? WHERE id = ?")
                .bind(format!(
                    "2026-01-0{}T00:00:00.{}Z",
                    i + 1,
                    if i == 2 { "5" } else { "000" }
                ))
                .bind(&up.log_id)
                .execute(f.app.db())
                .await
                .unwrap();
            ids.push(up.log_id);
        }
        upload(&f, &f.other, "even", &csv(99, |k| k as f64))
            .await
            .unwrap();
        let list = |req: pb::ListLogsRequest| {
            let app = f.app.clone();
            let p = f.reader.clone();
            async move { app.list_logs(&p, req).await }
        };
        let ids_of = |r: &pb::ListLogsResponse| -> Vec<String> {
            r.logs.iter().map(|l| l.log_id.clone()).collect()
        };
        let newest_first: Vec<String> = ids.iter().rev().cloned().collect();

        let all = list(pb::ListLogsRequest::default()).await.unwrap();
        assert_eq!(ids_of(&all), newest_first);
        assert!(all.next_cursor.is_empty());

        let odd = list(pb::ListLogsRequest {
            vehicle: "odd".into(),
            ..Default::default()
        })
        .await
        .unwrap();
        assert_eq!(ids_of(&odd), [ids[3].clone(), ids[1].clone()]);
        assert!(odd.logs.iter().all(|l| l.vehicle == "odd"));

        let csv_only = list(pb::ListLogsRequest {
            format: "csv".into(),
            ..Default::default()
        })
        .await
        .unwrap();
        assert_eq!(csv_only.logs.len(), 5);
        let ulog = list(pb::ListLogsRequest {
            format: "ulog".into(),
            ..Default::default()
        })
        .await
        .unwrap();
        assert!(ulog.logs.is_empty());

        // Exclusive bounds, any offset: 01:00+01:00 is midnight UTC of the 2nd; the third
        // log's half second counts.
        let window = list(pb::ListLogsRequest {
            uploaded_after: "2026-01-02T01:00:00+01:00".into(),
            uploaded_before: "2026-01-05T00:00:00Z".into(),
            ..Default::default()
        })
        .await
        .unwrap();
        assert_eq!(ids_of(&window), [ids[3].clone(), ids[2].clone()]);
        let half = list(pb::ListLogsRequest {
            uploaded_after: "2026-01-03T00:00:00.4Z".into(),
            uploaded_before: "2026-01-03T00:00:00.6Z".into(),
            ..Default::default()
        })
        .await
        .unwrap();
        assert_eq!(ids_of(&half), [ids[2].clone()]);

        let mut seen = Vec::new();
        let mut cursor = String::new();
        let mut pages = 0;
        loop {
            let page = list(pb::ListLogsRequest {
                page: Some(pb::Page {
                    limit: 2,
                    cursor: cursor.clone(),
                }),
                ..Default::default()
            })
            .await
            .unwrap();
            pages += 1;
            assert!(page.logs.len() <= 2);
            seen.extend(ids_of(&page));
            if page.next_cursor.is_empty() {
                break;
            }
            cursor = page.next_cursor;
        }
        assert_eq!((pages, seen), (3, newest_first));

        for (req, want) in [
            (
                pb::ListLogsRequest {
                    uploaded_after: "yesterday".into(),
                    ..Default::default()
                },
                "uploaded_after",
            ),
            (
                pb::ListLogsRequest {
                    uploaded_before: "2026-13-01T00:00:00Z".into(),
                    ..Default::default()
                },
                "uploaded_before",
            ),
            (
                pb::ListLogsRequest {
                    format: "xlsx".into(),
                    ..Default::default()
                },
                "format",
            ),
            (
                pb::ListLogsRequest {
                    page: Some(pb::Page {
                        limit: 1001,
                        cursor: String::new(),
                    }),
                    ..Default::default()
                },
                "page.limit",
            ),
            (
                pb::ListLogsRequest {
                    page: Some(pb::Page {
                        limit: 0,
                        cursor: "' OR 1=1 --".into(),
                    }),
                    ..Default::default()
                },
                "page.cursor",
            ),
        ] {
            assert_eq!(
                field(list(req).await),
                (Code::InvalidArgument, want.to_string())
            );
        }
    }

    #[tokio::test]
    async fn channel_data_is_decimated_by_min_max_and_keeps_a_one_sample_spike() {
        let f = fixture().await;
        // 20 000 samples of a slow sine with one spike of 50 at sample 12 345.
        let bytes = csv(20_000, |k| {
            if k == 12_345 {
                50.0
            } else {
                (k as f64 * 1e-3).sin()
            }
        });
        let id = upload(&f, &f.writer, "a1", &bytes).await.unwrap().log_id;
        let req = |window: Option<pb::Window>, max_points: u32, channel: &str| {
            pb::GetChannelDataRequest {
                log_id: id.clone(),
                channel: channel.into(),
                window,
                max_points,
            }
        };
        let data = f
            .app
            .get_channel_data(&f.reader, req(None, 100, "x"))
            .await
            .unwrap();
        assert!(data.decimated);
        assert!(
            data.time.len() <= 100 && data.time.len() >= 98,
            "{}",
            data.time.len()
        );
        assert_eq!(data.time.len(), data.values.len());
        assert!(data.time.windows(2).all(|w| w[0] < w[1]));
        assert!(data.values.contains(&50.0));
        // Spike at t = 123.45 s survives at its own time.
        let at = data.values.iter().position(|&v| v == 50.0).unwrap();
        assert!((data.time[at] - 123.45).abs() < 1e-9);
        // The extremes of the sine (±1 within 1e-3) survive too.
        let min = data.values.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!((min + 1.0).abs() < 1e-3, "{min}");

        // Default max_points (2000) and a window: 1000 samples fit undecimated, clipped ends.
        let w = pb::Window {
            start: Some(10.0),
            end: Some(19.995),
        };
        let data = f
            .app
            .get_channel_data(&f.reader, req(Some(w), 0, "x"))
            .await
            .unwrap();
        assert!(!data.decimated);
        assert_eq!(data.time.len(), 1000);
        assert!((data.time[0] - 10.0).abs() < 1e-9);
        let w = pb::Window {
            start: Some(190.0),
            end: Some(500.0),
        };
        let data = f
            .app
            .get_channel_data(&f.reader, req(Some(w), 0, "x"))
            .await
            .unwrap();
        assert_eq!(data.time.len(), 1000);

        for (w, max_points, channel, want) in [
            (
                Some(pb::Window {
                    start: Some(300.0),
                    end: None,
                }),
                0,
                "x",
                "window",
            ),
            (
                Some(pb::Window {
                    start: Some(5.0),
                    end: Some(4.0),
                }),
                0,
                "x",
                "window",
            ),
            (
                Some(pb::Window {
                    start: Some(f64::NAN),
                    end: None,
                }),
                0,
                "x",
                "window",
            ),
            (None, 1, "x", "max_points"),
            (None, 100_001, "x", "max_points"),
            (None, 0, "y", "channel"),
        ] {
            let r = f
                .app
                .get_channel_data(&f.reader, req(w, max_points, channel))
                .await;
            assert_eq!(field(r), (Code::InvalidArgument, want.to_string()));
        }
        let e = f
            .app
            .get_channel_data(&f.reader, req(None, 0, "X"))
            .await
            .unwrap_err();
        assert!(e.message.contains("did you mean `x`"), "{e}");
    }

    #[test]
    fn decimation_keeps_each_buckets_extremes_in_time_order() {
        let t: Vec<f64> = (0..10).map(f64::from).collect();
        let v = [0.0, 5.0, -1.0, 2.0, 2.0, 9.0, f64::NAN, 3.0, 1.0, 0.5];
        // 4 points: two buckets of 4.5 s: samples 0..=4 and 5..=9.
        let (tt, vv, dec) = decimate(&t, &v, 4);
        assert!(dec);
        assert_eq!(tt, [1.0, 2.0, 5.0, 9.0]);
        assert_eq!(vv[..3], [5.0, -1.0, 9.0]);
        assert_eq!(vv[3], 0.5);
        let (tt, _, dec) = decimate(&t, &v, 10);
        assert!(!dec);
        assert_eq!(tt, t);
    }

    #[tokio::test]
    async fn deleting_a_log_removes_the_blob_only_when_no_log_uses_it() {
        let f = fixture().await;
        let bytes = csv(20, |k| k as f64);
        let a = upload(&f, &f.writer, "a1", &bytes).await.unwrap().log_id;
        let b = upload(&f, &f.other, "b1", &bytes).await.unwrap().log_id;
        let blob_files = || files_under(&f.app.config().blob_dir()).len();

        f.app
            .delete_log(&f.writer, pb::DeleteLogRequest { log_id: a.clone() })
            .await
            .unwrap();
        assert_eq!(
            field(
                f.app
                    .get_log(&f.reader, pb::GetLogRequest { log_id: a.clone() })
                    .await
            )
            .0,
            Code::NotFound
        );
        assert_eq!((count(&f.app, "blobs").await, blob_files()), (1, 1));
        // The other fleet's log still decodes.
        assert_eq!(
            f.app
                .load_log(f.other.fleet_id, &b)
                .await
                .unwrap()
                .channels
                .len(),
            1
        );
        let again = f
            .app
            .delete_log(&f.writer, pb::DeleteLogRequest { log_id: a.clone() })
            .await;
        assert_eq!(field(again), (Code::NotFound, "log_id".into()));

        f.app
            .delete_log(&f.other, pb::DeleteLogRequest { log_id: b.clone() })
            .await
            .unwrap();
        assert_eq!(
            (
                count(&f.app, "logs").await,
                count(&f.app, "blobs").await,
                blob_files()
            ),
            (0, 0, 0)
        );
        assert_eq!(
            field(f.app.load_log(f.other.fleet_id, &b).await).0,
            Code::NotFound
        );
        // Uploading the bytes again after the blob went stores them afresh.
        let up = upload(&f, &f.writer, "a1", &bytes).await.unwrap();
        assert!(!up.already_stored);
        assert_eq!(blob_files(), 1);
    }
}
