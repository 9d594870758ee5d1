//! Pins the discretisation: the recursion, sample by sample, against independent fine-step RK4
//! integrations of the paper's own ODEs (the Gamma form, not the information form the crate
//! integrates), and against a case solved by hand.
#![allow(clippy::unwrap_used)]

use nalgebra::{SMatrix, SVector};
use sysid_cia::{CiaParams, Recursion};
use sysid_core::signal::Rng;

/// Classical RK4 over `[0, h]` in `sub` steps of `f(t, x)`.
fn rk4<const N: usize>(
    x: &mut SVector<f64, N>,
    h: f64,
    sub: usize,
    f: impl Fn(f64, &SVector<f64, N>) -> SVector<f64, N>,
) {
    let dt = h / sub as f64;
    for j in 0..sub {
        let t = j as f64 * dt;
        let k1 = f(t, x);
        let k2 = f(t + dt / 2.0, &(*x + k1 * (dt / 2.0)));
        let k3 = f(t + dt / 2.0, &(*x + k2 * (dt / 2.0)));
        let k4 = f(t + dt, &(*x + k3 * dt));
        *x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
    }
}

/// The three filters of ct n = 2 with `D = s^2 + d1 s + d2`, driven by y, u and 1:
/// `[zeta_1, zeta_2, sigma_1, sigma_2, kappa_1, kappa_2]`.
fn filters(d: [f64; 2], x: &SVector<f64, 6>, y: f64, u: f64) -> SVector<f64, 6> {
    let [d1, d2] = d;
    SVector::<f64, 6>::from([
        x[1],
        -d2 * x[0] - d1 * x[1] + y,
        x[3],
        -d2 * x[2] - d1 * x[3] + u,
        x[5],
        -d2 * x[4] - d1 * x[5] + 1.0,
    ])
}

/// `rho = [zeta_2, zeta_1, sigma_2, sigma_1, kappa_1]` (ct n = 2, m = 1, constant) and
/// `zeta~ = y - d2 zeta_1 - d1 zeta_2`.
fn regressor(d: [f64; 2], x: &SVector<f64, 6>, y: f64) -> (SVector<f64, 5>, f64) {
    (
        SVector::<f64, 5>::from([x[1], x[0], x[3], x[2], x[4]]),
        y - d[1] * x[0] - d[0] * x[1],
    )
}

/// The estimator ODE in the paper's Gamma form, state `[Omega (5), Gamma (25, column-major)]`,
/// driven by `R = rho rho^T` and `s = rho zeta~`.
fn estimator(
    alpha: f64,
    x: &SVector<f64, 30>,
    r: &SMatrix<f64, 5, 5>,
    s: &SVector<f64, 5>,
) -> SVector<f64, 30> {
    let omega = x.fixed_rows::<5>(0).into_owned();
    let gamma = SMatrix::<f64, 5, 5>::from_column_slice(&x.as_slice()[5..30]);
    let domega = gamma * (s - r * omega);
    let dgamma = -(gamma * r * gamma) + gamma * alpha;
    let mut out = SVector::<f64, 30>::zeros();
    out.fixed_rows_mut::<5>(0).copy_from(&domega);
    out.as_mut_slice()[5..].copy_from_slice(dgamma.as_slice());
    out
}

fn initial_estimator(gamma0: f64) -> SVector<f64, 30> {
    let mut x = SVector::<f64, 30>::zeros();
    for i in 0..5 {
        x[5 + i * 5 + i] = gamma0;
    }
    x
}

/// Largest difference between `rec` and the reference `[Omega, Gamma]`, relative to the
/// largest entry of each.
fn difference(rec: &Recursion, x: &SVector<f64, 30>) -> f64 {
    let omega = rec.omega().unwrap();
    let gamma = rec.gamma().unwrap();
    let oscale = omega.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let gscale = gamma.amax();
    let mut worst: f64 = 0.0;
    for i in 0..5 {
        worst = worst.max((omega[i] - x[i]).abs() / oscale);
        for j in 0..5 {
            worst = worst.max((gamma[(i, j)] - x[5 + j * 5 + i]).abs() / gscale);
        }
    }
    worst
}

const D: [f64; 2] = [4.0, 3.0];
const ALPHA: f64 = 0.5;
const GAMMA0: f64 = 10.0;

fn recursion(ts: f64) -> Recursion {
    // D = s^2 + 4 s + 3 (roots -1, -3) given as explicit coefficients, alpha = 0.5 so the
    // forgetting matters, Gamma(0) = 10 I.
    let params = CiaParams::ct(2, 1)
        .filter_coefficients(D.to_vec())
        .constant(true)
        .alpha(ALPHA)
        .gamma0(GAMMA0)
        .check()
        .unwrap();
    Recursion::new(&params, ts).unwrap()
}

