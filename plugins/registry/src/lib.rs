//! `sysid-plugins`: the explicit registries of decoders and estimators, and the pipeline that
//! takes a log file to a fit report.
//!
//! A registry is a plain list built in one function: no link-time magic, so the CLI, the
//! server and the tests see exactly the same set. Adding a plugin means adding one line here.
//!
//! This crate is not a plugin itself and holds no numerical code.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use sysid_core::checks::{self, Finding};
use sysid_core::{
    Dataset, DatasetSpec, DecodeOptions, Decoder, Error, Estimator, FitContext, FitReport,
    FlightLog, ModeSegment, RawParams, Reason, Result, Window,
};

/// Every decoder, binary formats first: CSV accepts almost any text, so it is tried last.
pub fn decoders() -> Vec<Box<dyn Decoder>> {
    vec![
        sysid_format_ulog::decoder(),
        sysid_format_dataflash::decoder(),
        sysid_format_mcap::decoder(),
        // No magic bytes: recognised by the structure of its first records, so after the
        // formats that have magic and before CSV.
        sysid_format_tlog::decoder(),
        sysid_format_csv::decoder(),
    ]
}

/// Every estimator.
pub fn estimators() -> Vec<Box<dyn Estimator>> {
    let mut all = Vec::new();
    all.extend(sysid_polynomial::estimators());
    all.extend(sysid_lse::estimators());
    all.extend(sysid_cia::estimators());
    all.extend(sysid_frequency::estimators());
    all
}

/// How many bytes decoders see to recognise their format.
pub const SNIFF_BYTES: usize = 4096;

/// Decodes `bytes` with the decoder named `format`, or the first whose `sniff` accepts them.
pub fn decode_bytes(
    bytes: &[u8],
    format: Option<&str>,
    options: &DecodeOptions,
) -> Result<FlightLog> {
    let decoders = decoders();
    let head = &bytes[..bytes.len().min(SNIFF_BYTES)];
    let decoder = pick(&decoders, head, format)?;
    decoder.decode_bytes(bytes, options)
}

/// Opens and decodes a log file, detecting its format by content unless `format` names one.
pub fn decode_file(
    path: &Path,
    format: Option<&str>,
    options: &DecodeOptions,
) -> Result<FlightLog> {
    let open = || {
        File::open(path)
            .map_err(|e| Error::arg("FILE", format!("cannot open `{}`: {e}", path.display())))
    };
    let meta = std::fs::metadata(path)
        .map_err(|e| Error::arg("FILE", format!("cannot open `{}`: {e}", path.display())))?;
    if meta.is_dir() {
        return Err(Error::arg(
            "FILE",
            format!("`{}` is a directory; give a log file", path.display()),
        ));
    }
    let mut head = Vec::with_capacity(SNIFF_BYTES);
    open()?.take(SNIFF_BYTES as u64).read_to_end(&mut head)?;
    if head.is_empty() {
        return Err(Error::decode(
            "log",
            Some(0),
            format!("`{}` is empty", path.display()),
        ));
    }
    let decoders = decoders();
    let decoder = pick(&decoders, &head, format)?;
    let mut reader = BufReader::with_capacity(1 << 16, open()?);
    decoder.decode(&mut reader, options)
}

fn pick<'a>(
    decoders: &'a [Box<dyn Decoder>],
    head: &[u8],
    format: Option<&str>,
) -> Result<&'a dyn Decoder> {
    match format {
        Some(id) => decoders
            .iter()
            .find(|d| d.id() == id)
            .map(|d| d.as_ref())
            .ok_or_else(|| {
                let known: Vec<&str> = decoders.iter().map(|d| d.id()).collect();
                Error::arg(
                    "--format",
                    format!("unknown format `{id}`; known: {}", known.join(", ")),
                )
            }),
        None => sysid_core::log::detect(decoders, head).ok_or_else(|| {
            let known: Vec<&str> = decoders.iter().map(|d| d.id()).collect();
            Error::decode(
                "log",
                Some(0),
                format!(
                    "the file is in no format sysid reads (tried {}); check the file or name one with --format",
                    known.join(", ")
                ),
            )
        }),
    }
}

/// Message encoding of [`convert_to_mcap`].
pub use sysid_format_mcap::Encoding as McapEncoding;

