//! The one error type of the plugin layer.
//!
//! Every variant carries enough to tell the user what was wrong and what to do; the server maps
//! [`ErrorKind`] once to gRPC codes and HTTP statuses.

use std::fmt;

/// What went wrong, coarsely: the server maps each kind to one gRPC code and one HTTP status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// A parameter, channel, window or option the caller gave is wrong.
    InvalidArgument,
    /// The data cannot support the request (too short, not exciting, rank deficient).
    FailedPrecondition,
    /// A file could not be decoded.
    InvalidData,
    /// The work was cancelled through the fit context.
    Cancelled,
    /// Reading or writing failed.
    Io,
    /// A bug or an unexpected numerical failure.
    Internal,
}

/// Errors of decoders, dataset building, estimators and metrics.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter has a bad value; `name` is the parameter key the user typed.
    #[error("parameter `{name}`: {reason}")]
    InvalidParam {
        /// The parameter key.
        name: String,
        /// Why the value is refused, with the accepted range.
        reason: String,
    },
    /// A parameter key the estimator does not know.
    #[error("unknown parameter `{name}` for estimator `{estimator}`; it takes: {known}")]
    UnknownParam {
        /// The key given.
        name: String,
        /// The estimator id.
        estimator: String,
        /// Comma-separated list of the keys it takes.
        known: String,
    },
    /// A channel name or expression that names no channel of the log.
    #[error("unknown channel `{name}`{hint}")]
    UnknownChannel {
        /// The name as given.
        name: String,
        /// A hint such as "; did you mean `IMU/GyrX`?" (may be empty).
        hint: String,
    },
    /// A bad argument other than a parameter or channel (window, expression syntax, option).
    #[error("{field}: {reason}")]
    InvalidArgument {
        /// The option or field, e.g. `--start` or `window`.
        field: String,
        /// What is wrong and what to do.
        reason: String,
    },
    /// The data cannot support the fit.
    #[error("{0}")]
    Data(String),
    /// A file could not be decoded.
    #[error("{format}: {reason}{}", offset.map(|o| format!(" (at byte {o})")).unwrap_or_default())]
    Decode {
        /// Decoder id, e.g. `csv`.
        format: String,
        /// Byte offset of the damage, where known.
        offset: Option<u64>,
        /// What is wrong.
        reason: String,
    },
    /// Cancelled through [`crate::FitContext`].
    #[error("cancelled")]
    Cancelled,
    /// An I/O error.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    /// An unexpected numerical failure (a bug or a degenerate case we did not foresee).
    #[error("internal error: {0}")]
    Internal(String),
}

impl Error {
    /// The kind used to choose gRPC codes and HTTP statuses.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::InvalidParam { .. }
            | Error::UnknownParam { .. }
            | Error::UnknownChannel { .. }
            | Error::InvalidArgument { .. } => ErrorKind::InvalidArgument,
            Error::Data(_) => ErrorKind::FailedPrecondition,
            Error::Decode { .. } => ErrorKind::InvalidData,
            Error::Cancelled => ErrorKind::Cancelled,
            Error::Io(_) => ErrorKind::Io,
            Error::Internal(_) => ErrorKind::Internal,
        }
    }

    /// The field a client should highlight, where the error names one.
    pub fn field(&self) -> Option<&str> {
        match self {
            Error::InvalidParam { name, .. } | Error::UnknownParam { name, .. } => Some(name),
            Error::InvalidArgument { field, .. } => Some(field),
            _ => None,
        }
    }

    /// Shorthand for [`Error::InvalidParam`].
    pub fn param(name: impl Into<String>, reason: impl fmt::Display) -> Self {
        Error::InvalidParam {
            name: name.into(),
            reason: reason.to_string(),
        }
    }

    /// Shorthand for [`Error::InvalidArgument`].
    pub fn arg(field: impl Into<String>, reason: impl fmt::Display) -> Self {
        Error::InvalidArgument {
            field: field.into(),
            reason: reason.to_string(),
        }
    }

    /// Shorthand for [`Error::Data`].
    pub fn data(reason: impl fmt::Display) -> Self {
        Error::Data(reason.to_string())
    }

    /// Shorthand for [`Error::Decode`].
    pub fn decode(format: &str, offset: Option<u64>, reason: impl fmt::Display) -> Self {
        Error::Decode {
            format: format.to_string(),
            offset,
            reason: reason.to_string(),
        }
    }
}

/// Result with the core [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
