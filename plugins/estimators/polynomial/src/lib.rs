//! `sysid-polynomial`: discrete polynomial models, estimators `arx`, `armax` and `oe`
//! (METHODS.md 0, 3, 4, 5; paper 003), and their closed-loop identification with a reference.
//!
//! What it is: MATLAB-convention polynomial models
//!
//! ```text
//! A(q) y(k) = sum_i B_i(q) u_i(k) + C(q) e(k)
//! A = 1 + a1 q^-1 + .. + a_na q^-na
//! B_i = b_nk q^-nk + .. + b_(nk+nb-1) q^-(nk+nb-1)
//! C = 1 + c1 q^-1 + .. + c_nc q^-nc
//! ```
//!
//! fitted on the rows `k = k0..N-1`, `k0 = max(na, nk+nb-1, nc)`:
//!
//! - `arx` ([`Arx`]): ordinary least squares by a streamed QR factorisation
//!   ([`sysid_linalg::LeastSquares`]; the regressor is pushed as shifted slices of the signals,
//!   never materialised), standard errors `sqrt(diag(sigma^2 (R^T R)^-1))`. With
//!   `orders=auto` a grid of (na, nb, nk) is fitted on common rows and the minimum of AIC, FPE
//!   or BIC is kept; the table goes to `diagnostics.extra["order_search"]`.
//! - `armax` ([`Armax`]): extended least squares (`method=els`, paper 003) or the
//!   prediction-error method (`method=pem`, Levenberg-Marquardt on the one-step prediction
//!   error, what MATLAB's `armax` does), see [`armax`].
//! - `oe` ([`Oe`]): output error `y = B/F u + e`, Levenberg-Marquardt on the simulation error
//!   with F kept stable (MATLAB's `oe`), see [`oe`].
//!
//! Closed loop: with a reference in the dataset (`--reference`), `arx` is estimated by
//! instrumental variables built from the reference and `oe` by the two-stage method (inputs
//! replaced by the part the reference explains); `armax` ignores the reference and says so.
//! Equations in [`closed_loop`].
//!
//! Parameters (`--param KEY=VALUE`):
//!
//! | Name | Default | Purpose | Range |
//! |---|---|---|---|
//! | `na` | 2 | order of A | 0..=100 |
//! | `nb` | 2 | B coefficients per input; one value or a comma list in input order (`nb=2,1`) | 0..=100, not all 0 |
//! | `nk` | 1 | delay per input in samples; one value or a list (`nk=1,3`) | 0..=100 |
//! | `orders` (arx) | fixed | `auto`: grid search na in 1..=na_max, nb in 1..=nb_max, nk in 1..=nk_max (nb, nk shared by all inputs) | `fixed\|auto` |
//! | `na_max`, `nb_max`, `nk_max` (arx) | 4 | grid bounds for `orders=auto` | 1..=30, at most 2000 candidates |
//! | `criterion` (arx) | aic | `N ln V + 2d`, `V (1+d/N)/(1-d/N)`, `N ln V + d ln N` | `aic\|fpe\|bic` |
//! | `nc` (armax) | 1 | order of C | 1..=100 |
//! | `method` (armax) | els | extended least squares or prediction error | `els\|pem` |
//! | `max_iter` (armax) | 100 | iteration limit | 1..=10000 |
//! | `tol` (armax) | 1e-8 | relative parameter change that stops the iteration | [0, 1) |
//! | `nf` (oe) | 2 | order of F, shared by every input | 0..=100 |
//! | `nb`, `nk` (oe) | 2, 1 | as for arx | as for arx |
//! | `max_iter`, `tol` (oe) | 100, 1e-8 | as for armax | as for armax |
//!
//! Output: [`sysid_core::Model::Polynomial`] (idpoly arrays: `b` per input padded with `nk`
//! leading zeros), parameters `a1..`, `b<lag>` (`b<lag>[<input>]` with several inputs), `c1..`
//! with standard errors, and diagnostics: condition number of the column-scaled regressor, the
//! poles of A with `unstable` when one lies outside the unit circle (a fit on an integrating
//! plant succeeds and says so), `converged`/`iterations` for ARMAX, and `extra` entries
//! `noise_variance`, `rows` (and `method`, `loss` for ARMAX; `order_search`, `order_criterion`
//! for `orders=auto`).
//!
//! Errors: unknown keys and out-of-range values name the key ([`sysid_core::Error::UnknownParam`],
//! [`sysid_core::Error::InvalidParam`]); so do bad combinations (`na` with `orders=auto`,
//! `na_max` without it, list lengths that match neither one nor every input, nb 0 for every
//! input, nc 0 for armax). Data errors ([`sysid_core::Error::Data`]): a constant input ("input
//! `u` does not excite the system"), a record too short for the orders (with the number of
//! samples needed), a regressor that is numerically a combination of the others (named, e.g.
//! `b2[u]`). Fits check the cancellation flag between iterations and candidates.
//!
//! Segments: a dataset split at gaps ([`sysid_core::Dataset::segments`]) is fitted as separate
//! experiments of one model: the rows are `k0..N_s-1` of every segment `s`, so no regressor
//! holds samples of two segments, and the ARMAX residual recursion and `1/C` filters restart
//! in every segment. With one segment nothing changes.
//!
//! What it is not: no recursive (online) estimation, no Box-Jenkins models, no per-input F
//! in `oe` (one shared denominator), no multi-output models, no offset term (detrend the
//! dataset instead).

pub mod adapter;
pub mod armax;
pub mod arx;
pub mod closed_loop;
pub mod oe;
pub mod orders;

#[cfg(test)]
mod segment_tests;

use sysid_core::Estimator;

pub use adapter::{
    ArmaxEstimator, ArxEstimator, OeEstimator, armax_params_from_raw, armax_specs,
    arx_params_from_raw, arx_specs, oe_params_from_raw, oe_specs,
};
pub use armax::{Armax, ArmaxMethod, ArmaxParams, CheckedArmaxParams, FittedArmax};
pub use arx::{
    Arx, ArxParams, CheckedArxParams, Criterion, FittedArx, OrderCandidate, OrderSearch,
};
pub use oe::{CheckedOeParams, FittedOe, Oe, OeParams};
pub use orders::Orders;

/// The estimators of this crate: `arx`, `armax` and `oe`.
pub fn estimators() -> Vec<Box<dyn Estimator>> {
    vec![
        Box::new(ArxEstimator),
        Box::new(ArmaxEstimator),
        Box::new(OeEstimator),
    ]
}
