//! ARX by ordinary least squares (METHODS.md 3) and the `orders=auto` grid search
//! (METHODS.md 5, MATLAB `arxstruc`/`selstruc`).
//!
//! ```text
//! y(k) = phi(k)^T theta + e(k),  phi(k) = [-y(k-1)..-y(k-na), u_i(k-nk_i)..u_i(k-nk_i-nb_i+1)]
//! ```
//!
//! solved on the rows `k = k0..N-1` by a streamed QR factorisation ([`sysid_linalg`]); standard
//! errors are `sqrt(diag(sigma^2 (R^T R)^-1))`, `sigma^2 = SSE / (rows - d)`. A dataset in
//! several segments (split at gaps) contributes the rows `k0..N_s-1` of every segment `s`: no
//! regressor mixes samples of two segments.
//!
//! With a reference in the dataset (closed loop) the estimate is the instrumental-variable one
//! of [`crate::closed_loop`] (instruments built from the reference only), and `orders=auto`
//! ranks the candidates by the criterion of their simulation error from the
//! reference-explained inputs (`V = sum (y - (B/A) û)^2 / N`).

use serde::Serialize;
use sysid_core::{
    Dataset, Diagnostics, Error, FitContext, FittedModel, Model, Parameter, Polynomial, Result,
};
use sysid_linalg::{LeastSquares, LsSolution};

use crate::closed_loop::{self, Stage1};
use crate::orders::{self, MAX_ORDER, Orders};

/// Estimator id of ARX.
pub const ARX_ID: &str = "arx";
/// Version of the ARX estimator.
pub const ARX_VERSION: u32 = 1;
/// Largest `na_max`, `nb_max`, `nk_max` of the grid search.
pub const MAX_SEARCH_ORDER: usize = 30;
/// Largest number of candidates of the grid search.
pub const MAX_CANDIDATES: usize = 2000;

/// Information criterion of the order search (METHODS.md 5), with `V = SSE / N`, N rows and d
/// parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Criterion {
    /// `N ln V + 2 d`.
    #[default]
    Aic,
    /// `V (1 + d/N) / (1 - d/N)`.
    Fpe,
    /// `N ln V + d ln N`.
    Bic,
}

impl Criterion {
    /// The key word (`aic`, `fpe`, `bic`).
    pub fn as_str(self) -> &'static str {
        match self {
            Criterion::Aic => "aic",
            Criterion::Fpe => "fpe",
            Criterion::Bic => "bic",
        }
    }

    /// The criterion of a loss `v` with `d` parameters over `n` rows.
    pub fn value(self, v: f64, d: usize, n: usize) -> f64 {
        let (d, n) = (d as f64, n as f64);
        match self {
            Criterion::Aic => n * v.ln() + 2.0 * d,
            Criterion::Fpe => v * (1.0 + d / n) / (1.0 - d / n),
            Criterion::Bic => n * v.ln() + d * n.ln(),
        }
    }
}

/// The grid of `orders=auto`: `na in 1..=na_max`, `nb in 1..=nb_max`, `nk in 1..=nk_max`, the
/// same nb and nk for every input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OrderSearch {
    /// Largest na tried.
    pub na_max: usize,
    /// Largest nb tried.
    pub nb_max: usize,
    /// Largest nk tried.
    pub nk_max: usize,
    /// Criterion minimised.
    pub criterion: Criterion,
}

impl Default for OrderSearch {
    fn default() -> Self {
        OrderSearch {
            na_max: 4,
            nb_max: 4,
            nk_max: 4,
            criterion: Criterion::Aic,
        }
    }
}

impl OrderSearch {
    fn candidates(&self) -> usize {
        self.na_max * self.nb_max * self.nk_max
    }
}

/// One row of the order-search table (`diagnostics.extra["order_search"]`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OrderCandidate {
    /// na.
    pub na: usize,
    /// nb (every input).
    pub nb: usize,
    /// nk (every input).
    pub nk: usize,
    /// Criterion value; `None` when the candidate's regressor was rank deficient.
    pub criterion: Option<f64>,
    /// Loss `V = SSE / N` on the common rows; `None` when rank deficient.
    pub loss: Option<f64>,
}

