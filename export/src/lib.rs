//! `sysid-export`: a fitted model as a file another tool reads: a MATLAB script (`idpoly`,
//! `tf`, `frd`), Python code for python-control (`control.tf`, `control.frd`), JSON, or a CSV
//! of its frequency response; with continuous <-> discrete conversion by zero-order hold on the
//! way out ([`convert`]).
//!
//! What it is not: no plotting (that is `sysid-plot`), no file or network I/O (the caller writes
//! [`Exported::content`] where it wants), and it never runs MATLAB or Python: the generated code
//! is text, checked by tests that evaluate the exported coefficients in Rust.
//!
//! # Formats
//!
//! | format | discrete polynomial | continuous transfer function | physical | frequency response |
//! |---|---|---|---|---|
//! | `matlab` | `idpoly(A, B, C, 1, 1, NoiseVariance, Ts)` and `filt(B, A, Ts)` | `tf(num, den, 'InputDelay', tau)` | `params` struct, `tf` of its dynamics | `frd(resp, w)` |
//! | `python` | `control.tf(num, den, Ts)` in powers of z | `control.tf(num, den)`, delay as a variable (with a `control.pade` line) | `params` dict, `control.tf` of its dynamics | `control.frd(resp, w)` |
//! | `csv` | response on a log grid up to Nyquist | response on a log grid around its poles and zeros | parameter table `name,value,std` | the measured response with coherence |
//! | `json` | the model object of DESIGN.md plus parameters and conversion notes | same | same | same |
//!
//! Polynomial arrays follow MATLAB's idpoly convention (METHODS.md 0): `b` of each input is
//! padded with the delay's leading zeros, so `nk` is in `B` and no `InputDelay` is written.
//! Numbers are written in Rust's shortest round-trip form (`{:?}`: `0.1`, `1.0`, `1e-7`), so
//! MATLAB and Python read back the exact `f64` the model holds.
//!
//! # Errors
//!
//! [`ExportError`]: an unknown format or domain name, a conversion that does not exist (a
//! measured frequency response has no coefficients; a discrete pole on the negative real axis
//! has no continuous equivalent), a bad sample time, non-finite coefficients.

pub mod convert;
pub mod response;
mod text;

use std::fmt;
use std::str::FromStr;

use sysid_core::{FitReport, Model};

pub use convert::{Converted, c2d, d2c};

/// What went wrong, in words that say what to do.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ExportError {
    /// A format name that is not one of `json|matlab|python|csv`.
    #[error("unknown export format {0:?}: use one of json, matlab, python, csv")]
    UnknownFormat(String),
    /// A domain name that is not `continuous|discrete`.
    #[error("unknown domain {0:?}: use continuous or discrete")]
    UnknownDomain(String),
    /// The model cannot be exported or converted this way.
    #[error("{0}")]
    Unsupported(String),
    /// The model itself is unusable (non-finite or improper).
    #[error("{0}")]
    BadModel(String),
    /// A sample time that is not a positive number of seconds.
    #[error("{0}")]
    BadSampleTime(String),
    /// The discrete model has no continuous equivalent under a zero-order hold.
    #[error("{0}")]
    NoContinuousEquivalent(String),
    /// A numerical step failed.
    #[error("{0}")]
    Numerical(String),
}

/// An export format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// DESIGN.md's model object, parameters and conversion notes.
    Json,
    /// A MATLAB script.
    Matlab,
    /// Python code for python-control.
    Python,
    /// Frequency response (or a physical model's parameters) as CSV.
    Csv,
}

impl Format {
    /// Every format, in the order the CLI lists them.
    pub const ALL: [Format; 4] = [Format::Json, Format::Matlab, Format::Python, Format::Csv];

    /// `json|matlab|python|csv` (case-insensitive; `m` and `py` are accepted too).
    pub fn parse(s: &str) -> Result<Format, ExportError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "json" => Ok(Format::Json),
            "matlab" | "m" => Ok(Format::Matlab),
            "python" | "py" => Ok(Format::Python),
            "csv" => Ok(Format::Csv),
            _ => Err(ExportError::UnknownFormat(s.to_string())),
        }
    }

    /// The name `parse` takes.
    pub fn name(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Matlab => "matlab",
            Format::Python => "python",
            Format::Csv => "csv",
        }
    }

    /// File extension without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Matlab => "m",
            Format::Python => "py",
            Format::Csv => "csv",
        }
    }

    /// MIME type for HTTP responses.
    pub fn content_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Matlab => "text/x-matlab; charset=utf-8",
            Format::Python => "text/x-python; charset=utf-8",
            Format::Csv => "text/csv; charset=utf-8",
        }
    }
}

impl FromStr for Format {
    type Err = ExportError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Format::parse(s)
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Continuous or discrete time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Domain {
    /// Transfer function in s.
    Continuous,
    /// Polynomial model in q^-1 with a sample time.
    Discrete,
}

impl Domain {
    /// `continuous|discrete` (case-insensitive; `c` and `d` are accepted too).
    pub fn parse(s: &str) -> Result<Domain, ExportError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "continuous" | "c" => Ok(Domain::Continuous),
            "discrete" | "d" => Ok(Domain::Discrete),
            _ => Err(ExportError::UnknownDomain(s.to_string())),
        }
    }

    /// The name `parse` takes.
    pub fn name(self) -> &'static str {
        match self {
            Domain::Continuous => "continuous",
            Domain::Discrete => "discrete",
        }
    }
}

