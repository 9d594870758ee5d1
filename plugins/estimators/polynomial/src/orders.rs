//! Model orders, parameter names, the regression layout shared by ARX and ARMAX, and the
//! translation of least-squares failures into messages that name the regressor.
//!
//! Internally the output regressors enter with a plus sign (`+y(k-i)`, coefficient `-a_i`): the
//! columns are then plain shifted slices of the signals, with no negated copy. The sign is
//! flipped once when a solution leaves this crate ([`to_matlab_signs`]).

use std::ops::Range;

use sysid_core::poles::discrete_poles;
use sysid_core::{Dataset, Error, Parameter, Polynomial, Result};
use sysid_linalg::{LeastSquares, LinalgError, LsSolution};

/// Largest accepted order or delay (`na`, `nb`, `nc`, `nk`): anything above is a typo.
pub const MAX_ORDER: usize = 100;
/// Largest accepted total number of parameters (bounds the factor's memory).
pub const MAX_PARAMS: usize = 200;

/// The orders of `A(q) y = sum_i B_i(q) u_i + C(q) e` (METHODS.md 0).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Orders {
    /// Order of A.
    pub na: usize,
    /// Number of B coefficients per input (0 leaves the input out).
    pub nb: Vec<usize>,
    /// Delay of each input in samples.
    pub nk: Vec<usize>,
    /// Order of C (0 for ARX).
    pub nc: usize,
}

impl Orders {
    /// Checks ranges and lengths (the messages name the parameter keys).
    pub(crate) fn validate(&self, n_inputs: usize) -> Result<()> {
        if n_inputs == 0 {
            return Err(Error::arg(
                "inputs",
                "a polynomial model needs at least one input channel (--input)",
            ));
        }
        for (key, v) in [("na", self.na), ("nc", self.nc)] {
            if v > MAX_ORDER {
                return Err(Error::param(
                    key,
                    format!("{v} is outside the accepted range 0..={MAX_ORDER}"),
                ));
            }
        }
        for (key, list) in [("nb", &self.nb), ("nk", &self.nk)] {
            if list.len() != n_inputs {
                return Err(Error::param(
                    key,
                    format!(
                        "{} values for {n_inputs} inputs; give one value per input in input \
                         order (e.g. {key}=2,1) or a single value for all inputs",
                        list.len()
                    ),
                ));
            }
            if let Some(v) = list.iter().find(|v| **v > MAX_ORDER) {
                return Err(Error::param(
                    key,
                    format!("{v} is outside the accepted range 0..={MAX_ORDER}"),
                ));
            }
        }
        if self.nb.iter().all(|b| *b == 0) {
            return Err(Error::param(
                "nb",
                "nb is 0 for every input, so the model has no input term; give nb >= 1 for at \
                 least one input",
            ));
        }
        if self.n_params() > MAX_PARAMS {
            return Err(Error::param(
                "na",
                format!(
                    "the orders give {} parameters, more than the {MAX_PARAMS} accepted; lower \
                     na, nb or nc",
                    self.n_params()
                ),
            ));
        }
        Ok(())
    }

    /// Number of parameters `na + sum nb + nc`.
    pub fn n_params(&self) -> usize {
        self.na + self.nb.iter().sum::<usize>() + self.nc
    }

    /// First regression row `k0 = max(na, nk+nb-1, nc)` over the inputs that enter.
    pub fn k0(&self) -> usize {
        let kb = self
            .nb
            .iter()
            .zip(&self.nk)
            .filter(|(b, _)| **b > 0)
            .map(|(b, k)| k + b - 1)
            .max()
            .unwrap_or(0);
        self.na.max(kb).max(self.nc)
    }

    /// What one parameter column is.
    pub(crate) fn column(&self, j: usize) -> Column {
        if j < self.na {
            return Column::A(j + 1);
        }
        let mut j = j - self.na;
        for (i, (&nb, &nk)) in self.nb.iter().zip(&self.nk).enumerate() {
            if j < nb {
                return Column::B {
                    input: i,
                    lag: nk + j,
                };
            }
            j -= nb;
        }
        Column::C(j + 1)
    }

