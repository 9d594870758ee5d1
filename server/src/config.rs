//! Server configuration: embedded defaults, overridden by a TOML file, then by environment
//! variables (`SYSID_*`), then by command-line flags (the binary applies those last).
//!
//! | Key | Env | Default | Purpose |
//! |---|---|---|---|
//! | `listen` | `SYSID_LISTEN` | `127.0.0.1:7070` | gRPC and HTTP on one address |
//! | `data_dir` | `SYSID_DATA_DIR` | `./sysid-data` | SQLite database and blobs |
//! | `workers` | `SYSID_WORKERS` | number of cores | fits running at once (CPU pool size) |
//! | `max_upload_bytes` | `SYSID_MAX_UPLOAD_BYTES` | 2 GiB | largest accepted log |
//! | `lease_secs` | `SYSID_LEASE_SECS` | 30 | a job's lease; a dead worker's job is retried after it |
//! | `heartbeat_secs` | `SYSID_HEARTBEAT_SECS` | 5 | how often a running job renews its lease |
//! | `max_attempts` | `SYSID_MAX_ATTEMPTS` | 3 | claims of one job before it fails |
//! | `tls_cert`, `tls_key` | `SYSID_TLS_CERT`, `SYSID_TLS_KEY` | none | PEM paths; both set = TLS |
//! | `log_format` | `SYSID_LOG_FORMAT` | `text` | `text` or `json` structured logs |

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// Errors reading the configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file `{path}`: {source}")]
    Read {
        /// The path given.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema.
    #[error("config file `{path}`: {message}")]
    Parse {
        /// The path given.
        path: PathBuf,
        /// What is wrong, from the TOML parser.
        message: String,
    },
    /// A value (from the file or the environment) is out of range.
    #[error("config `{key}`: {message}")]
    Invalid {
        /// The key or variable.
        key: String,
        /// What is wrong and what to use.
        message: String,
    },
}

/// Everything the server needs to start.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Address serving both gRPC and HTTP.
    pub listen: SocketAddr,
    /// Directory of the SQLite database (`sysid.db`) and blobs (`blobs/`).
    pub data_dir: PathBuf,
    /// Fits running at once; the CPU pool's size.
    pub workers: usize,
    /// Largest accepted upload in bytes.
    pub max_upload_bytes: u64,
    /// Job lease in seconds.
    pub lease_secs: u64,
    /// Lease renewal period in seconds (must be shorter than the lease).
    pub heartbeat_secs: u64,
    /// Claims of one job before it is failed with its history.
    pub max_attempts: u32,
    /// PEM certificate chain for TLS.
    pub tls_cert: Option<PathBuf>,
    /// PEM private key for TLS.
    pub tls_key: Option<PathBuf>,
    /// `text` or `json`.
    pub log_format: String,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            listen: SocketAddr::from(([127, 0, 0, 1], 7070)),
            data_dir: PathBuf::from("sysid-data"),
            workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
            max_upload_bytes: 2 << 30,
            lease_secs: 30,
            heartbeat_secs: 5,
            max_attempts: 3,
            tls_cert: None,
            tls_key: None,
            log_format: "text".into(),
        }
    }
}

