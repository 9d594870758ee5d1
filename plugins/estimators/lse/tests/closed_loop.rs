//! The rate template on a simulated closed rate loop ([`sysid_core::signal::ClosedLoop`]): plant
//! `40 / (s + 4)` with a 30 ms delay at 200 Hz, a PID, doublets and a multisine on the rate
//! target, turbulence at the plant input and gyro noise.
#![allow(clippy::unwrap_used)]

mod common;

use common::fit;
use sysid_core::Dataset;
use sysid_core::signal::ClosedLoop;
use sysid_lse::FittedLse;

const GAIN: f64 = 40.0;
const POLE: f64 = 4.0;
const DELAY: f64 = 0.03;
/// The flight of the instrument test: 480 s, where seeds 1-3 scatter by 2 % in the gain (on
/// 240 s by 4-13 %).
const SEED: u64 = 1;
const SECONDS: f64 = 480.0;

/// The loop's command and measured rate, with the rate target as the reference.
fn flight(seed: u64, seconds: f64) -> (Dataset, f64) {
    let mut cl = ClosedLoop::rate_loop(seed);
    cl.n = (seconds / cl.ts).round() as usize;
    assert_eq!((cl.gain, cl.pole, cl.delay), (GAIN, POLE, DELAY));
    let run = cl.run();
    let data = Dataset::new(
        cl.ts,
        vec![run.input],
        run.output,
        vec!["u".into()],
        "p".into(),
    )
    .unwrap()
    .with_reference("r", run.reference)
    .unwrap();
    (data, cl.ts)
}

fn show(what: &str, f: &FittedLse) {
    let v = |n: &str| (f.value(n).unwrap(), f.std(n).unwrap_or(f64::NAN));
    let ((a, sa), (b, sb), (tau, st)) = (v("a"), v("b"), v("tau"));
    eprintln!("{what}: a = {a:.3} +- {sa:.3}, b = {b:.3} +- {sb:.3}, tau = {tau:.4} +- {st:.4}");
}

#[test]
fn closed_loop_least_squares_is_biased_and_says_so() {
    // The command answers the turbulence the rate feels: least squares of the command finds
    // a near-integrator with a fifth of the gain and three times the delay (observed over
    // seeds 1-3: a = -0.14..-0.21, b = 7.0..8.6, tau = 0.085..0.091 s).
    let (data, _) = flight(1, 60.0);
    let f = fit(&["model=rate", "instrument=none"], &data);
    show("least squares, 60 s", &f);
    assert!(f.value("a").unwrap() < 0.25 * POLE);
    assert!(f.value("b").unwrap() < 0.3 * GAIN);
    assert!(f.value("tau").unwrap() > 2.0 * DELAY);
    assert!(f.delay_search.as_ref().unwrap().reference.is_none());
    assert!(
        f.findings.iter().any(|r| r.code == "unstable_model"),
        "{:?}",
        f.findings
    );
}

#[test]
fn the_reference_as_instrument_removes_the_feedback_bias() {
    // Two-stage least squares with the filtered rate target as instruments: consistent, with
    // the turbulence as its variance (without turbulence it recovers the plant to 0.1 %).
    // Observed over seeds 1-3 on 480 s: a within 7.5-19 %, b within 1.3-2.3 %, tau within
    // -0.04..1.2 samples; on 60 s the same fits scatter by 35 % in b and 2.5 samples in tau.
    let (data, ts) = flight(SEED, SECONDS);
    let f = fit(&["model=rate"], &data);
    show("two-stage least squares, 480 s", &f);
    let search = f.delay_search.as_ref().unwrap();
    assert_eq!(search.reference.as_deref(), Some("r"));
    assert_eq!(search.instrument_lags, vec![0.0, 0.05, 0.1]);
    let (a, b, tau) = (
        f.value("a").unwrap(),
        f.value("b").unwrap(),
        f.value("tau").unwrap(),
    );
    assert!((a - POLE).abs() < 0.25 * POLE, "a = {a}");
    assert!((b - GAIN).abs() < 0.05 * GAIN, "b = {b}");
    assert!((tau - DELAY).abs() < 2.0 * ts, "tau = {tau}");
    assert!(f.findings.is_empty(), "{:?}", f.findings);
    // The standard errors of b and tau cover the truth (observed 1.1 and 0.6 of them); a's,
    // 0.10 against an error of 0.30, shows how optimistic white-residual standard errors are
    // on filtered, coloured equation errors (a lower bound, as the crate docs say).
    for (name, truth) in [("b", GAIN), ("tau", DELAY)] {
        let (v, s) = (f.value(name).unwrap(), f.std(name).unwrap());
        assert!((v - truth).abs() < 3.0 * s, "{name} = {v} +- {s}");
    }
}

#[test]
fn two_stage_solve_matches_statsmodels_iv2sls() {
    // Reference: the loop of `flight(1, 60.0)` written by `dump_loop_for_the_oracle` below,
    // then
    //   ~/.cache/sysid-oracles/bin/python plugins/estimators/lse/tests/rate_oracle.py \
    //       /tmp/lse_closed_loop.csv --iv --lam 20 --delay-max 0.03 \
    //       --taus 0,0.005,0.01,0.015,0.02,0.025,0.03
    // (the same filtered regressors and instruments from scipy lsim, statsmodels IV2SLS for the
    // estimates and standard errors, numpy QR for the projected residual; rows 107..).
    const COST: [f64; 7] = [
        0.4199261878473022,
        0.33320730942026483,
        0.25977694430668613,
        0.20017330060027766,
        0.15356544308402878,
        0.11800785833396467,
        0.09126969271838845,
    ];
    const HELD: [(&str, f64, f64); 3] = [
        ("a", 2.849456550667378, 0.16152154838306618),
        ("b", 32.89841690031674, 1.1162402612230404),
        ("c", 0.8591950214055303, 0.07873350594273992),
    ];
    let (data, _) = flight(1, 60.0);
    let f = fit(&["model=rate", "delay_max=0.03"], &data);
    let search = f.delay_search.as_ref().unwrap();
    assert_eq!(search.instrument_lags, vec![0.0, 0.015, 0.03]);
    assert_eq!(f.rows, 11893);
    for (got, want) in search.cost.iter().zip(COST) {
        assert!(
            (got - want).abs() < 1e-9 * want,
            "cost {got} vs oracle {want}"
        );
    }
    let held = fit(&["model=rate", "delay_min=0.03", "delay_max=0.03"], &data);
    for (name, want, want_std) in HELD {
        let (got, std) = (held.value(name).unwrap(), held.std(name).unwrap());
        assert!(
            (got - want).abs() < 1e-9 * want.abs(),
            "{name}: {got} vs {want}"
        );
        assert!(
            (std - want_std).abs() < 1e-6 * want_std,
            "std {name}: {std} vs {want_std}"
        );
    }
}

#[test]
#[ignore = "writes the CSV the oracle constants above were computed from"]
fn dump_loop_for_the_oracle() {
    let (data, _) = flight(1, 60.0);
    let r = data.reference.as_ref().unwrap();
    let mut s = String::from("t,u,r,y\n");
    for (k, ((u, r), y)) in data.inputs[0].iter().zip(r).zip(&data.output).enumerate() {
        s.push_str(&format!(
            "{:.17e},{u:.17e},{r:.17e},{y:.17e}\n",
            data.time(k)
        ));
    }
    std::fs::write("/tmp/lse_closed_loop.csv", s).unwrap();
}