    /// Parameter names in column order: `a1..`, `b<lag>` (`b<lag>[<input>]` with several
    /// inputs), `c1..` (METHODS.md 0).
    pub fn parameter_names(&self, input_names: &[String]) -> Vec<String> {
        (0..self.n_params())
            .map(|j| self.column(j).name(input_names))
            .collect()
    }

    /// MATLAB idpoly arrays from parameters in MATLAB signs and column order.
    pub(crate) fn polynomial(&self, theta: &[f64], sample_time: f64) -> Polynomial {
        let mut a = vec![1.0];
        a.extend_from_slice(&theta[..self.na]);
        let mut at = self.na;
        let mut b = Vec::with_capacity(self.nb.len());
        for (&nb, &nk) in self.nb.iter().zip(&self.nk) {
            if nb == 0 {
                b.push(Vec::new());
                continue;
            }
            let mut bi = vec![0.0; nk];
            bi.extend_from_slice(&theta[at..at + nb]);
            at += nb;
            b.push(bi);
        }
        let mut c = vec![1.0];
        c.extend_from_slice(&theta[at..at + self.nc]);
        Polynomial {
            sample_time,
            a,
            b,
            c,
            nk: self.nk.clone(),
        }
    }

    /// Refuses records too short for the orders, with the number of samples needed.
    pub(crate) fn require_samples(&self, n: usize) -> Result<()> {
        let need = self.k0() + self.n_params() + 1;
        if n < need {
            return Err(Error::data(format!(
                "{n} samples are too few for {}: the regression needs {} samples of history \
                 and more rows than its {} parameters, i.e. at least {need} samples; use a \
                 longer window or lower orders",
                self.describe(),
                self.k0(),
                self.n_params()
            )));
        }
        Ok(())
    }

    /// Refuses data whose regression rows are too few for the orders. With several segments
    /// (a dataset split at gaps) every segment spends its own first `k0` samples on history.
    pub(crate) fn require_rows(&self, data: &Dataset) -> Result<()> {
        if data.segments().len() <= 1 {
            return self.require_samples(data.len());
        }
        let rows = regression_rows(data, self.k0())
            .iter()
            .map(|r| r.len())
            .sum::<usize>();
        if rows <= self.n_params() {
            return Err(Error::data(format!(
                "{} segments give {rows} regression rows (each segment spends its first {} \
                 samples on history), too few for the {} parameters of {}; use longer \
                 segments or lower orders",
                data.segments().len(),
                self.k0(),
                self.n_params(),
                self.describe()
            )));
        }
        Ok(())
    }

    /// `na=2 nb=1 nk=3` style description for messages.
    pub(crate) fn describe(&self) -> String {
        let list = |v: &[usize]| {
            v.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(",")
        };
        let mut s = format!("na={} nb={} nk={}", self.na, list(&self.nb), list(&self.nk));
        if self.nc > 0 {
            s.push_str(&format!(" nc={}", self.nc));
        }
        s
    }
}

/// What a regressor column multiplies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Column {
    /// `a_i`, regressor `y(k-i)`.
    A(usize),
    /// `b_lag` of input `input`, regressor `u(k-lag)`.
    B { input: usize, lag: usize },
    /// `c_i`, regressor `e(k-i)`.
    C(usize),
}

impl Column {
    fn name(self, input_names: &[String]) -> String {
        match self {
            Column::A(i) => format!("a{i}"),
            Column::B { input, lag } => {
                if input_names.len() > 1 {
                    format!("b{lag}[{}]", input_names[input])
                } else {
                    format!("b{lag}")
                }
            }
            Column::C(i) => format!("c{i}"),
        }
    }
}

