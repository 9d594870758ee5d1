//! Typed parameters of the CIA estimator: [`CiaParams`] (unchecked) -> [`CiaParams::check`] ->
//! [`CheckedCiaParams`], and the raw `KEY=VALUE` table they are read from.

use sysid_core::{Error, ParamKind, ParamSpec, RawParams, Result};

use crate::filter::{MAX_ORDER, bandwidth_polynomial, check_hurwitz, slowest_rate};

/// Estimator id.
pub const ID: &str = "cia";

/// Which model the recursion estimates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Template {
    /// `z'' + K z' = Ku Uz - g` (paper 000, eq. 9): n = 2, m = 0, a2 held at 0, a constant
    /// extra input for g. Reports `K`, `Ku`, `g`.
    Altitude,
    /// `y^(n) + a1 y^(n-1) + .. + an y = b0 u^(m) + .. + bm u [+ forcing]` (paper 000, eq. 1).
    Ct,
}

impl Template {
    /// The word used for `model=`.
    pub fn name(self) -> &'static str {
        match self {
            Template::Altitude => "altitude",
            Template::Ct => "ct",
        }
    }
}

/// How the filter polynomial `D(s) = s^n + d1 s^(n-1) + .. + dn` is given.
#[derive(Debug, Clone, PartialEq)]
pub enum FilterSpec {
    /// `D(s) = (s + lambda)^n`, lambda in rad/s.
    Bandwidth(f64),
    /// Explicit `[d1, .., dn]`; must be Hurwitz.
    Coefficients(Vec<f64>),
}

/// Unchecked parameters of the CIA estimator (see the crate docs for the table).
#[derive(Debug, Clone, PartialEq)]
pub struct CiaParams {
    /// Model template.
    pub template: Template,
    /// Order of the output side (number of `a` coefficients).
    pub n: usize,
    /// Order of the input side (`b0..bm`, m + 1 coefficients), `m < n`.
    pub m: usize,
    /// Filter polynomial.
    pub filter: FilterSpec,
    /// Forgetting rate alpha (1/s), > 0.
    pub alpha: f64,
    /// `Gamma(0) = gamma0 I`, > 0.
    pub gamma0: f64,
    /// Extra constant input (its coefficient is `forcing`; `-g` in the altitude template).
    pub constant: bool,
    /// Relative band of the convergence verdict.
    pub settle_band: f64,
    /// Fraction of the record, at its end, over which a parameter must stay in the band.
    pub settle_window: f64,
    /// Seconds at the start during which only the filters run (the estimator waits for their
    /// initial-condition transients to die out); `None`: 10 / slowest root of `D(s)`.
    pub warmup: Option<f64>,
}

/// Default filter bandwidth of the altitude template (rad/s): a little above the altitude
/// dynamics of small quadrotors (K about 0.5-0.8 1/s), and slow enough that the filtered
/// regressors (of size signal / lambda^2) outweigh the paper's `Gamma(0)^-1 = 1e-3 I`.
pub const DEFAULT_LAMBDA_ALTITUDE: f64 = 1.0;
/// Default filter bandwidth of `ct` models (rad/s), as `lse`'s.
pub const DEFAULT_LAMBDA_CT: f64 = 5.0;
/// Default forgetting rate (the paper's setting).
pub const DEFAULT_ALPHA: f64 = 0.001;
/// Default `Gamma(0)` scale (the paper's setting).
pub const DEFAULT_GAMMA0: f64 = 1000.0;
/// Default relative convergence band.
pub const DEFAULT_SETTLE_BAND: f64 = 0.05;
/// Default convergence window (last quarter of the record).
pub const DEFAULT_SETTLE_WINDOW: f64 = 0.25;
/// Default warm-up in time constants of the slowest filter root: an initial-condition
/// transient `t^(n-1) e^(-lambda t)` keeps well under 1e-3 of its energy after it.
pub const WARMUP_TIME_CONSTANTS: f64 = 10.0;

impl Default for CiaParams {
    fn default() -> Self {
        CiaParams::altitude()
    }
}

impl CiaParams {
    /// The altitude template with the paper's settings and `lambda = 1 rad/s`.
    pub fn altitude() -> Self {
        CiaParams {
            template: Template::Altitude,
            n: 2,
            m: 0,
            filter: FilterSpec::Bandwidth(DEFAULT_LAMBDA_ALTITUDE),
            alpha: DEFAULT_ALPHA,
            gamma0: DEFAULT_GAMMA0,
            constant: true,
            settle_band: DEFAULT_SETTLE_BAND,
            settle_window: DEFAULT_SETTLE_WINDOW,
            warmup: None,
        }
    }

