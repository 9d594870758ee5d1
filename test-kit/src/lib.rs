//! `sysid-test-kit`: what the tests of every crate share, so that a fresh clone passes them.
//!
//! - [`fixture`]: a file bundled in `tests/fixtures` (real data whose licence allows copying,
//!   see `tests/fixtures/README.md`); always there.
//! - [`shared_only`]: a file that may not be redistributed and lives only in `../shared/data`
//!   beside the repository (or in `$SYSID_SHARED_DATA`).
//! - [`skip`]: the one place a test decides it cannot run: it prints one line on stderr naming
//!   what is missing and how to get it, and returns; under `SYSID_REQUIRE_ALL=1` (what
//!   `.ci/run` sets) it panics instead, so CI runs everything. With `SYSID_SKIP_LOG=FILE` the
//!   line is also appended to FILE (cargo hides a passing test's stderr).
//!
//! What it is not: no data generators (those live beside the tests that use them).

use std::path::PathBuf;

/// The repository's root.
pub fn root() -> PathBuf {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    here.parent().map(PathBuf::from).unwrap_or(here)
}

/// A bundled file: `tests/fixtures/REL` (e.g. `logs/ardupilot/log171.bin`).
pub fn fixture(rel: &str) -> PathBuf {
    root().join("tests/fixtures").join(rel)
}

/// The directory of the data that may not be copied: `$SYSID_SHARED_DATA`, else
/// `../shared/data` beside the repository.
pub fn shared_dir() -> PathBuf {
    match std::env::var_os("SYSID_SHARED_DATA") {
        Some(d) => PathBuf::from(d),
        None => root().join("../shared/data"),
    }
}

/// True when `SYSID_REQUIRE_ALL=1`: every skip is then a failure.
pub fn require_all() -> bool {
    std::env::var("SYSID_REQUIRE_ALL").is_ok_and(|v| v == "1")
}

/// Reports that the calling test cannot run because `missing` is not there (`how`: how to
/// get it). Prints one line on stderr and returns; panics under `SYSID_REQUIRE_ALL=1`.
///
/// # Panics
/// Under `SYSID_REQUIRE_ALL=1`.
pub fn skip(missing: &str, how: &str) {
    let line = format!("skipped: {missing} is missing ({how})");
    if require_all() {
        panic!("{line}; SYSID_REQUIRE_ALL=1 makes every skip a failure");
    }
    eprintln!("{line}");
    // cargo test hides a passing test's stderr: `.ci/run` collects the skips in a file.
    if let Some(log) = std::env::var_os("SYSID_SKIP_LOG") {
        use std::io::Write;
        if let Ok(mut f) = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
        {
            let _ = writeln!(f, "{line}");
        }
    }
}

/// A file only in the shared data directory (`REL` under [`shared_dir`]), or `None` after a
/// [`skip`] line that names it.
pub fn shared_only(rel: &str) -> Option<PathBuf> {
    let p = shared_dir().join(rel);
    if p.is_file() {
        Some(p)
    } else {
        skip(
            &format!("{} (not redistributable, so not bundled)", p.display()),
            "put the project's shared data beside the repository as ../shared/data or set \
             SYSID_SHARED_DATA",
        );
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_fixtures_are_found_from_the_repository_root() {
        assert!(fixture("README.md").is_file());
        assert!(fixture("logs/ardupilot/log171.bin").is_file());
    }
}
