//! Zero-order-hold conversion: exact closed forms, scipy's numbers, round trips and refusals.
//! No external tool runs here: the reference numbers are constants.
#![allow(clippy::unwrap_used)]

use sysid_core::{Model, Polynomial, TransferFunction};
use sysid_export::response::evaluate;
use sysid_export::{Domain, ExportError, c2d, convert, d2c};

fn tf(num: &[f64], den: &[f64], delay: f64) -> TransferFunction {
    TransferFunction {
        num: vec![num.to_vec()],
        den: den.to_vec(),
        delay,
    }
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol * scale)
}

/// Step response of a polynomial model from rest (`u = 1` for k >= 0).
fn step(p: &Polynomial, n: usize) -> Vec<f64> {
    let mut y = vec![0.0; n];
    for k in 0..n {
        let mut v = 0.0;
        for (l, bl) in p.b[0].iter().enumerate() {
            if k >= l {
                v += bl;
            }
        }
        for (i, ai) in p.a.iter().enumerate().skip(1) {
            if k >= i {
                v -= ai * y[k - i];
            }
        }
        y[k] = v;
    }
    y
}

#[test]
fn c2d_of_a_first_order_lag_is_the_textbook_zoh_result() {
    let d = c2d(&tf(&[1.0], &[1.0, 1.0], 0.0), 0.1).unwrap().model;
    let e = (-0.1f64).exp();
    assert_eq!(d.b[0].len(), 2);
    assert_eq!(d.b[0][0], 0.0);
    assert!((d.b[0][1] - (1.0 - e)).abs() < 1e-12, "{:?}", d.b);
    assert_eq!(d.a.len(), 2);
    assert!(
        (d.a[0] - 1.0).abs() < 1e-12 && (d.a[1] + e).abs() < 1e-12,
        "{:?}",
        d.a
    );
    assert_eq!(d.nk, vec![1]);
    assert_eq!(d.c, vec![1.0]);
}

#[test]
fn c2d_of_a_second_order_plant_matches_scipy_cont2discrete() {
    // /root/.cache/sysid-oracles/bin/python -c "from scipy.signal import cont2discrete;
    //   print(cont2discrete(([2.,30.],[1.,6.,25.]), 0.1, 'zoh'))"  (scipy 1.17.1)
    let b = [0.0, 0.2657981985601703, -0.04483727536706261];
    let a = [1.0, -1.3646775334331038, 0.5488116360940266];
    let d = c2d(&tf(&[2.0, 30.0], &[1.0, 6.0, 25.0], 0.0), 0.1)
        .unwrap()
        .model;
    assert!(close(&d.b[0], &b, 1e-12), "{:?}", d.b);
    assert!(close(&d.a, &a, 1e-12), "{:?}", d.a);
}

#[test]
fn whole_sample_delay_becomes_leading_zeros_of_b() {
    let g = tf(&[2.0, 30.0], &[1.0, 6.0, 25.0], 0.3);
    let d = c2d(&g, 0.1).unwrap().model;
    let d0 = c2d(&tf(&[2.0, 30.0], &[1.0, 6.0, 25.0], 0.0), 0.1)
        .unwrap()
        .model;
    assert_eq!(d.b[0][..3], [0.0, 0.0, 0.0]);
    assert_eq!(d.b[0][3..], d0.b[0][..]);
    assert_eq!(d.nk, vec![4]);
}

#[test]
fn fractional_delay_step_response_is_exact_at_the_samples() {
    // 1/(s+1) delayed 0.25 s at Ts = 0.1: a held step gives y(t) = 1 - exp(-(t - 0.25)) for
    // t >= 0.25 exactly, so the discrete step response must match at every sample.
    let d = c2d(&tf(&[1.0], &[1.0, 1.0], 0.25), 0.1).unwrap().model;
    // Two whole samples, the hold's own sample, and one more coefficient for the 0.05 s.
    assert_eq!(d.b[0].len(), 5, "{:?}", d.b);
    assert_eq!(d.nk, vec![3]);
    let y = step(&d, 60);
    for (k, yk) in y.iter().enumerate() {
        let t = k as f64 * 0.1;
        let want = if t >= 0.25 {
            1.0 - (-(t - 0.25f64)).exp()
        } else {
            0.0
        };
        assert!((yk - want).abs() < 1e-12, "k={k}: {yk} vs {want}");
    }
}

