//! The server's one error type and its table of codes.
//!
//! Every failure the server reports has a [`Code`]; the code maps once to a gRPC status code
//! ([`Code::grpc`]) and once to an HTTP status ([`Code::http`]), so the two APIs can never
//! disagree. Errors about something the caller sent name the offending `field` (a request field
//! such as `params.na`, `inputs[1]` or `window.end`); the gRPC mapping carries it in the status
//! message and as the `sysid-field` metadata entry, HTTP in the JSON body.

use std::fmt;

/// What kind of failure: the rows of the error table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Code {
    /// A field of the request is wrong (parameter, channel, window, hash, size).
    InvalidArgument,
    /// The request is well formed but the data cannot support it (too short, not exciting).
    FailedPrecondition,
    /// The id names nothing visible to the caller's fleet.
    NotFound,
    /// A thing with this name already exists.
    AlreadyExists,
    /// No token, or a token that is unknown or revoked.
    Unauthenticated,
    /// The token's role does not allow the call.
    PermissionDenied,
    /// A size or count limit was exceeded.
    ResourceExhausted,
    /// The work was cancelled.
    Cancelled,
    /// The server is shutting down or a dependency is unavailable.
    Unavailable,
    /// A bug or an unexpected storage failure.
    Internal,
}

impl Code {
    /// The gRPC status code of this kind.
    pub fn grpc(self) -> tonic::Code {
        match self {
            Code::InvalidArgument => tonic::Code::InvalidArgument,
            Code::FailedPrecondition => tonic::Code::FailedPrecondition,
            Code::NotFound => tonic::Code::NotFound,
            Code::AlreadyExists => tonic::Code::AlreadyExists,
            Code::Unauthenticated => tonic::Code::Unauthenticated,
            Code::PermissionDenied => tonic::Code::PermissionDenied,
            Code::ResourceExhausted => tonic::Code::ResourceExhausted,
            Code::Cancelled => tonic::Code::Cancelled,
            Code::Unavailable => tonic::Code::Unavailable,
            Code::Internal => tonic::Code::Internal,
        }
    }

    /// The HTTP status of this kind.
    pub fn http(self) -> u16 {
        match self {
            Code::InvalidArgument => 400,
            Code::FailedPrecondition => 422,
            Code::NotFound => 404,
            Code::AlreadyExists => 409,
            Code::Unauthenticated => 401,
            Code::PermissionDenied => 403,
            Code::ResourceExhausted => 413,
            Code::Cancelled => 499,
            Code::Unavailable => 503,
            Code::Internal => 500,
        }
    }

    /// The snake_case name used in JSON error bodies and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            Code::InvalidArgument => "invalid_argument",
            Code::FailedPrecondition => "failed_precondition",
            Code::NotFound => "not_found",
            Code::AlreadyExists => "already_exists",
            Code::Unauthenticated => "unauthenticated",
            Code::PermissionDenied => "permission_denied",
            Code::ResourceExhausted => "resource_exhausted",
            Code::Cancelled => "cancelled",
            Code::Unavailable => "unavailable",
            Code::Internal => "internal",
        }
    }
}

/// A failure of an application call.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ApiError {
    /// The row of the error table.
    pub code: Code,
    /// What is wrong and what to do, for a person.
    pub message: String,
    /// The request field at fault, when the caller sent something wrong.
    pub field: Option<String>,
}

impl fmt::Display for ApiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.field {
            Some(field) => write!(f, "{field}: {}", self.message),
            None => f.write_str(&self.message),
        }
    }
}

/// Result of an application call.
pub type ApiResult<T> = std::result::Result<T, ApiError>;

impl ApiError {
    /// An error of `code` with no field.
    pub fn new(code: Code, message: impl Into<String>) -> Self {
        ApiError {
            code,
            message: message.into(),
            field: None,
        }
    }

