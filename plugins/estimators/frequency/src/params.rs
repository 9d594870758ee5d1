//! The `freq` estimator's parameters, linfa-style: unchecked [`FreqParams`] ->
//! [`FreqParams::check`] -> [`FreqValidParams`], and the published table [`param_specs`]
//! (the table itself is in the [`crate::estimator`] docs).

use sysid_core::{Error, ParamKind, ParamSpec, RawParams, Result};

use crate::estimator::{ID, MAX_ORDER};
use crate::navfit::CoherenceWeight;
/// Unchecked parameters (see the module docs for the table).
#[derive(Debug, Clone, PartialEq)]
pub struct FreqParams {
    /// Numerator order.
    pub num: usize,
    /// Denominator order.
    pub den: usize,
    /// Lower delay bound (s).
    pub delay_min: f64,
    /// Upper delay bound (s).
    pub delay_max: f64,
    /// Low end of the fit band (rad/s); `None`: from coherence ([`crate::band`]).
    pub w_min: Option<f64>,
    /// High end of the fit band (rad/s); `None`: from coherence, searched up to half the
    /// Nyquist frequency.
    pub w_max: Option<f64>,
    /// Coherence threshold of the fit points.
    pub coherence_min: f64,
    /// Number of automatic window lengths.
    pub windows: usize,
    /// Explicit window lengths (s).
    pub window_lengths: Option<Vec<f64>>,
    /// Overlap fraction of consecutive windows.
    pub overlap: f64,
    /// Number of fit frequencies `n_omega`.
    pub fit_points: usize,
    /// Number of reported frequencies.
    pub grid_points: usize,
    /// Coherence weighting of the cost.
    pub coherence_weight: CoherenceWeight,
    /// Random restarts.
    pub starts: usize,
    /// Keep the fitted denominator stable.
    pub stable: bool,
    /// Iterations per start.
    pub max_iter: usize,
}

impl Default for FreqParams {
    fn default() -> Self {
        FreqParams {
            num: 0,
            den: 2,
            delay_min: 0.0,
            delay_max: 0.1,
            w_min: None,
            w_max: None,
            coherence_min: 0.6,
            windows: 5,
            window_lengths: None,
            overlap: 0.5,
            fit_points: 20,
            grid_points: 200,
            coherence_weight: CoherenceWeight::Book,
            starts: 8,
            stable: true,
            max_iter: 200,
        }
    }
}

/// Parameters that passed [`FreqParams::check`].
#[derive(Debug, Clone, PartialEq)]
pub struct FreqValidParams(FreqParams);

impl FreqValidParams {
    /// The checked values.
    pub fn get(&self) -> &FreqParams {
        &self.0
    }
}

impl FreqParams {
    /// Checks ranges and combinations that need no data.
    pub fn check(self) -> Result<FreqValidParams> {
        let p = &self;
        if p.den > MAX_ORDER {
            return Err(Error::param(
                "den",
                format!("{} is above the highest order {MAX_ORDER}", p.den),
            ));
        }
        if p.num > p.den {
            return Err(Error::param(
                "num",
                format!(
                    "num = {} exceeds den = {}: the transfer function would be improper; \
                     choose num <= den",
                    p.num, p.den
                ),
            ));
        }
        for (name, v) in [("delay_min", p.delay_min), ("delay_max", p.delay_max)] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(Error::param(
                    name,
                    format!("{v} s is outside [0, 10] s: a delay cannot be negative"),
                ));
            }
        }
        if p.delay_min > p.delay_max {
            return Err(Error::param(
                "delay_min",
                format!(
                    "delay_min = {} s is above delay_max = {} s; swap them",
                    p.delay_min, p.delay_max
                ),
            ));
        }
        for (name, v) in [("w_min", p.w_min), ("w_max", p.w_max)] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return Err(Error::param(
                    name,
                    format!("{v} rad/s is not a positive frequency"),
                ));
            }
        }
        if let (Some(lo), Some(hi)) = (p.w_min, p.w_max)
            && lo >= hi
        {
            return Err(Error::param(
                "w_min",
                format!("w_min = {lo} rad/s is not below w_max = {hi} rad/s"),
            ));
        }
        if !(0.0..1.0).contains(&p.coherence_min) {
            return Err(Error::param(
                "coherence_min",
                format!("{} is outside [0, 1)", p.coherence_min),
            ));
        }
        if !(1..=10).contains(&p.windows) {
            return Err(Error::param(
                "windows",
                format!("{} is outside 1..=10", p.windows),
            ));
        }
        if let Some(wl) = &p.window_lengths {
            if wl.is_empty() || wl.len() > 10 {
                return Err(Error::param(
                    "window_lengths",
                    "give 1 to 10 window lengths",
                ));
            }
            if let Some(bad) = wl.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                return Err(Error::param(
                    "window_lengths",
                    format!("{bad} s is not a positive window length"),
                ));
            }
        }
        if !(0.0..=0.9).contains(&p.overlap) {
            return Err(Error::param(
                "overlap",
                format!("{} is outside [0, 0.9]", p.overlap),
            ));
        }
        if !(4..=200).contains(&p.fit_points) {
            return Err(Error::param(
                "fit_points",
                format!("{} is outside 4..=200", p.fit_points),
            ));
        }
        if !(8..=2000).contains(&p.grid_points) {
            return Err(Error::param(
                "grid_points",
                format!("{} is outside 8..=2000", p.grid_points),
            ));
        }
        if p.starts > 100 {
            return Err(Error::param("starts", format!("{} is above 100", p.starts)));
        }
        if !(1..=10_000).contains(&p.max_iter) {
            return Err(Error::param(
                "max_iter",
                format!("{} is outside 1..=10000", p.max_iter),
            ));
        }
        // Every parameter of the fit needs half a fit point (two residuals each) at least.
        let n_params = p.den + p.num + 1 + usize::from(p.delay_max > p.delay_min);
        if 2 * p.fit_points <= n_params {
            return Err(Error::param(
                "fit_points",
                format!(
                    "{} fit points give {} residuals, not more than the {n_params} parameters of \
                     num = {}, den = {}; raise fit_points or lower the orders",
                    p.fit_points,
                    2 * p.fit_points,
                    p.num,
                    p.den
                ),
            ));
        }
        Ok(FreqValidParams(self))
    }

    /// Typed parameters from raw `KEY=VALUE` pairs (unknown keys refused).
    pub fn from_raw(raw: &RawParams) -> Result<Self> {
        raw.check_against(ID, &param_specs())?;
        let d = FreqParams::default();
        let weight = match raw
            .choice("coherence_weight", &["book", "compat"])?
            .as_deref()
        {
            Some("compat") => CoherenceWeight::Compat,
            _ => CoherenceWeight::Book,
        };
        Ok(FreqParams {
            num: raw.usize("num", MAX_ORDER)?.unwrap_or(d.num),
            den: raw.usize("den", MAX_ORDER)?.unwrap_or(d.den),
            delay_min: raw.float("delay_min", 0.0, 10.0)?.unwrap_or(d.delay_min),
            delay_max: raw.float("delay_max", 0.0, 10.0)?.unwrap_or(d.delay_max),
            w_min: raw.float("w_min", f64::MIN_POSITIVE, f64::MAX)?,
            w_max: raw.float("w_max", f64::MIN_POSITIVE, f64::MAX)?,
            coherence_min: raw
                .float("coherence_min", 0.0, 1.0)?
                .unwrap_or(d.coherence_min),
            windows: raw.usize("windows", 10)?.unwrap_or(d.windows),
            window_lengths: raw.float_list("window_lengths")?,
            overlap: raw.float("overlap", 0.0, 0.9)?.unwrap_or(d.overlap),
            fit_points: raw.usize("fit_points", 200)?.unwrap_or(d.fit_points),
            grid_points: raw.usize("grid_points", 2000)?.unwrap_or(d.grid_points),
            coherence_weight: weight,
            starts: raw.usize("starts", 100)?.unwrap_or(d.starts),
            stable: raw.bool("stable")?.unwrap_or(d.stable),
            max_iter: raw.usize("max_iter", 10_000)?.unwrap_or(d.max_iter),
        })
    }
}

