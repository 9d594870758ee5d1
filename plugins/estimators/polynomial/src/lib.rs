//! `sysid-polynomial`: ARX and ARMAX polynomial estimators (work in progress: the estimators
//! land in the next commit; this stub lets the registry compile).

use sysid_core::Estimator;

/// The estimators of this crate (`arx`, `armax`).
pub fn estimators() -> Vec<Box<dyn Estimator>> {
    Vec::new()
}
