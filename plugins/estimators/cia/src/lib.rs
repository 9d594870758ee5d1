//! `sysid-cia`: the continuous-time recursive identification algorithm (CIA) of paper 000,
//! section 2 (after Gawthrop 1987), as specified in METHODS.md section 2.
//!
//! What it is: state-variable filters and a continuous-time least-squares estimator with
//! forgetting, run once through a record, returning the final estimates, their time histories
//! (the paper's figures 4-6) and a per-parameter convergence verdict. Two models: the
//! `altitude` template of paper 000 and a general continuous transfer function (`ct`).
//! [`Recursion`] runs the same algorithm sample by sample for streaming use.
//!
//! What it is not: no batch least squares (that is `sysid-lse`), no delay estimation, no
//! multi-input models, no noise model: the estimate is that of a filtered equation-error
//! criterion and carries the errors-in-variables bias of any such method when the output is
//! noisy (METHODS.md 2 notes K converging poorly on noisy data; the verdicts report it).
//!
//! # Equations
//!
//! Plant (METHODS.md 0, paper 000 eq. 1), with an optional constant input:
//!
//! ```text
//! y^(n) + a1 y^(n-1) + ... + an y = b0 u^(m) + ... + bm u [+ forcing]
//! ```
//!
//! Filters `zeta' = Ad zeta + bd y`, `sigma' = Ad sigma + bd u`, `kappa' = Ad kappa + bd 1`,
//! `(Ad, bd)` controllable canonical with characteristic polynomial
//! `D(s) = s^n + d1 s^(n-1) + ... + dn` (Hurwitz; `(s + lambda)^n` by default), so
//! `zeta_i = s^(i-1) y / D(s)`. With `zeta~ = y - sum_i d_(n-i+1) zeta_i = s^n y / D(s)` and
//! `rho~ = [zeta_n, .., zeta_1, sigma_(m+1), .., sigma_1, kappa_1]` the filtered plant is
//! `zeta~ = rho~^T Omega`, `Omega = [-a1, .., -an, b0, .., bm, forcing]`, and the estimator is
//!
//! ```text
//! Omega' = -Gamma rho~ rho~^T Omega + Gamma rho~ zeta~
//! Gamma' = -Gamma rho~ rho~^T Gamma + alpha Gamma,   Gamma(0) = gamma0 I, Omega(0) = 0
//! ```
//!
//! The `altitude` template `z'' + K z' = Ku Uz - g` (paper 000, eq. 9) is n = 2, m = 0 with the
//! constant input and `a2` held at zero: `rho~ = [zeta_2, sigma_1, kappa_1]`,
//! `Omega = [-K, Ku, -g]`. Because z itself does not enter the equation, the output filter is
//! driven by `z - z(0)`, which removes the initial-altitude transient without changing the
//! model.
//!
//! # Discretisation
//!
//! Filters are integrated exactly between samples for an input held over each sample interval
//! (zero-order hold) and an output linear between samples (first-order hold). The estimator
//! ODE is integrated through its information form `P = Gamma^-1`, `q = P Omega`, which obeys
//! linear equations: with the integrands `rho rho^T`, `rho zeta~` linear between their sample
//! values the solution is exact (trapezoidal rule with exponential weights), unconditionally
//! stable, and keeps `Gamma` symmetric positive definite by construction (see [`recursion`]).
//! On a noise-free record the estimate converges to the true parameters as `Ts^2`; against a
//! fine RK4 solution of the paper's Gamma-form ODE under the same inter-sample assumptions the
//! recursion agrees to 3e-12 (tests/discretisation.rs). Trajectories are `Omega(t)` at no
//! more than 2000 evenly spread samples.
//!
//! # Segments
//!
//! A dataset in several segments (a log split at gaps, [`sysid_core::Dataset::segments`]) runs
//! through one estimator, segment after segment: at each new segment the filters restart from
//! rest ([`Recursion::restart_filters`]), the altitude offset is that segment's first sample,
//! and the warm-up is spent again before estimation resumes. The gap itself carries no data
//! and forgets nothing (the estimator's clock stops); trajectories keep the dataset's times.
//!
//! # Parameters
//!
//! | Name | Default | Purpose | Range |
//! |---|---|---|---|
//! | `model` | `altitude` | `altitude` (reports `K`, `Ku`, `g`) or `ct` (reports `a1..an`, `b0..bm`, and `forcing` with `constant=true`) | `altitude`, `ct` |
//! | `n` | 2 | order of the output side and of `D(s)`; fixed at 2 for `altitude` | 1..=8 |
//! | `m` | 0 | order of the input side (`b0..bm`); fixed at 0 for `altitude` | 0..=n-1 |
//! | `lambda` | 1 (`altitude`), 5 (`ct`) | filter bandwidth (rad/s): `D(s) = (s + lambda)^n` | (0, 1e6], `lambda * Ts <= 1` |
//! | `d` | none | explicit `d1..dn` of `D(s) = s^n + d1 s^(n-1) + .. + dn`, instead of `lambda` | n finite values, Hurwitz, fastest root `* Ts <= 1` |
//! | `alpha` | 0.001 | forgetting rate (1/s): memory of about `1/alpha` seconds | (0, 1e6], `alpha * Ts <= 1` |
//! | `gamma0` | 1000 | `Gamma(0) = gamma0 I`: initial adaptation speed (and `1/gamma0` regularisation toward 0) | [1e-12, 1e12] |
//! | `constant` | `false` (`ct`), always on for `altitude` | extra constant input, coefficient `forcing` | `true`, `false` |
//! | `warmup` | `10 / slowest root of D(s)` | seconds at the start when only the filters run, so initial-condition transients die out; 0 is the paper (estimator from t = 0) | [0, 1e6] s, leaving 10 samples per parameter |
//! | `settle_band` | 0.05 | convergence verdict: relative band around the final value | (0, 1] |
//! | `settle_window` | 0.25 | convergence verdict: fraction of the record, at its end, the band must hold over | (0, 1] |
//!
//! `alpha = 0.001, gamma0 = 1000` are the paper's settings. The paper does not state `D(s)`.
//! With the monic filter of METHODS.md the regressors are of the size of the signals divided
//! by `lambda^n`, so `Gamma(0)^-1 = gamma0^-1 I` competes with the data: a fast filter with the
//! paper's `gamma0` shrinks every estimate toward 0 (with eq. 15 data and `lambda = 5`, to about
//! a fifth after 120 s). Hence the altitude default `lambda = 1`; the fit reports the pull of
//! the prior per parameter (`prior_shift`) and warns above 1 %; raise `gamma0` (1e6 or more)
//! to make the final estimate the plain least-squares one (it then agrees with `lse`).
//!
//! # What the paper's settings show
//!
//! On records simulated from paper 000's eq. 15 with 20 cm noise on z (tests/altitude.rs,
//! twenty seeds, `lambda = 1`, estimator from t = 0): Ku and g settle within 5 % in every
//! seed; K settles last in 15 of 20, by 1.7 s on average, so the paper's observation appears as
//! a tendency, not a rule. The dominant effect in the trajectories is a common shrinkage of all
//! three estimates by `Gamma(0)^-1` along the poorly excited Ku/g direction (Uz stays near
//! hover), fading as information accumulates; final values are within 4.3 % of eq. 15.
//!
//! # Output
//!
//! - `model`: `physical` (template `altitude`, dynamics `Ku / (s^2 + K s)`, forcing `-g`; or
//!   template `ct` with `forcing`) or `transfer_function` (`b0..bm` over `1, a1..an`).
//! - `parameters`: final estimates with standard errors from the sandwich `Gamma S Gamma`,
//!   `S` the batch-means covariance of the score `int rho~ (zeta~ - rho~^T Omega)` over blocks
//!   of at least 5 filter time constants (10 to 100 blocks; `None` when fewer fit). Unlike
//!   `s^2 Gamma` this holds for the coloured equation error filtering makes; over 30 noise
//!   seeds it matched the observed spread within 0.6-1.0 (slightly conservative). It does not
//!   include the errors-in-variables bias of noisy outputs.
//! - `series.trajectories`: `{"t": [...], "<parameter>": [...], ...}`, at most 2000 points
//!   (times in the dataset's clock, the last point the final estimate).
//! - `diagnostics.extra.convergence`: one `{parameter, settled, band, tolerance,
//!   window_start, final, max_deviation, settling_time}` per parameter; a parameter is settled
//!   when it stays within `settle_band * |final|` of its final value over the last
//!   `settle_window` of the record (checked at the trajectory points); `settling_time` is the
//!   first trajectory time from which it stays in the band. Each unsettled parameter also gets
//!   a warning, and `diagnostics.converged` is true only when all settled.
//! - `diagnostics.extra`: `filter.d`, `gamma_final` (rows), `prior_shift` (per parameter),
//!   `residual_rms` (of the filtered equation error).
//!
//! # Errors
//!
//! - `InvalidParam`: unknown keys; `n`, `m` outside their ranges or `m >= n`; `altitude` with
//!   other orders or `constant=false`; both `lambda` and `d`; `d` of the wrong length or not
//!   Hurwitz (the message names the offending coefficient or root); `alpha` or `gamma0` not
//!   positive and finite; a filter or forgetting rate too fast for the sample time; a warm-up
//!   that leaves too few samples.
//! - `InvalidArgument`: not exactly one input.
//! - `Data`: fewer than 10 samples per parameter; a constant input; non-finite samples; data
//!   that do not determine the parameters (scaled condition number above 1e12, e.g. orders the
//!   excitation cannot separate); overflow (signals too large); loss of definiteness of
//!   `Gamma^-1` when strong forgetting meets data that stopped exciting the model.
//! - `Cancelled`: through the fit context (checked every 4096 samples, with progress reports).

pub mod adapter;
pub mod filter;
pub mod fit;
pub mod params;
pub mod recursion;

#[cfg(test)]
mod segment_tests;

pub use adapter::CiaEstimator;
pub use fit::{Cia, Convergence, FittedCia, MAX_TRAJECTORY_POINTS, VERSION};
pub use params::{CheckedCiaParams, CiaParams, FilterSpec, ID, Template, param_specs};
pub use recursion::Recursion;
pub use recursion::Snapshot;

use sysid_core::Estimator;

/// The estimators of this crate, for the registry.
pub fn estimators() -> Vec<Box<dyn Estimator>> {
    vec![Box::new(CiaEstimator)]
}
