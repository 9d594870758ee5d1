//! Deterministic simulated data shared by the integration tests.
#![allow(dead_code, clippy::unwrap_used)]
// 0.6931 is the published a2 of the altitude model, not ln 2.
#![allow(clippy::approx_constant)]

use sysid_core::Dataset;
use sysid_core::signal::Rng;

/// Paper 003 Table 1 sample time (s).
pub const TS: f64 = 0.065;
/// Samples of every simulated record.
pub const N: usize = 2000;

/// A published ARMAX model (METHODS.md 4, Table 1), nk = 3, one B coefficient at lag 3.
#[derive(Debug, Clone, Copy)]
pub struct Table1 {
    pub a1: f64,
    pub a2: f64,
    pub b3: f64,
    pub c1: f64,
}

pub const ALTITUDE: Table1 = Table1 {
    a1: -1.696,
    a2: 0.6931,
    b3: 0.012,
    c1: -0.01045,
};
pub const ROLL: Table1 = Table1 {
    a1: -1.471,
    a2: 0.5828,
    b3: 0.03727,
    c1: 0.1092,
};
pub const PITCH: Table1 = Table1 {
    a1: -1.562,
    a2: 0.6735,
    b3: 0.03811,
    c1: 0.04269,
};

/// `A(q) y = B(q) u + C(q) e` from zero initial conditions; `a = [1, a1..]`, `b[lag]`,
/// `c = [1, c1..]`.
pub fn simulate(a: &[f64], b: &[Vec<f64>], c: &[f64], u: &[Vec<f64>], e: &[f64]) -> Vec<f64> {
    let n = e.len();
    let mut y = vec![0.0; n];
    for k in 0..n {
        let mut v = e[k];
        for (i, ci) in c.iter().enumerate().skip(1) {
            if k >= i {
                v += ci * e[k - i];
            }
        }
        for (i, ai) in a.iter().enumerate().skip(1) {
            if k >= i {
                v -= ai * y[k - i];
            }
        }
        for (bj, uj) in b.iter().zip(u) {
            for (l, bl) in bj.iter().enumerate() {
                if k >= l {
                    v += bl * uj[k - l];
                }
            }
        }
        y[k] = v;
    }
    y
}

/// A Table 1 model driven by white PRBS +-1, white noise std 0.01 through C/A, N = 2000.
pub fn table1_data(m: Table1, seed: u64) -> Dataset {
    let mut rng = Rng::new(seed);
    let u = rng.prbs(N, 1.0, 1);
    let e = rng.white(N, 0.01);
    let y = simulate(
        &[1.0, m.a1, m.a2],
        &[vec![0.0, 0.0, 0.0, m.b3]],
        &[1.0, m.c1],
        std::slice::from_ref(&u),
        &e,
    );
    Dataset::new(TS, vec![u], y, vec!["u".into()], "y".into()).unwrap()
}

/// Writes `t,u,y` for `oracle.py`.
pub fn write_csv(path: &str, d: &Dataset) {
    let mut s = String::from("t,u,y\n");
    for k in 0..d.len() {
        s.push_str(&format!(
            "{:.17e},{:.17e},{:.17e}\n",
            d.time(k),
            d.inputs[0][k],
            d.output[k]
        ));
    }
    std::fs::write(path, s).unwrap();
}

/// Relative error.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// The hidden output-error model of the `oe` tests: `F = 1 - 1.5 q^-1 + 0.7 q^-2`,
/// `B = 0.5 q^-1 + 0.3 q^-2` (nb 2, nf 2, nk 1).
pub const OE_F: [f64; 3] = [1.0, -1.5, 0.7];
/// See [`OE_F`].
pub const OE_B: [f64; 3] = [0.0, 0.5, 0.3];

/// `y = B/F u + v`: u a PRBS +-1 held 3 samples, v white noise (std 0.3) through
/// `1 / (1 - 0.9 q^-1)` (coloured, so ARX is biased); 0.1 s samples, N = 2000.
pub fn oe_data(seed: u64) -> Dataset {
    let mut rng = Rng::new(seed);
    let u = rng.prbs(N, 1.0, 3);
    let w = rng.white(N, 0.3);
    let x = simulate(
        &OE_F,
        &[OE_B.to_vec()],
        &[1.0],
        std::slice::from_ref(&u),
        &vec![0.0; N],
    );
    let mut v = vec![0.0; N];
    for k in 0..N {
        v[k] = w[k] + if k > 0 { 0.9 * v[k - 1] } else { 0.0 };
    }
    let y: Vec<f64> = x.iter().zip(&v).map(|(a, b)| a + b).collect();
    Dataset::new(0.1, vec![u], y, vec!["u".into()], "y".into()).unwrap()
}
