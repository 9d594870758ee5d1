//! The upload form (`GET /upload`) and its multipart submission (`POST /upload`).
//!
//! A browser sends neither the file's size nor its SHA-256 up front, but `UploadLog` wants
//! both declared (and checks them). So the file part is first spooled to a temporary file under
//! the data directory while it is hashed and counted, refused as soon as it passes
//! `max_upload_bytes`, and then streamed from the spool into [`App::upload_log`] with the
//! computed size and digest. The spool file is removed however the request ends.

use std::path::{Path, PathBuf};

use axum::extract::multipart::MultipartError;
use axum::extract::{Multipart, State};
use axum::http::StatusCode;
use axum::response::Response;
use bytes::Bytes;
use futures::StreamExt;
use futures::stream::BoxStream;
use sha2::{Digest, Sha256};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use super::html::{document, esc, respond, seg, size, status_of};
use super::session::Session;
use crate::app::{App, new_id, pb};
use crate::auth::Role;
use crate::error::{ApiError, ApiResult, Code};

/// Bytes read from the spool per chunk handed to `upload_log`.
const CHUNK: usize = 256 * 1024;
/// Longest text field (`vehicle`, `format`) accepted, in bytes.
const MAX_TEXT_FIELD: usize = 1024;
/// Room for the multipart framing and the text fields on top of the file itself.
pub(crate) const FORM_OVERHEAD: u64 = 64 * 1024;

/// A spooled file, removed when dropped.
struct Spool {
    path: PathBuf,
}

impl Drop for Spool {
    fn drop(&mut self) {
        // Best effort: a file left by a crash is only a stray temporary file.
        let _ = std::fs::remove_file(&self.path);
    }
}

/// The directory of spooled uploads.
fn spool_dir(app: &App) -> PathBuf {
    app.config().data_dir.join("web-uploads")
}

/// The form, with the values of a previous attempt and `message` (escaped HTML) above it.
fn form_page(
    s: &Session,
    status: StatusCode,
    vehicle: &str,
    message: Option<&str>,
    max: u64,
) -> Response {
    let mut body = String::from("<h1>Upload a log</h1>");
    if let Some(m) = message {
        body.push_str(m);
    }
    let mut formats = String::from("<option value=\"\">detect from the contents</option>");
    for d in sysid_plugins::decoders() {
        formats.push_str(&format!(
            "<option value=\"{}\">{} — {}</option>",
            esc(d.id()),
            esc(d.id()),
            esc(d.summary())
        ));
    }
    body.push_str(&format!(
        "<form class=\"box\" method=\"post\" action=\"/upload\" enctype=\"multipart/form-data\">\
         <label for=\"vehicle\">Vehicle</label>\
         <input type=\"text\" id=\"vehicle\" name=\"vehicle\" value=\"{}\" required \
          maxlength=\"64\" pattern=\"[A-Za-z0-9_.\\-]+\" placeholder=\"copter-171\">\
         <span class=\"muted\">Letters, digits, <code>-</code>, <code>_</code> and \
          <code>.</code>; a new name registers the vehicle.</span>\
         <label for=\"file\">Log file</label>\
         <input type=\"file\" id=\"file\" name=\"file\" required>\
         <span class=\"muted\">DataFlash <code>.bin</code>, MAVLink <code>.tlog</code>, PX4 \
          <code>.ulg</code>, MCAP or CSV; at most {}.</span>\
         <label for=\"format\">Format</label><select id=\"format\" name=\"format\">{formats}\
         </select><button type=\"submit\" id=\"upload\">Upload</button></form>",
        esc(vehicle),
        esc(&size(max))
    ));
    respond(status, document("Upload a log", s.fleet(), &body))
}

/// `GET /upload`.
pub(crate) async fn upload_form(s: Session, State(app): State<App>) -> Response {
    form_page(&s, StatusCode::OK, "", None, app.config().max_upload_bytes)
}

/// What the form sent.
#[derive(Default)]
struct Submitted {
    vehicle: String,
    format: String,
    file: Option<(String, Spool, u64, String)>,
}