/// Writes `log` as an MCAP file at `out`: written to a temporary name beside it and renamed,
/// so an interrupted conversion never leaves a half file under the final name.
pub fn convert_to_mcap(
    log: &FlightLog,
    out: &Path,
    encoding: McapEncoding,
) -> Result<sysid_format_mcap::WriteSummary> {
    let dir = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = out
        .file_name()
        .ok_or_else(|| Error::arg("OUT", format!("`{}` is not a file name", out.display())))?;
    if out.is_dir() {
        return Err(Error::arg(
            "OUT",
            format!(
                "`{}` is a directory; give a file name such as flight.mcap",
                out.display()
            ),
        ));
    }
    let tmp = dir.join(format!(".{}.partial", name.to_string_lossy()));
    let file = File::create(&tmp)
        .map_err(|e| Error::arg("OUT", format!("cannot create `{}`: {e}", tmp.display())))?;
    let result = sysid_format_mcap::write_mcap(log, std::io::BufWriter::new(file), encoding);
    match result {
        Ok(summary) => {
            std::fs::rename(&tmp, out).map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                Error::arg("OUT", format!("cannot write `{}`: {e}", out.display()))
            })?;
            Ok(summary)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// Everything a fit needs besides the log.
#[derive(Debug, Clone)]
pub struct FitRequest {
    /// Estimator id.
    pub method: String,
    /// Raw parameters.
    pub params: RawParams,
    /// Channels, grid and estimation window; with `spec.split_gaps` a log's pieces between
    /// gaps are fitted as separate segments (the validation window is split the same way).
    pub spec: DatasetSpec,
    /// Optional validation window `(start, end)`. With a start and no estimation end, the
    /// estimation window ends where validation starts.
    pub validation: Option<(Option<f64>, Option<f64>)>,
    /// Restrict the estimation window to the longest segment in this flight mode.
    pub mode: Option<String>,
    /// Fit the longest clean stretch of each window instead of warning about what the
    /// flight-segment checks find ([`sysid_core::checks`]).
    pub trim_unsafe: bool,
}

/// The window of the longest segment of the log in flight mode `mode` (case-insensitive),
/// intersected with `window`.
pub fn mode_window(log: &FlightLog, mode: &str, window: Window) -> Result<Window> {
    let segs: Vec<&ModeSegment> = log
        .metadata
        .modes
        .iter()
        .filter(|m| m.mode.eq_ignore_ascii_case(mode))
        .collect();
    let Some(best) = segs
        .iter()
        .max_by(|a, b| (a.end - a.start).total_cmp(&(b.end - b.start)))
    else {
        let mut known: Vec<&str> = log.metadata.modes.iter().map(|m| m.mode.as_str()).collect();
        known.sort_unstable();
        known.dedup();
        let known = if known.is_empty() {
            "the log records no flight modes".to_string()
        } else {
            format!("the log has {}", known.join(", "))
        };
        return Err(Error::arg(
            "--mode",
            format!("no segment in mode `{mode}`; {known}"),
        ));
    };
    let start = window.start.map_or(best.start, |s| s.max(best.start));
    let end = window.end.map_or(best.end, |e| e.min(best.end));
    if start >= end {
        return Err(Error::arg(
            "--mode",
            format!(
                "the `{mode}` segment {:.3}..{:.3} s does not overlap the window given",
                best.start, best.end
            ),
        ));
    }
    Ok(Window {
        start: Some(start),
        end: Some(end),
    })
}

/// The datasets of a request and what the flight-segment checks found in them.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The estimation dataset.
    pub estimation: Dataset,
    /// The validation dataset, when the request has a validation window.
    pub validation: Option<Dataset>,
    /// What the checks found in the windows fitted (after trimming, with `trim_unsafe`), as
    /// quality reasons.
    pub findings: Vec<Reason>,
    /// What trimming did, for the report's warnings.
    pub notes: Vec<String>,
}

