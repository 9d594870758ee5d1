//! `sysid-lse`: batch least squares of continuous-time models (METHODS.md 1, paper 000
//! section 3.2), estimator id `lse`.
//!
//! What it is: two models fitted in one QR least-squares solve ([`sysid_linalg::LeastSquares`],
//! rows streamed, never the normal equations):
//!
//! - `model=altitude` (default), paper 000 eq. 9, one input Uz (summed motor command), output z:
//!
//!   ```text
//!   z'' + K z' = Ku Uz - g        Y = z''(i),  rows [Uz(i), 1, -z'(i)],  theta = [Ku, -g, K]
//!   ```
//!
//!   reported as `K`, `Ku`, `g` and as [`sysid_core::Model::Physical`] with the dynamics
//!   `Ku / (s^2 + K s)` and the forcing `-g`. With `g=VALUE` gravity is held and moved to the
//!   left-hand side (`Y = z'' + g`, rows `[Uz, -z']`).
//! - `model=ct`: `y^(n) + a1 y^(n-1) + .. + an y = sum_i (b0 u_i^(m) + .. + bm u_i)`
//!   (METHODS.md 0), one numerator of order m per input over a common denominator, reported as
//!   `a1..an`, `b0..bm` (`b<l>[<input>]` with several inputs) and a
//!   [`sysid_core::Model::TransferFunction`] with poles (wn, zeta).
//!
//! Derivatives (`derivative=`):
//!
//! - `svf` (default): every signal goes through the same state-variable filter
//!   `lambda^n/(s + lambda)^n` (n = 2 for altitude), whose outputs carry the exact derivatives of
//!   the filtered signal (`lambda^n s^k/(s + lambda)^n z`), so the regression holds exactly for
//!   the filtered signals ([`svf`]). Filters are discretised exactly: inputs held between
//!   samples (zero-order hold), the output linear between samples (first-order hold), matching
//!   how [`sysid_core::Dataset`] resamples by default. The first `(6 + 2n)/lambda` seconds are
//!   dropped while the filters' unknown initial conditions die out. Unbiased on noise-free data;
//!   on noisy data the filter removes most of the noise before it reaches the regressors.
//! - `euler`: the paper's reproduction, `z'(i) = (z(i) - z(i-1))/Ts`,
//!   `z''(i) = (z(i+1) - 2 z(i) + z(i-1))/Ts^2`; `central`: `z'(i) = (z(i+1) - z(i-1))/(2 Ts)`.
//!   Differencing noisy altitude biases K (METHODS.md 1); the fit says so in
//!   `diagnostics.warnings`. Altitude only.
//!
//! Parameters:
//!
//! | Name | Default | Purpose | Range |
//! |---|---|---|---|
//! | `model` | `altitude` | `altitude` (z'' + K z' = Ku Uz - g) or `ct` (transfer function) | `altitude\|ct` |
//! | `derivative` | `svf` | state-variable filter, or Euler / central differences (altitude only) | `svf\|euler\|central` |
//! | `lambda` | 5 | SVF bandwidth (rad/s): at or a little above the dynamics' bandwidth; svf only | (0, 1e6], below pi/Ts |
//! | `g` | fitted | hold gravity at this value (m/s^2); altitude only | [-1000, 1000] |
//! | `n` | 2 | ct denominator order; ct only | 1..=10 |
//! | `m` | 0 | ct numerator order, the same for every input; ct only | 0..=n-1 |
//!
//! Errors: unknown keys, values out of range, bad combinations (`g` or `derivative=euler` with
//! ct, `n`/`m` with altitude, `lambda` with a difference method, `m >= n`); altitude with other
//! than one input; too few samples for the filter transient and the parameters; a constant
//! input, or a regressor that is numerically a combination of the others (the message names it
//! and says what to do); `lambda` at or above the Nyquist frequency `pi/Ts` (a warning above a
//! quarter of it); cancellation.
//!
//! Segments: a dataset in several segments (a log split at gaps, [`Dataset::segments`]) is
//! fitted as separate experiments: filters restart from rest (and the altitude from its own
//! first sample) in every segment, every segment loses its own transient, and differences
//! never take a neighbour from another segment.
//!
//! Standard errors are the least-squares ones, `sqrt(diag(sigma2 (X^T X)^-1))`: they assume
//! white equation errors, which filtered or differenced noise is not, so read them as a lower
//! bound.
//!
//! What it is not: no recursive estimation (that is `sysid-cia`), no delay estimation, no
//! noise model; ct data should be detrended (no constant term) and the altitude model wants
//! raw (undetrended) data for a physical g.

pub mod fit;
pub mod params;
pub mod svf;

#[cfg(test)]
mod segment_tests;

use sysid_core::{Dataset, Estimator, EstimatorInfo, FitContext, FittedModel, RawParams, Result};

pub use fit::{ALTITUDE_EQUATION, FittedLse};
pub use params::{Derivative, Lse, LseModel, LseParams, specs};

/// Estimator id.
pub const ID: &str = "lse";
/// Estimator version: bumped whenever the same input can give a different model.
pub const VERSION: u32 = 1;

/// The `lse` estimator on raw `KEY=VALUE` parameters (the [`Estimator`] adapter of
/// [`LseParams`] / [`Lse`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct LseEstimator;

impl Estimator for LseEstimator {
    fn info(&self) -> EstimatorInfo {
        EstimatorInfo {
            id: ID.into(),
            version: VERSION,
            summary: "batch least squares of the altitude model z'' + K z' = Ku Uz - g or a \
                      continuous-time transfer function, on state-variable-filtered signals \
                      (paper 000)"
                .into(),
            params: specs(),
        }
    }

    fn check_params(&self, params: &RawParams, n_inputs: usize) -> Result<()> {
        LseParams::from_raw(params)?.check()?.check_inputs(n_inputs)
    }

    fn fit(&self, data: &Dataset, params: &RawParams, ctx: &FitContext) -> Result<FittedModel> {
        let lse = LseParams::from_raw(params)?.check()?;
        Ok(lse.fit(data, ctx)?.to_fitted_model())
    }
}

/// The estimators of this crate, for the plugin registry.
pub fn estimators() -> Vec<Box<dyn Estimator>> {
    vec![Box::new(LseEstimator)]
}
