//! Closed-loop identification with the loop's reference `r` (the rate or attitude target, a
//! pilot stick): the part of the plant input that the reference explains, and the
//! instrumental-variable ARX estimate built from it.
//!
//! In a closed loop `u = S r - S C v` the plant input `u` carries the feedback of the output
//! noise `v`, so a least-squares fit of `y` on `u` (and on `y`'s own lags) is biased towards
//! the inverse of the controller. The reference is independent of `v`; every signal computed
//! from `r` alone is too.
//!
//! **Stage 1** (both `arx` and `oe`): for each input, the output-error fit (the `oe` of this
//! crate, zero-mean signals)
//!
//! ```text
//! u_i(k) - mean(u_i) = S_i(q) (r(k) - mean(r)) + w(k),   S_i = (s_0 + .. + s_8 q^-8) / F_S(q), nf = 8
//! ```
//!
//! and `û_i = mean(u_i) + S_i(q) (r - mean(r))`, the noise-free part of the input. An
//! output-error fit is consistent whatever the colour of `w`, because `r` is independent of
//! it; unlike a FIR it captures the long tails a PID's integrator gives `S_i`.
//!
//! **`oe`** (two-stage method, Van den Hof & Schrama 1993): the output-error fit of `y` on `û`.
//! Its regressors are filtered `û` only, so the plant estimate `B/F` is consistent.
//!
//! **`arx`** (instrumental variables, Söderström & Stoica 1983): with the ARX regressor
//! `phi(k) = [-y(k-1)..-y(k-na), u(k-nk)..]` and the instruments
//!
//! ```text
//! zeta(k) = [-x(k-1)..-x(k-na), û(k-nk)..],   x = (B0/A0) û   (noise-free simulated output)
//! theta_IV = (sum zeta phi^T)^-1 sum zeta y
//! ```
//!
//! where `A0, B0` is first the least-squares ARX fit of `y` on `û`, then the IV estimate of
//! the first pass (two passes, as in the IV4 recipe). Covariance
//! `sigma^2 M^-1 (sum zeta zeta^T) M^-T`, `M = sum zeta phi^T`.
//!
//! Written by hand: no crate offers closed-loop system identification.

use sysid_core::{Dataset, Error, Result};
use sysid_linalg::LsSolution;

use crate::orders::{self, Orders};

/// Order of stage 1's output-error model of each input from the reference: `nf` = this,
/// `nb` = this + 1 from lag 0 (a PID and a low-order plant with a few samples of delay fit in
/// it; an over-fitted stage 1 costs only variance).
pub const STAGE1_ORDER: usize = 8;

/// What stage 1 found.
#[derive(Debug, Clone)]
pub struct Stage1 {
    /// The reference-explained part of every input, on the dataset's rows.
    pub inputs: Vec<Vec<f64>>,
    /// Share of each input's variance the reference explains (0..1).
    pub explained: Vec<f64>,
}

/// Stage 1: the part of every input explained by `data.reference` (see the module docs).
///
/// Errors ([`Error::Data`]): no reference, a constant reference, or a window too short for
/// stage 1's model.
pub fn stage1(data: &Dataset) -> Result<Stage1> {
    let r = data
        .reference
        .as_deref()
        .ok_or_else(|| Error::data("closed-loop identification needs a reference (--reference)"))?;
    let name = data.reference_name.as_deref().unwrap_or("reference");
    let n = r.len().max(1) as f64;
    let r_mean = r.iter().sum::<f64>() / n;
    let var = r.iter().map(|v| (v - r_mean).powi(2)).sum::<f64>() / n;
    if var.is_nan() || var <= 1e-300 || !var.is_finite() {
        return Err(Error::data(format!(
            "the reference `{name}` is constant over the window: it does not excite the loop; \
             pick a window where the target moves (stick inputs, doublets) or drop --reference"
        )));
    }
    let rc: Vec<f64> = r.iter().map(|v| v - r_mean).collect();
    let params = crate::oe::OeParams::new()
        .nb(vec![STAGE1_ORDER + 1])
        .nf(STAGE1_ORDER)
        .nk(vec![0])
        .max_iter(50)
        .tol(1e-6)
        .check(1)?;
    let mut inputs = Vec::with_capacity(data.n_inputs());
    let mut explained = Vec::with_capacity(data.n_inputs());
    for (u, uname) in data.inputs.iter().zip(&data.input_names) {
        let u_mean = u.iter().sum::<f64>() / n;
        let mut d = data.clone();
        d.reference = None;
        d.reference_name = None;
        d.inputs = vec![rc.clone()];
        d.input_names = vec![name.to_string()];
        d.output = u.iter().map(|v| v - u_mean).collect();
        d.output_name = uname.clone();
        let fitted = crate::oe::Oe::new(params.clone())
            .fit(&d, &sysid_core::FitContext::default())
            .map_err(|e| {
                Error::data(format!(
                    "the first stage (input `{uname}` from reference `{name}`) failed: {e}"
                ))
            })?;
        let uhat = fitted.simulation(&d);
        let total: f64 = d.output.iter().map(|v| v * v).sum();
        let sse: f64 = d
            .output
            .iter()
            .zip(&uhat)
            .map(|(a, b)| (a - b).powi(2))
            .sum();
        explained.push(if total > 0.0 {
            (1.0 - sse / total).clamp(0.0, 1.0)
        } else {
            0.0
        });
        inputs.push(uhat.into_iter().map(|v| v + u_mean).collect());
    }
    Ok(Stage1 { inputs, explained })
}