/// Builds a window's dataset; with `trim`, rebuilds it on the longest clean stretch when the
/// checks find something. Returns the dataset, its findings and a note about any trimming.
fn checked_dataset(
    log: &FlightLog,
    spec: &DatasetSpec,
    trim: bool,
    which: &str,
) -> Result<(Dataset, Vec<Finding>, Option<String>)> {
    let ds = Dataset::from_log(log, spec)?;
    let found = checks::findings(log, &ds);
    if !trim || found.is_empty() {
        return Ok((ds, found, None));
    }
    let bad = checks::unsafe_ranges(&found);
    let Some((a, b)) = checks::clean_window(ds.start, ds.end(), &bad) else {
        return Err(Error::data(format!(
            "--trim-unsafe: nothing of the {which} window {:.3}..{:.3} s is clean flight ({}); \
             choose another window",
            ds.start,
            ds.end(),
            checks::reasons(&found)
                .iter()
                .map(|r| r.code.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    };
    let trimmed_spec = spec.with_window(Some(a), Some(b));
    let trimmed = Dataset::from_log(log, &trimmed_spec).map_err(|e| {
        Error::data(format!(
            "--trim-unsafe: the longest clean stretch of the {which} window is {a:.3}..{b:.3} s, \
             too short to fit: {e}"
        ))
    })?;
    let note = format!(
        "--trim-unsafe: the {which} window {:.3}..{:.3} s was trimmed to its longest clean \
         stretch {:.3}..{:.3} s, leaving out {}",
        ds.start,
        ds.end(),
        trimmed.start,
        trimmed.end(),
        bad.iter()
            .map(|(x, y)| format!("{:.2}..{:.2} s", x.max(ds.start), y.min(ds.end())))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let again = checks::findings(log, &trimmed);
    Ok((trimmed, again, Some(note)))
}

/// Checks a request against a log and builds its datasets, with the flight-segment checks of
/// both windows (see [`Prepared`]).
pub fn prepare_checked(log: &FlightLog, req: &FitRequest) -> Result<Prepared> {
    let registry = estimators();
    let est = sysid_core::estimator::find(&registry, &req.method)?;
    if req.spec.inputs.is_empty() {
        return Err(Error::arg("--input", "give at least one input channel"));
    }
    est.check_params(&req.params, req.spec.inputs.len())?;
    let mut spec = req.spec.clone();
    if let Some(mode) = &req.mode {
        spec.window = mode_window(log, mode, spec.window)?;
    }
    // Validation after a start and no estimation end: the estimation window ends there.
    let validation_start = req.validation.and_then(|(s, _)| s);
    let cut_at = match (validation_start, spec.window.end) {
        (Some(vs), None) => {
            spec.window.end = Some(vs);
            Some(vs)
        }
        _ => None,
    };
    let (mut data, mut found, note) = checked_dataset(log, &spec, req.trim_unsafe, "estimation")?;
    if let Some(vs) = cut_at {
        // The sample at the validation start belongs to validation.
        let tol = 1e-6 * data.sample_time;
        let keep = (0..data.len())
            .take_while(|k| data.time(*k) < vs - tol)
            .count();
        if keep < data.len() {
            data = data.slice(0, keep.max(1)).map_err(|_| {
                Error::arg(
                    "--validate-start",
                    format!(
                        "validation starts at {vs} s, at or before the estimation window's \
                         start {} s; give --start before it or --end",
                        data.start
                    ),
                )
            })?;
        }
    }
    let mut notes: Vec<String> = note.into_iter().collect();
    let val = match req.validation {
        Some((s, e)) => {
            let mut vspec = req.spec.with_window(s, e);
            // Validation runs on the estimation grid.
            vspec.sample_time = Some(data.sample_time);
            let (v, vfound, vnote) = checked_dataset(log, &vspec, req.trim_unsafe, "validation")
                .map_err(|err| match err {
                    Error::InvalidArgument { reason, .. } => {
                        Error::arg("--validate-start/--validate-end", reason)
                    }
                    other => other,
                })?;
            notes.extend(vnote);
            found.extend(vfound.into_iter().map(|mut f| {
                f.what = format!("validation window: {}", f.what);
                f
            }));
            Some(v)
        }
        None => None,
    };
    Ok(Prepared {
        estimation: data,
        validation: val,
        findings: checks::reasons(&found),
        notes,
    })
}

/// Checks a request against a log without fitting: estimator, parameters, channels, windows.
/// Returns the estimation and validation datasets.
pub fn prepare(log: &FlightLog, req: &FitRequest) -> Result<(Dataset, Option<Dataset>)> {
    prepare_checked(log, req).map(|p| (p.estimation, p.validation))
}

/// Fits `req` on `log` and assembles the report (metrics on both windows, the flight-segment
/// checks and the quality verdict).
pub fn fit(log: &FlightLog, req: &FitRequest, ctx: &FitContext) -> Result<FitReport> {
    let p = prepare_checked(log, req)?;
    let registry = estimators();
    let est = sysid_core::estimator::find(&registry, &req.method)?;
    let mut fitted = est.fit(&p.estimation, &req.params, ctx)?;
    if let Some(r) = &p.estimation.reference_name
        && !est.uses_reference()
    {
        fitted.diagnostics.warnings.push(format!(
            "estimator `{}` does not use a reference: `{r}` was ignored; arx, oe and freq \
             identify in closed loop with one",
            req.method
        ));
    }
    fitted.diagnostics.warnings.extend(p.notes);
    let mut report = FitReport::assemble_with_findings(
        fitted,
        &p.estimation,
        p.validation.as_ref(),
        p.findings,
    )?;
    let unit = |e: &str| sysid_core::expr::unit_of(e, log);
    let units = sysid_core::Units {
        output: unit(&req.spec.output),
        inputs: req.spec.inputs.iter().map(|i| unit(i)).collect(),
    };
    if units.output.is_some() || units.inputs.iter().any(Option::is_some) {
        report.data.units = Some(units);
    }
    Ok(report)
}
