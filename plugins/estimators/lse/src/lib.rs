//! `sysid-lse`: batch least squares of continuous-time models (METHODS.md 1, paper 000
//! section 3.2), estimator id `lse`.
//!
//! What it is: three models fitted by QR least squares ([`sysid_linalg::LeastSquares`], rows
//! streamed, never the normal equations):
//!
//! - `model=altitude` (default), paper 000 eq. 9, one input Uz (summed motor command), output z:
//!
//!   ```text
//!   z'' + K z' = Ku Uz - g        Y = z''(i),  rows [Uz(i), 1, -z'(i)],  theta = [Ku, -g, K]
//!   ```
//!
//!   reported as `K`, `Ku`, `g` and as [`sysid_core::Model::Physical`] with the dynamics
//!   `Ku / (s^2 + K s)` and the forcing `-g`. With `g=VALUE` gravity is held and moved to the
//!   left-hand side (`Y = z'' + g`, rows `[Uz, -z']`). `g` is gravity only when Uz is zero at
//!   zero thrust: with a raw PWM or throttle input the fitted constant is `g + Ku U0` (U0 the
//!   command at zero thrust), and `g/Ku` lands near the mean command for any fit with an
//!   intercept, so it checks nothing; the fit warns when `g` is more than 25 % from 9.80665 and
//!   then gives the implied U0. The check METHODS.md 1 recommends instead, Ku against the
//!   accelerometer's thrust sensitivity, needs the log's accelerometer, which an estimator does
//!   not see (it gets the dataset of Uz and z only): the warning says how to do it.
//! - `model=ct`: `y^(n) + a1 y^(n-1) + .. + an y = sum_i (b0 u_i^(m) + .. + bm u_i)`
//!   (METHODS.md 0), one numerator of order m per input over a common denominator, reported as
//!   `a1..an`, `b0..bm` (`b<l>[<input>]` with several inputs) and a
//!   [`sysid_core::Model::TransferFunction`] with poles (wn, zeta).
//! - `model=rate`, a body rate p driven by actuator commands through a first-order lag and a
//!   pure delay, with a constant torque offset:
//!
//!   ```text
//!   p' = -a p + sum_i b_i u_i(t - tau) + c
//!   ```
//!
//!   one solve per candidate delay, tau the one with the smallest equation error, searched on
//!   a grid of `delay_min..delay_max` in steps of the sample time (at most 201 delays) and
//!   refined between grid points; one delay for all inputs (see [`rate`]). With a closed-loop
//!   reference in the dataset (`--reference`, e.g. the rate target `RATE/RDes`) every solve is
//!   two-stage least squares with instruments from the filtered reference, which removes the
//!   feedback bias (`instrument=none` turns it off). Reported as `a`,
//!   `b` (`b[<input>]` with several inputs), `c`, `tau` and as a
//!   [`sysid_core::Model::Physical`] of template `rate` with the dynamics
//!   `b / (s + a) e^(-tau s)` and the forcing `c`, plus `diagnostics.delay_search` (the cost of
//!   every candidate).
//!
//! Derivatives (`derivative=`):
//!
//! - `svf` (default): every signal goes through the same state-variable filter
//!   `lambda^n/(s + lambda)^n` (n = 2 for altitude and rate), whose outputs carry the exact derivatives of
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
//! | `model` | `altitude` | `altitude` (z'' + K z' = Ku Uz - g), `ct` (transfer function) or `rate` (p' = -a p + b u(t - tau) + c) | `altitude\|ct\|rate` |
//! | `derivative` | `svf` | state-variable filter, or Euler / central differences (altitude only) | `svf\|euler\|central` |
//! | `lambda` | 5 (altitude, ct), 20 (rate) | SVF bandwidth (rad/s): at or a little above the dynamics' bandwidth; svf only | (0, 1e6], below pi/Ts |
//! | `g` | fitted | hold gravity at this value (m/s^2); altitude only | [-1000, 1000] |
//! | `n` | 2 | ct denominator order; ct only | 1..=10 |
//! | `m` | 0 | ct numerator order, the same for every input; ct only | 0..=n-1 |
//! | `delay_min` | 0 | shortest delay searched (s); rate only | [0, 10], at most `delay_max` |
//! | `delay_max` | 0.1 | longest delay searched (s), attitude loops have 10-60 ms; `delay_min = delay_max` holds the delay; rate only | [0, 10], shorter than the window |
//! | `instrument` | `auto` | `auto`: instruments from the dataset's reference when it has one; `none`: plain least squares; rate only | `auto\|none` |
//!
//! Errors: unknown keys, values out of range, bad combinations (`g` or `derivative=euler` with
//! ct or rate, `n`/`m` with altitude or rate, delays with altitude or ct, `lambda` with a
//! difference method, `m >= n`, `delay_min > delay_max`, `instrument` outside rate); altitude
//! with other than one input,
//! rate or ct without one; a delay search reaching back as far as the window (naming
//! `delay_max`); a reference that cannot serve as an instrument (constant, or too slow for the
//! lags); too few samples for the filter transient and the parameters; a constant
//! input, or a regressor that is numerically a combination of the others (the message names it
//! and says what to do); `lambda` at or above the Nyquist frequency `pi/Ts` (a warning above a
//! quarter of it); cancellation.
//!
//! Findings ([`checks`]): what the signs mean physically goes to `diagnostics.findings`
//! (`unstable_model` for K < 0 or a < 0 with the time constant of the divergence,
//! `negative_gain` for Ku < 0 or b < 0, naming the input), with what to look at.
//!
//! Segments: a dataset in several segments (a log split at gaps, [`Dataset::segments`]) is
//! fitted as separate experiments: filters restart from rest (and the altitude from its own
//! first sample) in every segment, every segment loses its own transient (and, for the rate
//! model, the samples the delay reaches back), and differences never take a neighbour from
//! another segment.
//!
//! Standard errors are the least-squares ones, `sqrt(diag(sigma2 (X^T X)^-1))`, reported for
//! every fitted parameter however large (a std above the value is the data saying the
//! parameter is not determined; core flags it `parameters_insignificant`): they assume white
//! equation errors, which filtered or differenced noise is not, so read them as a lower bound.
//! The rate model's are joint with the delay (one Gauss-Newton step's covariance at the
//! estimate, [`rate`]); a held delay has none.
//!
//! What it is not: no recursive estimation (that is `sysid-cia`), no noise model, no
//! closed-loop correction outside the rate model's instruments: on data flown by a controller
//! the equation error is correlated with the command and the altitude and ct fits are biased
//! (the findings say what that looks like; a reference they cannot use is warned about); ct
//! data should be detrended (no constant term) and the altitude model wants raw
//! (undetrended) data for a physical g.