/// Unchecked ARX parameters (builder); [`ArxParams::check`] turns them into
/// [`CheckedArxParams`].
///
/// | Name | Default | Purpose | Range |
/// |---|---|---|---|
/// | `na` | 2 | order of A | 0..=100 |
/// | `nb` | 2 | B coefficients per input (one value for all, or one per input) | 0..=100, not all 0 |
/// | `nk` | 1 | delay per input (samples) | 0..=100 |
/// | `search` | none | `orders=auto`: grid search instead of fixed orders | see [`OrderSearch`] |
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ArxParams {
    /// Order of A.
    pub na: usize,
    /// B coefficients: one value for all inputs or one per input.
    pub nb: Vec<usize>,
    /// Delays: one value for all inputs or one per input.
    pub nk: Vec<usize>,
    /// `Some` for `orders=auto`.
    pub search: Option<OrderSearch>,
}

impl Default for ArxParams {
    fn default() -> Self {
        ArxParams {
            na: 2,
            nb: vec![2],
            nk: vec![1],
            search: None,
        }
    }
}

/// Expands a one-element list to every input.
pub(crate) fn per_input(list: &[usize], n_inputs: usize) -> Vec<usize> {
    if list.len() == 1 {
        vec![list[0]; n_inputs]
    } else {
        list.to_vec()
    }
}

impl ArxParams {
    /// Defaults (`na=2 nb=2 nk=1`).
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets na.
    pub fn na(mut self, na: usize) -> Self {
        self.na = na;
        self
    }

    /// Sets nb (one value for all inputs or one per input).
    pub fn nb(mut self, nb: impl Into<Vec<usize>>) -> Self {
        self.nb = nb.into();
        self
    }

    /// Sets nk (one value for all inputs or one per input).
    pub fn nk(mut self, nk: impl Into<Vec<usize>>) -> Self {
        self.nk = nk.into();
        self
    }

    /// Selects the orders by a grid search.
    pub fn search(mut self, search: OrderSearch) -> Self {
        self.search = Some(search);
        self
    }

    /// Checks the parameters for `n_inputs` inputs.
    ///
    /// Errors ([`Error::InvalidParam`] naming the key): an order above 100, a list whose
    /// length is neither 1 nor `n_inputs`, nb 0 for every input, more than 200 parameters, a
    /// search bound out of `1..=30` or a grid above 2000 candidates; no inputs at all
    /// ([`Error::InvalidArgument`]).
    pub fn check(&self, n_inputs: usize) -> Result<CheckedArxParams> {
        let orders = Orders {
            na: self.na,
            nb: per_input(&self.nb, n_inputs),
            nk: per_input(&self.nk, n_inputs),
            nc: 0,
        };
        orders.validate(n_inputs)?;
        if let Some(s) = &self.search {
            for (key, v) in [
                ("na_max", s.na_max),
                ("nb_max", s.nb_max),
                ("nk_max", s.nk_max),
            ] {
                if !(1..=MAX_SEARCH_ORDER).contains(&v) {
                    return Err(Error::param(
                        key,
                        format!("{v} is outside the accepted range 1..={MAX_SEARCH_ORDER}"),
                    ));
                }
            }
            if s.candidates() > MAX_CANDIDATES {
                return Err(Error::param(
                    "na_max",
                    format!(
                        "the grid na_max*nb_max*nk_max has {} candidates, more than the \
                         {MAX_CANDIDATES} accepted; lower na_max, nb_max or nk_max",
                        s.candidates()
                    ),
                ));
            }
            let largest = Orders {
                na: s.na_max,
                nb: vec![s.nb_max; n_inputs],
                nk: vec![s.nk_max; n_inputs],
                nc: 0,
            };
            largest.validate(n_inputs).map_err(|_| {
                Error::param(
                    "nb_max",
                    format!(
                        "the largest candidate has {} parameters, more than the {} accepted; \
                         lower na_max or nb_max",
                        largest.n_params(),
                        orders::MAX_PARAMS
                    ),
                )
            })?;
        }
        const { assert!(MAX_SEARCH_ORDER <= MAX_ORDER) };
        Ok(CheckedArxParams {
            orders,
            search: self.search,
            n_inputs,
        })
    }
}

/// Checked ARX parameters for a given number of inputs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckedArxParams {
    orders: Orders,
    search: Option<OrderSearch>,
    n_inputs: usize,
}

