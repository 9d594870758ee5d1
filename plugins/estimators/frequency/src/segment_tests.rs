//! Records in several segments (separate flights, or one log split at gaps).
#![allow(clippy::unwrap_used)]

use sysid_core::signal::Rng;
use sysid_core::{Dataset, FitContext, TransferFunction};

use crate::spectra::{SegmentDetrend, Segmenting, spectral_matrix, spectral_matrix_in};
use crate::{Freq, FreqParams};

const TS: f64 = 0.025;
const WN: f64 = 12.0;
const ZETA: f64 = 0.35;

/// 60 s of a PRBS through `1.5 wn^2 / (s^2 + 2 zeta wn s + wn^2)` (exact for the held
/// input), plus `offset` on the output (another operating point).
fn flight(seed: u64, offset: f64) -> Dataset {
    let n = 2400;
    let u = Rng::new(seed).prbs(n, 1.0, 2);
    let tf = TransferFunction {
        num: vec![vec![1.5 * WN * WN]],
        den: vec![1.0, 2.0 * ZETA * WN, WN * WN],
        delay: 0.0,
    };
    let inputs = vec![u];
    let y = sysid_core::sim::simulate_continuous(&tf, 0.0, &inputs, &vec![0.0; n], TS).unwrap();
    let y = y.iter().map(|v| v + offset).collect();
    Dataset::new(TS, inputs, y, vec!["u".into()], "y".into()).unwrap()
}

fn view(s: &[Vec<f64>]) -> Vec<&[f64]> {
    s.iter().map(Vec::as_slice).collect()
}

#[test]
fn window_starts_stay_inside_their_segment() {
    let seg = Segmenting {
        window_len: 100,
        overlap: 50,
        detrend: SegmentDetrend::Constant,
    };
    // 0..260 holds windows at 0, 50, 100, 150; 260..300 none; 300..520 at 300..400.
    let starts = seg.window_starts(&[0..260, 260..300, 300..520]).unwrap();
    assert_eq!(starts, vec![0, 50, 100, 150, 300, 350, 400]);
    let err = seg
        .window_starts(&[0..60, 60..120])
        .unwrap_err()
        .to_string();
    assert!(err.contains("longer than every segment"), "{err}");
    assert_eq!(
        seg.window_starts(std::slice::from_ref(&(0..260))).unwrap(),
        vec![0, 50, 100, 150]
    );
}

#[test]
fn spectra_over_two_segments_average_the_windows_of_each() {
    let a = flight(1, 0.0);
    let b = flight(2, 40.0);
    let joined = Dataset::concat(&[a.clone(), b.clone()]).unwrap();
    let seg = Segmenting::scipy_default(400);
    let w = [1.0, 5.0, 12.0, 30.0];
    let sig = |d: &Dataset| -> Vec<Vec<f64>> { vec![d.inputs[0].clone(), d.output.clone()] };
    let (sa, sb, sj) = (sig(&a), sig(&b), sig(&joined));
    let ma = spectral_matrix(&view(&sa), TS, &seg, &w).unwrap();
    let mb = spectral_matrix(&view(&sb), TS, &seg, &w).unwrap();
    let ranges: Vec<_> = joined.segments().iter().map(|s| s.rows()).collect();
    let mj = spectral_matrix_in(&view(&sj), TS, &seg, &w, &ranges).unwrap();
    assert_eq!(mj.segments, ma.segments + mb.segments);
    let (na, nb) = (ma.segments as f64, mb.segments as f64);
    for (k, _) in w.iter().enumerate() {
        for (i, j) in [(0, 0), (0, 1), (1, 1)] {
            let want = (ma.at(k, i, j) * na + mb.at(k, i, j) * nb) / (na + nb);
            let got = mj.at(k, i, j);
            assert!(
                (got - want).norm() <= 1e-9 * want.norm(),
                "w {} ({i},{j}): {got} vs {want}",
                w[k]
            );
        }
    }
    // Across the junction a window would see the 40-unit step: the glued record's output
    // spectrum at 1 rad/s is dominated by it.
    let glued = spectral_matrix(&view(&sj), TS, &seg, &w).unwrap();
    assert!(glued.at(0, 1, 1).re > 10.0 * mj.at(0, 1, 1).re);
}

#[test]
fn freq_on_two_flights_matches_each_flight_alone_and_beats_naive_concatenation() {
    let a = flight(1, 0.0);
    let b = flight(2, 40.0);
    let split = Dataset::concat(&[a.clone(), b]).unwrap();
    let naive = Dataset::new(
        TS,
        split.inputs.clone(),
        split.output.clone(),
        vec!["u".into()],
        "y".into(),
    )
    .unwrap();
    let params = FreqParams {
        num: 0,
        den: 2,
        delay_min: 0.0,
        delay_max: 0.1,
        w_min: Some(1.0),
        w_max: Some(40.0),
        ..FreqParams::default()
    };
    let freq = Freq::new(params.check().unwrap());
    let error = |d: &Dataset| -> f64 {
        let fit = freq.fit(d, &FitContext::default()).unwrap();
        let Some(p) = fit.poles.iter().find(|p| p.im > 0.0) else {
            return f64::INFINITY;
        };
        let (wn, zeta) = (p.wn.unwrap(), p.zeta.unwrap());
        ((wn - WN) / WN).abs().max(((zeta - ZETA) / ZETA).abs())
    };
    let (got, alone, bad) = (error(&split), error(&a), error(&naive));
    eprintln!(
        "freq two flights: worst of wn, zeta {got:.2e}; first alone {alone:.2e}; glued {bad:.2e}"
    );
    // 1.0 % against 0.8 % for the first flight alone (the delay absorbs the hold's half
    // sample).
    assert!(
        got < 0.02 && got <= 1.5 * alone,
        "split {got:.2e}, alone {alone:.2e}"
    );
    // Glued, the windows across the 40-unit step swamp the spectra: with these seeds the fit
    // finds no oscillatory pole at all (an infinite error here).
    assert!(bad > 3.0 * got, "glued {bad:.2e} vs split {got:.2e}");
}