/// The dataset with its inputs replaced by `inputs` (same grid, segments and names).
pub fn with_inputs(data: &Dataset, inputs: Vec<Vec<f64>>) -> Dataset {
    let mut d = data.clone();
    d.inputs = inputs;
    d
}

/// Noise-free simulation `x = (B/A) u` per segment from zero state, `theta` in MATLAB signs
/// (`a` then `b` per input in column order).
fn simulate_arx(orders: &Orders, theta: &[f64], data: &Dataset, inputs: &[Vec<f64>]) -> Vec<f64> {
    let n = data.len();
    let mut x = vec![0.0; n];
    let na = orders.na;
    for seg in data.segments() {
        for k in seg.start..seg.end() {
            let mut v = 0.0;
            for i in 1..=na {
                if k >= seg.start + i {
                    v -= theta[i - 1] * x[k - i];
                }
            }
            let mut j = na;
            for ((&nb, &nk), u) in orders.nb.iter().zip(&orders.nk).zip(inputs) {
                for lag in nk..nk + nb {
                    if k >= seg.start + lag {
                        v += theta[j] * u[k - lag];
                    }
                    j += 1;
                }
            }
            x[k] = if v.is_finite() { v } else { 0.0 };
        }
    }
    x
}

/// One instrumental-variable ARX solve with instruments from `x` (simulated output) and
/// `uhat` (reference-explained inputs). Returns the solution in MATLAB signs.
fn iv_solve(orders: &Orders, data: &Dataset, x: &[f64], uhat: &[Vec<f64>]) -> Result<LsSolution> {
    let d = orders.n_params();
    let k0 = orders.k0();
    let (y, u) = (&data.output, &data.inputs);
    let mut m = vec![vec![0.0; d]; d];
    let mut zy = vec![0.0; d];
    let mut zz = vec![vec![0.0; d]; d];
    let mut phi = vec![0.0; d];
    let mut zeta = vec![0.0; d];
    let rows = orders::regression_rows(data, k0);
    for rr in &rows {
        for k in rr.clone() {
            let mut j = 0;
            for i in 1..=orders.na {
                phi[j] = -y[k - i];
                zeta[j] = -x[k - i];
                j += 1;
            }
            for (((&nb, &nk), ui), uh) in orders.nb.iter().zip(&orders.nk).zip(u).zip(uhat) {
                for lag in nk..nk + nb {
                    phi[j] = ui[k - lag];
                    zeta[j] = uh[k - lag];
                    j += 1;
                }
            }
            for a in 0..d {
                zy[a] += zeta[a] * y[k];
                for b in 0..d {
                    m[a][b] += zeta[a] * phi[b];
                    zz[a][b] += zeta[a] * zeta[b];
                }
            }
        }
    }
    let n_rows: usize = rows.iter().map(|r| r.len()).sum();
    let singular = |what: &str| {
        Error::data(format!(
            "the instrumental-variable system of {} is singular ({what}): the reference does \
             not excite every regressor; lower the orders or pick a window with more \
             reference motion",
            orders.describe()
        ))
    };
    let (minv, cond) = invert(&m).ok_or_else(|| singular("a zero pivot"))?;
    if cond > 1e13 {
        return Err(singular(&format!("pivot ratio {cond:.1e}")));
    }
    let theta: Vec<f64> = (0..d)
        .map(|r| (0..d).map(|c| minv[r][c] * zy[c]).sum())
        .collect();
    if theta.iter().any(|v| !v.is_finite()) {
        return Err(singular("non-finite estimate"));
    }
    // Residuals of the IV estimate and its covariance.
    let mut sse = 0.0;
    for rr in &rows {
        for k in rr.clone() {
            let mut pred = 0.0;
            let mut j = 0;
            for i in 1..=orders.na {
                pred -= theta[j] * y[k - i];
                j += 1;
            }
            for ((&nb, &nk), ui) in orders.nb.iter().zip(&orders.nk).zip(u) {
                for lag in nk..nk + nb {
                    pred += theta[j] * ui[k - lag];
                    j += 1;
                }
            }
            sse += (y[k] - pred).powi(2);
        }
    }
    let sigma2 = sse / (n_rows.saturating_sub(d)).max(1) as f64;
    // cov = sigma2 * Minv * ZZ * Minv^T
    let mut t = vec![vec![0.0; d]; d];
    for r in 0..d {
        for c in 0..d {
            t[r][c] = (0..d).map(|q| minv[r][q] * zz[q][c]).sum();
        }
    }
    let mut cov = vec![vec![0.0; d]; d];
    for r in 0..d {
        for c in 0..d {
            cov[r][c] = sigma2 * (0..d).map(|q| t[r][q] * minv[c][q]).sum::<f64>();
        }
    }
    let std = (0..d).map(|i| cov[i][i].max(0.0).sqrt()).collect();
    Ok(LsSolution {
        theta,
        std,
        covariance: cov,
        sse,
        sigma2,
        rows: n_rows,
        condition_number: cond,
    })
}

