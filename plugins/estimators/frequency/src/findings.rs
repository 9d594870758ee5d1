//! The estimator's own quality findings (`sysid_core::Reason`s in
//! `diagnostics.findings`), from what only the frequency-domain fit knows: the NAVFIT cost,
//! the coherence over the fit band, and the feedback signature of the measured response.
//!
//! | code | when |
//! |---|---|
//! | `fit_cost_poor` | NAVFIT `J > 100` (METHODS.md 6) |
//! | `low_coherence` | mean coherence over the fit frequencies below `coherence_min`, or fewer than half of them reach it |
//! | `closed_loop_suspected` | no reference, and the measured response shows the feedback signature at the low end of the band ([`crate::band`]) |

use sysid_core::quality::{Reason, code};

use crate::band::{Band, FeedbackCheck};

/// NAVFIT cost above which the fit is poor.
pub const COST_POOR: f64 = 100.0;

/// What the findings are judged on.
pub struct Judged<'a> {
    /// Mean NAVFIT cost.
    pub cost: f64,
    /// Mean selection coherence over the fit frequencies.
    pub coherence_mean: f64,
    /// Fit frequencies of the first input that reach the threshold.
    pub passed: usize,
    /// Fit frequencies.
    pub fit_points: usize,
    /// `coherence_min`.
    pub threshold: f64,
    /// The band.
    pub band: &'a Band,
    /// The feedback check (no reference).
    pub feedback: Option<&'a FeedbackCheck>,
    /// Name of the first input.
    pub input: &'a str,
}

/// The findings of a fit.
pub fn findings(j: &Judged) -> Vec<Reason> {
    let mut out = Vec::new();
    let band = format!("[{:.3}, {:.3}] rad/s", j.band.lo, j.band.hi);
    if j.cost > COST_POOR {
        out.push(Reason::new(
            code::FIT_COST_POOR,
            format!(
                "the NAVFIT cost J = {:.1} over {band} exceeds {COST_POOR}: the model does not \
                 follow the measured response; try other orders, delay bounds or band",
                j.cost
            ),
        ));
    }
    if j.coherence_mean < j.threshold || 2 * j.passed < j.fit_points {
        out.push(Reason::new(
            code::LOW_COHERENCE,
            format!(
                "over the fit band {band} the mean coherence is {:.2} and {} of the {} fit \
                 frequencies reach coherence_min = {}: the output there is mostly not explained \
                 by `{}`; choose a band or a record where the input excites the output",
                j.coherence_mean, j.passed, j.fit_points, j.threshold, j.input
            ),
        ));
    }
    if let Some(fb) = j.feedback
        && fb.suspected()
    {
        let mut what = Vec::new();
        if let Some((w, count)) = fb.phase_stretch {
            what.push(format!(
                "up to {w:.3} rad/s the phase of {count} coherent frequencies lies beyond what \
                 a stable model with positive gain, these orders and the delay bound can \
                 reach (near +-180 deg: a negative gain, the controller's inverse)"
            ));
        }
        for (end, r) in [("lowest", fb.rising_low), ("highest", fb.rising_high)] {
            if let Some((m, f)) = r {
                what.push(format!(
                    "over the {end} octave of the band the magnitude does not fall ({m:+.1} \
                     dB/decade, the fitted model {f:+.1} dB/decade) while the phase lags more \
                     than 90 deg: the plateau of a negative gain, the controller's inverse"
                ));
            }
        }
        if let Some(c) = fb.low_coherence_below {
            what.push(format!(
                "just below the band the coherence falls to {c:.2} although the input has \
                 power there (the controller and the disturbance mix)"
            ));
        }
        let raised = match j.band.coherent {
            Some((lo, hi)) => format!(
                "; the coherent range was [{lo:.3}, {hi:.3}] rad/s and the band starts at \
                 {:.3} rad/s, above the feedback-dominated frequencies",
                j.band.lo
            ),
            None => String::new(),
        };
        out.push(Reason::new(
            code::CLOSED_LOOP_SUSPECTED,
            format!(
                "the measured response of `{}` shows the feedback signature: {}{raised}; in \
                 closed loop the direct estimate mixes the plant with the negative inverse of \
                 the controller, so the fit is biased: pass the loop's reference (rate or \
                 attitude target, pilot stick) with --reference",
                j.input,
                what.join("; ")
            ),
        ));
    }
    out
}