/// `POST /upload`.
pub(crate) async fn upload(s: Session, State(app): State<App>, multipart: Multipart) -> Response {
    let max = app.config().max_upload_bytes;
    let refuse = |vehicle: &str, e: &ApiError| {
        form_page(
            &s,
            status_of(e.code),
            vehicle,
            Some(&format!(
                "<p class=\"error\" id=\"error\">The log was not stored: {}</p>",
                super::html::error_html(e)
            )),
            max,
        )
    };
    // Read tokens are refused before a byte is spooled.
    if let Err(e) = s.p.require(Role::Write) {
        return refuse("", &e);
    }
    let sub = match read_form(&app, multipart).await {
        Ok(sub) => sub,
        Err((vehicle, e)) => return refuse(&vehicle, &e),
    };
    let Some((file_name, spool, bytes, sha256)) = sub.file else {
        return refuse(
            &sub.vehicle,
            &ApiError::invalid("file", "choose a log file to upload"),
        );
    };
    if bytes == 0 {
        return refuse(
            &sub.vehicle,
            &ApiError::invalid(
                "file",
                format!("`{file_name}` is empty; choose a log file with data"),
            ),
        );
    }
    let meta = pb::UploadMetadata {
        vehicle: sub.vehicle.clone(),
        file_name: file_name.clone(),
        size: bytes,
        sha256: sha256.clone(),
        format: sub.format.clone(),
    };
    let chunks = match read_spool(&spool.path).await {
        Ok(c) => c,
        Err(e) => return refuse(&sub.vehicle, &e),
    };
    let stored = app.upload_log(&s.p, meta, chunks).await;
    drop(spool);
    match stored {
        Ok(r) => {
            let log = app
                .get_log(
                    &s.p,
                    pb::GetLogRequest {
                        log_id: r.log_id.clone(),
                    },
                )
                .await
                .ok();
            let what = match &log {
                Some(l) => format!(
                    "{}, {} channels, {} – {} s",
                    esc(&l.format),
                    l.channel_count,
                    super::html::num(l.start),
                    super::html::num(l.end)
                ),
                None => String::new(),
            };
            let headline = if r.already_stored {
                "was already stored"
            } else {
                "is stored"
            };
            // The vehicle the stored log belongs to: for bytes already stored, the one of the
            // first upload, whatever this form named.
            let vehicle = log
                .as_ref()
                .map_or_else(|| sub.vehicle.clone(), |l| l.vehicle.clone());
            let message = format!(
                "<p class=\"notice\" id=\"result\"><b class=\"file\">{}</b> {headline} as log \
                 <code>{}</code> of vehicle <a href=\"/vehicles/{}\">{}</a>: {} ({}), SHA-256 \
                 <code>{}</code>.</p>",
                esc(&file_name),
                esc(&r.log_id),
                esc(&seg(&vehicle)),
                esc(&vehicle),
                esc(&size(r.bytes)),
                what,
                esc(&r.sha256)
            );
            form_page(&s, StatusCode::OK, &sub.vehicle, Some(&message), max)
        }
        Err(e) => refuse(&sub.vehicle, &e),
    }
}

/// A multipart error as an API error (the body limit becomes `ResourceExhausted`).
fn multipart_error(e: MultipartError, max: u64) -> ApiError {
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        too_large(max)
    } else {
        ApiError::invalid(
            "file",
            format!(
                "the form did not arrive whole ({}); send it again",
                e.body_text()
            ),
        )
    }
}

fn too_large(max: u64) -> ApiError {
    ApiError {
        code: Code::ResourceExhausted,
        message: format!(
            "the file is larger than this server's limit of {max} bytes ({}, max_upload_bytes); \
             split the log or ask the operator to raise the limit",
            size(max)
        ),
        field: Some("file".into()),
    }
}

/// Reads the fields; the file part is spooled, hashed and counted. On error returns the
/// vehicle typed so far (to refill the form) with the error.
async fn read_form(app: &App, mut multipart: Multipart) -> Result<Submitted, (String, ApiError)> {
    let max = app.config().max_upload_bytes;
    let mut sub = Submitted::default();
    loop {
        let field = match multipart.next_field().await {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(e) => return Err((sub.vehicle, multipart_error(e, max))),
        };
        let name = field.name().unwrap_or_default().to_string();
        match name.as_str() {
            "file" => {
                if sub.file.is_some() {
                    return Err((
                        sub.vehicle,
                        ApiError::invalid("file", "send one file per upload"),
                    ));
                }
                let file_name = base_name(field.file_name().unwrap_or_default());
                match spool_field(app, field, max).await {
                    Ok((spool, bytes, sha)) => sub.file = Some((file_name, spool, bytes, sha)),
                    Err(e) => return Err((sub.vehicle, e)),
                }
            }
            "vehicle" | "format" => {
                let text = match text_field(field, &name, max).await {
                    Ok(t) => t,
                    Err(e) => return Err((sub.vehicle, e)),
                };
                if name == "vehicle" {
                    sub.vehicle = text.trim().to_string();
                } else {
                    sub.format = text.trim().to_string();
                }
            }
            // Fields this form does not have are skipped (their bytes still count against the
            // body limit).
            _ => {}
        }
    }
    Ok(sub)
}

