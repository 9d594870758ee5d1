//! Every plot kind on real fit reports (the bundled dryer record through the CLI's registry):
//! well-formed SVG with its axis labels and curves, and clear errors when a series is missing.
#![allow(clippy::unwrap_used)]

#[path = "../../tests/support/fit_reports.rs"]
mod common;

use sysid_core::FitReport;
use sysid_plot::{HistoryPoint, PlotError, PlotKind, PlotOptions, history_plot, plot, plot_with};

/// Total number of points over every `<polyline points="...">`.
fn polyline_points(svg: &str) -> usize {
    svg.split("points=\"")
        .skip(1)
        .map(|rest| {
            let end = rest.find('"').unwrap();
            rest[..end]
                .split_whitespace()
                .filter(|p| p.contains(','))
                .count()
        })
        .sum()
}

/// The text of every `<text>` element.
fn texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|rest| {
            let start = rest.find('>')? + 1;
            let end = rest.find("</text>")?;
            Some(rest[start..end].trim().to_string())
        })
        .collect()
}

/// Checks the document shape and that each label appears as a text element.
fn check_svg(svg: &str, labels: &[&str], min_points: usize) {
    assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(200)]);
    assert!(svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("width=\"800\"") && svg.contains("height=\"600\""));
    assert_eq!(svg.matches("<text").count(), svg.matches("</text>").count());
    let t = texts(svg);
    for l in labels {
        assert!(t.iter().any(|x| x == l), "no text {l:?} among {t:?}");
    }
    let n = polyline_points(svg);
    assert!(n >= min_points, "{n} polyline points");
}

fn dryer(method: &str, params: &[(&str, &str)]) -> FitReport {
    common::dryer_fit(method, params)
}

#[test]
fn fit_plot_shows_measured_simulated_and_predicted_on_both_windows() {
    let r = dryer("arx", &[]);
    let svg = plot(&r, PlotKind::Fit).unwrap();
    check_svg(
        &svg,
        &[
            "time (s)",
            "y",
            "measured",
            "simulated",
            "one-step predicted",
        ],
        // Three curves over 626 + 374 samples.
        3 * 1000,
    );
    let t = texts(&svg);
    assert!(
        t.iter().any(|x| x.starts_with("estimation window")),
        "{t:?}"
    );
    assert!(
        t.iter().any(|x| x.starts_with("validation window")),
        "{t:?}"
    );
    let fit = format!("{:.1} %", r.metrics.estimation.fit_percent);
    assert!(t.iter().any(|x| x.contains(&fit)), "{fit} not in {t:?}");
    // The measurement is drawn after (on top of) the simulation it is judged against.
    let measured = svg.find("stroke=\"#282828\"").unwrap();
    let simulated = svg.find("stroke=\"#1F77B4\"").unwrap();
    assert!(
        measured > simulated,
        "the measured curve is drawn under the model"
    );
}

#[test]
fn fit_plot_of_a_model_without_noise_model_draws_one_model_curve() {
    // The dryer's delay (about 0.2 s) lies beyond freq's default bound of 0.1 s: with the
    // default the fit is poor (J > 100) and core does not simulate it.
    let r = dryer("freq", &[("delay_max", "0.5")]);
    let svg = plot_with(
        &r,
        PlotKind::Fit,
        &PlotOptions {
            output_unit: Some("degC".into()),
            ..PlotOptions::default()
        },
    )
    .unwrap();
    check_svg(
        &svg,
        &["y (degC)", "simulated (= one-step prediction)"],
        2000,
    );
    assert!(!texts(&svg).iter().any(|x| x == "one-step predicted"));
}

#[test]
fn bode_plot_draws_the_fitted_model_over_the_measured_response_with_coherence() {
    let r = dryer("freq", &[]);
    let svg = plot(&r, PlotKind::Bode).unwrap();
    check_svg(
        &svg,
        &[
            "frequency (rad/s)",
            "magnitude (dB)",
            "phase (deg)",
            "coherence (-)",
            "measured",
            "fitted model (freq)",
            // The fit's coherence threshold, drawn dashed in the coherence panel.
            "threshold 0.6",
        ],
        // Measured (w, mag, phase, coherence) and 300-point model curves.
        600,
    );
}

