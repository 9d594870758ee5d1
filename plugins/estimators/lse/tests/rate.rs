//! The rate template `p' = -a p + b u(t - tau) + c` recovered from simulated flights.
#![allow(clippy::unwrap_used)]

mod common;

use common::{fit, held_random, rate_flight, rel, simulate_rate, write_csv};
use sysid_core::signal::Rng;
use sysid_core::{Dataset, Estimator, FitContext, FitReport, Model, RawParams};
use sysid_lse::{FittedLse, LseEstimator};

const TS: f64 = 0.02; // 50 Hz, as log171 logs IMU and RCOU
const N: usize = 3000; // 60 s
const A: f64 = 5.0; // 1/s: time constant 0.2 s
const B: f64 = 0.4; // rad/s^2 per command unit
const C: f64 = -2.0; // rad/s^2
const TAU: f64 = 0.044; // s: 2.2 samples
const NOISE: f64 = 0.1; // rad/s gyro noise

/// The rate template through the estimator interface, as the CLI and the server run it.
fn fitted_rate(data: &Dataset) -> sysid_core::FittedModel {
    LseEstimator
        .fit(
            data,
            &RawParams::new().with("model", "rate"),
            &FitContext::default(),
        )
        .unwrap()
}

fn codes(f: &FittedLse) -> Vec<&str> {
    f.findings.iter().map(|r| r.code.as_str()).collect()
}

#[test]
fn rate_template_recovers_a_b_c_within_three_percent_and_the_delay_within_a_tenth_of_a_sample() {
    // Observed over seeds 1-8 (lambda = 20): a, b, c within 0.03-2.2 %, of which 0.6 % is the
    // first-order hold of the rate between samples (the noise-free test below), tau within
    // 0.003-0.075 samples of the truth.
    for seed in 1..=4 {
        let data = rate_flight(seed, N, TS, A, &[B], C, TAU, NOISE);
        let f = fit(&["model=rate"], &data);
        let v = |n: &str| f.value(n).unwrap();
        eprintln!(
            "seed {seed}: a = {:.4} +- {:.4}, b = {:.5} +- {:.5}, c = {:.4} +- {:.4}, tau = {:.5} \
             +- {:.5} s ({:+.3} samples)",
            v("a"),
            f.std("a").unwrap(),
            v("b"),
            f.std("b").unwrap(),
            v("c"),
            f.std("c").unwrap(),
            v("tau"),
            f.std("tau").unwrap(),
            (v("tau") - TAU) / TS
        );
        assert!(rel(v("a"), A) < 0.03, "a = {}", v("a"));
        assert!(rel(v("b"), B) < 0.03, "b = {}", v("b"));
        assert!(rel(v("c"), C) < 0.03, "c = {}", v("c"));
        assert!((v("tau") - TAU).abs() < 0.1 * TS, "tau = {}", v("tau"));
        assert!(f.findings.is_empty(), "{:?}", f.findings);
        assert!(f.warnings.is_empty(), "{:?}", f.warnings);
    }
}

#[test]
fn noise_free_rate_data_leave_only_the_first_order_hold_error() {
    let data = rate_flight(1, N, TS, A, &[B], C, TAU, 0.0);
    let f = fit(&["model=rate"], &data);
    let v = |n: &str| f.value(n).unwrap();
    eprintln!(
        "noise-free: a = {:.5}, b = {:.6}, c = {:.5}, tau = {:.6}",
        v("a"),
        v("b"),
        v("c"),
        v("tau")
    );
    // The rate is taken linear between samples; between the delayed command's switches it is
    // an exponential with a kink. Observed 0.6 % on a, b, c and 0.013 samples on tau at
    // lambda = 20 (0.2 % and 0.009 samples at lambda = 5).
    assert!(rel(v("a"), A) < 0.01, "a = {}", v("a"));
    assert!(rel(v("b"), B) < 0.01, "b = {}", v("b"));
    assert!(rel(v("c"), C) < 0.01, "c = {}", v("c"));
    assert!((v("tau") - TAU).abs() < 0.03 * TS, "tau = {}", v("tau"));
    let slow = fit(&["model=rate", "lambda=5"], &data);
    assert!(rel(slow.value("a").unwrap(), A) < 0.005);
}

