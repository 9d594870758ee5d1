//! Fitted models: a closed set of representations plus named parameters, diagnostics and
//! plot-ready series. The JSON shape is DESIGN.md's `model` object.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// A discrete polynomial model in MATLAB's idpoly convention (METHODS.md 0):
/// `A(q) y(k) = sum_i B_i(q) u_i(k) + C(q) e(k)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Polynomial {
    /// Sample time (s).
    pub sample_time: f64,
    /// `[1, a1, .., a_na]`.
    pub a: Vec<f64>,
    /// One vector per input, padded with the delay's leading zeros: `b[i][lag]`.
    pub b: Vec<Vec<f64>>,
    /// `[1, c1, .., c_nc]` (just `[1]` for ARX).
    pub c: Vec<f64>,
    /// Delay of each input in samples.
    pub nk: Vec<usize>,
}

impl Polynomial {
    /// Order of A.
    pub fn na(&self) -> usize {
        self.a.len().saturating_sub(1)
    }

    /// Order of C.
    pub fn nc(&self) -> usize {
        self.c.len().saturating_sub(1)
    }

    /// The first regression row `k0 = max(na, nk+nb-1, nc)` (METHODS.md 0).
    pub fn k0(&self) -> usize {
        let nb_max = self.b.iter().map(Vec::len).max().unwrap_or(0);
        self.na().max(nb_max.saturating_sub(1)).max(self.nc())
    }
}

/// A continuous transfer function `T(s) = N(s)/D(s) exp(-delay s)`, coefficients in descending
/// powers of s. With several inputs `num` holds one numerator per input over the common `den`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransferFunction {
    /// Numerators, one per input, descending powers of s.
    pub num: Vec<Vec<f64>>,
    /// Denominator, descending powers of s, leading coefficient 1.
    pub den: Vec<f64>,
    /// Pure input delay (s).
    pub delay: f64,
}

/// A physical-parameter model (a template such as `altitude`): named parameters, plus the linear
/// dynamics it implies so that core can simulate it: `den(s) y = sum num_i(s) u_i + forcing/s`
/// style constant forcing, i.e. `y^(n) + .. = .. + forcing`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Physical {
    /// Template name, e.g. `altitude`.
    pub template: String,
    /// The model equation in words, e.g. `z'' + K z' = Ku Uz - g`.
    pub equation: String,
    /// Parameter values by name.
    pub values: BTreeMap<String, f64>,
    /// The equivalent linear dynamics (delay 0), for simulation.
    pub dynamics: TransferFunction,
    /// Constant term on the right-hand side of the differential equation (e.g. `-g`).
    pub forcing: f64,
}

/// A measured (non-parametric) frequency response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrequencyResponse {
    /// Frequencies (rad/s).
    pub w: Vec<f64>,
    /// Magnitude (dB).
    pub mag_db: Vec<f64>,
    /// Phase (deg).
    pub phase_deg: Vec<f64>,
    /// Coherence in [0, 1].
    pub coherence: Vec<f64>,
}

/// The closed set of model representations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Model {
    /// Discrete polynomial (ARX, ARMAX).
    Polynomial(Polynomial),
    /// Continuous transfer function with delay.
    TransferFunction(TransferFunction),
    /// Physical-parameter template.
    Physical(Physical),
    /// Measured frequency response.
    FrequencyResponse(FrequencyResponse),
}

/// One identified parameter with its standard error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    /// Name following METHODS.md 0 (`a1`, `b3`, `b3[u2]`, `K`, ...).
    pub name: String,
    /// Estimate.
    pub value: f64,
    /// Standard error, where the estimator can state one.
    pub std: Option<f64>,
}

/// A pole, with natural frequency and damping where they mean something.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pole {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
    /// Natural frequency (rad/s); for discrete poles that of `ln(z)/Ts`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wn: Option<f64>,
    /// Damping ratio.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub zeta: Option<f64>,
}

impl Pole {
    /// Modulus `|p|`.
    pub fn abs(&self) -> f64 {
        self.re.hypot(self.im)
    }
}

/// How the fit went.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Whether an iterative method met its tolerance (`None` for direct solves).
    pub converged: Option<bool>,
    /// Iterations used by an iterative method.
    pub iterations: Option<usize>,
    /// 2-norm condition number of the (column-scaled) regressor.
    pub condition_number: Option<f64>,
    /// Poles of the model.
    pub poles: Vec<Pole>,
    /// True when a discrete pole lies outside the unit circle or a continuous one in the
    /// right half plane.
    pub unstable: bool,
    /// Things the user should know (bias of a method, poor convergence of one parameter, ...).
    pub warnings: Vec<String>,
    /// Quality reasons the estimator found itself (e.g. a poor frequency-domain cost or low
    /// coherence); core adds them to the report's `quality.reasons`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub findings: Vec<crate::quality::Reason>,
    /// Estimator-specific extras (e.g. `order_search` for `orders=auto`).
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

/// What an estimator returns: a model, its parameters, diagnostics and plot-ready series.
/// Metrics are computed afterwards by core ([`crate::report`]), the same way for every estimator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FittedModel {
    /// Estimator id.
    pub estimator: String,
    /// Estimator version.
    pub estimator_version: u32,
    /// The model.
    pub model: Model,
    /// Named parameters.
    pub parameters: Vec<Parameter>,
    /// Fit diagnostics.
    pub diagnostics: Diagnostics,
    /// Plot-ready series by name (e.g. `frequency_response`, `trajectories`).
    pub series: BTreeMap<String, serde_json::Value>,
}

impl FittedModel {
    /// A parameter's estimate by name.
    pub fn parameter(&self, name: &str) -> Option<&Parameter> {
        self.parameters.iter().find(|p| p.name == name)
    }
}