impl CheckedArxParams {
    /// The fixed orders (ignored when a search is set).
    pub fn orders(&self) -> &Orders {
        &self.orders
    }

    /// The order search, for `orders=auto`.
    pub fn search(&self) -> Option<&OrderSearch> {
        self.search.as_ref()
    }

    /// Number of inputs the parameters were checked for.
    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }
}

/// The ARX estimator.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Arx {
    params: CheckedArxParams,
}

/// A fitted ARX model.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedArx {
    /// Orders fitted (the chosen ones with `orders=auto`).
    pub orders: Orders,
    /// Least-squares solution in MATLAB signs (`theta` in column order a, b per input).
    pub solution: LsSolution,
    /// The model as MATLAB idpoly arrays.
    pub polynomial: Polynomial,
    /// Named parameters with standard errors.
    pub parameters: Vec<Parameter>,
    /// The searched grid, for `orders=auto`.
    pub order_search: Option<(Criterion, Vec<OrderCandidate>)>,
    /// With a reference (instrumental variables): the share of each input's variance the
    /// reference explains.
    pub reference_explained: Option<Vec<f64>>,
}

/// Solves one ARX regression on the rows `k0..N` of every segment (internal signs).
pub(crate) fn solve_arx(
    orders: &Orders,
    k0: usize,
    data: &Dataset,
) -> std::result::Result<LsSolution, sysid_linalg::LinalgError> {
    let mut ls = LeastSquares::new(orders.n_params());
    for rows in orders::regression_rows(data, k0) {
        orders::push_regression(
            &mut ls,
            orders,
            rows,
            &data.output,
            &data.inputs,
            None,
            &data.output,
        );
    }
    ls.finish()
}

impl Arx {
    /// An estimator with checked parameters.
    pub fn new(params: CheckedArxParams) -> Self {
        Arx { params }
    }

    /// Fits the model to `data`.
    ///
    /// Errors ([`Error::Data`]): a constant input ("input `u` does not excite the system"),
    /// too few samples for the orders, a regressor that is a linear combination of the others
    /// (named), non-finite results; [`Error::InvalidArgument`] when `data` has another number
    /// of inputs than the parameters were checked for; [`Error::Cancelled`].
    pub fn fit(&self, data: &Dataset, ctx: &FitContext) -> Result<FittedArx> {
        if data.n_inputs() != self.params.n_inputs {
            return Err(Error::arg(
                "inputs",
                format!(
                    "the parameters were checked for {} inputs but the data have {}",
                    self.params.n_inputs,
                    data.n_inputs()
                ),
            ));
        }
        let stage1 = match data.reference {
            Some(_) => {
                ctx.progress(0.05, "arx: first stage on the reference");
                Some(closed_loop::stage1(data)?)
            }
            None => None,
        };
        let (orders, order_search) = match &self.params.search {
            None => (self.params.orders.clone(), None),
            Some(search) => {
                let (best, table) = search_orders(search, data, ctx, stage1.as_ref())?;
                (best, Some((search.criterion, table)))
            }
        };
        orders::require_excited_inputs(&orders, data)?;
        orders.require_rows(data)?;
        ctx.check()?;
        ctx.progress(0.9, "arx: least squares");
        let solution = match &stage1 {
            Some(s1) => closed_loop::iv_arx_with(&orders, data, s1)?,
            None => {
                let mut s = solve_arx(&orders, orders.k0(), data)
                    .map_err(|e| orders::ls_error(e, &orders, &data.input_names))?;
                orders::to_matlab_signs(&mut s, orders.na);
                s
            }
        };
        let polynomial = orders.polynomial(&solution.theta, data.sample_time);
        let parameters = orders::parameters(&orders, &solution, &data.input_names);
        ctx.progress(1.0, "arx: done");
        Ok(FittedArx {
            orders,
            solution,
            polynomial,
            parameters,
            order_search,
            reference_explained: stage1.map(|s| s.explained),
        })
    }
}