#[test]
fn biproper_transfer_function_keeps_its_feedthrough() {
    // (s + 2)/(s + 1) = 1 + 1/(s + 1): b0 = 1 (no sample of delay), step response
    // 2 - exp(-t) at the samples.
    let d = c2d(&tf(&[1.0, 2.0], &[1.0, 1.0], 0.0), 0.1).unwrap().model;
    assert_eq!(d.nk, vec![0]);
    let y = step(&d, 30);
    for (k, yk) in y.iter().enumerate() {
        let want = 2.0 - (-(k as f64) * 0.1).exp();
        assert!((yk - want).abs() < 1e-12, "k={k}: {yk} vs {want}");
    }
}

#[test]
fn d2c_undoes_c2d_for_whole_sample_delays() {
    for (num, den, delay) in [
        (vec![2.0, 30.0], vec![1.0, 6.0, 25.0], 0.0),
        (vec![2.0, 30.0], vec![1.0, 6.0, 25.0], 0.2),
        (vec![1.0], vec![1.0, 1.0], 0.0),
        (vec![5.0], vec![1.0, 3.0, 3.0, 1.0], 0.1), // triple pole at -1
        (vec![0.5], vec![1.0, 0.3, 0.0], 0.0),      // integrator (altitude-like)
        (vec![1.0, 2.0], vec![1.0, 1.0], 0.0),      // biproper
    ] {
        let g = tf(&num, &den, delay);
        let back = d2c(&c2d(&g, 0.1).unwrap().model).unwrap().model;
        assert!(close(&back.den, &den, 1e-8), "{den:?}: den {:?}", back.den);
        assert!(
            close(&back.num[0], &num, 1e-8),
            "{num:?}: num {:?}",
            back.num
        );
        assert!((back.delay - delay).abs() < 1e-12, "delay {}", back.delay);
    }
}

#[test]
fn d2c_of_the_dryer_arx_model_matches_scipy_logm() {
    // ARX(2,2,1) of dryer.dat (sysid fit ... --method arx); reference:
    // /root/.cache/sysid-oracles/bin/python: Ad,Bd,Cd,Dd = scipy.signal.tf2ss(b, a);
    // M = [[Ad, Bd], [0, 1]]; L = scipy.linalg.logm(M).real / 0.08;
    // scipy.signal.ss2tf(L[:n,:n], L[:n,n:], Cd, Dd)  (scipy 1.17.1)
    let p = Polynomial {
        sample_time: 0.08,
        a: vec![1.0, -1.6889547224140742, 0.7384833964537962],
        b: vec![vec![0.0, 0.003800920334185024, 0.04417623952205529]],
        c: vec![1.0],
        nk: vec![1],
    };
    let g = d2c(&p).unwrap().model;
    assert!(
        close(&g.num[0], &[-0.31309260298380925, 8.73188750851177], 1e-9),
        "{:?}",
        g.num
    );
    assert!(
        close(&g.den, &[1.0, 3.7894582507660304, 9.014264526214008], 1e-9),
        "{:?}",
        g.den
    );
    assert_eq!(g.delay, 0.0);
}

#[test]
fn miso_models_convert_both_ways_with_one_denominator() {
    let g = TransferFunction {
        num: vec![vec![1.0, 4.0], vec![3.0]],
        den: vec![1.0, 5.0, 6.0],
        delay: 0.04,
    };
    let d = c2d(&g, 0.02).unwrap().model;
    assert_eq!(d.b.len(), 2);
    let back = d2c(&d).unwrap().model;
    assert!(close(&back.den, &g.den, 1e-8), "{:?}", back.den);
    for i in 0..2 {
        assert!(close(&back.num[i], &g.num[i], 1e-8), "{:?}", back.num);
    }
    assert!((back.delay - 0.04).abs() < 1e-12);
}

