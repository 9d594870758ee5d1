//! Physical plausibility of the fitted templates: what a flight-dynamics engineer would say
//! about the signs and sizes of the parameters, as quality findings (stable codes of
//! [`sysid_core::quality::code`]) and warnings. Core checks stability and gain signs
//! generically; these messages say what they mean for the template (time constants, what the
//! intercept is) and what to do.

use sysid_core::quality::{Reason, code};

use crate::fit::FittedLse;
use crate::params::LseModel;

/// Standard gravity (m/s^2), what the altitude template's `g` should come out as when the
/// command is zero at zero thrust.
pub const STANDARD_GRAVITY: f64 = 9.80665;
/// Relative departure of a fitted `g` from standard gravity beyond which the fit says that `g`
/// is not gravity.
pub const G_TOLERANCE: f64 = 0.25;

/// Findings and warnings of a fit; appends to its lists.
pub(crate) fn review(fit: &mut FittedLse, detrended: bool) {
    match fit.model {
        LseModel::Altitude => altitude(fit, detrended),
        LseModel::Rate => rate(fit),
        LseModel::Ct => {}
    }
}

fn altitude(fit: &mut FittedLse, detrended: bool) {
    let (Some(k), Some(ku), Some(g)) = (fit.value("K"), fit.value("Ku"), fit.value("g")) else {
        return;
    };
    if k < 0.0 {
        fit.findings.push(Reason::new(
            code::UNSTABLE_MODEL,
            format!(
                "K = {k:.4} 1/s < 0: the fitted vertical-speed dynamics are unstable (negative \
                 drag), a speed disturbance grows as exp(t / {:.3} s) instead of settling with \
                 time constant 1/K; no airframe does that — check that the window is airborne \
                 flight without ground effect, and that the altitude was not held by a \
                 controller (LOITER, ALT_HOLD), whose feedback biases the fit",
                1.0 / k.abs()
            ),
        ));
    }
    if ku < 0.0 {
        fit.findings.push(Reason::new(
            code::NEGATIVE_GAIN,
            format!(
                "Ku = {ku:.4e} < 0: more thrust command would lower the vehicle; check that the \
                 input is the summed motor command and the output the altitude (not depth), \
                 and that the window is not closed-loop altitude hold"
            ),
        ));
    }
    let held = fit.std("g").is_none();
    if !held && !detrended && (g - STANDARD_GRAVITY).abs() > G_TOLERANCE * STANDARD_GRAVITY {
        let significant = fit.std("Ku").is_some_and(|s| ku > 2.0 * s);
        let implied = if significant {
            let u0 = (g - STANDARD_GRAVITY) / ku;
            let u0 = if (1e-2..1e6).contains(&u0.abs()) {
                format!("{u0:.1}")
            } else {
                format!("{u0:.3e}")
            };
            format!(
                " (taking gravity as {STANDARD_GRAVITY}, the command at zero thrust would be \
                 U0 = (g - 9.80665)/Ku = {u0})"
            )
        } else {
            String::new()
        };
        fit.warnings.push(format!(
            "g = {g:.4} m/s^2 is not gravity: the constant term of the fit is g + Ku U0, U0 the \
             command at zero thrust, which is far from 0 for a raw PWM or throttle input{implied}; \
             K and Ku are unaffected. g / Ku comes out near the mean command for any fit with an \
             intercept, so it is no plausibility check: check Ku against the accelerometer's \
             thrust sensitivity instead (tilt-corrected vertical specific force regressed on the \
             command, METHODS.md 1; the estimator sees only the command and the altitude, so it \
             cannot do this itself)"
        ));
    }
}

fn rate(fit: &mut FittedLse) {
    let Some(a) = fit.value("a") else {
        return;
    };
    if a < 0.0 {
        let reference = fit.delay_search.as_ref().and_then(|d| d.reference.clone());
        let why = match (reference, fit.std("a")) {
            (Some(r), Some(sa)) => format!(
                "The fit already took its instruments from the reference `{r}`, so this is \
                 not the feedback bias: with a standard error of {sa:.3} the data {} the pole \
                 (a short window, or excitation far above the pole, leaves it undetermined)",
                if sa >= a.abs() {
                    "do not determine"
                } else {
                    "do determine"
                }
            ),
            _ => "On closed-loop data (a rate controller flying the vehicle) the equation \
                  error is correlated with the command through the feedback, which biases a \
                  and b: give the loop's reference (the rate target) or fit the frequency \
                  response in the coherent band"
                .to_string(),
        };
        fit.findings.push(Reason::new(
            code::UNSTABLE_MODEL,
            format!(
                "a = {a:.4} 1/s < 0: the fitted rate dynamics are unstable, a rate disturbance \
                 grows as exp(t / {:.3} s) instead of decaying with time constant 1/a; an \
                 airframe has rate damping. {why}",
                1.0 / a.abs()
            ),
        ));
    }
    let gains: Vec<(String, f64)> = fit
        .parameters
        .iter()
        .filter(|p| p.name == "b" || p.name.starts_with("b["))
        .map(|p| (p.name.clone(), p.value))
        .collect();
    for (name, b) in gains {
        if b < 0.0 {
            fit.findings.push(Reason::new(
                code::NEGATIVE_GAIN,
                format!(
                    "{name} = {b:.4e} < 0: a positive command would decelerate the rate; check \
                     the sign of the input mix (motor order) and of the output axis — on \
                     closed-loop data a negative gain is also the signature of the feedback (the \
                     fit found the inverse of the controller)"
                ),
            ));
        }
    }
}