/// Refuses inputs that are constant over the record: they cannot excite the system (and with
/// one B coefficient they would pass for an offset instead of failing the rank check).
pub(crate) fn require_excited_inputs(orders: &Orders, data: &Dataset) -> Result<()> {
    for ((name, u), &nb) in data.input_names.iter().zip(&data.inputs).zip(&orders.nb) {
        if nb == 0 {
            continue;
        }
        // Early exit at the first sample that differs from the first one: O(1) on real data.
        let moves = u.first().is_some_and(|&u0| {
            u.iter()
                .any(|&v| (v - u0).abs() > 1e-12 * v.abs().max(u0.abs()).max(f64::MIN_POSITIVE))
        });
        if !moves {
            return Err(Error::data(format!(
                "input `{name}` does not excite the system: it is constant over the window; \
                 choose a window where the input moves or another input channel"
            )));
        }
    }
    Ok(())
}

/// The regression rows of a model needing `k0` samples of history: every segment's rows from
/// its own `k0`-th on, so that no lag reaches into another segment (`k0..N` for one segment).
pub(crate) fn regression_rows(data: &Dataset, k0: usize) -> Vec<Range<usize>> {
    data.rows_with_history(k0)
}

/// Pushes the rows `rows` (all `>= k0`) of the regression `[y lags, u lags, e lags] ->
/// target` into a solver. Every column is a shifted slice: nothing is materialised beyond the
/// solver's block.
pub(crate) fn push_regression(
    ls: &mut LeastSquares,
    orders: &Orders,
    rows: Range<usize>,
    y: &[f64],
    inputs: &[Vec<f64>],
    e: Option<&[f64]>,
    target: &[f64],
) {
    let cols: Vec<&[f64]> = columns(orders, rows.clone(), y, inputs, e)
        .map(|(_, c)| c)
        .collect();
    ls.push_columns(&cols, &target[rows]);
}

