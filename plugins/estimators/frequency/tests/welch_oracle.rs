#![allow(clippy::unwrap_used)]
//! Test (a): single-window Welch spectra and coherence equal scipy's to 1e-9.
//!
//! Reference numbers: the record below written by the ignored test `write_oracle_csv`
//! (`ORACLE_CSV=/tmp/freq_welch.csv cargo test -p sysid-frequency --test welch_oracle --
//! --ignored`), then
//! `/root/.cache/sysid-oracles/bin/python /work/shared/tools/oracle.py /tmp/freq_welch.csv
//! --method spectral --nperseg 256` (scipy.signal.welch/csd/coherence, window 'hann',
//! noverlap 128, detrend 'constant', fs = 100 Hz), values at the listed bins of
//! `scipy_welch.f_hz`, `Puu`, `Pyy`, `Puy_re`, `Puy_im`, `coherence`.

use sysid_core::signal::Rng;
use sysid_frequency::spectra::{Segmenting, welch};

const TS: f64 = 0.01;
const N: usize = 4096;

fn oracle_data() -> (Vec<f64>, Vec<f64>) {
    let mut rng = Rng::new(2024);
    let u = rng.white(N, 1.0);
    let e = rng.white(N, 0.3);
    let mut y = vec![0.0; N];
    for k in 2..N {
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.5 * u[k - 1] + 0.25 * u[k - 2] + e[k];
    }
    // An offset, so that the per-segment detrending matters.
    let y = y.iter().map(|v| v + 2.0).collect();
    (u, y)
}

#[test]
#[ignore = "writes the CSV the oracle numbers were computed from"]
fn write_oracle_csv() {
    let path = std::env::var("ORACLE_CSV").unwrap_or_else(|_| "/tmp/freq_welch.csv".into());
    let (u, y) = oracle_data();
    let mut s = String::from("t,u,y\n");
    for k in 0..N {
        s.push_str(&format!("{:?},{:?},{:?}\n", k as f64 * TS, u[k], y[k]));
    }
    std::fs::write(path, s).unwrap();
}

/// (bin, f_hz, Puu, Pyy, Puy_re, Puy_im, coherence) from the oracle run in the file docs.
const SCIPY: [(usize, f64, f64, f64, f64, f64, f64); 7] = [
    (
        0,
        0.0,
        0.0026432100348570816,
        0.0420477983584494,
        0.009725295608421955,
        0.0,
        0.851002207360671,
    ),
    (
        1,
        0.390625,
        0.014047556758636368,
        0.21751797190717392,
        0.04999559915468713,
        0.0004244756274553437,
        0.8180859211306086,
    ),
    (
        5,
        1.953125,
        0.01184902563181496,
        0.2740740841814266,
        0.048261409647522124,
        -0.01144837266212863,
        0.7575737272523546,
    ),
    (
        20,
        7.8125,
        0.02476976532008831,
        0.6830375964180392,
        -0.024084903905569135,
        -0.11929676321064087,
        0.8754701584968833,
    ),
    (
        64,
        25.0,
        0.02879202219174549,
        0.00511128027827744,
        -0.011009657570015974,
        0.002757840587980041,
        0.8753374547120805,
    ),
    (
        100,
        39.0625,
        0.021131487849971854,
        0.000614948084050851,
        -0.0027180062461691534,
        0.00129335857060824,
        0.6972294056922481,
    ),
    (
        128,
        50.0,
        0.007779758630276937,
        0.00011042623580150185,
        -0.0005574099162789924,
        0.0,
        0.36166875381016256,
    ),
];

fn close(got: f64, want: f64, what: &str) {
    let tol = 1e-9 * want.abs().max(1e-12);
    assert!((got - want).abs() <= tol, "{what}: {got} vs scipy {want}");
}

#[test]
fn welch_spectra_and_coherence_equal_scipy_to_1e_9() {
    let (u, y) = oracle_data();
    let s = welch(&u, &y, TS, &Segmenting::scipy_default(256)).unwrap();
    assert_eq!(s.segments, 31);
    assert_eq!(s.f_hz.len(), 129);
    for (k, f, puu, pyy, re, im, coh) in SCIPY {
        close(s.f_hz[k], f, &format!("f[{k}]"));
        close(s.gxx[k], puu, &format!("Puu[{k}]"));
        close(s.gyy[k], pyy, &format!("Pyy[{k}]"));
        close(s.gxy[k].re, re, &format!("Puy_re[{k}]"));
        // scipy's DC and Nyquist cross terms are exactly real; ours are rounding noise there.
        if im == 0.0 {
            assert!(s.gxy[k].im.abs() < 1e-12 * s.gxy[k].re.abs(), "Puy_im[{k}]");
        } else {
            close(s.gxy[k].im, im, &format!("Puy_im[{k}]"));
        }
        close(s.coherence[k], coh, &format!("coherence[{k}]"));
    }
}

#[test]
fn log_grid_spectra_at_the_bins_equal_scipy_to_1e_9() {
    use sysid_frequency::spectra::spectral_matrix;
    let (u, y) = oracle_data();
    let w: Vec<f64> = SCIPY
        .iter()
        .map(|r| 2.0 * std::f64::consts::PI * r.1)
        .collect();
    let m = spectral_matrix(&[&u, &y], TS, &Segmenting::scipy_default(256), &w).unwrap();
    for (q, (k, _, puu, pyy, re, im, coh)) in SCIPY.into_iter().enumerate() {
        close(m.at(q, 0, 0).re, puu, &format!("Puu[{k}]"));
        close(m.at(q, 1, 1).re, pyy, &format!("Pyy[{k}]"));
        close(m.at(q, 0, 1).re, re, &format!("Puy_re[{k}]"));
        if im != 0.0 {
            close(m.at(q, 0, 1).im, im, &format!("Puy_im[{k}]"));
        }
        let g = sysid_frequency::spectra::coherence_of(
            m.at(q, 0, 0).re,
            m.at(q, 1, 1).re,
            m.at(q, 0, 1),
        );
        assert!((g - coh).abs() < 1e-9 * coh, "coherence[{k}]: {g} vs {coh}");
    }
}
