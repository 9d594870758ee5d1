//! Simulation and prediction of fitted models on a dataset's inputs.
//!
//! - Polynomial models: free-run simulation (noise set to zero) and k-step-ahead prediction with
//!   the noise model, as MATLAB's `sim` and `predict`.
//! - Continuous models: exact zero-order-hold discretisation of a controllable canonical
//!   realisation (augmented matrix exponential), the delay applied to the input (fractional
//!   part by linear interpolation).
//!
//! # The initial-condition rule
//!
//! One rule for every model kind, the same on estimation and validation windows: the initial
//! state of a free-run simulation is the least-squares fit to the first
//! [`initial_state_samples`] measured outputs of the window (of each segment): its first tenth,
//! `P = max(nx, ceil(N / 10))` samples for a model with `nx` states (a polynomial model's `k0`
//! past outputs, a continuous model's order) and `N` samples. The simulation metrics are
//! computed over the samples after that prefix only, so the fitted start never counts as fit,
//! and the prefix is long enough that measurement noise does not set the initial velocity of
//! a slow or integrating model.
//! (MATLAB's `compare` estimates the initial state over the whole record by default, which
//! lets a model with a free initial state score what a straight line would on short windows.)

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};
use crate::model::{Model, Polynomial, TransferFunction};

/// Samples at the start of an `n`-sample window from which the initial state of a model with
/// `nx` states is fitted (the module docs' rule): `max(nx, ceil(n / 10))`, at most `n`.
pub fn initial_state_prefix(nx: usize, n: usize) -> usize {
    n.div_ceil(10).max(nx).min(n)
}

/// The number of states the initial-condition rule fits for `model`: a polynomial model's `k0`
/// past outputs, a continuous model's denominator order; 0 for a frequency response.
pub fn model_states(model: &Model) -> usize {
    let order = |den: &[f64]| {
        let lead = den.iter().position(|v| *v != 0.0).unwrap_or(den.len());
        den.len().saturating_sub(lead + 1)
    };
    match model {
        Model::Polynomial(p) => p.k0(),
        Model::TransferFunction(tf) => order(&tf.den),
        Model::Physical(ph) => order(&ph.dynamics.den),
        Model::FrequencyResponse(_) => 0,
    }
}

/// [`initial_state_prefix`] of `model` on an `n`-sample window.
pub fn initial_state_samples(model: &Model, n: usize) -> usize {
    initial_state_prefix(model_states(model), n)
}

/// Least-squares solution of `o x = r` by SVD with a relative rank cut; `None` when the
/// system is empty, all zero or not finite.
fn ls_solve(o: DMatrix<f64>, r: DVector<f64>) -> Option<DVector<f64>> {
    if o.iter().chain(r.iter()).any(|v| !v.is_finite()) {
        return None;
    }
    if o.iter().all(|v| *v == 0.0) {
        return None;
    }
    let svd = o.svd(true, true);
    let top = svd.singular_values.max();
    if !(top.is_finite() && top > 0.0) {
        return None;
    }
    svd.solve(&r, 1e-10 * top).ok()
}

/// Free-run simulation of a polynomial model from the initial values that best explain the
/// first [`initial_state_prefix`] samples of `y` (the module docs' rule). The simulation is
/// affine in the `k0` initial output values, so they are found by least squares on the prefix
/// from `k0 + 1` simulations of the prefix alone, then the whole record is simulated once.
pub fn simulate_polynomial_fitted(p: &Polynomial, inputs: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
    let n = y.len();
    let k0 = p.k0().min(n);
    let pl = initial_state_prefix(k0, n);
    if k0 == 0 || pl == 0 {
        return simulate_polynomial(p, inputs, y);
    }
    let u_pre: Vec<Vec<f64>> = inputs
        .iter()
        .map(|u| u[..pl.min(u.len())].to_vec())
        .collect();
    let forced = simulate_polynomial(p, &u_pre, &vec![0.0; pl]);
    let zero_u: Vec<Vec<f64>> = u_pre.iter().map(|u| vec![0.0; u.len()]).collect();
    let mut o = DMatrix::<f64>::zeros(pl, k0);
    for j in 0..k0 {
        let mut e = vec![0.0; pl];
        e[j] = 1.0;
        for (i, v) in simulate_polynomial(p, &zero_u, &e).into_iter().enumerate() {
            o[(i, j)] = v;
        }
    }
    let r = DVector::from_iterator(pl, (0..pl).map(|i| y[i] - forced[i]));
    let Some(v) = ls_solve(o, r) else {
        return simulate_polynomial(p, inputs, y);
    };
    let mut start = y.to_vec();
    for (s, x) in start.iter_mut().zip(v.iter()) {
        *s = *x;
    }
    simulate_polynomial(p, inputs, &start)
}