    /// A continuous transfer model of orders `n`, `m`, no constant input, `lambda = 5 rad/s`.
    pub fn ct(n: usize, m: usize) -> Self {
        CiaParams {
            template: Template::Ct,
            n,
            m,
            filter: FilterSpec::Bandwidth(DEFAULT_LAMBDA_CT),
            constant: false,
            ..CiaParams::altitude()
        }
    }

    /// Sets `D(s) = (s + lambda)^n`.
    pub fn lambda(mut self, lambda: f64) -> Self {
        self.filter = FilterSpec::Bandwidth(lambda);
        self
    }

    /// Sets explicit filter coefficients `[d1, .., dn]`.
    pub fn filter_coefficients(mut self, d: Vec<f64>) -> Self {
        self.filter = FilterSpec::Coefficients(d);
        self
    }

    /// Sets alpha.
    pub fn alpha(mut self, alpha: f64) -> Self {
        self.alpha = alpha;
        self
    }

    /// Sets `Gamma(0) = gamma0 I`.
    pub fn gamma0(mut self, gamma0: f64) -> Self {
        self.gamma0 = gamma0;
        self
    }

    /// Adds (or removes) the constant extra input.
    pub fn constant(mut self, constant: bool) -> Self {
        self.constant = constant;
        self
    }

    /// Sets the convergence verdict's band and window.
    pub fn settle(mut self, band: f64, window: f64) -> Self {
        self.settle_band = band;
        self.settle_window = window;
        self
    }

    /// Sets the warm-up (s); 0 starts the estimator at the first sample, as the paper does.
    pub fn warmup(mut self, seconds: f64) -> Self {
        self.warmup = Some(seconds);
        self
    }

    /// Checks ranges and combinations that need no data.
    pub fn check(self) -> Result<CheckedCiaParams> {
        match self.template {
            Template::Altitude => {
                if self.n != 2 || self.m != 0 {
                    return Err(Error::param(
                        "n",
                        format!(
                            "model=altitude is z'' + K z' = Ku Uz - g, i.e. n = 2 and m = 0 \
                             (got n = {}, m = {}); use model=ct for other orders",
                            self.n, self.m
                        ),
                    ));
                }
                if !self.constant {
                    return Err(Error::param(
                        "constant",
                        "model=altitude always has the constant input that carries g; \
                         drop `constant=false` or use model=ct",
                    ));
                }
            }
            Template::Ct => {
                if self.n == 0 || self.n > MAX_ORDER {
                    return Err(Error::param(
                        "n",
                        format!("{} is outside the accepted range 1..={MAX_ORDER}", self.n),
                    ));
                }
                if self.m >= self.n {
                    return Err(Error::param(
                        "m",
                        format!(
                            "m = {} must be below n = {}: the filter holds s^0..s^(n-1) of u, \
                             so the model must be strictly proper; lower m or raise n",
                            self.m, self.n
                        ),
                    ));
                }
            }
        }
        let d = match &self.filter {
            FilterSpec::Bandwidth(l) => {
                if !(l.is_finite() && *l > 0.0 && *l <= 1e6) {
                    return Err(Error::param(
                        "lambda",
                        format!("{l} is not a bandwidth in (0, 1e6] rad/s"),
                    ));
                }
                bandwidth_polynomial(self.n, *l)
            }
            FilterSpec::Coefficients(d) => {
                if d.len() != self.n {
                    return Err(Error::param(
                        "d",
                        format!(
                            "{} coefficients given for a filter of order n = {}: give d1..d{} of \
                             s^{} + d1 s^{} + ... + d{}",
                            d.len(),
                            self.n,
                            self.n,
                            self.n,
                            self.n - 1,
                            self.n
                        ),
                    ));
                }
                check_hurwitz("d", d)?;
                d.clone()
            }
        };
        if !(self.alpha.is_finite() && self.alpha > 0.0 && self.alpha <= 1e6) {
            return Err(Error::param(
                "alpha",
                format!(
                    "{} is not a forgetting rate in (0, 1e6] 1/s (the paper uses 0.001)",
                    self.alpha
                ),
            ));
        }
        if !(self.gamma0.is_finite() && self.gamma0 >= 1e-12 && self.gamma0 <= 1e12) {
            return Err(Error::param(
                "gamma0",
                format!(
                    "{} is outside [1e-12, 1e12]: Gamma(0) = gamma0 I must be positive definite \
                     (the paper uses 1000)",
                    self.gamma0
                ),
            ));
        }
        if !(self.settle_band.is_finite() && self.settle_band > 0.0 && self.settle_band <= 1.0) {
            return Err(Error::param(
                "settle_band",
                format!("{} is not a relative band in (0, 1]", self.settle_band),
            ));
        }
        if !(self.settle_window.is_finite()
            && self.settle_window > 0.0
            && self.settle_window <= 1.0)
        {
            return Err(Error::param(
                "settle_window",
                format!(
                    "{} is not a fraction of the record in (0, 1]",
                    self.settle_window
                ),
            ));
        }
        if let Some(w) = self.warmup
            && !(w.is_finite() && (0.0..=1e6).contains(&w))
        {
            return Err(Error::param(
                "warmup",
                format!("{w} is not a duration in [0, 1e6] s"),
            ));
        }
        let warmup = self
            .warmup
            .unwrap_or_else(|| WARMUP_TIME_CONSTANTS / slowest_rate(&d));
        Ok(CheckedCiaParams {
            params: self,
            d,
            warmup,
        })
    }

