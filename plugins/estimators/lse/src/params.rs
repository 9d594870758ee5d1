//! Parameters of the `lse` estimator: the published table, the unchecked [`LseParams`] read from
//! raw `KEY=VALUE` pairs, and their check into the ready-to-fit [`Lse`].

use sysid_core::{Error, ParamKind, ParamSpec, RawParams, Result};

use crate::ID;
use crate::svf::MAX_ORDER;

/// Default SVF bandwidth (rad/s) of the altitude and ct models.
pub const DEFAULT_LAMBDA: f64 = 5.0;
/// Default SVF bandwidth (rad/s) of the rate model: the band where pilots and rate controllers
/// excite a small multirotor's body rates (1-4 Hz).
pub const DEFAULT_RATE_LAMBDA: f64 = 20.0;
/// Default shortest delay searched by the rate model (s).
pub const DEFAULT_DELAY_MIN: f64 = 0.0;
/// Default longest delay searched by the rate model (s): attitude loops of small multirotors
/// have 10-60 ms (motor spin-up, filters, logging).
pub const DEFAULT_DELAY_MAX: f64 = 0.1;
/// Largest accepted `delay_min` / `delay_max` (s).
pub const MAX_DELAY: f64 = 10.0;
/// Default ct denominator order.
pub const DEFAULT_N: usize = 2;
/// Default ct numerator order.
pub const DEFAULT_M: usize = 0;
/// Largest accepted `lambda` (rad/s).
pub const MAX_LAMBDA: f64 = 1e6;
/// Largest accepted `|g|`.
pub const MAX_G: f64 = 1e3;

/// Which model is fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LseModel {
    /// `z'' + K z' = Ku Uz - g` (paper 000, eq. 9): one input Uz, output z.
    #[default]
    Altitude,
    /// `y^(n) + a1 y^(n-1) + .. + an y = sum_i (b0 u_i^(m) + .. + bm u_i)` (METHODS.md 0).
    Ct,
    /// `p' = -a p + sum_i b_i u_i(t - tau) + c`: a body rate p driven by actuator commands
    /// through a first-order lag and one pure delay, with a constant torque offset.
    Rate,
}

impl LseModel {
    /// The word used in `model=`.
    pub fn as_str(self) -> &'static str {
        match self {
            LseModel::Altitude => "altitude",
            LseModel::Ct => "ct",
            LseModel::Rate => "rate",
        }
    }
}

/// Whether the rate model uses the dataset's reference as an instrument.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Instrument {
    /// Two-stage least squares with instruments from the reference when the dataset has one,
    /// plain least squares otherwise.
    #[default]
    Auto,
    /// Plain least squares, reference or not.
    None,
}

impl Instrument {
    /// The word used in `instrument=`.
    pub fn as_str(self) -> &'static str {
        match self {
            Instrument::Auto => "auto",
            Instrument::None => "none",
        }
    }
}

/// How the derivatives in the regression are obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Derivative {
    /// State-variable filter `(s + lambda)^-n`: exact derivatives of the filtered signals.
    #[default]
    Svf,
    /// Paper 000's Euler differences: `z'(i) = (z(i) - z(i-1))/Ts`,
    /// `z''(i) = (z'(i+1) - z'(i))/Ts` (altitude only).
    Euler,
    /// Central differences: `z'(i) = (z(i+1) - z(i-1))/(2 Ts)`,
    /// `z''(i) = (z(i+1) - 2 z(i) + z(i-1))/Ts^2` (altitude only).
    Central,
}

impl Derivative {
    /// The word used in `derivative=`.
    pub fn as_str(self) -> &'static str {
        match self {
            Derivative::Svf => "svf",
            Derivative::Euler => "euler",
            Derivative::Central => "central",
        }
    }
}