/// Free-run simulation of a polynomial model. Samples before `k0` are the measured ones.
pub fn simulate_polynomial(p: &Polynomial, inputs: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
    let n = y.len();
    let k0 = p.k0().min(n);
    let mut ys = Vec::with_capacity(n);
    ys.extend_from_slice(&y[..k0]);
    for k in k0..n {
        ys.push(poly_step(p, inputs, &ys, k));
    }
    ys
}

/// `-sum a_i y(k-i) + sum_j sum_l b_j[l] u_j(k-l)` using the history in `yh`.
fn poly_step(p: &Polynomial, inputs: &[Vec<f64>], yh: &[f64], k: usize) -> f64 {
    let mut v = 0.0;
    for (i, ai) in p.a.iter().enumerate().skip(1) {
        v -= ai * yh[k - i];
    }
    for (bj, uj) in p.b.iter().zip(inputs) {
        for (l, bl) in bj.iter().enumerate() {
            if *bl != 0.0 {
                v += bl * uj[k - l];
            }
        }
    }
    v
}

/// One-step prediction errors `e` of a polynomial model: `C(q) e = A(q) y - B(q) u`, zero
/// before `k0`.
pub fn innovations(p: &Polynomial, inputs: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
    let n = y.len();
    let k0 = p.k0().min(n);
    let mut e = vec![0.0; n];
    for k in k0..n {
        let mut v = y[k] - poly_step(p, inputs, y, k);
        for (i, ci) in p.c.iter().enumerate().skip(1) {
            v -= ci * e[k - i];
        }
        e[k] = v;
    }
    e
}

/// `horizon`-step-ahead prediction of a polynomial model (`horizon >= 1`). Samples before
/// `k0 + horizon - 1` are the measured ones.
pub fn predict_polynomial(
    p: &Polynomial,
    inputs: &[Vec<f64>],
    y: &[f64],
    horizon: usize,
) -> Vec<f64> {
    let n = y.len();
    let e = innovations(p, inputs, y);
    if horizon <= 1 {
        return y.iter().zip(&e).map(|(y, e)| y - e).collect();
    }
    let k0 = p.k0().min(n);
    let mut out = y.to_vec();
    let mut yh = y.to_vec();
    let mut eh = e.clone();
    for t in (k0 + horizon - 1)..n {
        let origin = t + 1 - horizon; // last sample whose measurement is known is origin - 1
        for j in origin..=t {
            let mut v = poly_step(p, inputs, &yh, j);
            for (i, ci) in p.c.iter().enumerate().skip(1) {
                // Future innovations are zero: only those before the origin count.
                if j - i < origin {
                    v += ci * eh[j - i];
                }
            }
            yh[j] = v;
        }
        out[t] = yh[t];
        // Restore the measured history for the next origin.
        yh[origin..=t].copy_from_slice(&y[origin..=t]);
        eh[origin..=t].copy_from_slice(&e[origin..=t]);
    }
    out
}

/// A discretised SISO subsystem `x(k+1) = F x(k) + g u(k)`, `y = h x + d u`.
struct Discrete {
    f: DMatrix<f64>,
    g: DVector<f64>,
    h: DVector<f64>,
    d: f64,
}