/// The parameter table as published by [`FreqEstimator::info`].
pub fn param_specs() -> Vec<ParamSpec> {
    let int = |min, max| ParamKind::Int { min, max };
    let float = |min, max| ParamKind::Float { min, max };
    vec![
        ParamSpec::new("num", Some("0"), int(0, 8), "numerator order (num <= den)"),
        ParamSpec::new("den", Some("2"), int(0, 8), "denominator order"),
        ParamSpec::new(
            "delay_min",
            Some("0"),
            float(0.0, 10.0),
            "lower bound of the delay (s)",
        ),
        ParamSpec::new(
            "delay_max",
            Some("0.1"),
            float(0.0, 10.0),
            "upper bound of the delay (s); equal bounds fix it",
        ),
        ParamSpec::new(
            "w_min",
            None,
            float(0.0, f64::MAX),
            "low end of the fit band (rad/s); default: the coherent band's",
        ),
        ParamSpec::new(
            "w_max",
            None,
            float(0.0, f64::MAX),
            "high end of the fit band (rad/s), at most Nyquist; default: the coherent band's (searched up to half of Nyquist)",
        ),
        ParamSpec::new(
            "coherence_min",
            Some("0.6"),
            float(0.0, 0.999_999),
            "band and fit points need at least this coherence (partial; with a reference r->u and r->y)",
        ),
        ParamSpec::new(
            "windows",
            Some("5"),
            int(1, 10),
            "number of composite window lengths",
        ),
        ParamSpec::new(
            "window_lengths",
            None,
            ParamKind::FloatList,
            "explicit window lengths (s), overriding the automatic ones",
        ),
        ParamSpec::new(
            "overlap",
            Some("0.5"),
            float(0.0, 0.9),
            "window overlap fraction",
        ),
        ParamSpec::new(
            "fit_points",
            Some("20"),
            int(4, 200),
            "number of log-spaced fit points",
        ),
        ParamSpec::new(
            "grid_points",
            Some("200"),
            int(8, 2000),
            "number of log-spaced frequencies of the reported response",
        ),
        ParamSpec::new(
            "coherence_weight",
            Some("book"),
            ParamKind::Choice {
                options: vec!["book".into(), "compat".into()],
            },
            "W_gamma with exp(-gamma^2) (book) or exp(-gamma^4) (compat)",
        ),
        ParamSpec::new(
            "starts",
            Some("8"),
            int(0, 100),
            "random restarts of the optimiser",
        ),
        ParamSpec::new(
            "stable",
            Some("true"),
            ParamKind::Bool,
            "keep the denominator stable (roots in the closed left half plane): a drone's \
             open-loop rate and attitude dynamics are stable or integrating, and a pole far \
             below the fit band is otherwise free to cross",
        ),
        ParamSpec::new(
            "max_iter",
            Some("200"),
            int(1, 10_000),
            "Levenberg-Marquardt iterations per start",
        ),
    ]
}
