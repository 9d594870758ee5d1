//! Least-squares accuracy, rank detection and block-size independence.
#![allow(clippy::unwrap_used, clippy::needless_range_loop)]

use sysid_linalg::{LeastSquares, LinalgError, lstsq};

/// The closed-form 60 x 4 test problem, written so that numpy reproduces it exactly.
fn problem() -> (Vec<Vec<f64>>, Vec<f64>) {
    let (m, n) = (60usize, 4usize);
    let a = (0..m)
        .map(|i| {
            (0..n)
                .map(|j| {
                    let mut v = (0.37 * (i + 1) as f64 * (j + 1) as f64).sin() + 0.1 * j as f64;
                    if j == 0 {
                        v += 0.01 * i as f64;
                    }
                    v
                })
                .collect()
        })
        .collect();
    let b = (0..m)
        .map(|i| (0.05 * (i * i) as f64).cos() + 0.5 * i as f64 / m as f64)
        .collect();
    (a, b)
}

// Reference computed with:
// /root/.cache/sysid-oracles/bin/python -c "
// import numpy as np
// m,n=60,4
// i=np.arange(m)[:,None]; j=np.arange(n)[None,:]
// A=np.sin(0.37*(i+1)*(j+1))+0.1*j+0.01*i*(j==0)
// b=np.cos(0.05*np.arange(m)**2)+0.5*np.arange(m)/m
// x,res,rk,sv=np.linalg.lstsq(A,b,rcond=None)
// sse=float(res[0]); s2=sse/(m-n)
// cov=s2*np.linalg.inv(A.T@A)
// np.set_printoptions(precision=17)
// print(repr(x)); print(repr(np.sqrt(np.diag(cov)))); print(repr(sse))
// D=np.linalg.norm(A,axis=0); print(np.linalg.cond(A/D))"
const THETA: [f64; 4] = [
    0.2847512974639872,
    0.01316839461257682,
    0.12988597911572933,
    0.0214012005800815,
];
const STD: [f64; 4] = [
    0.11941893531310598,
    0.1333200889226928,
    0.1296849789006983,
    0.12506086548863352,
];
const SSE: f64 = 30.204062632264968;
const COND_SCALED: f64 = 1.2648089353899246;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn well_posed_problem_matches_numpy_to_1e_10() {
    let (a, b) = problem();
    let s = lstsq(&a, &b).unwrap();
    for j in 0..4 {
        assert!(
            rel(s.theta[j], THETA[j]) < 1e-10,
            "theta[{j}] = {}",
            s.theta[j]
        );
        assert!(rel(s.std[j], STD[j]) < 1e-10, "std[{j}] = {}", s.std[j]);
        assert!(rel(s.covariance[j][j].sqrt(), STD[j]) < 1e-10);
    }
    assert!(rel(s.sse, SSE) < 1e-10, "sse = {}", s.sse);
    assert!(rel(s.sigma2, SSE / 56.0) < 1e-10);
    assert!(
        rel(s.condition_number, COND_SCALED) < 1e-10,
        "{}",
        s.condition_number
    );
    assert_eq!(s.rows, 60);
    for i in 0..4 {
        for j in 0..4 {
            assert!((s.covariance[i][j] - s.covariance[j][i]).abs() < 1e-15);
        }
    }
}

#[test]
fn block_sizes_give_the_same_solution() {
    let (a, b) = problem();
    let reference = lstsq(&a, &b).unwrap();
    for block in [1, 2, 7, 13, 59, 60, 61, 1000] {
        let mut ls = LeastSquares::with_block_rows(4, block);
        // Mix row pushes and column pushes.
        for (row, &y) in a.iter().zip(&b).take(11) {
            ls.push_row(row, y);
        }
        let cols: Vec<Vec<f64>> = (0..4)
            .map(|j| a[11..].iter().map(|r| r[j]).collect())
            .collect();
        let col_refs: Vec<&[f64]> = cols.iter().map(|c| c.as_slice()).collect();
        ls.push_columns(&col_refs, &b[11..]);
        assert_eq!(ls.rows(), 60);
        let s = ls.finish().unwrap();
        for j in 0..4 {
            assert!(
                rel(s.theta[j], reference.theta[j]) < 1e-12,
                "block {block}: theta[{j}] {} vs {}",
                s.theta[j],
                reference.theta[j]
            );
            assert!(rel(s.std[j], reference.std[j]) < 1e-12);
        }
        assert!(rel(s.sse, reference.sse) < 1e-12);
    }
}

#[test]
fn dependent_column_is_named() {
    let (mut a, b) = problem();
    for row in &mut a {
        row[2] = 2.0 * row[0] - 0.5 * row[1];
    }
    match lstsq(&a, &b) {
        Err(LinalgError::RankDeficient { column, condition }) => {
            assert_eq!(column, 2);
            assert!(condition > 1e12, "condition {condition}");
        }
        other => panic!("expected rank deficiency, got {other:?}"),
    }
}

#[test]
fn zero_column_is_named_even_if_later_blocks_are_fine() {
    let (mut a, b) = problem();
    for row in &mut a {
        row[3] = 0.0;
    }
    let err = lstsq(&a, &b).unwrap_err();
    assert_eq!(
        err,
        LinalgError::RankDeficient {
            column: 3,
            condition: f64::INFINITY
        }
    );
    // A column that is zero only in the first block is no rank deficiency.
    let (mut a, b) = problem();
    for row in a.iter_mut().take(20) {
        row[1] = 0.0;
    }
    let mut ls = LeastSquares::with_block_rows(4, 8);
    for (row, &y) in a.iter().zip(&b) {
        ls.push_row(row, y);
    }
    let s = ls.finish().unwrap();
    let mut ls = LeastSquares::with_block_rows(4, 1000);
    for (row, &y) in a.iter().zip(&b) {
        ls.push_row(row, y);
    }
    let t = ls.finish().unwrap();
    for j in 0..4 {
        assert!(rel(s.theta[j], t.theta[j]) < 1e-12);
    }
}

#[test]
fn too_few_rows_and_non_finite_values_are_refused() {
    let (a, b) = problem();
    assert_eq!(
        lstsq(&a[..4], &b[..4]).unwrap_err(),
        LinalgError::TooFewRows { rows: 4, params: 4 }
    );
    let mut b2 = b.clone();
    b2[30] = f64::NAN;
    assert_eq!(lstsq(&a, &b2).unwrap_err(), LinalgError::NonFinite);
}

#[test]
fn exact_fit_has_zero_residual() {
    let (a, _) = problem();
    let truth = [1.5, -2.0, 0.25, 3.0];
    let b: Vec<f64> = a
        .iter()
        .map(|r| r.iter().zip(&truth).map(|(x, t)| x * t).sum())
        .collect();
    let s = lstsq(&a, &b).unwrap();
    for j in 0..4 {
        assert!((s.theta[j] - truth[j]).abs() < 1e-13);
    }
    assert!(s.sse < 1e-24);
}