/// The last component of a file name as browsers or other clients may send it with a path.
fn base_name(name: &str) -> String {
    let base = name.rsplit(['/', '\\']).next().unwrap_or_default().trim();
    if base.is_empty() {
        "upload".to_string()
    } else {
        base.to_string()
    }
}

/// A short text field.
async fn text_field(
    mut field: axum::extract::multipart::Field<'_>,
    name: &str,
    max: u64,
) -> ApiResult<String> {
    let mut buf: Vec<u8> = Vec::new();
    while let Some(chunk) = field.chunk().await.map_err(|e| multipart_error(e, max))? {
        if buf.len() + chunk.len() > MAX_TEXT_FIELD {
            return Err(ApiError::invalid(
                name,
                format!("the {name} field is longer than {MAX_TEXT_FIELD} bytes"),
            ));
        }
        buf.extend_from_slice(&chunk);
    }
    String::from_utf8(buf)
        .map_err(|_| ApiError::invalid(name, format!("the {name} field is not UTF-8 text")))
}

/// Writes the file part to a new spool file, hashing and counting; refuses past `max` bytes.
async fn spool_field(
    app: &App,
    mut field: axum::extract::multipart::Field<'_>,
    max: u64,
) -> ApiResult<(Spool, u64, String)> {
    let dir = spool_dir(app);
    tokio::fs::create_dir_all(&dir).await.map_err(|e| {
        ApiError::internal(format!(
            "cannot create the upload spool directory `{}`: {e}",
            dir.display()
        ))
    })?;
    let spool = Spool {
        path: dir.join(format!("{}.part", new_id())),
    };
    let io = |e: std::io::Error| {
        ApiError::internal(format!(
            "cannot write the upload spool file `{}`: {e}",
            spool.path.display()
        ))
    };
    let mut file = tokio::fs::File::create(&spool.path).await.map_err(io)?;
    let mut hasher = Sha256::new();
    let mut bytes: u64 = 0;
    while let Some(chunk) = field.chunk().await.map_err(|e| multipart_error(e, max))? {
        bytes += chunk.len() as u64;
        if bytes > max {
            return Err(too_large(max));
        }
        hasher.update(&chunk);
        file.write_all(&chunk).await.map_err(io)?;
    }
    file.flush().await.map_err(io)?;
    drop(file);
    Ok((spool, bytes, hex::encode(hasher.finalize())))
}

/// The spool file as the chunk stream `upload_log` reads.
async fn read_spool(path: &Path) -> ApiResult<BoxStream<'static, ApiResult<Bytes>>> {
    let file = tokio::fs::File::open(path).await.map_err(|e| {
        ApiError::internal(format!(
            "cannot read back the upload spool file `{}`: {e}",
            path.display()
        ))
    })?;
    let stream = futures::stream::unfold(Some(file), |state| async move {
        let mut file = state?;
        let mut buf = vec![0u8; CHUNK];
        match file.read(&mut buf).await {
            Ok(0) => None,
            Ok(n) => {
                buf.truncate(n);
                Some((Ok(Bytes::from(buf)), Some(file)))
            }
            // The error ends the stream.
            Err(e) => Some((
                Err(ApiError::internal(format!(
                    "cannot read back the upload spool file: {e}"
                ))),
                None,
            )),
        }
    });
    Ok(stream.boxed())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_in_sent_file_names_are_dropped() {
        assert_eq!(base_name("C:\\logs\\00000171.BIN"), "00000171.BIN");
        assert_eq!(base_name("/home/a/log.ulg"), "log.ulg");
        assert_eq!(base_name(""), "upload");
        assert_eq!(base_name("<b>x</b>.bin"), "b>.bin");
    }
}