pub mod checks;
pub mod fit;
pub mod params;
pub mod rate;
pub mod svf;

#[cfg(test)]
mod segment_tests;

use sysid_core::{Dataset, Estimator, EstimatorInfo, FitContext, FittedModel, RawParams, Result};

pub use fit::{ALTITUDE_EQUATION, FittedLse};
pub use params::{Derivative, Instrument, Lse, LseModel, LseParams, specs};
pub use rate::{DelaySearch, RATE_EQUATION, RATE_EQUATION_MISO};

/// Estimator id.
pub const ID: &str = "lse";
/// Estimator version: bumped whenever the same input can give a different model.
pub const VERSION: u32 = 2;

/// The `lse` estimator on raw `KEY=VALUE` parameters (the [`Estimator`] adapter of
/// [`LseParams`] / [`Lse`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct LseEstimator;

impl Estimator for LseEstimator {
    fn info(&self) -> EstimatorInfo {
        EstimatorInfo {
            id: ID.into(),
            version: VERSION,
            summary: "batch least squares of the altitude model z'' + K z' = Ku Uz - g, the rate \
                      model p' = -a p + b u(t - tau) + c (two-stage with a reference) or a \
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

    /// The rate template uses a reference as its instruments; the other models say in their
    /// warnings that they ignore it.
    fn uses_reference(&self) -> bool {
        true
    }
}

/// The estimators of this crate, for the plugin registry.
pub fn estimators() -> Vec<Box<dyn Estimator>> {
    vec![Box::new(LseEstimator)]
}