impl Config {
    /// Defaults, then the file at `path` if given, then `SYSID_*` environment variables.
    pub fn load(path: Option<&Path>) -> Result<Config, ConfigError> {
        let mut config = match path {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                    path: path.to_path_buf(),
                    source,
                })?;
                toml::from_str(&text).map_err(|e| ConfigError::Parse {
                    path: path.to_path_buf(),
                    message: e.to_string(),
                })?
            }
            None => Config::default(),
        };
        config.apply_env(|key| std::env::var(key).ok())?;
        config.validate()?;
        Ok(config)
    }

    /// Applies `SYSID_*` variables read through `get` (a function so tests need not touch the
    /// process environment).
    pub fn apply_env(&mut self, get: impl Fn(&str) -> Option<String>) -> Result<(), ConfigError> {
        fn parse<T: std::str::FromStr>(key: &str, v: &str) -> Result<T, ConfigError>
        where
            T::Err: std::fmt::Display,
        {
            v.parse().map_err(|e: T::Err| ConfigError::Invalid {
                key: key.into(),
                message: format!("`{v}`: {e}"),
            })
        }
        if let Some(v) = get("SYSID_LISTEN") {
            self.listen = parse("SYSID_LISTEN", &v)?;
        }
        if let Some(v) = get("SYSID_DATA_DIR") {
            self.data_dir = PathBuf::from(v);
        }
        if let Some(v) = get("SYSID_WORKERS") {
            self.workers = parse("SYSID_WORKERS", &v)?;
        }
        if let Some(v) = get("SYSID_MAX_UPLOAD_BYTES") {
            self.max_upload_bytes = parse("SYSID_MAX_UPLOAD_BYTES", &v)?;
        }
        if let Some(v) = get("SYSID_LEASE_SECS") {
            self.lease_secs = parse("SYSID_LEASE_SECS", &v)?;
        }
        if let Some(v) = get("SYSID_HEARTBEAT_SECS") {
            self.heartbeat_secs = parse("SYSID_HEARTBEAT_SECS", &v)?;
        }
        if let Some(v) = get("SYSID_MAX_ATTEMPTS") {
            self.max_attempts = parse("SYSID_MAX_ATTEMPTS", &v)?;
        }
        if let Some(v) = get("SYSID_TLS_CERT") {
            self.tls_cert = Some(PathBuf::from(v));
        }
        if let Some(v) = get("SYSID_TLS_KEY") {
            self.tls_key = Some(PathBuf::from(v));
        }
        if let Some(v) = get("SYSID_LOG_FORMAT") {
            self.log_format = v;
        }
        Ok(())
    }

    /// Checks ranges and combinations.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let invalid = |key: &str, message: &str| {
            Err(ConfigError::Invalid {
                key: key.into(),
                message: message.into(),
            })
        };
        if self.workers == 0 || self.workers > 1024 {
            return invalid("workers", "must be between 1 and 1024");
        }
        if self.max_upload_bytes == 0 {
            return invalid("max_upload_bytes", "must be positive");
        }
        if self.lease_secs == 0
            || self.heartbeat_secs == 0
            || self.heartbeat_secs >= self.lease_secs
        {
            return invalid(
                "heartbeat_secs",
                "both lease_secs and heartbeat_secs must be positive and the heartbeat shorter than the lease",
            );
        }
        if self.max_attempts == 0 || self.max_attempts > 100 {
            return invalid("max_attempts", "must be between 1 and 100");
        }
        if self.tls_cert.is_some() != self.tls_key.is_some() {
            return invalid("tls_cert", "give both tls_cert and tls_key, or neither");
        }
        if self.log_format != "text" && self.log_format != "json" {
            return invalid("log_format", "use `text` or `json`");
        }
        Ok(())
    }

    /// Path of the SQLite database.
    pub fn database_path(&self) -> PathBuf {
        self.data_dir.join("sysid.db")
    }

    /// Directory of the content-addressed blobs.
    pub fn blob_dir(&self) -> PathBuf {
        self.data_dir.join("blobs")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn environment_overrides_defaults_and_bad_values_name_the_variable() {
        let mut c = Config::default();
        c.apply_env(|k| (k == "SYSID_WORKERS").then(|| "7".to_string()))
            .unwrap();
        assert_eq!(c.workers, 7);
        let err = c
            .apply_env(|k| (k == "SYSID_LEASE_SECS").then(|| "soon".to_string()))
            .unwrap_err();
        assert!(err.to_string().contains("SYSID_LEASE_SECS"), "{err}");
    }

    #[test]
    fn a_heartbeat_not_shorter_than_the_lease_is_refused() {
        let c = Config {
            lease_secs: 5,
            heartbeat_secs: 5,
            ..Config::default()
        };
        assert!(c.validate().is_err());
        assert!(Config::default().validate().is_ok());
    }

    #[test]
    fn unknown_keys_in_the_file_are_refused() {
        let e = toml::from_str::<Config>("listn = \"1.2.3.4:5\"").unwrap_err();
        assert!(e.to_string().contains("listn"), "{e}");
    }
}