/// The parameter table of `lse` (Name | Default | Purpose | Range), as published in
/// [`sysid_core::EstimatorInfo`].
pub fn specs() -> Vec<ParamSpec> {
    vec![
        ParamSpec::new(
            "model",
            Some("altitude"),
            ParamKind::Choice {
                options: vec!["altitude".into(), "ct".into(), "rate".into()],
            },
            "altitude: z'' + K z' = Ku Uz - g (one input); ct: continuous transfer function of \
             orders n, m; rate: p' = -a p + b u(t - tau) + c with the delay searched (one or more \
             inputs)",
        ),
        ParamSpec::new(
            "derivative",
            Some("svf"),
            ParamKind::Choice {
                options: vec!["svf".into(), "euler".into(), "central".into()],
            },
            "how derivatives are formed: state-variable filter (unbiased default), or the paper's \
             Euler / central differences of z (altitude only; biased on noisy data)",
        ),
        ParamSpec::new(
            "lambda",
            None,
            ParamKind::Float {
                min: 0.0,
                max: MAX_LAMBDA,
            },
            "state-variable filter bandwidth (rad/s), > 0 and below the Nyquist frequency pi/Ts; \
             at or a little above the bandwidth of the dynamics (default 5 for altitude and ct, \
             20 for rate)",
        ),
        ParamSpec::new(
            "g",
            None,
            ParamKind::Float {
                min: -MAX_G,
                max: MAX_G,
            },
            "hold gravity at this value (m/s^2) and fit only K and Ku (altitude only)",
        ),
        ParamSpec::new(
            "n",
            Some("2"),
            ParamKind::Int {
                min: 1,
                max: MAX_ORDER as i64,
            },
            "ct denominator order (model=ct only)",
        ),
        ParamSpec::new(
            "m",
            Some("0"),
            ParamKind::Int {
                min: 0,
                max: MAX_ORDER as i64 - 1,
            },
            "ct numerator order, m < n, the same for every input (model=ct only)",
        ),
        ParamSpec::new(
            "delay_min",
            Some("0"),
            ParamKind::Float {
                min: 0.0,
                max: MAX_DELAY,
            },
            "shortest input delay searched (s), at most delay_max (model=rate only)",
        ),
        ParamSpec::new(
            "delay_max",
            Some("0.1"),
            ParamKind::Float {
                min: 0.0,
                max: MAX_DELAY,
            },
            "longest input delay searched (s), shorter than the window; delay_min = delay_max \
             holds the delay (model=rate only)",
        ),
        ParamSpec::new(
            "instrument",
            Some("auto"),
            ParamKind::Choice {
                options: vec!["auto".into(), "none".into()],
            },
            "auto: with a closed-loop reference in the dataset, two-stage least squares with \
             instruments from it (no feedback bias); none: plain least squares (model=rate only)",
        ),
    ]
}

/// Unchecked parameters: what the user gave, `None` where a default applies.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LseParams {
    /// `model`.
    pub model: LseModel,
    /// `derivative`.
    pub derivative: Derivative,
    /// `lambda` (rad/s).
    pub lambda: Option<f64>,
    /// `g`: gravity held at this value.
    pub g: Option<f64>,
    /// `n` (ct only).
    pub n: Option<usize>,
    /// `m` (ct only).
    pub m: Option<usize>,
    /// `delay_min` (s, rate only).
    pub delay_min: Option<f64>,
    /// `delay_max` (s, rate only).
    pub delay_max: Option<f64>,
    /// `instrument` (rate only).
    pub instrument: Option<Instrument>,
}

impl LseParams {
    /// Reads raw `KEY=VALUE` parameters, refusing unknown keys and values outside their range.
    pub fn from_raw(raw: &RawParams) -> Result<Self> {
        raw.check_against(ID, &specs())?;
        let model = match raw.choice("model", &["altitude", "ct", "rate"])?.as_deref() {
            Some("ct") => LseModel::Ct,
            Some("rate") => LseModel::Rate,
            _ => LseModel::Altitude,
        };
        let derivative = match raw
            .choice("derivative", &["svf", "euler", "central"])?
            .as_deref()
        {
            Some("euler") => Derivative::Euler,
            Some("central") => Derivative::Central,
            _ => Derivative::Svf,
        };
        Ok(LseParams {
            model,
            derivative,
            lambda: raw.float("lambda", 0.0, MAX_LAMBDA)?,
            g: raw.float("g", -MAX_G, MAX_G)?,
            n: raw.usize("n", MAX_ORDER)?,
            m: raw.usize("m", MAX_ORDER - 1)?,
            delay_min: raw.float("delay_min", 0.0, MAX_DELAY)?,
            delay_max: raw.float("delay_max", 0.0, MAX_DELAY)?,
            instrument: match raw.choice("instrument", &["auto", "none"])?.as_deref() {
                Some("none") => Some(Instrument::None),
                Some(_) => Some(Instrument::Auto),
                None => None,
            },
        })
    }

