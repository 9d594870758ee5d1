//! Minimising the NAVFIT cost from several starts: the Sanathanan-Koerner and ARX seeds
//! ([`crate::seed`]) at five delays across the bounds, then random restarts around the best,
//! Levenberg-Marquardt from each ([`crate::navfit`]); only finite costs and parameters count.

use sysid_core::{Dataset, Error, FitContext, Result};

use crate::navfit::{self, FitPoints, Problem};
use crate::params::FreqParams;
use crate::seed;

/// The best start.
pub(crate) struct Best {
    /// Normalised parameters.
    pub x: Vec<f64>,
    /// Whether its minimisation converged.
    pub converged: bool,
    /// Its iterations.
    pub iterations: usize,
    /// Starts run in all.
    pub starts: usize,
}

/// Minimises `problem` over the fit points from every seed and `p.starts` restarts.
pub(crate) fn minimise(
    p: &FreqParams,
    problem: &Problem,
    points: &[FitPoints],
    data: &Dataset,
    ctx: &FitContext,
) -> Result<Best> {
    let ts = data.sample_time;
    let taus: Vec<f64> = if problem.fits_delay() {
        (0..5)
            .map(|i| p.delay_min + (p.delay_max - p.delay_min) * i as f64 / 4.0)
            .collect()
    } else {
        vec![p.delay_min]
    };
    let mut seeds: Vec<Vec<f64>> = Vec::new();
    for &tau in &taus {
        let tn = tau * problem.w0;
        if let Some(x) = seed::sk_seed(problem, points, tn, 5) {
            seeds.push(x);
        }
        let nk = 1 + (tau / ts).floor() as usize;
        let ranges: Vec<std::ops::Range<usize>> =
            data.segments().iter().map(|s| s.rows()).collect();
        let seed_den = seed::arx_denominator_in(&data.inputs, &data.output, ts, p.den, nk, &ranges);
        if let Some(den) = seed_den {
            let a = seed::normalise_den(problem, &den);
            if let Some(x) = seed::numerators_for(problem, points, &a, tn) {
                seeds.push(x);
            }
        }
    }
    if seeds.is_empty() {
        // Always have a start: a first-order-like denominator and a unit numerator.
        let a = vec![1.0; p.den];
        let b: Vec<Vec<f64>> = (0..points.len()).map(|_| vec![1.0; p.num + 1]).collect();
        seeds.push(problem.pack(&a, &b, taus[0] * problem.w0));
    }
    let mut best: Option<navfit::LmResult> = None;
    let mut runs = 0;
    let total = seeds.len() + p.starts;
    let consider = |r: navfit::LmResult, best: &mut Option<navfit::LmResult>| {
        if r.cost.is_finite()
            && r.x.iter().all(|v| v.is_finite())
            && best.as_ref().is_none_or(|b| r.cost < b.cost)
        {
            *best = Some(r);
        }
    };
    for x0 in &seeds {
        ctx.check()?;
        let r = navfit::levenberg_marquardt(problem, x0, p.max_iter);
        runs += 1;
        ctx.progress(
            0.5 + 0.5 * runs as f64 / total as f64,
            "transfer-function fit",
        );
        consider(r, &mut best);
    }
    let mut rng = sysid_core::signal::Rng::new(ctx.seed ^ 0x5eed_f0e1);
    for _ in 0..p.starts {
        ctx.check()?;
        let Some(b) = best.as_ref() else {
            break;
        };
        let mut x0: Vec<f64> = b.x.iter().map(|v| v * (0.5 * rng.normal()).exp()).collect();
        if problem.fits_delay() {
            let last = x0.len() - 1;
            x0[last] = problem.tau_lo + (problem.tau_hi - problem.tau_lo) * rng.uniform();
        }
        let r = navfit::levenberg_marquardt(problem, &x0, p.max_iter);
        runs += 1;
        ctx.progress(
            0.5 + 0.5 * runs as f64 / total as f64,
            "transfer-function fit",
        );
        consider(r, &mut best);
    }
    let b = best.ok_or_else(|| {
        Error::data(
            "the transfer-function fit failed from every start (non-finite cost); lower \
             the orders or check the data",
        )
    })?;
    Ok(Best {
        x: b.x,
        converged: b.converged,
        iterations: b.iterations,
        starts: runs,
    })
}