/// ZOH discretisation of `num(s)/den(s)` (descending powers, proper).
fn discretise(num: &[f64], den: &[f64], ts: f64) -> Result<Discrete> {
    let lead = den
        .iter()
        .position(|v| *v != 0.0)
        .ok_or_else(|| Error::data("transfer function has a zero denominator"))?;
    let den = &den[lead..];
    let nlead = num.iter().position(|v| *v != 0.0).unwrap_or(num.len());
    let num = &num[nlead.min(num.len())..];
    let n = den.len() - 1;
    if num.len() > den.len() {
        return Err(Error::data(
            "transfer function numerator has a higher degree than its denominator (improper)",
        ));
    }
    let a0 = den[0];
    let den: Vec<f64> = den.iter().map(|v| v / a0).collect();
    let mut b = vec![0.0; n + 1];
    let off = n + 1 - num.len();
    for (i, v) in num.iter().enumerate() {
        b[off + i] = v / a0;
    }
    let d = b[0];
    if n == 0 {
        return Ok(Discrete {
            f: DMatrix::zeros(0, 0),
            g: DVector::zeros(0),
            h: DVector::zeros(0),
            d,
        });
    }
    // Controllable canonical form: x' = A x + e_n u, y = c x + d u.
    let mut a = DMatrix::<f64>::zeros(n, n);
    for i in 0..n - 1 {
        a[(i, i + 1)] = 1.0;
    }
    for j in 0..n {
        a[(n - 1, j)] = -den[n - j];
    }
    let mut h = DVector::<f64>::zeros(n);
    for j in 0..n {
        h[j] = b[n - j] - den[n - j] * d;
    }
    let mut aug = DMatrix::<f64>::zeros(n + 1, n + 1);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * ts));
    aug[(n - 1, n)] = ts;
    let e = aug.exp();
    if e.iter().any(|v| !v.is_finite()) {
        return Err(Error::data(
            "the model's poles are too fast for the sample time: its discretisation overflows",
        ));
    }
    let f = e.view((0, 0), (n, n)).into_owned();
    let g = e.view((0, n), (n, 1)).column(0).into_owned();
    Ok(Discrete { f, g, h, d })
}

fn run(sys: &Discrete, u: &[f64], x0: Option<&DVector<f64>>) -> Vec<f64> {
    let n = sys.f.nrows();
    let mut x = x0.cloned().unwrap_or_else(|| DVector::zeros(n));
    let mut out = Vec::with_capacity(u.len());
    let mut next = DVector::zeros(n);
    for uk in u {
        out.push(sys.h.dot(&x) + sys.d * uk);
        sys.f.mul_to(&x, &mut next);
        next.axpy(*uk, &sys.g, 1.0);
        std::mem::swap(&mut x, &mut next);
    }
    out
}

fn delayed(u: &[f64], delay_samples: f64) -> Vec<f64> {
    if delay_samples <= 0.0 {
        return u.to_vec();
    }
    let m = delay_samples.floor() as usize;
    let frac = delay_samples - m as f64;
    let at = |k: isize| -> f64 { if k < 0 { u[0] } else { u[k as usize] } };
    (0..u.len())
        .map(|k| {
            let k = k as isize - m as isize;
            (1.0 - frac) * at(k) + frac * at(k - 1)
        })
        .collect()
}