#[test]
fn recursion_matches_rk4_of_the_papers_ode_at_every_sample() {
    // The discretisation's assumptions made explicit in an independent integration: y linear
    // and u held between samples drive the filters (RK4, 200 steps per sample), and the
    // integrands rho rho^T, rho zeta~ are linear between their sample values while RK4 (200
    // steps) solves the Gamma-form Riccati ODE. The recursion must agree to the reference's
    // precision at every sample (measured 3e-12).
    let ts = 0.1;
    let mut rec = recursion(ts);
    let mut rng = Rng::new(11);
    let n = 81;
    let u = rng.prbs(n, 1.0, 3);
    let y: Vec<f64> = (0..n)
        .map(|k| (0.7 * k as f64 * ts).sin() + 0.3 * rng.normal())
        .collect();
    let mut xf = SVector::<f64, 6>::zeros();
    let mut xe = initial_estimator(GAMMA0);
    let (mut rho0, mut zt0) = regressor(D, &xf, y[0]);
    let mut worst: f64 = 0.0;
    for k in 1..n {
        rec.step(y[k - 1], y[k], u[k - 1]);
        let (ya, yb, uk) = (y[k - 1], y[k], u[k - 1]);
        rk4(&mut xf, ts, 200, |t, x| {
            filters(D, x, ya + (yb - ya) * t / ts, uk)
        });
        let (rho1, zt1) = regressor(D, &xf, yb);
        let (r0, r1) = (rho0 * rho0.transpose(), rho1 * rho1.transpose());
        let (s0, s1) = (rho0 * zt0, rho1 * zt1);
        rk4(&mut xe, ts, 200, |t, x| {
            let f = t / ts;
            estimator(
                ALPHA,
                x,
                &(r0 * (1.0 - f) + r1 * f),
                &(s0 * (1.0 - f) + s1 * f),
            )
        });
        (rho0, zt0) = (rho1, zt1);
        let diff = difference(&rec, &xe);
        worst = worst.max(diff);
        assert!(diff < 1e-9, "sample {k}: relative difference {diff:.3e}");
        let (rho, zt) = rec.regressor();
        for (a, b) in rho.iter().zip(rho1.iter()) {
            assert!(
                (a - b).abs() < 1e-12,
                "sample {k}: filter state {a} vs RK4 {b}"
            );
        }
        assert!((zt - zt1).abs() < 1e-12);
    }
    assert!(worst > 0.0);
}

/// Final relative difference between the recursion (fed the samples) and the ideal
/// continuous-time estimator driven by the exact output of `30 / (s^2 + 6 s + 25)`, over 8 s.
fn difference_from_ideal(ts: f64) -> f64 {
    let mut rec = recursion(ts);
    let n = (8.0 / ts).round() as usize + 1;
    let u: Vec<f64> = (0..n)
        .map(|k| (1.3 * k as f64 * ts).sin().signum())
        .collect();
    // [plant (2), filters (6), Omega (5), Gamma (25)]
    let mut x = SVector::<f64, 38>::zeros();
    x.fixed_rows_mut::<30>(8)
        .copy_from(&initial_estimator(GAMMA0));
    let mut y = vec![0.0; n];
    for k in 1..n {
        let uk = u[k - 1];
        rk4(&mut x, ts, 100, |_, x| {
            let yt = 30.0 * x[0];
            let xf = x.fixed_rows::<6>(2).into_owned();
            let (rho, zt) = regressor(D, &xf, yt);
            let xe = x.fixed_rows::<30>(8).into_owned();
            let mut out = SVector::<f64, 38>::zeros();
            out[0] = x[1];
            out[1] = -25.0 * x[0] - 6.0 * x[1] + uk;
            out.fixed_rows_mut::<6>(2)
                .copy_from(&filters(D, &xf, yt, uk));
            let de = estimator(ALPHA, &xe, &(rho * rho.transpose()), &(rho * zt));
            out.fixed_rows_mut::<30>(8).copy_from(&de);
            out
        });
        y[k] = 30.0 * x[0];
        rec.step(y[k - 1], y[k], uk);
    }
    difference(&rec, &x.fixed_rows::<30>(8).into_owned())
}

#[test]
fn recursion_converges_to_the_ideal_continuous_estimator_at_second_order() {
    // Against the paper's ODE driven by the true continuous output (not its samples), the
    // recursion differs by the trapezoid rule and the linear interpolation of y: O(Ts^2).
    // Measured: 9.2e-3 at Ts = 0.1 s, 1.9e-3 at 0.05 s, 4.7e-4 at 0.025 s (omega Ts = 0.5 for
    // the plant's 5 rad/s at the coarsest).
    let coarse = difference_from_ideal(0.1);
    let fine = difference_from_ideal(0.05);
    assert!(coarse < 1.5e-2, "Ts = 0.1 s: {coarse:.3e}");
    let order = (coarse / fine).log2();
    assert!(
        (1.8..2.5).contains(&order),
        "order {order:.2}: {coarse:.3e} / {fine:.3e}"
    );
}