    /// Reads the raw `KEY=VALUE` table (keys already checked against [`param_specs`]).
    pub fn from_raw(raw: &RawParams) -> Result<Self> {
        let template = match raw.choice("model", &["altitude", "ct"])?.as_deref() {
            Some("ct") => Template::Ct,
            _ => Template::Altitude,
        };
        let n = raw.usize("n", MAX_ORDER)?;
        let m = raw.usize("m", MAX_ORDER)?;
        let lambda = raw.float("lambda", f64::MIN_POSITIVE, 1e6)?;
        let d = raw.float_list("d")?;
        let base = match template {
            Template::Altitude => CiaParams::altitude(),
            Template::Ct => CiaParams::ct(2, 0),
        };
        let filter = match (lambda, d) {
            (Some(_), Some(_)) => {
                return Err(Error::param(
                    "d",
                    "give either `lambda` (D(s) = (s + lambda)^n) or `d` (explicit \
                     coefficients), not both",
                ));
            }
            (_, Some(d)) => FilterSpec::Coefficients(d),
            (Some(l), None) => FilterSpec::Bandwidth(l),
            (None, None) => base.filter.clone(),
        };
        let p = CiaParams {
            template,
            n: n.unwrap_or(base.n),
            m: m.unwrap_or(base.m),
            filter,
            alpha: raw
                .float("alpha", f64::MIN_POSITIVE, 1e6)?
                .unwrap_or(base.alpha),
            gamma0: raw.float("gamma0", 1e-12, 1e12)?.unwrap_or(base.gamma0),
            constant: raw.bool("constant")?.unwrap_or(base.constant),
            settle_band: raw
                .float("settle_band", f64::MIN_POSITIVE, 1.0)?
                .unwrap_or(base.settle_band),
            settle_window: raw
                .float("settle_window", f64::MIN_POSITIVE, 1.0)?
                .unwrap_or(base.settle_window),
            warmup: raw.float("warmup", 0.0, 1e6)?,
        };
        Ok(p)
    }
}

/// Parameters that passed [`CiaParams::check`], with `D(s)` resolved to coefficients.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedCiaParams {
    params: CiaParams,
    d: Vec<f64>,
    warmup: f64,
}

impl CheckedCiaParams {
    /// The parameters as given.
    pub fn params(&self) -> &CiaParams {
        &self.params
    }

    /// `[d1, .., dn]` of `D(s)`.
    pub fn filter_coefficients(&self) -> &[f64] {
        &self.d
    }

    /// Warm-up (s), resolved.
    pub fn warmup(&self) -> f64 {
        self.warmup
    }

    /// Names of the estimated parameters, in the order of `Omega`.
    pub fn parameter_names(&self) -> Vec<String> {
        let p = &self.params;
        match p.template {
            Template::Altitude => vec!["K".into(), "Ku".into(), "g".into()],
            Template::Ct => {
                let mut v: Vec<String> = (1..=p.n).map(|i| format!("a{i}")).collect();
                v.extend((0..=p.m).map(|j| format!("b{j}")));
                if p.constant {
                    v.push("forcing".into());
                }
                v
            }
        }
    }
}

