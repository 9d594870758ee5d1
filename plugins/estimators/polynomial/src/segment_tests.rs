//! Datasets in several segments (separate experiments, or one log split at gaps).
#![allow(clippy::unwrap_used)]

use sysid_core::signal::Rng;
use sysid_core::{Dataset, Detrend, FitContext};

use crate::{Armax, ArmaxMethod, ArmaxParams, Arx, ArxParams};

/// The true model: `y(k) = 1.5 y(k-1) - 0.7 y(k-2) + 1.0 u(k-1) + 0.5 u(k-2) + e(k) + c1 e(k-1)`
/// in deviations; MATLAB signs `a = [-1.5, 0.7]`, `b = [1.0, 0.5]`.
const A: [f64; 2] = [-1.5, 0.7];
const B: [f64; 2] = [1.0, 0.5];

/// One experiment of `n` samples around the operating point `(u0, y0)`: the recorded signals
/// are `u0 + du` and `y0 + dy`, with `du` a PRBS and `dy` the model's response plus noise.
fn experiment(seed: u64, n: usize, u0: f64, y0: f64, c1: f64) -> Dataset {
    let mut rng = Rng::new(seed);
    let du = rng.prbs(n, 1.0, 3);
    let e = rng.white(n, 0.1);
    let mut dy = vec![0.0; n];
    for k in 2..n {
        dy[k] = -A[0] * dy[k - 1] - A[1] * dy[k - 2]
            + B[0] * du[k - 1]
            + B[1] * du[k - 2]
            + e[k]
            + c1 * e[k - 1];
    }
    let u = du.iter().map(|v| u0 + v).collect();
    let y = dy.iter().map(|v| y0 + v).collect();
    Dataset::new(0.01, vec![u], y, vec!["u".into()], "y".into()).unwrap()
}

/// Two experiments at different operating points: hover-like around (0, 0) and a second one
/// around (3, 25), recorded 100 s later.
fn two_experiments(c1: f64) -> (Dataset, Dataset) {
    let a = experiment(11, 1500, 0.0, 0.0, c1);
    let mut b = experiment(12, 1500, 3.0, 25.0, c1);
    b.start = 100.0;
    let mut split = Dataset::concat(&[a, b]).unwrap();
    // The same signals glued into one record, as if the gap did not exist.
    let mut naive = Dataset::new(
        0.01,
        split.inputs.clone(),
        split.output.clone(),
        vec!["u".into()],
        "y".into(),
    )
    .unwrap();
    split.apply_detrend(Detrend::Mean);
    naive.apply_detrend(Detrend::Mean);
    (split, naive)
}

/// Largest `|estimate - truth| / std` over a, b (and c when given).
fn worst_sigma(values: &[f64], stds: &[f64], truth: &[f64]) -> f64 {
    values
        .iter()
        .zip(stds)
        .zip(truth)
        .map(|((v, s), t)| (v - t).abs() / s)
        .fold(0.0, f64::max)
}

/// Euclidean distance.
fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn arx_on_two_experiments_recovers_the_model_within_three_sigma_and_beats_naive_concatenation() {
    let (split, naive) = two_experiments(0.0);
    assert_eq!(split.segments().len(), 2);
    let arx = Arx::new(ArxParams::new().check(1).unwrap());
    let truth = [A[0], A[1], B[0], B[1]];
    let fit = arx.fit(&split, &FitContext::default()).unwrap();
    let got = worst_sigma(&fit.solution.theta, &fit.solution.std, &truth);
    let fit_naive = arx.fit(&naive, &FitContext::default()).unwrap();
    let bad = worst_sigma(&fit_naive.solution.theta, &fit_naive.solution.std, &truth);
    eprintln!(
        "arx two segments: theta {:?} std {:?} worst {got:.2} sigma; naive theta {:?} worst \
         {bad:.1} sigma",
        fit.solution.theta, fit.solution.std, fit_naive.solution.theta
    );
    assert!(got < 3.0, "split estimate {got:.2} sigma from the truth");
    // One mean for both operating points leaves each run with an offset the model cannot
    // carry: the naive estimate is biased beyond its own standard errors (9.0 sigma with
    // these seeds, against 2.2 for the split) and ~18 times farther from the truth.
    assert!(
        bad > 3.0 && bad > 2.0 * got,
        "naive {bad:.2} vs split {got:.2} sigma"
    );
    let (d_split, d_naive) = (
        distance(&fit.solution.theta, &truth),
        distance(&fit_naive.solution.theta, &truth),
    );
    assert!(
        d_naive > 5.0 * d_split,
        "naive {d_naive:.4} vs split {d_split:.4}"
    );
    // Each segment spends its own k0 = 2 samples on history.
    assert_eq!(fit.solution.rows, 2 * (1500 - 2));
}

#[test]
fn arx_on_two_segments_uses_exactly_the_rows_inside_each_segment() {
    let (split, _) = two_experiments(0.0);
    let arx = Arx::new(ArxParams::new().check(1).unwrap());
    let fit = arx.fit(&split, &FitContext::default()).unwrap();
    // The reference: the rows k = 2.. of each segment written out by hand, dense lstsq.
    let (y, u) = (&split.output, &split.inputs[0]);
    let mut rows = Vec::new();
    let mut target = Vec::new();
    for seg in split.segments() {
        for k in seg.start + 2..seg.end() {
            rows.push(vec![-y[k - 1], -y[k - 2], u[k - 1], u[k - 2]]);
            target.push(y[k]);
        }
    }
    let want = sysid_linalg::lstsq(&rows, &target).unwrap();
    for (g, w) in fit.solution.theta.iter().zip(&want.theta) {
        assert!((g - w).abs() <= 1e-10 * w.abs(), "{g} vs {w}");
    }
}

#[test]
fn armax_on_two_experiments_recovers_the_model_within_three_sigma_by_els_and_pem() {
    let (split, naive) = two_experiments(0.5);
    let truth = [A[0], A[1], B[0], B[1], 0.5];
    for method in [ArmaxMethod::Els, ArmaxMethod::Pem] {
        let est = Armax::new(ArmaxParams::new().method(method).check(1).unwrap());
        let fit = est.fit(&split, &FitContext::default()).unwrap();
        let got = worst_sigma(&fit.solution.theta, &fit.solution.std, &truth);
        let fit_naive = est.fit(&naive, &FitContext::default()).unwrap();
        let bad = worst_sigma(&fit_naive.solution.theta, &fit_naive.solution.std, &truth);
        eprintln!(
            "armax {method:?} two segments: theta {:?} worst {got:.2} sigma; naive worst \
             {bad:.1} sigma",
            fit.solution.theta
        );
        assert!(got < 3.0, "{method:?}: {got:.2} sigma from the truth");
        // Naive concatenation: 45 sigma off with these seeds.
        assert!(
            bad > 10.0 * got,
            "{method:?}: naive {bad:.2} vs split {got:.2}"
        );
        // The loss is that of core's predictor run segment by segment from zero history.
        let sysid_core::Model::Polynomial(p) = &fit.clone().into_fitted_model().model else {
            unreachable!()
        };
        let mut sse = 0.0;
        let mut rows = 0;
        for seg in split.segments() {
            let part = split.slice(seg.start, seg.end()).unwrap();
            let e = sysid_core::sim::innovations(p, &part.inputs, &part.output);
            sse += e[2..].iter().map(|v| v * v).sum::<f64>();
            rows += e.len() - 2;
        }
        let v = sse / rows as f64;
        assert!((fit.loss - v).abs() <= 1e-9 * v, "{} vs {v}", fit.loss);
    }
}