#[test]
fn rate_fit_matches_the_python_oracle_at_grid_and_fractional_delays() {
    // Reference: the flight of `rate_flight(1, 3000, 0.02, 5, [0.4], -2, 0.044, 0.1)` written to
    // CSV by the ignored test `dump_flight_for_the_oracle` below, then
    //   ~/.cache/sysid-oracles/bin/python plugins/estimators/lse/tests/rate_oracle.py \
    //       /tmp/lse_rate_flight.csv --lam 20                      (grid costs, rows 31..)
    //   ~/.cache/sysid-oracles/bin/python plugins/estimators/lse/tests/rate_oracle.py \
    //       /tmp/lse_rate_flight.csv --lam 20 --delay-min 0.044 --delay-max 0.044 --taus 0.044
    // (scipy lsim of lambda^2 s^k/(s + lambda)^2, the rate linear between samples, the command
    // held and delayed on a ten times finer grid where 0.044 s is whole samples; numpy lstsq).
    const GRID_COST: [f64; 6] = [
        2.5345064592510576,
        1.0559854449989385,
        0.31518054981360977,
        0.7341648615317031,
        2.6219210935321486,
        5.990982332826542,
    ];
    const HELD: [(&str, f64, f64); 3] = [
        ("a", 4.989001681468432, 0.020860919431156266),
        ("b", 0.3982848364987468, 0.0010994996501322287),
        ("c", -1.9925109413946842, 0.011434735031393355),
    ];
    const HELD_MSE: f64 = 0.2938356178883965;
    let data = rate_flight(1, N, TS, A, &[B], C, TAU, NOISE);
    let f = fit(&["model=rate"], &data);
    let search = f.delay_search.as_ref().unwrap();
    assert_eq!(search.grid.len(), 6);
    assert_eq!(f.rows, 2969);
    for (got, want) in search.cost.iter().zip(GRID_COST) {
        assert!(rel(*got, want) < 1e-9, "cost {got} vs oracle {want}");
    }
    let held = fit(&["model=rate", "delay_min=0.044", "delay_max=0.044"], &data);
    assert_eq!(held.rows, 2972);
    for (name, want, want_std) in HELD {
        let (got, std) = (held.value(name).unwrap(), held.std(name).unwrap());
        assert!(rel(got, want) < 1e-9, "{name}: {got} vs oracle {want}");
        assert!(rel(std, want_std) < 1e-6, "std {name}: {std} vs {want_std}");
    }
    let hs = held.delay_search.as_ref().unwrap();
    assert!(hs.held);
    assert!(rel(hs.cost_at_estimate, HELD_MSE) < 1e-9);
    assert_eq!(held.value("tau"), Some(0.044));
    assert_eq!(held.std("tau"), None);
}

#[test]
fn two_inputs_get_their_own_gains_and_share_one_delay() {
    let data = rate_flight(3, N, TS, A, &[B, 0.15], C, TAU, NOISE);
    let f = fit(&["model=rate"], &data);
    for (name, want) in [("a", A), ("b[u1]", B), ("b[u2]", 0.15), ("c", C)] {
        let got = f.value(name).unwrap();
        eprintln!("{name} = {got:.5} +- {:.5} ({want})", f.std(name).unwrap());
        assert!(rel(got, want) < 0.03, "{name} = {got}, want {want}");
    }
    let tau = f.value("tau").unwrap();
    assert!((tau - TAU).abs() < 0.1 * TS, "tau = {tau}");
    assert_eq!(
        f.dynamics.num,
        vec![
            vec![f.value("b[u1]").unwrap()],
            vec![f.value("b[u2]").unwrap()]
        ]
    );
    let fitted = fitted_rate(&data);
    let Model::Physical(ph) = &fitted.model else {
        panic!("expected a physical model, got {:?}", fitted.model);
    };
    assert_eq!(ph.equation, "p' = -a p + sum_i b[u_i] u_i(t - tau) + c");
    let names: Vec<&str> = fitted.parameters.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["a", "b[u1]", "b[u2]", "c", "tau"]);
}