#[test]
fn converted_model_matches_the_continuous_response_at_low_frequency() {
    // The hold's phase lag is w Ts / 2: well below Nyquist the responses agree closely.
    let g = Model::TransferFunction(tf(&[2.0, 30.0], &[1.0, 6.0, 25.0], 0.0));
    let d = convert(&g, Domain::Discrete, Some(0.001)).unwrap().model;
    for w in [0.1, 1.0, 5.0] {
        let hc = evaluate(&g, 0, w).unwrap();
        let hd = evaluate(&d, 0, w).unwrap() * nalgebra::Complex::from_polar(1.0, w * 0.0005);
        assert!((hc - hd).norm() / hc.norm() < 1e-6, "w={w}: {hc} vs {hd}");
    }
}

#[test]
fn pole_on_the_negative_real_axis_has_no_continuous_equivalent() {
    let p = Polynomial {
        sample_time: 0.1,
        a: vec![1.0, 0.5],
        b: vec![vec![0.0, 1.0]],
        c: vec![1.0],
        nk: vec![1],
    };
    let e = d2c(&p).unwrap_err();
    assert!(matches!(e, ExportError::NoContinuousEquivalent(_)), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("z = -0.5") && msg.contains("negative real axis"),
        "{msg}"
    );
}

#[test]
fn numerator_longer_than_the_denominator_is_refused_for_d2c() {
    // na = 1, nb = 3, nk = 1: poles at z = 0 hidden in B.
    let p = Polynomial {
        sample_time: 0.1,
        a: vec![1.0, -0.9],
        b: vec![vec![0.0, 1.0, 0.5, 0.2]],
        c: vec![1.0],
        nk: vec![1],
    };
    let msg = d2c(&p).unwrap_err().to_string();
    assert!(msg.contains("na >= nb + nk - 1"), "{msg}");
}

#[test]
fn inputs_with_different_delays_are_refused_for_d2c() {
    let p = Polynomial {
        sample_time: 0.1,
        a: vec![1.0, -0.9],
        b: vec![vec![0.0, 1.0], vec![0.0, 0.0, 0.0, 1.0]],
        c: vec![1.0],
        nk: vec![1, 3],
    };
    let msg = d2c(&p).unwrap_err().to_string();
    assert!(msg.contains("different whole-sample delays"), "{msg}");
}

#[test]
fn bad_combinations_give_clear_errors() {
    let g = Model::TransferFunction(tf(&[1.0], &[1.0, 1.0], 0.0));
    let e = convert(&g, Domain::Discrete, None).unwrap_err().to_string();
    assert!(e.contains("--ts"), "{e}");
    let e = convert(&g, Domain::Discrete, Some(-1.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("positive number of seconds"), "{e}");
    let e = convert(&g, Domain::Continuous, Some(0.1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("drop --ts"), "{e}");
    let fr = Model::FrequencyResponse(sysid_core::FrequencyResponse {
        w: vec![1.0],
        mag_db: vec![0.0],
        phase_deg: vec![0.0],
        coherence: vec![1.0],
    });
    let e = convert(&fr, Domain::Discrete, Some(0.1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("method freq"), "{e}");
    let improper = tf(&[1.0, 0.0, 0.0], &[1.0, 1.0], 0.0);
    let e = c2d(&improper, 0.1).unwrap_err().to_string();
    assert!(e.contains("improper"), "{e}");
}

#[test]
fn discrete_to_discrete_resamples_through_continuous_time() {
    let g = tf(&[2.0, 30.0], &[1.0, 6.0, 25.0], 0.0);
    let d1 = Model::Polynomial(c2d(&g, 0.1).unwrap().model);
    let d2 = convert(&d1, Domain::Discrete, Some(0.05)).unwrap().model;
    let want = c2d(&g, 0.05).unwrap().model;
    let Model::Polynomial(d2) = d2 else {
        panic!("expected a polynomial model");
    };
    assert!(close(&d2.a, &want.a, 1e-9) && close(&d2.b[0], &want.b[0], 1e-9));
    // The same sample time is a no-op.
    assert_eq!(convert(&d1, Domain::Discrete, Some(0.1)).unwrap().model, d1);
}