impl FromStr for Domain {
    type Err = ExportError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Domain::parse(s)
    }
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An exported file.
#[derive(Debug, Clone, PartialEq)]
pub struct Exported {
    /// MIME type.
    pub content_type: &'static str,
    /// A suggested file name (a valid MATLAB/Python identifier plus the extension).
    pub file_name: String,
    /// The file's bytes (UTF-8 text).
    pub content: Vec<u8>,
}

/// The model in the other domain (or the same domain at another sample time).
///
/// - continuous (transfer function, or a physical model's dynamics) -> discrete: [`c2d`] at
///   `ts` (required);
/// - discrete -> continuous: [`d2c`] (`ts` must be `None`: the model has its own);
/// - discrete -> discrete at another `ts`: `d2c` then `c2d` (MATLAB's `d2d`); the same `ts` or
///   none leaves it unchanged;
/// - continuous -> continuous: unchanged (`ts` must be `None`).
///
/// A measured frequency response has no coefficients and is refused.
pub fn convert(
    model: &Model,
    to: Domain,
    ts: Option<f64>,
) -> Result<Converted<Model>, ExportError> {
    let same = |m: &Model| Converted {
        model: m.clone(),
        notes: Vec::new(),
    };
    let no_ts = |what: &str| {
        ExportError::Unsupported(format!(
            "--ts applies to a conversion to discrete time only: {what} has no sample time to set; \
             drop --ts"
        ))
    };
    match (model, to) {
        (Model::FrequencyResponse(_), _) => Err(ExportError::Unsupported(
            "a measured frequency response has no coefficients to convert: fit a transfer \
             function to it (method freq) and export that"
                .into(),
        )),
        (Model::TransferFunction(_) | Model::Physical(_), Domain::Continuous) => match ts {
            Some(_) => Err(no_ts("a continuous model")),
            None => Ok(same(model)),
        },
        (Model::TransferFunction(tf), Domain::Discrete) => {
            let ts = ts.ok_or_else(|| {
                ExportError::BadSampleTime(
                    "converting to discrete time needs a sample time: give --ts S".into(),
                )
            })?;
            let c = c2d(tf, ts)?;
            Ok(Converted {
                model: Model::Polynomial(c.model),
                notes: c.notes,
            })
        }
        (Model::Physical(ph), Domain::Discrete) => {
            let ts = ts.ok_or_else(|| {
                ExportError::BadSampleTime(
                    "converting to discrete time needs a sample time: give --ts S".into(),
                )
            })?;
            let mut c = c2d(&ph.dynamics, ts)?;
            if ph.forcing != 0.0 {
                c.notes.push(format!(
                    "the physical model's constant forcing term ({}) is not part of the transfer \
                     function: add it as a constant input",
                    ph.forcing
                ));
            }
            c.notes.push(format!(
                "converted the linear dynamics of the physical model {:?} ({})",
                ph.template, ph.equation
            ));
            Ok(Converted {
                model: Model::Polynomial(c.model),
                notes: c.notes,
            })
        }
        (Model::Polynomial(p), Domain::Continuous) => {
            if ts.is_some() {
                return Err(no_ts("a continuous model"));
            }
            let c = d2c(p)?;
            Ok(Converted {
                model: Model::TransferFunction(c.model),
                notes: c.notes,
            })
        }
        (Model::Polynomial(p), Domain::Discrete) => match ts {
            None => Ok(same(model)),
            Some(t) if t == p.sample_time => Ok(same(model)),
            Some(t) => {
                let c = d2c(p)?;
                let d = c2d(&c.model, t)?;
                let mut notes = c.notes;
                notes.extend(d.notes);
                Ok(Converted {
                    model: Model::Polynomial(d.model),
                    notes,
                })
            }
        },
    }
}

/// A default file stem: `sysid_<estimator>_<output>`, made a valid identifier.
pub fn file_stem(report: &FitReport) -> String {
    text::identifier(&format!(
        "sysid_{}_{}",
        report.estimator, report.data.output
    ))
}

/// Exports the report's model in `format`, converted first when `to` is given (`ts` defaults to
/// the report's sample time for a conversion to discrete time).
pub fn export(
    report: &FitReport,
    format: Format,
    to: Option<(Domain, Option<f64>)>,
) -> Result<Exported, ExportError> {
    export_as(report, format, to, &file_stem(report))
}

/// [`export`] with a chosen file stem (e.g. `roll_v3`; made a valid identifier).
pub fn export_as(
    report: &FitReport,
    format: Format,
    to: Option<(Domain, Option<f64>)>,
    stem: &str,
) -> Result<Exported, ExportError> {
    let conversion = match to {
        None => None,
        Some((domain, ts)) => {
            let ts = match (domain, &report.model, ts) {
                (Domain::Discrete, Model::TransferFunction(_) | Model::Physical(_), None) => {
                    Some(report.data.sample_time)
                }
                _ => ts,
            };
            let c = convert(&report.model, domain, ts)?;
            Some((domain, c))
        }
    };
    let (model, notes, domain) = match &conversion {
        Some((d, c)) => (&c.model, c.notes.as_slice(), Some(*d)),
        None => (&report.model, &[][..], None),
    };
    let ctx = text::Ctx {
        report,
        model,
        notes,
        converted_to: domain.filter(|_| model != &report.model),
    };
    let content = match format {
        Format::Json => text::json(&ctx)?,
        Format::Matlab => text::matlab(&ctx)?,
        Format::Python => text::python(&ctx)?,
        Format::Csv => text::csv(&ctx)?,
    };
    let mut stem = text::identifier(stem);
    if let Some(d) = ctx.converted_to {
        stem.push('_');
        stem.push_str(d.name());
    }
    Ok(Exported {
        content_type: format.content_type(),
        file_name: format!("{stem}.{}", format.extension()),
        content: content.into_bytes(),
    })
}