#[test]
fn fitted_rate_model_is_a_physical_template_with_the_delay_in_its_dynamics() {
    let data = rate_flight(1, N, TS, A, &[B], C, TAU, NOISE);
    let fitted = fitted_rate(&data);
    let Model::Physical(ph) = &fitted.model else {
        panic!("expected a physical model, got {:?}", fitted.model);
    };
    assert_eq!(ph.template, "rate");
    assert_eq!(ph.equation, "p' = -a p + b u(t - tau) + c");
    let keys: Vec<&str> = ph.values.keys().map(String::as_str).collect();
    assert_eq!(keys, ["a", "b", "c", "tau"]);
    assert_eq!(ph.dynamics.den, vec![1.0, ph.values["a"]]);
    assert_eq!(ph.dynamics.num, vec![vec![ph.values["b"]]]);
    assert_eq!(ph.dynamics.delay, ph.values["tau"]);
    assert_eq!(ph.forcing, ph.values["c"]);
    assert!(fitted.parameters.iter().all(|p| p.std.is_some()));
    let search = &fitted.diagnostics.extra["delay_search"];
    assert_eq!(search["cost"].as_array().unwrap().len(), 6);
    assert_eq!(search["grid_s"].as_array().unwrap().len(), 6);
    assert!(search["at_bound"].is_null());
    let poles = &fitted.diagnostics.poles;
    assert_eq!(poles.len(), 1);
    assert!(rel(-poles[0].re, A) < 0.03, "{poles:?}");
    assert!(!fitted.diagnostics.unstable);
    let report = FitReport::assemble(fitted, &data, None).unwrap();
    let m = &report.metrics.estimation;
    eprintln!(
        "rate report: fit = {:.2} %, fit_sim = {:?}",
        m.fit_percent, m.fit_percent_sim
    );
    // The best any model can do is leave the gyro noise: fit = 100 (1 - |noise| / |y - mean|).
    let mean = data.output.iter().sum::<f64>() / N as f64;
    let spread = data
        .output
        .iter()
        .map(|y| (y - mean).powi(2))
        .sum::<f64>()
        .sqrt();
    let floor = 100.0 * (1.0 - NOISE * (N as f64).sqrt() / spread);
    eprintln!("noise floor of the fit: {floor:.2} %");
    // Observed 85.57 % against a floor of 85.72 %.
    assert!(m.fit_percent_sim.unwrap() > floor - 1.0, "{m:?}");
}

#[test]
fn unstable_rate_dynamics_are_a_finding_with_the_time_constant() {
    // p' = 0.5 p + ...: a divergence with time constant 2 s, over 10 s.
    let data = rate_flight(2, 500, TS, -0.5, &[B], C, TAU, 0.01);
    let f = fit(&["model=rate"], &data);
    let a = f.value("a").unwrap();
    eprintln!("a = {a:.4}, findings {:?}", f.findings);
    assert!(rel(a, -0.5) < 0.05, "a = {a}");
    assert_eq!(codes(&f), ["unstable_model"]);
    let msg = &f.findings[0].message;
    assert!(
        msg.contains("a = -0.5") && msg.contains("exp(t / 2.0"),
        "{msg}"
    );
    let fitted = fitted_rate(&data);
    assert!(fitted.diagnostics.unstable);
}

#[test]
fn negative_input_gain_is_a_finding_naming_the_input() {
    let data = rate_flight(4, N, TS, A, &[B, -0.2], C, TAU, NOISE);
    let f = fit(&["model=rate"], &data);
    assert_eq!(codes(&f), ["negative_gain"]);
    assert!(
        f.findings[0].message.starts_with("b[u2] = "),
        "{}",
        f.findings[0].message
    );
}