    /// Checks ranges and combinations and fills in defaults.
    pub fn check(&self) -> Result<Lse> {
        if let Some(l) = self.lambda
            && !(l.is_finite() && l > 0.0 && l <= MAX_LAMBDA)
        {
            return Err(Error::param(
                "lambda",
                format!("{l} is not a bandwidth in (0, {MAX_LAMBDA}] rad/s; choose e.g. lambda=5"),
            ));
        }
        if let Some(g) = self.g
            && !(g.is_finite() && g.abs() <= MAX_G)
        {
            return Err(Error::param(
                "g",
                format!("{g} is outside [-{MAX_G}, {MAX_G}]; give gravity in m/s^2, e.g. g=9.81"),
            ));
        }
        if self.derivative != Derivative::Svf && self.lambda.is_some() {
            return Err(Error::param(
                "lambda",
                format!(
                    "lambda is the state-variable filter bandwidth and has no effect with \
                     derivative={}; drop it or use derivative=svf",
                    self.derivative.as_str()
                ),
            ));
        }
        for (key, v) in [("delay_min", self.delay_min), ("delay_max", self.delay_max)] {
            if let Some(v) = v
                && !(v.is_finite() && (0.0..=MAX_DELAY).contains(&v))
            {
                return Err(Error::param(
                    key,
                    format!("{v} s is outside [0, {MAX_DELAY}] s; give the delay in seconds"),
                ));
            }
            if v.is_some() && self.model != LseModel::Rate {
                return Err(Error::param(
                    key,
                    format!(
                        "{key} bounds the delay search of model=rate; model={} has no delay — \
                         drop the key or use model=rate",
                        self.model.as_str()
                    ),
                ));
            }
        }
        if self.instrument.is_some() && self.model != LseModel::Rate {
            return Err(Error::param(
                "instrument",
                format!(
                    "instrument chooses how model=rate treats a closed-loop reference; \
                     model={} is plain least squares — drop the key or use model=rate",
                    self.model.as_str()
                ),
            ));
        }
        let lambda = self.lambda.unwrap_or(match self.model {
            LseModel::Rate => DEFAULT_RATE_LAMBDA,
            _ => DEFAULT_LAMBDA,
        });
        match self.model {
            LseModel::Rate => self.check_rate(lambda),
            LseModel::Altitude => {
                self.refuse_orders("the altitude model has fixed order 2")?;
                Ok(Lse {
                    model: LseModel::Altitude,
                    derivative: self.derivative,
                    lambda,
                    g: self.g,
                    n: 2,
                    m: 0,
                    delay_min: 0.0,
                    delay_max: 0.0,
                    instrument: Instrument::None,
                })
            }
            LseModel::Ct => {
                if self.g.is_some() {
                    return Err(Error::param(
                        "g",
                        "gravity can only be held in model=altitude; drop g or use model=altitude",
                    ));
                }
                self.require_svf()?;
                let n = self.n.unwrap_or(DEFAULT_N);
                let m = self.m.unwrap_or(DEFAULT_M);
                if n == 0 || n > MAX_ORDER {
                    return Err(Error::param(
                        "n",
                        format!("{n} is outside the accepted range 1..={MAX_ORDER}"),
                    ));
                }
                if m >= n {
                    return Err(Error::param(
                        "m",
                        format!(
                            "m = {m} must be below n = {n} (strictly proper model); lower m or \
                             raise n"
                        ),
                    ));
                }
                Ok(Lse {
                    model: LseModel::Ct,
                    derivative: Derivative::Svf,
                    lambda,
                    g: None,
                    n,
                    m,
                    delay_min: 0.0,
                    delay_max: 0.0,
                    instrument: Instrument::None,
                })
            }
        }
    }