/// The regressor columns over `rows` with their index: `y(k-i)`, `u(k-lag)`, `e(k-i)` (the
/// last only when `e` is given).
fn columns<'a>(
    orders: &'a Orders,
    rows: Range<usize>,
    y: &'a [f64],
    inputs: &'a [Vec<f64>],
    e: Option<&'a [f64]>,
) -> impl Iterator<Item = (usize, &'a [f64])> + 'a {
    let (s, t) = (rows.start, rows.end);
    let a = (1..=orders.na).map(move |i| &y[s - i..t - i]);
    let b = orders
        .nb
        .iter()
        .zip(&orders.nk)
        .zip(inputs)
        .flat_map(move |((&nb, &nk), u)| (nk..nk + nb).map(move |lag| &u[s - lag..t - lag]));
    let c = e
        .into_iter()
        .flat_map(move |e| (1..=orders.nc).map(move |i| &e[s - i..t - i]));
    a.chain(b).chain(c).enumerate()
}

/// Regression residuals `out[k] = y(k) - phi(k)^T theta` for `k` in `rows` (all `>= k0`;
/// `out` must be at least `rows.end` long), with `theta` in internal signs (columns as in
/// [`push_regression`]; without `e` the C part is left out).
///
/// Computed in cache-sized chunks so that every signal is read once and `out` written once,
/// instead of one pass over `out` per parameter.
pub(crate) fn regression_residuals(
    orders: &Orders,
    rows: Range<usize>,
    theta: &[f64],
    y: &[f64],
    inputs: &[Vec<f64>],
    e: Option<&[f64]>,
    out: &mut [f64],
) {
    const CHUNK: usize = 2048;
    let cols: Vec<(f64, &[f64])> = columns(orders, rows.clone(), y, inputs, e)
        .map(|(j, c)| (theta[j], c))
        .collect();
    let mut start = rows.start;
    while start < rows.end {
        let end = (start + CHUNK).min(rows.end);
        let o = &mut out[start..end];
        o.copy_from_slice(&y[start..end]);
        let at = start - rows.start;
        for (coef, src) in &cols {
            for (oi, si) in o.iter_mut().zip(&src[at..at + (end - start)]) {
                *oi -= coef * si;
            }
        }
        start = end;
    }
}

/// Flips the internal `+y(k-i)` sign convention to MATLAB's `a_i` (estimates and covariance).
pub(crate) fn to_matlab_signs(sol: &mut LsSolution, na: usize) {
    let s = |i: usize| if i < na { -1.0 } else { 1.0 };
    for (i, t) in sol.theta.iter_mut().enumerate() {
        *t *= s(i);
    }
    for (i, row) in sol.covariance.iter_mut().enumerate() {
        for (j, c) in row.iter_mut().enumerate() {
            *c *= s(i) * s(j);
        }
    }
}

/// Turns a least-squares failure into a data error naming the regressor and what to do.
pub(crate) fn ls_error(err: LinalgError, orders: &Orders, input_names: &[String]) -> Error {
    match err {
        LinalgError::TooFewRows { rows, params } => Error::data(format!(
            "{rows} regression rows are too few for {params} parameters ({}); use a longer \
             window or lower orders",
            orders.describe()
        )),
        LinalgError::NonFinite => Error::data(
            "the regression produced NaN or infinite values (the data or the iteration \
             diverged); check the signals' scale or lower the orders",
        ),
        LinalgError::RankDeficient { column, condition } => {
            let col = orders.column(column);
            let name = col.name(input_names);
            let cond = if condition.is_finite() {
                format!("condition number {condition:.2e}")
            } else {
                "exactly singular".to_string()
            };
            match col {
                Column::B { input, lag } => Error::data(format!(
                    "input `{}` does not excite the system enough for {}: its regressor \
                     `{name}` (u(k-{lag})) is a linear combination of the others ({cond}); \
                     choose a window where the input moves, a richer input, or a lower nb",
                    input_names[input],
                    orders.describe()
                )),
                Column::A(i) => Error::data(format!(
                    "the output regressor `{name}` (y(k-{i})) is a linear combination of the \
                     others ({cond}): the output is (nearly) constant or follows an exact \
                     recursion of lower order; lower na or choose a window where the output \
                     moves"
                )),
                Column::C(i) => Error::data(format!(
                    "the noise regressor `{name}` (e(k-{i})) is a linear combination of the \
                     others ({cond}): the residuals are (nearly) zero or deterministic, so \
                     there is no noise model to fit; lower nc or use arx"
                )),
            }
        }
    }
}

/// Named parameters with standard errors (MATLAB signs).
pub(crate) fn parameters(
    orders: &Orders,
    sol: &LsSolution,
    input_names: &[String],
) -> Vec<Parameter> {
    orders
        .parameter_names(input_names)
        .into_iter()
        .zip(sol.theta.iter().zip(&sol.std))
        .map(|(name, (&value, &std))| Parameter {
            name,
            value,
            std: Some(std),
        })
        .collect()
}

/// Poles of A and whether any lies outside the unit circle.
pub(crate) fn poles(p: &Polynomial) -> (Vec<sysid_core::Pole>, bool) {
    let poles = discrete_poles(&p.a, p.sample_time);
    let unstable = poles.iter().any(|z| z.abs() > 1.0);
    (poles, unstable)
}

/// Warnings every polynomial fit may carry.
pub(crate) fn common_warnings(
    unstable: bool,
    poles: &[sysid_core::Pole],
    cond: f64,
) -> Vec<String> {
    let mut w = Vec::new();
    if unstable {
        let max = poles.iter().map(|p| p.abs()).fold(0.0, f64::max);
        w.push(format!(
            "the model is unstable: A has a pole at |z| = {max:.6} outside the unit circle \
             (an integrating or unstable plant); its free-run simulation diverges"
        ));
    }
    if cond > 1e10 {
        w.push(format!(
            "the regressor is badly conditioned (condition number {cond:.2e}): the estimates \
             carry few significant digits; consider detrending or lower orders"
        ));
    }
    w
}