/// Simulates a continuous MISO model (common denominator) plus a constant `forcing` term on
/// the right-hand side, with the initial state fitted by least squares to the first
/// [`initial_state_prefix`] samples of `y` (the module docs' rule).
///
/// Errors ([`Error::Data`]): a model with non-finite coefficients, poles too fast for the
/// sample time, or a simulation that overflows.
pub fn simulate_continuous(
    tf: &TransferFunction,
    forcing: f64,
    inputs: &[Vec<f64>],
    y: &[f64],
    ts: f64,
) -> Result<Vec<f64>> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !(finite(&tf.den)
        && tf.num.iter().all(|n| finite(n))
        && tf.delay.is_finite()
        && forcing.is_finite())
    {
        return Err(Error::data(
            "the model has non-finite coefficients: it cannot be simulated",
        ));
    }
    if tf.num.len() != inputs.len() {
        return Err(Error::Internal(format!(
            "model has {} numerators for {} inputs",
            tf.num.len(),
            inputs.len()
        )));
    }
    let n = y.len();
    let mut forced = vec![0.0; n];
    let dsamp = tf.delay / ts;
    for (num, u) in tf.num.iter().zip(inputs) {
        let sys = discretise(num, &tf.den, ts)?;
        let ud = delayed(u, dsamp);
        for (f, v) in forced.iter_mut().zip(run(&sys, &ud, None)) {
            *f += v;
        }
    }
    let basis = discretise(&[1.0], &tf.den, ts)?;
    if forcing != 0.0 {
        let ones = vec![forcing; n];
        for (f, v) in forced.iter_mut().zip(run(&basis, &ones, None)) {
            *f += v;
        }
    }
    if !finite(&forced) {
        return Err(Error::data(
            "the simulation overflows: the model diverges on this record",
        ));
    }
    // Free responses of the n states; fit the initial state on the documented prefix.
    let order = basis.f.nrows();
    if order == 0 || n == 0 {
        return Ok(forced);
    }
    let rows = initial_state_prefix(order, n);
    let zeros = vec![0.0; rows];
    let mut o = DMatrix::<f64>::zeros(rows, order);
    for j in 0..order {
        let mut x0 = DVector::zeros(order);
        x0[j] = 1.0;
        let col = run(&basis, &zeros, Some(&x0));
        for (i, v) in col.into_iter().enumerate() {
            o[(i, j)] = v;
        }
    }
    let r = DVector::from_iterator(rows, (0..rows).map(|i| y[i] - forced[i]));
    let x0 = ls_solve(o, r).unwrap_or_else(|| DVector::zeros(order));
    let free = run(&basis, &vec![0.0; n], Some(&x0));
    let out: Vec<f64> = forced.iter().zip(free).map(|(a, b)| a + b).collect();
    if !finite(&out) {
        return Err(Error::data(
            "the simulation overflows: the model diverges on this record",
        ));
    }
    Ok(out)
}

/// Free-run simulation of any simulable model on `inputs`, its initial state fitted to the
/// first samples of `y` by the module docs' rule. `None` for a model kind that cannot be
/// simulated (a bare frequency response).
pub fn simulate(
    model: &Model,
    inputs: &[Vec<f64>],
    y: &[f64],
    ts: f64,
) -> Result<Option<Vec<f64>>> {
    Ok(match model {
        Model::Polynomial(p) => Some(simulate_polynomial_fitted(p, inputs, y)),
        Model::TransferFunction(tf) => Some(simulate_continuous(tf, 0.0, inputs, y, ts)?),
        Model::Physical(ph) => Some(simulate_continuous(
            &ph.dynamics,
            ph.forcing,
            inputs,
            y,
            ts,
        )?),
        Model::FrequencyResponse(_) => None,
    })
}