    /// Refuses `n` and `m` for the templates of fixed order (`why` says which order).
    fn refuse_orders(&self, why: &str) -> Result<()> {
        for (key, given) in [("n", self.n.is_some()), ("m", self.m.is_some())] {
            if given {
                return Err(Error::param(
                    key,
                    format!(
                        "n and m are the orders of model=ct; {why} — drop the key or use \
                         model=ct"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Refuses the paper's difference methods for the models fitted on filtered signals only.
    fn require_svf(&self) -> Result<()> {
        if self.derivative == Derivative::Svf {
            return Ok(());
        }
        Err(Error::param(
            "derivative",
            format!(
                "derivative={} is the paper's altitude method; model={} is fitted on \
                 state-variable-filtered signals only: use derivative=svf",
                self.derivative.as_str(),
                self.model.as_str()
            ),
        ))
    }

    /// The checks of `model=rate`: no altitude or ct keys, filtered signals, ordered delays.
    fn check_rate(&self, lambda: f64) -> Result<Lse> {
        if self.g.is_some() {
            return Err(Error::param(
                "g",
                "gravity can only be held in model=altitude; the rate model's constant term is \
                 c (fitted) — drop g",
            ));
        }
        self.refuse_orders("the rate model is first order with a delay")?;
        self.require_svf()?;
        let delay_min = self.delay_min.unwrap_or(DEFAULT_DELAY_MIN);
        let delay_max = self.delay_max.unwrap_or(DEFAULT_DELAY_MAX);
        if delay_min > delay_max {
            let (key, which) = match (self.delay_min.is_some(), self.delay_max.is_some()) {
                (true, false) => ("delay_min", " (delay_max defaults to 0.1 s)"),
                (false, true) => ("delay_max", " (delay_min defaults to 0 s)"),
                _ => ("delay_min", ""),
            };
            return Err(Error::param(
                key,
                format!(
                    "delay_min = {delay_min} s is above delay_max = {delay_max} s{which}; give \
                     delay_min <= delay_max (equal values hold the delay)"
                ),
            ));
        }
        Ok(Lse {
            model: LseModel::Rate,
            derivative: Derivative::Svf,
            lambda,
            g: None,
            n: 1,
            m: 0,
            delay_min,
            delay_max,
            instrument: self.instrument.unwrap_or_default(),
        })
    }
}

/// Checked parameters: the estimator ready to fit (see [`Lse::fit`](crate::Lse::fit)).
#[derive(Debug, Clone, PartialEq)]
pub struct Lse {
    pub(crate) model: LseModel,
    pub(crate) derivative: Derivative,
    pub(crate) lambda: f64,
    pub(crate) g: Option<f64>,
    pub(crate) n: usize,
    pub(crate) m: usize,
    pub(crate) delay_min: f64,
    pub(crate) delay_max: f64,
    pub(crate) instrument: Instrument,
}

impl Lse {
    /// The model fitted.
    pub fn model(&self) -> LseModel {
        self.model
    }

    /// How derivatives are formed.
    pub fn derivative(&self) -> Derivative {
        self.derivative
    }

    /// SVF bandwidth (rad/s); unused by the difference methods.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// Gravity held fixed, if any.
    pub fn held_g(&self) -> Option<f64> {
        self.g
    }

    /// Orders `(n, m)` (`(2, 0)` for the altitude model, `(1, 0)` for the rate model).
    pub fn orders(&self) -> (usize, usize) {
        (self.n, self.m)
    }

    /// The delay search range `(delay_min, delay_max)` in seconds (rate model; `(0, 0)` for
    /// the others).
    pub fn delay_range(&self) -> (f64, f64) {
        (self.delay_min, self.delay_max)
    }

    /// Whether the rate model may use a reference as an instrument.
    pub fn instrument(&self) -> Instrument {
        self.instrument
    }

    /// Refuses a number of inputs the model cannot take.
    pub fn check_inputs(&self, n_inputs: usize) -> Result<()> {
        match self.model {
            LseModel::Altitude if n_inputs != 1 => Err(Error::arg(
                "inputs",
                format!(
                    "model=altitude takes exactly one input (the summed motor command Uz), got \
                     {n_inputs}; give one input (an expression such as RCOU/C1+RCOU/C2+RCOU/C3+\
                     RCOU/C4 sums channels) or use model=ct"
                ),
            )),
            LseModel::Ct if n_inputs == 0 => Err(Error::arg(
                "inputs",
                "model=ct needs at least one input channel",
            )),
            LseModel::Rate if n_inputs == 0 => Err(Error::arg(
                "inputs",
                "model=rate needs at least one input channel (the actuator command of the axis, \
                 e.g. the roll mix of the motor outputs)",
            )),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn check(pairs: &[&str]) -> Result<Lse> {
        LseParams::from_raw(&RawParams::parse_pairs(pairs)?)?.check()
    }

    #[test]
    fn defaults_give_the_altitude_model_on_filtered_signals() {
        let lse = check(&[]).unwrap();
        assert_eq!(lse.model(), LseModel::Altitude);
        assert_eq!(lse.derivative(), Derivative::Svf);
        assert_eq!(lse.lambda(), DEFAULT_LAMBDA);
        assert_eq!(lse.orders(), (2, 0));
    }

    #[test]
    fn zero_lambda_is_refused_with_its_key() {
        let err = check(&["lambda=0"]).unwrap_err();
        assert_eq!(err.field(), Some("lambda"), "{err}");
    }

    #[test]
    fn numerator_order_must_stay_below_denominator_order() {
        let err = check(&["model=ct", "n=2", "m=2"]).unwrap_err();
        assert_eq!(err.field(), Some("m"), "{err}");
        assert!(check(&["model=ct", "n=3", "m=2"]).is_ok());
    }

    #[test]
    fn gravity_is_refused_for_the_ct_model_and_orders_for_altitude() {
        assert_eq!(
            check(&["model=ct", "g=9.81"]).unwrap_err().field(),
            Some("g")
        );
        assert_eq!(check(&["n=3"]).unwrap_err().field(), Some("n"));
    }

    #[test]
    fn lambda_with_a_difference_method_is_refused() {
        let err = check(&["derivative=euler", "lambda=3"]).unwrap_err();
        assert_eq!(err.field(), Some("lambda"), "{err}");
    }

    #[test]
    fn rate_defaults_search_the_attitude_loop_delays_on_a_faster_filter() {
        let lse = check(&["model=rate"]).unwrap();
        assert_eq!(lse.model(), LseModel::Rate);
        assert_eq!(lse.lambda(), DEFAULT_RATE_LAMBDA);
        assert_eq!(lse.delay_range(), (0.0, 0.1));
        assert_eq!(lse.orders(), (1, 0));
    }

    #[test]
    fn delays_out_of_order_or_outside_the_rate_model_are_refused_with_their_key() {
        let err = check(&["model=rate", "delay_min=0.2", "delay_max=0.1"]).unwrap_err();
        assert_eq!(err.field(), Some("delay_min"), "{err}");
        let err = check(&["model=rate", "delay_min=0.3"]).unwrap_err();
        assert!(err.to_string().contains("defaults to 0.1"), "{err}");
        assert_eq!(
            check(&["delay_max=0.1"]).unwrap_err().field(),
            Some("delay_max")
        );
        assert!(check(&["model=rate", "delay_min=0.05", "delay_max=0.05"]).is_ok());
    }

    #[test]
    fn altitude_refuses_two_inputs() {
        let err = check(&[]).unwrap().check_inputs(2).unwrap_err();
        assert!(err.to_string().contains("exactly one input"), "{err}");
    }
}