#[test]
fn delay_at_the_end_of_the_search_is_warned_with_what_to_do() {
    let data = rate_flight(5, N, TS, A, &[B], C, 0.08, NOISE);
    let f = fit(&["model=rate", "delay_max=0.05"], &data);
    let search = f.delay_search.as_ref().unwrap();
    assert_eq!(search.at_bound, Some("delay_max"));
    assert!((f.value("tau").unwrap() - 0.05).abs() < 1e-3);
    assert!(
        f.warnings.iter().any(|w| w.contains("raise delay_max")),
        "{:?}",
        f.warnings
    );
    // With room, the delay is found.
    let wide = fit(&["model=rate", "delay_max=0.2"], &data);
    assert!((wide.value("tau").unwrap() - 0.08).abs() < 0.1 * TS);
}

#[test]
fn long_delay_ranges_are_searched_on_at_most_201_delays() {
    // 400 Hz, delays up to 1 s: 400 sample times, so the grid steps 5 ms; the refinement
    // between grid points still finds the delay.
    let ts = 0.0025;
    let data = rate_flight(6, 16_000, ts, A, &[B], C, 0.3137, NOISE);
    let f = fit(&["model=rate", "delay_max=1"], &data);
    let search = f.delay_search.as_ref().unwrap();
    assert_eq!(search.grid.len(), 201);
    assert!((search.step - 0.005).abs() < 1e-12);
    let tau = f.value("tau").unwrap();
    eprintln!("tau = {tau:.5} after {} solves", search.evaluations);
    assert!((tau - 0.3137).abs() < 0.2 * ts, "tau = {tau}");
}

#[test]
fn rate_on_two_flights_restarts_the_filters_and_beats_naive_concatenation() {
    // The second flight starts mid-manoeuvre at 4 rad/s: glued to the first, the jump is a
    // torque impulse that never happened and the first flight's commands leak through the
    // delay into the second.
    let first = rate_flight(7, 1500, TS, A, &[B], C, TAU, NOISE);
    let mut rng = Rng::new(8);
    let u = held_random(&mut rng, 1500, 5.0, 30.0, 3);
    let p = simulate_rate(A, &[B], C, TAU, std::slice::from_ref(&u), TS, 4.0);
    let y: Vec<f64> = p.iter().map(|v| v + NOISE * rng.normal()).collect();
    let mut second = Dataset::new(TS, vec![u], y, vec!["u".into()], "p".into()).unwrap();
    second.start = 100.0;
    let split = Dataset::concat(&[first.clone(), second.clone()]).unwrap();
    let glued = Dataset::new(
        TS,
        split.inputs.clone(),
        split.output.clone(),
        vec!["u".into()],
        "p".into(),
    )
    .unwrap();
    let worst = |f: &FittedLse| {
        [("a", A), ("b", B), ("c", C)]
            .iter()
            .map(|(n, v)| rel(f.value(n).unwrap(), *v))
            .fold(0.0, f64::max)
    };
    let s = fit(&["model=rate"], &split);
    let g = fit(&["model=rate"], &glued);
    let alone = worst(&fit(&["model=rate"], &first)).max(worst(&fit(&["model=rate"], &second)));
    eprintln!(
        "two flights: split {:.2e}, each alone at most {alone:.2e}, glued {:.2e}",
        worst(&s),
        worst(&g)
    );
    assert!(worst(&s) <= 1.5 * alone.max(0.005), "split {}", worst(&s));
    assert!(worst(&g) > 2.0 * worst(&s), "glued {}", worst(&g));
    // Each segment loses its own filter transient and delay history.
    assert_eq!(s.rows, 2 * (1500 - s.transient_samples));
    assert_eq!(s.transient_samples, 25 + 6);
}

#[test]
#[ignore = "writes the CSV the oracle constants above were computed from"]
fn dump_flight_for_the_oracle() {
    let data = rate_flight(1, N, TS, A, &[B], C, TAU, NOISE);
    write_csv(&data, "/tmp/lse_rate_flight.csv");
}
