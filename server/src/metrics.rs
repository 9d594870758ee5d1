//! Prometheus metrics served at `/metrics`.
//!
//! (Skeleton: the transport helper completes this module.)

/// The server's metric families.
#[derive(Default)]
pub struct Metrics {}

impl Metrics {
    /// Records one finished fit of `estimator` taking `seconds`, ending in `state`.
    pub fn fit_finished(&self, estimator: &str, state: &str, seconds: f64) {
        let _ = (estimator, state, seconds);
    }
}