/// The instrumental-variable ARX estimate with the reference (see the module docs), in
/// MATLAB signs, and stage 1's result.
pub fn iv_arx(orders: &Orders, data: &Dataset) -> Result<(LsSolution, Stage1)> {
    let s1 = stage1(data)?;
    Ok((iv_arx_with(orders, data, &s1)?, s1))
}

/// [`iv_arx`] with stage 1 already computed (the order search shares it).
pub fn iv_arx_with(orders: &Orders, data: &Dataset, s1: &Stage1) -> Result<LsSolution> {
    let on_uhat = with_inputs(data, s1.inputs.clone());
    let mut ls = crate::arx::solve_arx(orders, orders.k0(), &on_uhat)
        .map_err(|e| orders::ls_error(e, orders, &data.input_names))?;
    orders::to_matlab_signs(&mut ls, orders.na);
    let mut theta = ls.theta;
    let mut sol = None;
    for _ in 0..2 {
        let x = simulate_arx(orders, &theta, data, &s1.inputs);
        let s = iv_solve(orders, data, &x, &s1.inputs)?;
        theta.clone_from(&s.theta);
        sol = Some(s);
    }
    sol.ok_or_else(|| Error::Internal("IV ran no pass".into()))
}

/// The loss `sum (y - (B/A) û)^2 / rows` of an IV estimate (MATLAB signs) over the rows
/// `k >= k0`: how the order search ranks closed-loop candidates (the IV residual does not
/// measure the fit of the plant).
pub fn iv_simulation_loss(orders: &Orders, theta: &[f64], data: &Dataset, s1: &Stage1) -> f64 {
    let x = simulate_arx(orders, theta, data, &s1.inputs);
    let rows = orders::regression_rows(data, orders.k0());
    let n: usize = rows.iter().map(|r| r.len()).sum();
    let v: f64 = rows
        .iter()
        .flat_map(|r| r.clone())
        .map(|k| (data.output[k] - x[k]).powi(2))
        .sum();
    if v.is_finite() {
        v / n.max(1) as f64
    } else {
        f64::INFINITY
    }
}

/// One open-loop instrumental-variable pass from an ARX estimate `arx` (MATLAB signs): the
/// instruments are the noise-free simulation `(B/A) u` and the inputs themselves. Returns the
/// `[a.., b..]` estimate (the start of `oe` on coloured noise).
pub fn iv_on_simulation(orders: &Orders, data: &Dataset, arx: &[f64]) -> Result<Vec<f64>> {
    let x = simulate_arx(orders, arx, data, &data.inputs);
    Ok(iv_solve(orders, data, &x, &data.inputs)?.theta)
}

/// The inverse of a square matrix by Gauss-Jordan elimination with partial pivoting on the
/// column-equilibrated matrix, and the ratio of the largest to the smallest pivot (a cheap
/// condition estimate); `None` for a zero or non-finite pivot.
fn invert(m: &[Vec<f64>]) -> Option<(Vec<Vec<f64>>, f64)> {
    let d = m.len();
    let scale: Vec<f64> = (0..d)
        .map(|c| {
            let n = (0..d).map(|r| m[r][c].abs()).fold(0.0, f64::max);
            if n > 0.0 { 1.0 / n } else { 1.0 }
        })
        .collect();
    let mut a: Vec<Vec<f64>> = (0..d)
        .map(|r| {
            let mut row: Vec<f64> = (0..d).map(|c| m[r][c] * scale[c]).collect();
            row.extend((0..d).map(|c| if c == r { 1.0 } else { 0.0 }));
            row
        })
        .collect();
    let (mut pmax, mut pmin) = (0.0f64, f64::INFINITY);
    for col in 0..d {
        let piv = (col..d).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        let p = a[piv][col];
        if p == 0.0 || !p.is_finite() {
            return None;
        }
        pmax = pmax.max(p.abs());
        pmin = pmin.min(p.abs());
        a.swap(col, piv);
        let inv = 1.0 / p;
        for v in a[col].iter_mut() {
            *v *= inv;
        }
        let pivot_row = a[col].clone();
        for (r, row) in a.iter_mut().enumerate() {
            if r != col {
                let f = row[col];
                if f != 0.0 {
                    for (v, pv) in row.iter_mut().zip(&pivot_row) {
                        *v -= f * pv;
                    }
                }
            }
        }
    }
    // A = M S, so M^-1 = S A^-1: scale the rows of the inverse.
    let inv = (0..d)
        .map(|r| (0..d).map(|c| scale[r] * a[r][d + c]).collect())
        .collect();
    Some((inv, pmax / pmin))
}