/// One-step prediction: the noise model's predictor for polynomial models; for models without
/// a noise model the prediction is the simulation.
pub fn predict(model: &Model, inputs: &[Vec<f64>], y: &[f64], ts: f64) -> Result<Option<Vec<f64>>> {
    match model {
        Model::Polynomial(p) => Ok(Some(predict_polynomial(p, inputs, y, 1))),
        other => simulate(other, inputs, y, ts),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn first_order() -> Polynomial {
        // y(k) = 0.9 y(k-1) + 0.5 u(k-1) + e(k) + 0.3 e(k-1)
        Polynomial {
            sample_time: 1.0,
            a: vec![1.0, -0.9],
            b: vec![vec![0.0, 0.5]],
            c: vec![1.0, 0.3],
            nk: vec![1],
        }
    }

    #[test]
    fn simulation_of_a_step_reaches_the_static_gain() {
        let p = first_order();
        let u = vec![vec![1.0; 200]];
        let y = vec![0.0; 200];
        let ys = simulate_polynomial(&p, &u, &y);
        assert!((ys[199] - 5.0).abs() < 1e-6, "{}", ys[199]);
    }

    #[test]
    fn innovations_recover_the_noise_that_generated_the_data() {
        let p = first_order();
        let mut rng = crate::signal::Rng::new(3);
        let u = rng.prbs(500, 1.0, 1);
        let e = rng.white(500, 0.1);
        let mut y = vec![0.0; 500];
        for k in 1..500 {
            y[k] = 0.9 * y[k - 1] + 0.5 * u[k - 1] + e[k] + 0.3 * e[k - 1];
        }
        let inputs = vec![u];
        let eh = innovations(&p, &inputs, &y);
        // e(0) is unknown to the predictor; its effect decays as (-0.3)^k.
        assert!((eh[40] - e[40]).abs() < 1e-12);
        let yh = predict_polynomial(&p, &inputs, &y, 1);
        assert!((y[100] - yh[100] - e[100]).abs() < 1e-12);
    }

    #[test]
    fn long_horizon_prediction_approaches_simulation() {
        let p = first_order();
        let mut rng = crate::signal::Rng::new(4);
        let u = rng.prbs(400, 1.0, 1);
        let y: Vec<f64> = rng.white(400, 1.0);
        let inputs = vec![u];
        let y2 = predict_polynomial(&p, &inputs, &y, 2);
        // 2-step: yhat(t) = -a1*yhat(t-1|t-2) + b u(t-1), yhat(t-1|t-2) = 0.9 y(t-2) + 0.5 u(t-2) + 0.3 e(t-2)
        let e = innovations(&p, &inputs, &y);
        let t = 50;
        let y1 = 0.9 * y[t - 2] + 0.5 * inputs[0][t - 2] + 0.3 * e[t - 2];
        let want = 0.9 * y1 + 0.5 * inputs[0][t - 1];
        assert!((y2[t] - want).abs() < 1e-12, "{} {}", y2[t], want);
    }

    #[test]
    fn continuous_first_order_step_matches_the_closed_form() {
        // 2/(s+1), ZOH is exact for a step: y = 2 (1 - exp(-t)).
        let tf = TransferFunction {
            num: vec![vec![2.0]],
            den: vec![1.0, 1.0],
            delay: 0.0,
        };
        let ts = 0.01;
        let n = 500;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * ts).collect();
        let y: Vec<f64> = t.iter().map(|t| 2.0 * (1.0 - (-t).exp())).collect();
        let ys = simulate_continuous(&tf, 0.0, &[vec![1.0; n]], &y, ts).unwrap();
        for k in [1, 10, 100, 499] {
            assert!((ys[k] - y[k]).abs() < 1e-9, "k={k}: {} vs {}", ys[k], y[k]);
        }
    }

    #[test]
    fn integrator_with_forcing_falls_like_a_stone() {
        // y'' = -g: y = y0 + v0 t - g t^2 / 2, initial state estimated from y.
        let tf = TransferFunction {
            num: vec![vec![0.0]],
            den: vec![1.0, 0.0, 0.0],
            delay: 0.0,
        };
        let ts = 0.01;
        let n = 300;
        let y: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 * ts;
                10.0 + 2.0 * t - 9.81 * t * t / 2.0
            })
            .collect();
        let ys = simulate_continuous(&tf, -9.81, &[vec![0.0; n]], &y, ts).unwrap();
        assert!((ys[299] - y[299]).abs() < 1e-6, "{} {}", ys[299], y[299]);
    }

    #[test]
    fn delay_shifts_the_step_response() {
        // 1/(s+1) with a 50 ms delay, unit step at t = 0.2 s: y = 1 - exp(-(t - 0.25)).
        let tf = TransferFunction {
            num: vec![vec![1.0]],
            den: vec![1.0, 1.0],
            delay: 0.05,
        };
        let ts = 0.01;
        let n = 200;
        let u: Vec<f64> = (0..n).map(|k| if k >= 20 { 1.0 } else { 0.0 }).collect();
        let y: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 * ts;
                if t >= 0.25 {
                    1.0 - (-(t - 0.25)).exp()
                } else {
                    0.0
                }
            })
            .collect();
        let ys = simulate_continuous(&tf, 0.0, &[u], &y, ts).unwrap();
        for k in [10, 25, 26, 60, 199] {
            assert!((ys[k] - y[k]).abs() < 1e-9, "k={k}: {} vs {}", ys[k], y[k]);
        }
    }
}