/// The parameter table published in [`sysid_core::EstimatorInfo`].
pub fn param_specs() -> Vec<ParamSpec> {
    let max = MAX_ORDER as i64;
    vec![
        ParamSpec::new(
            "model",
            Some("altitude"),
            ParamKind::Choice {
                options: vec!["altitude".into(), "ct".into()],
            },
            "altitude: z'' + K z' = Ku Uz - g (reports K, Ku, g); ct: y^(n) + a1 y^(n-1) + .. + an y = b0 u^(m) + .. + bm u",
        ),
        ParamSpec::new(
            "n",
            Some("2"),
            ParamKind::Int { min: 1, max },
            "order of the output side (a1..an) and of the filter D(s); fixed at 2 for altitude",
        ),
        ParamSpec::new(
            "m",
            Some("0"),
            ParamKind::Int {
                min: 0,
                max: max - 1,
            },
            "order of the input side (b0..bm), below n; fixed at 0 for altitude",
        ),
        ParamSpec::new(
            "lambda",
            None,
            ParamKind::Float { min: 0.0, max: 1e6 },
            "filter bandwidth (rad/s): D(s) = (s + lambda)^n; default 1 for altitude, 5 for ct; lambda * Ts must not exceed 1",
        ),
        ParamSpec::new(
            "d",
            None,
            ParamKind::FloatList,
            "explicit filter coefficients d1..dn of D(s) = s^n + d1 s^(n-1) + .. + dn (Hurwitz), instead of lambda",
        ),
        ParamSpec::new(
            "alpha",
            Some("0.001"),
            ParamKind::Float { min: 0.0, max: 1e6 },
            "forgetting rate (1/s) of Gamma' = -Gamma rho rho^T Gamma + alpha Gamma; > 0, alpha * Ts <= 1",
        ),
        ParamSpec::new(
            "gamma0",
            Some("1000"),
            ParamKind::Float {
                min: 1e-12,
                max: 1e12,
            },
            "initial gain Gamma(0) = gamma0 I: larger adapts faster at the start",
        ),
        ParamSpec::new(
            "constant",
            Some("false"),
            ParamKind::Bool,
            "extra constant input (its coefficient is reported as `forcing`); always on for altitude (g)",
        ),
        ParamSpec::new(
            "settle_band",
            Some("0.05"),
            ParamKind::Float { min: 0.0, max: 1.0 },
            "convergence verdict: relative band around the final value a settled parameter stays in",
        ),
        ParamSpec::new(
            "settle_window",
            Some("0.25"),
            ParamKind::Float { min: 0.0, max: 1.0 },
            "convergence verdict: fraction of the record, at its end, the band must hold over",
        ),
        ParamSpec::new(
            "warmup",
            None,
            ParamKind::Float { min: 0.0, max: 1e6 },
            "seconds at the start when only the filters run, so initial-condition transients die out; default 10 / slowest root of D(s); 0 = the paper (estimator from t = 0)",
        ),
    ]
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn default_parameters_are_the_papers_altitude_settings() {
        let c = CiaParams::from_raw(&RawParams::new())
            .unwrap()
            .check()
            .unwrap();
        assert_eq!(c.params().template, Template::Altitude);
        assert_eq!(c.params().alpha, 0.001);
        assert_eq!(c.params().gamma0, 1000.0);
        assert_eq!(c.filter_coefficients(), &[2.0, 1.0]);
        assert!((c.warmup() - 10.0).abs() < 1e-9, "{}", c.warmup());
        let ct = CiaParams::from_raw(&RawParams::new().with("model", "ct")).unwrap();
        assert_eq!(ct.check().unwrap().filter_coefficients(), &[10.0, 25.0]);
        assert_eq!(c.parameter_names(), vec!["K", "Ku", "g"]);
    }

    #[test]
    fn ct_names_follow_the_methods_convention() {
        let c = CiaParams::ct(3, 1).constant(true).check().unwrap();
        assert_eq!(
            c.parameter_names(),
            vec!["a1", "a2", "a3", "b0", "b1", "forcing"]
        );
    }

    #[test]
    fn bad_combinations_name_the_key() {
        let cases: Vec<(RawParams, &str)> = vec![
            (RawParams::new().with("n", 3), "n"),
            (RawParams::new().with("constant", "false"), "constant"),
            (
                RawParams::new()
                    .with("model", "ct")
                    .with("n", 2)
                    .with("m", 2),
                "m",
            ),
            (RawParams::new().with("lambda", 2).with("d", "4,4"), "d"),
            (RawParams::new().with("d", "4"), "d"),
            (RawParams::new().with("d", "-1,4"), "d"),
            (RawParams::new().with("d", "1,-4"), "d"),
            (RawParams::new().with("alpha", 0), "alpha"),
            (RawParams::new().with("alpha", -1), "alpha"),
            (RawParams::new().with("gamma0", 0), "gamma0"),
            (RawParams::new().with("gamma0", "nan"), "gamma0"),
            (RawParams::new().with("lambda", 0), "lambda"),
            (RawParams::new().with("settle_band", 0), "settle_band"),
            (RawParams::new().with("warmup", -1), "warmup"),
        ];
        for (raw, key) in cases {
            let err = CiaParams::from_raw(&raw)
                .and_then(CiaParams::check)
                .expect_err(&format!("{raw:?} should be refused"));
            assert_eq!(err.field(), Some(key), "{raw:?}: {err}");
        }
    }

    #[test]
    fn explicit_hurwitz_coefficients_are_used_as_given() {
        let raw = RawParams::new()
            .with("model", "ct")
            .with("n", 2)
            .with("d", "3,2");
        let c = CiaParams::from_raw(&raw).unwrap().check().unwrap();
        assert_eq!(c.filter_coefficients(), &[3.0, 2.0]);
    }
}