    /// `InvalidArgument` naming `field`.
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        ApiError {
            code: Code::InvalidArgument,
            message: message.into(),
            field: Some(field.into()),
        }
    }

    /// `NotFound` for a `what` (e.g. `log`) with `id`, naming the field that carried the id.
    pub fn not_found(field: impl Into<String>, what: &str, id: &str) -> Self {
        // Where the ids are listed: the CLI command and the HTTP resource.
        let listing = match what {
            "log" | "model" | "job" | "vehicle" => {
                format!("`sysid {what}s list` or GET /api/v1/{what}s shows the ids")
            }
            _ => format!("list the {what}s to see the ids"),
        };
        ApiError {
            code: Code::NotFound,
            message: format!("no {what} `{id}` in this fleet; {listing}"),
            field: Some(field.into()),
        }
    }

    /// `Internal` with a message for the logs; the caller sees the same text.
    pub fn internal(message: impl Into<String>) -> Self {
        ApiError::new(Code::Internal, message)
    }

    /// Replaces the field, keeping the code and message.
    pub fn with_field(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }

    /// The gRPC status of this error: the table's code, the message with the field, and the
    /// field alone as `sysid-field` metadata for programs.
    pub fn to_status(&self) -> tonic::Status {
        let mut status = tonic::Status::new(self.code.grpc(), self.to_string());
        if let Some(field) = &self.field
            && let Ok(value) = field.parse()
        {
            status.metadata_mut().insert("sysid-field", value);
        }
        status
    }

    /// The JSON body of the HTTP error response: `{"error": {"code", "message", "field"}}`.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "error": {
                "code": self.code.as_str(),
                "message": self.to_string(),
                "field": self.field,
            }
        })
    }
}

impl From<ApiError> for tonic::Status {
    fn from(e: ApiError) -> Self {
        e.to_status()
    }
}

/// Maps plugin errors (decoders, datasets, estimators) onto the table. The plugin's own field
/// names are CLI flags (`--start`); `request_field` translates them to request fields.
impl From<sysid_core::Error> for ApiError {
    fn from(e: sysid_core::Error) -> Self {
        use sysid_core::ErrorKind as K;
        let code = match e.kind() {
            K::InvalidArgument => Code::InvalidArgument,
            K::FailedPrecondition => Code::FailedPrecondition,
            K::InvalidData => Code::InvalidArgument,
            K::Cancelled => Code::Cancelled,
            K::Io | K::Internal => Code::Internal,
        };
        let field = match &e {
            sysid_core::Error::InvalidParam { name, .. }
            | sysid_core::Error::UnknownParam { name, .. } => Some(format!("params.{name}")),
            _ => e.field().map(request_field),
        };
        ApiError {
            code,
            message: e.to_string(),
            field,
        }
    }
}

impl From<sqlx::Error> for ApiError {
    fn from(e: sqlx::Error) -> Self {
        tracing::error!(error = %e, "database error");
        ApiError::internal(format!("database error: {e}"))
    }
}

/// Translates a CLI flag named by a plugin error into the API's request field.
pub fn request_field(flag: &str) -> String {
    match flag {
        "--start" | "--end" | "--start/--end" => "window".into(),
        "--validate-start" | "--validate-end" | "--validate-start/--validate-end" => {
            "validation".into()
        }
        "--input" => "inputs".into(),
        "--output" => "output".into(),
        "--ts" => "sample_time".into(),
        "--mode" => "mode".into(),
        "--method" => "estimator".into(),
        "--format" | "FILE" => "format".into(),
        other => match other.strip_prefix("--") {
            Some(rest) => rest.replace('-', "_"),
            None => other.to_string(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_maps_to_a_distinct_http_status_and_grpc_code() {
        let all = [
            Code::InvalidArgument,
            Code::FailedPrecondition,
            Code::NotFound,
            Code::AlreadyExists,
            Code::Unauthenticated,
            Code::PermissionDenied,
            Code::ResourceExhausted,
            Code::Cancelled,
            Code::Unavailable,
            Code::Internal,
        ];
        let mut http: Vec<u16> = all.iter().map(|c| c.http()).collect();
        http.sort_unstable();
        http.dedup();
        assert_eq!(http.len(), all.len());
        let mut grpc: Vec<i32> = all.iter().map(|c| c.grpc() as i32).collect();
        grpc.sort_unstable();
        grpc.dedup();
        assert_eq!(grpc.len(), all.len());
    }

    #[test]
    fn parameter_errors_keep_the_parameter_name_as_the_field() {
        let e: ApiError = sysid_core::Error::param("na", "must be at least 1").into();
        assert_eq!(e.code, Code::InvalidArgument);
        assert_eq!(e.to_status().code(), tonic::Code::InvalidArgument);
        assert_eq!(e.field.as_deref(), Some("params.na"));
        assert_eq!(request_field("--start/--end"), "window");
        assert!(e.to_string().contains("na"), "{e}");
    }
}