#[test]
fn bode_plot_of_a_polynomial_model_draws_its_own_response() {
    let r = dryer("arx", &[]);
    let svg = plot(&r, PlotKind::Bode).unwrap();
    check_svg(
        &svg,
        &[
            "frequency (rad/s)",
            "magnitude (dB)",
            "phase (deg)",
            "model (arx)",
        ],
        600,
    );
    assert!(!texts(&svg).iter().any(|x| x == "coherence (-)"));
    assert!(
        texts(&svg)
            .iter()
            .any(|x| x.contains("no measured response"))
    );
}

#[test]
fn bode_plot_of_two_inputs_labels_each() {
    let log = common::miso();
    let r = common::fit(&log, &["u1", "u2"], "freq", &[], false);
    let svg = plot(&r, PlotKind::Bode).unwrap();
    check_svg(
        &svg,
        &["measured, u1", "measured, u2", "model, u1", "model, u2"],
        1200,
    );
}

#[test]
fn residual_plot_shows_both_correlations_with_their_bands() {
    let r = dryer("arx", &[]);
    let res = r.residuals.as_ref().unwrap();
    let svg = plot(&r, PlotKind::Residuals).unwrap();
    check_svg(
        &svg,
        &["lag (samples)", "r_e(k) (-)", "r_eu(k) (-)"],
        // One stem per lag: 25 + 51, two points each.
        2 * (25 + 51),
    );
    let t = texts(&svg);
    // The band's half-width, to four significant digits (1.96 / sqrt(N)).
    let band = format!("95 % band (±{:.5})", res.bound_95);
    assert!(t.iter().any(|x| x == &band), "{band} not in {t:?}");
    assert!(
        t.iter().any(|x| x.starts_with("Autocorrelation: ")),
        "{t:?}"
    );
    assert!(
        t.iter()
            .any(|x| x.starts_with("Cross-correlation with u: ")),
        "{t:?}"
    );
}

#[test]
fn trajectory_plot_has_a_panel_per_cia_parameter() {
    let r = dryer("cia", &[("model", "ct"), ("n", "2"), ("m", "1")]);
    let svg = plot(&r, PlotKind::Trajectories).unwrap();
    check_svg(&svg, &["time (s)", "a1", "a2", "b0", "b1"], 4 * 500);
    let r = dryer("cia", &[]);
    let svg = plot(&r, PlotKind::Trajectories).unwrap();
    check_svg(&svg, &["K", "Ku", "g"], 3 * 500);
}