/// Fits every candidate of the grid on the same rows (the `k0` of the largest orders, as
/// `arxstruc` does, so that the criteria compare like with like) and returns the best orders
/// and the table.
fn search_orders(
    search: &OrderSearch,
    data: &Dataset,
    ctx: &FitContext,
    stage1: Option<&Stage1>,
) -> Result<(Orders, Vec<OrderCandidate>)> {
    let n_inputs = data.n_inputs();
    let largest = Orders {
        na: search.na_max,
        nb: vec![search.nb_max; n_inputs],
        nk: vec![search.nk_max; n_inputs],
        nc: 0,
    };
    orders::require_excited_inputs(&largest, data)?;
    largest.require_rows(data).map_err(|e| {
        Error::data(format!(
            "{e} (orders=auto fits every candidate on the rows of the largest one)"
        ))
    })?;
    let k0 = largest.k0();
    let rows: usize = orders::regression_rows(data, k0)
        .iter()
        .map(|r| r.len())
        .sum();
    let total = search.candidates();
    let mut table = Vec::with_capacity(total);
    let mut best: Option<(f64, Orders)> = None;
    let mut first_error = None;
    for na in 1..=search.na_max {
        for nb in 1..=search.nb_max {
            for nk in 1..=search.nk_max {
                ctx.check()?;
                ctx.progress(0.9 * table.len() as f64 / total as f64, "arx: order search");
                let cand = Orders {
                    na,
                    nb: vec![nb; n_inputs],
                    nk: vec![nk; n_inputs],
                    nc: 0,
                };
                let solved = match stage1 {
                    None => solve_arx(&cand, k0, data)
                        .map_err(|e| orders::ls_error(e, &cand, &data.input_names)),
                    Some(s1) => closed_loop::iv_arx_with(&cand, data, s1),
                };
                match solved {
                    Ok(sol) => {
                        let loss = match stage1 {
                            None => sol.sse / sol.rows.max(1) as f64,
                            Some(s1) => {
                                closed_loop::iv_simulation_loss(&cand, &sol.theta, data, s1)
                            }
                        };
                        let rows = if stage1.is_some() { sol.rows } else { rows };
                        let value = search.criterion.value(loss, cand.n_params(), rows);
                        if best.as_ref().is_none_or(|(b, _)| value < *b) {
                            best = Some((value, cand));
                        }
                        table.push(OrderCandidate {
                            na,
                            nb,
                            nk,
                            criterion: Some(value),
                            loss: Some(loss),
                        });
                    }
                    Err(e) => {
                        if first_error.is_none() {
                            first_error = Some(e);
                        }
                        table.push(OrderCandidate {
                            na,
                            nb,
                            nk,
                            criterion: None,
                            loss: None,
                        });
                    }
                }
            }
        }
    }
    match best {
        Some((_, orders)) => Ok((orders, table)),
        None => Err(first_error
            .unwrap_or_else(|| Error::Internal("order search tried no candidate".to_string()))),
    }
}

impl FittedArx {
    /// The estimator-independent result (model, parameters, diagnostics).
    pub fn into_fitted_model(self) -> FittedModel {
        let (poles, unstable) = orders::poles(&self.polynomial);
        let mut diagnostics = Diagnostics {
            condition_number: Some(self.solution.condition_number),
            warnings: orders::common_warnings(unstable, &poles, self.solution.condition_number),
            poles,
            unstable,
            ..Diagnostics::default()
        };
        diagnostics
            .extra
            .insert("noise_variance".into(), self.solution.sigma2.into());
        diagnostics
            .extra
            .insert("rows".into(), self.solution.rows.into());
        if let Some(explained) = self.reference_explained {
            diagnostics.extra.insert(
                "closed_loop".into(),
                "instrumental variables: instruments from the reference's first stage and \
                 the noise-free simulation (the inputs' feedback part is not used)"
                    .into(),
            );
            diagnostics.extra.insert(
                "reference_explained".into(),
                serde_json::to_value(explained).unwrap_or(serde_json::Value::Null),
            );
        }
        if let Some((criterion, table)) = self.order_search {
            diagnostics
                .extra
                .insert("order_criterion".into(), criterion.as_str().into());
            diagnostics.extra.insert(
                "order_search".into(),
                serde_json::to_value(&table).unwrap_or(serde_json::Value::Null),
            );
        }
        FittedModel {
            estimator: ARX_ID.to_string(),
            estimator_version: ARX_VERSION,
            model: Model::Polynomial(self.polynomial),
            parameters: self.parameters,
            diagnostics,
            series: Default::default(),
        }
    }
}