#[test]
fn constant_signals_converge_to_the_closed_form_solution_at_second_order() {
    // n = 1, D = s + l, y = 1 and u = c from t = 0, alpha ~ 0. Solved by hand:
    // zeta = (1 - e^(-lt))/l, sigma = c zeta, zeta~ = y - l zeta = e^(-lt), rho = zeta [1, c],
    // P = p0 I + I2 v v^T, q = I1 v with v = [1, c],
    // I1 = int zeta e^(-ls) = ((1 - e^(-lt))/l - (1 - e^(-2lt))/(2l)) / l,
    // I2 = int zeta^2 = (t - 2 (1 - e^(-lt))/l + (1 - e^(-2lt))/(2l)) / l^2,
    // and by Sherman-Morrison Omega = I1 v / (p0 + I2 |v|^2). The filter states are exact (y is
    // constant, so linear between samples); the trapezoid rule makes Omega O(Ts^2).
    let (l, c, gamma0, t_end) = (2.0, 3.0, 50.0, 4.0);
    let p0 = 1.0 / gamma0;
    let closed = |t: f64| {
        let e1 = (-l * t).exp();
        let e2 = (-2.0 * l * t).exp();
        let i1 = ((1.0 - e1) / l - (1.0 - e2) / (2.0 * l)) / l;
        let i2 = (t - 2.0 * (1.0 - e1) / l + (1.0 - e2) / (2.0 * l)) / (l * l);
        i1 / (p0 + i2 * (1.0 + c * c))
    };
    let run = |ts: f64| {
        let params = CiaParams::ct(1, 0)
            .lambda(l)
            .alpha(1e-12)
            .gamma0(gamma0)
            .check()
            .unwrap();
        let mut rec = Recursion::new(&params, ts).unwrap();
        let steps = (t_end / ts).round() as usize;
        let mut worst: f64 = 0.0;
        for k in 1..=steps {
            rec.step(1.0, 1.0, c);
            let t = k as f64 * ts;
            let (rho, zt) = rec.regressor();
            assert!(
                (rho[0] - (1.0 - (-l * t).exp()) / l).abs() < 1e-13,
                "zeta at {t}"
            );
            assert!((rho[1] - c * rho[0]).abs() < 1e-13, "sigma at {t}");
            assert!((zt - (-l * t).exp()).abs() < 1e-13, "zeta~ at {t}");
            // Relative errors are O(Ts) while the integrals are O(Ts^2) small: judge from 1 s on.
            if t >= 1.0 {
                let want = closed(t);
                let omega = rec.omega().unwrap();
                worst = worst.max((omega[0] - want).abs() / want);
                worst = worst.max((omega[1] - c * want).abs() / (c * want));
            }
        }
        worst
    };
    let coarse = run(0.05);
    let fine = run(0.025);
    // Measured 2.70e-3 and 6.75e-4.
    assert!(coarse < 4e-3, "Ts = 0.05 s: {coarse:.3e}");
    let order = (coarse / fine).log2();
    assert!(
        (1.8..2.2).contains(&order),
        "order {order:.2}: {coarse:.3e} / {fine:.3e}"
    );
}

#[test]
fn gamma_stays_symmetric_positive_definite_under_the_papers_large_initial_gain() {
    // Gamma(0) = 1000 I with strongly collinear regressors (u = 600 + small PRBS next to the
    // constant input) is where explicit Riccati integration loses definiteness.
    let params = CiaParams::altitude().check().unwrap();
    let ts = 0.02;
    let mut rec = Recursion::new(&params, ts).unwrap();
    let mut rng = Rng::new(5);
    let u: Vec<f64> = rng
        .prbs(20_000, 1.0, 10)
        .iter()
        .map(|v| 600.0 + v)
        .collect();
    let y: Vec<f64> = (0..20_000)
        .map(|k| 0.01 * rng.normal() + (k as f64 * 1e-3).sin())
        .collect();
    for k in 1..y.len() {
        rec.step(y[k - 1], y[k], u[k - 1]);
        if k % 2000 == 0 {
            let g = rec.gamma().unwrap();
            assert_eq!(g, g.transpose(), "Gamma not symmetric at sample {k}");
            let eig = g.clone().symmetric_eigenvalues();
            assert!(
                eig.iter().all(|e| *e > 0.0),
                "Gamma not positive definite: {eig}"
            );
        }
    }
}