#[test]
fn history_plot_draws_error_bars_over_versions() {
    let pts = [
        HistoryPoint {
            version: 1,
            value: 0.31,
            std: Some(0.02),
        },
        HistoryPoint {
            version: 2,
            value: 0.29,
            std: Some(0.015),
        },
        HistoryPoint {
            version: 3,
            value: 0.35,
            std: None,
        },
        HistoryPoint {
            version: 5,
            value: 0.33,
            std: Some(0.01),
        },
    ];
    let svg = history_plot(&pts, "K", "1/s").unwrap();
    check_svg(
        &svg,
        &[
            "model version",
            "K (1/s)",
            "± 1 standard error",
            "1",
            "2",
            "5",
        ],
        // The connecting line (4) and three bars with caps (3 x 3 x 2).
        4 + 18,
    );
    let e = history_plot(&[], "K", "1/s").unwrap_err();
    assert!(
        matches!(
            e,
            PlotError::NoSeries {
                kind: PlotKind::History,
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn missing_series_give_no_series_errors_that_say_what_to_do() {
    let r = dryer("arx", &[]);
    let e = plot(&r, PlotKind::Trajectories).unwrap_err();
    assert!(
        matches!(
            &e,
            PlotError::NoSeries {
                kind: PlotKind::Trajectories,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "no trajectories plot for this model: only the cia estimator records parameter \
         trajectories (series.trajectories); this model comes from arx"
    );
    let e = plot(&r, PlotKind::History).unwrap_err().to_string();
    assert!(e.contains("history_plot"), "{e}");
    let mut bare = r.clone();
    bare.residuals = None;
    bare.series.clear();
    let e = plot(&bare, PlotKind::Residuals).unwrap_err().to_string();
    assert!(e.contains("no residual tests"), "{e}");
    let e = plot(&bare, PlotKind::Fit).unwrap_err().to_string();
    assert!(e.contains("plot bode instead"), "{e}");
    // Bode needs no series: the model's own response.
    assert!(plot(&bare, PlotKind::Bode).is_ok());
}

#[test]
fn available_kinds_follow_the_reports_series() {
    assert_eq!(
        PlotKind::available(&dryer("arx", &[])),
        vec![PlotKind::Fit, PlotKind::Bode, PlotKind::Residuals]
    );
    assert_eq!(
        // The default altitude template makes no sense for a dryer (it comes out unstable
        // and is not simulated); the continuous-time model does.
        PlotKind::available(&dryer("cia", &[("model", "ct")])),
        vec![
            PlotKind::Fit,
            PlotKind::Bode,
            PlotKind::Trajectories,
            PlotKind::Residuals
        ]
    );
}

#[test]
fn plot_kinds_parse_by_name() {
    for k in PlotKind::ALL {
        assert_eq!(PlotKind::parse(k.name()).unwrap(), k);
    }
    assert_eq!(PlotKind::parse("Bode.svg").unwrap(), PlotKind::Bode);
    let e = PlotKind::parse("pie").unwrap_err().to_string();
    assert_eq!(
        e,
        "unknown plot kind \"pie\": use one of fit, bode, trajectories, residuals, history"
    );
}

#[test]
fn hostile_channel_names_are_escaped_in_the_svg() {
    let mut r = dryer("arx", &[]);
    r.data.output = "<script>alert(1)</script>&".into();
    let svg = plot(&r, PlotKind::Fit).unwrap();
    assert!(!svg.contains("<script>"));
    assert!(svg.contains("&lt;script&gt;"));
}

#[test]
fn broken_series_give_errors_not_panics() {
    let r = dryer("freq", &[]);
    // Every value of a window NaN, a simulation that diverges, a wrong-length array, a series
    // that is not an object: each either draws or says what is wrong.
    let mut nan = r.clone();
    let est = nan.series.get_mut("fit_estimation").unwrap();
    let n = est["measured"].as_array().unwrap().len();
    est["measured"] = serde_json::json!(vec![serde_json::Value::Null; n]);
    est["simulated"] = serde_json::json!((0..n).map(|k| 1e300 * k as f64).collect::<Vec<_>>());
    assert!(plot(&nan, PlotKind::Fit).unwrap().starts_with("<svg"));
    let mut short = r.clone();
    short.series.get_mut("fit_estimation").unwrap()["t"] = serde_json::json!([0.0, 1.0]);
    let e = plot(&short, PlotKind::Fit).unwrap_err();
    assert!(matches!(e, PlotError::BadSeries { .. }), "{e:?}");
    assert!(e.to_string().contains("values for 2 times"), "{e}");
    let mut odd = r.clone();
    odd.series
        .insert("frequency_response".into(), serde_json::json!({"w": "x"}));
    let e = plot(&odd, PlotKind::Bode).unwrap_err().to_string();
    assert!(e.contains("frequency_response") && e.contains("`w`"), "{e}");
    let mut traj = dryer("cia", &[]);
    traj.series
        .insert("trajectories".into(), serde_json::json!([1, 2, 3]));
    let e = plot(&traj, PlotKind::Trajectories).unwrap_err().to_string();
    assert!(e.contains("trajectories"), "{e}");
}

#[test]
fn the_fit_plot_labels_its_axis_with_the_unit_the_report_carries() {
    let mut r = dryer("arx", &[]);
    r.data.units = Some(sysid_core::Units {
        output: Some("degC".into()),
        inputs: vec![Some("V".into())],
    });
    let svg = plot(&r, PlotKind::Fit).unwrap();
    assert!(
        texts(&svg).iter().any(|x| x == "y (degC)"),
        "{:?}",
        texts(&svg)
    );
}
