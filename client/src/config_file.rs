//! The `sysid login` configuration file: the server address and token the remote commands use
//! when neither `--server`/`--token` nor `SYSID_SERVER`/`SYSID_TOKEN` is given.
//!
//! It lives at `$XDG_CONFIG_HOME/sysid/config.toml`, or `~/.config/sysid/config.toml` when
//! `XDG_CONFIG_HOME` is unset (or not an absolute path, as the XDG specification says), and is
//! written with mode 0600 because it holds a secret. It is a two-key TOML file:
//!
//! ```toml
//! server = "http://127.0.0.1:7070"
//! token = "sysid_..."
//! ```
//!
//! What it is not: a general settings store; unknown keys are refused so a typo is noticed.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The saved connection settings.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigFile {
    /// Server address (`http://host:port`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub server: Option<String>,
    /// API token.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub token: Option<String>,
}

/// Why the configuration file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Neither `XDG_CONFIG_HOME` nor `HOME` says where the file goes.
    #[error(
        "cannot find the configuration directory: neither XDG_CONFIG_HOME nor HOME is set; \
         set one, or pass --server and --token"
    )]
    NoHome,
    /// Reading or writing failed.
    #[error("cannot {action} `{path}`: {source}")]
    Io {
        /// `read` or `write`.
        action: &'static str,
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not the TOML this module writes.
    #[error(
        "`{path}` is not a valid sysid configuration ({message}); fix it or write it again \
         with `sysid login --server URL --token TOKEN`"
    )]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's reason.
        message: String,
    },
}

/// Where the file is for these environment values (`XDG_CONFIG_HOME`, `HOME`).
pub fn path_from(
    xdg_config_home: Option<&str>,
    home: Option<&str>,
) -> Result<PathBuf, ConfigError> {
    if let Some(xdg) = xdg_config_home.filter(|x| Path::new(x).is_absolute()) {
        return Ok(Path::new(xdg).join("sysid").join("config.toml"));
    }
    match home.filter(|h| !h.is_empty()) {
        Some(home) => Ok(Path::new(home)
            .join(".config")
            .join("sysid")
            .join("config.toml")),
        None => Err(ConfigError::NoHome),
    }
}

/// Where the file is for this process's environment.
pub fn default_path() -> Result<PathBuf, ConfigError> {
    let xdg = std::env::var("XDG_CONFIG_HOME").ok();
    let home = std::env::var("HOME").ok();
    path_from(xdg.as_deref(), home.as_deref())
}

impl ConfigFile {
    /// Reads the file at `path`; a missing file is an empty configuration.
    pub fn load(path: &Path) -> Result<ConfigFile, ConfigError> {
        let text = match std::fs::read_to_string(path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Ok(ConfigFile::default());
            }
            Err(source) => {
                return Err(ConfigError::Io {
                    action: "read",
                    path: path.to_path_buf(),
                    source,
                });
            }
        };
        toml::from_str(&text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.message().to_string(),
        })
    }

    /// Writes the file at `path` (creating its directory) readable by its owner only: the
    /// bytes go to a temporary file of mode 0600 that is then renamed over the old one, so a
    /// crash never leaves a half file and the token is never readable by others.
    pub fn save(&self, path: &Path) -> Result<(), ConfigError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| ConfigError::Io {
                action: "write",
                path,
                source,
            }
        };
        let text = toml::to_string(self).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let tmp = dir.join(".config.toml.tmp");
        write_private(&tmp, text.as_bytes()).map_err(io(&tmp))?;
        std::fs::rename(&tmp, path).map_err(io(path))
    }
}

#[cfg(unix)]
fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)?;
    // A file left over from an earlier run keeps its old mode through `open`.
    file.set_permissions(std::fs::Permissions::from_mode(0o600))?;
    file.write_all(bytes)?;
    file.sync_all()
}

#[cfg(not(unix))]
fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    std::fs::write(path, bytes)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_file_goes_under_xdg_config_home_else_under_home_dot_config() {
        assert_eq!(
            path_from(Some("/x/cfg"), Some("/home/u")).unwrap(),
            PathBuf::from("/x/cfg/sysid/config.toml")
        );
        assert_eq!(
            path_from(None, Some("/home/u")).unwrap(),
            PathBuf::from("/home/u/.config/sysid/config.toml")
        );
        // The XDG specification ignores relative values.
        assert_eq!(
            path_from(Some("rel"), Some("/home/u")).unwrap(),
            PathBuf::from("/home/u/.config/sysid/config.toml")
        );
        assert!(matches!(path_from(None, None), Err(ConfigError::NoHome)));
    }

    #[test]
    fn a_saved_config_reads_back_and_only_its_owner_can_read_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a").join("sysid").join("config.toml");
        assert_eq!(ConfigFile::load(&path).unwrap(), ConfigFile::default());
        let cfg = ConfigFile {
            server: Some("http://127.0.0.1:7070".into()),
            token: Some("sysid_secret\"quoted".into()),
        };
        cfg.save(&path).unwrap();
        assert_eq!(ConfigFile::load(&path).unwrap(), cfg);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&path).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, 0o600);
        }
        // Saving again replaces it.
        let other = ConfigFile {
            server: Some("http://h:1".into()),
            token: None,
        };
        other.save(&path).unwrap();
        assert_eq!(ConfigFile::load(&path).unwrap(), other);
    }

    #[test]
    fn a_broken_file_names_itself_and_says_how_to_fix_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("config.toml");
        std::fs::write(&path, "servr = \"x\"\n").unwrap();
        let e = ConfigFile::load(&path).unwrap_err().to_string();
        assert!(e.contains("config.toml"), "{e}");
        assert!(e.contains("sysid login"), "{e}");
    }
}
