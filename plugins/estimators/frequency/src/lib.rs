//! `sysid-frequency`: CIFER-style frequency-domain identification (METHODS.md section 6;
//! paper 002; Tischler and Remple), estimator id `freq`.
//!
//! What it is:
//!
//! - [`spectra`]: Welch auto/cross spectra with Hann windows and overlap, at the FFT bins with
//!   scipy's conventions ([`spectra::welch`]) and, exactly, at arbitrary (log-spaced)
//!   frequencies for any number of signals ([`spectra::spectral_matrix`]);
//! - [`composite`]: CIFER's composite of several window lengths, weighted per frequency by the
//!   random error `eps = 0.7416 sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d))`;
//! - [`miso`]: conditioned frequency responses `H = Gxx^-1 Gxy`, partial and multiple
//!   coherence, for any number of inputs, and the input-correlation check;
//! - [`reference`]: closed-loop identification with the loop's reference, the plant as
//!   `G = S_ry / S_ru` (the joint input-output / indirect spectral method), with its
//!   equations, assumptions and limits; [`measure`]: the responses either way;
//! - [`band`]: the fit band from coherence (windows with enough averages, the widest
//!   contiguous coherent range) and the feedback signature of closed-loop data without a
//!   reference; [`findings`]: the estimator's quality findings (`fit_cost_poor`,
//!   `low_coherence`, `closed_loop_suspected`);
//! - [`navfit`]: the NAVFIT cost (book coherence weighting, with the compatibility switch) and a
//!   bounded Levenberg-Marquardt minimiser; [`seed`]: ARX (time-domain, `sysid-linalg`) and
//!   Sanathanan-Koerner starting points;
//! - [`estimator`]: the `freq` estimator (typed parameters in [`params`], fitted result, and
//!   the `sysid_core::Estimator` adapter [`FreqEstimator`]).
//!
//! The fitted model is a `sysid_core::TransferFunction` with delay (one numerator per input over
//! a common denominator), so core simulates it for the time-domain verification (`j_rms`,
//! `tic`, `fit_percent` on a validation window). NAVFIT `cost`, `cost_verdict`,
//! `coherence_mean` and the band (`fit_band_min`, `fit_band_max`, `band_source`) travel in
//! `diagnostics.extra["metrics"]`, which `sysid_core::FitReport` moves to
//! `metrics.estimation`; the findings travel in `diagnostics.findings` to the report's
//! quality verdict.
//!
//! Segments: a record in several segments (a log split at gaps,
//! `sysid_core::Dataset::segments`) is averaged over the windows that lie wholly inside one
//! segment ([`spectra::Segmenting::window_starts`]), window lengths are bounded by the longest
//! segment, and the ARX seed has its rows inside segments and one intercept per segment.
//!
//! What it is not: no state-space identification (CIFER's DERIVID), no real-time or recursive
//! spectra, no frequency-sweep design, no log decoding, no closed-loop identification of
//! several inputs from one reference.

pub mod band;
pub mod composite;
pub mod estimator;
pub mod findings;
pub mod measure;
pub mod miso;
pub mod navfit;
mod output;
pub mod params;
pub mod reference;
pub mod seed;
mod solve;
pub mod spectra;

#[cfg(test)]
mod segment_tests;

pub use estimator::{FittedFreq, Freq, FreqEstimator, Verdict};
pub use params::{FreqParams, FreqValidParams};

/// The estimators of this crate, for the registry.
pub fn estimators() -> Vec<Box<dyn sysid_core::Estimator>> {
    vec![Box::new(FreqEstimator)]
}
