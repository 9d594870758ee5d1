//! Measured vs simulated and one-step predicted output, one panel per window.

use plotters::prelude::*;
use serde_json::Value;
use sysid_core::{FitReport, Metrics};

use crate::draw::{
    Area, CAPTION_SIZE, FONT, LABEL_SIZE, MEASURED, OrDraw, clamp_all, colour, floats, legend,
    legend_line, median_step, range, runs, tick, tick_in, titled,
};
use crate::{PlotError, PlotOptions};

/// At most this many characters of a channel expression in an axis label.
pub(crate) const LABEL_CHARS: usize = 40;

/// `s` cut to `n` characters with an ellipsis.
pub(crate) fn short(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        let mut out: String = s.chars().take(n.saturating_sub(1)).collect();
        out.push('…');
        out
    }
}

struct Window<'a> {
    name: &'static str,
    series: &'a Value,
    metrics: Option<&'a Metrics>,
}

pub(crate) fn draw(report: &FitReport, opts: &PlotOptions) -> Result<String, PlotError> {
    let mut windows = Vec::new();
    if let Some(s) = report.series.get("fit_estimation") {
        windows.push(Window {
            name: "estimation",
            series: s,
            metrics: Some(&report.metrics.estimation),
        });
    }
    if let Some(s) = report.series.get("fit_validation") {
        windows.push(Window {
            name: "validation",
            series: s,
            metrics: report.metrics.validation.as_ref(),
        });
    }
    // The unit given, else the one the log states for the output.
    let unit = opts
        .output_unit
        .clone()
        .or_else(|| report.data.units.as_ref().and_then(|u| u.output.clone()));
    let ylabel = match &unit {
        Some(u) => format!("{} ({u})", short(&report.data.output, LABEL_CHARS)),
        None => short(&report.data.output, LABEL_CHARS),
    };
    let title = short(
        &format!(
            "Measured vs model output: {} ({})",
            report.data.output, report.estimator
        ),
        90,
    );
    let (w, h) = opts.size();
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let body = titled(&root, &title)?;
        let panels = body.split_evenly((windows.len().max(1), 1));
        // One legend (the curves are the same in every window), in the first panel.
        for (i, (panel, win)) in panels.iter().zip(&windows).enumerate() {
            draw_window(panel, win, &ylabel, i == 0)?;
        }
        root.present().or_draw()?;
    }
    Ok(buf)
}

fn series_name(win: &Window<'_>) -> String {
    format!("fit_{}", win.name)
}

fn draw_window(
    area: &Area<'_>,
    win: &Window<'_>,
    ylabel: &str,
    with_legend: bool,
) -> Result<(), PlotError> {
    let bad = |reason: &str| PlotError::BadSeries {
        series: series_name(win),
        reason: reason.to_string(),
    };
    let t = floats(win.series, "t").ok_or_else(|| bad("it has no `t` array"))?;
    let measured =
        floats(win.series, "measured").ok_or_else(|| bad("it has no `measured` array"))?;
    let predicted = floats(win.series, "predicted");
    let simulated = floats(win.series, "simulated");
    let n = t.len();
    if n < 2 {
        return Err(bad("it has fewer than two samples"));
    }
    for (name, v) in [
        ("measured", Some(&measured)),
        ("predicted", predicted.as_ref()),
        ("simulated", simulated.as_ref()),
    ] {
        if let Some(v) = v
            && v.len() != n
        {
            return Err(bad(&format!(
                "`{name}` has {} values for {n} times",
                v.len()
            )));
        }
    }
    // Models without a noise model predict by simulating: draw one curve, say so.
    let same = match (&predicted, &simulated) {
        (Some(p), Some(s)) => {
            let scale = measured
                .iter()
                .filter(|v| v.is_finite())
                .fold(0.0f64, |m, v| m.max(v.abs()))
                .max(1e-300);
            p.iter()
                .zip(s)
                .all(|(a, b)| (a - b).abs() <= 1e-12 * scale || (a.is_nan() && b.is_nan()))
        }
        _ => false,
    };
    let (mlo, mhi) = range(measured.iter().copied());
    let span = mhi - mlo;
    let (lo, hi) = range(
        measured
            .iter()
            .chain(predicted.iter().flatten())
            .chain(simulated.iter().flatten())
            .copied(),
    );
    // A diverging simulation must not flatten the measurement: at most one measured span
    // beyond it on each side, the curve clamped there.
    let (lo, hi) = (lo.max(mlo - span), hi.min(mhi + span));
    // No finite measurement (or nothing overlapping it): fall back to the measured range.
    let (lo, hi) = if lo < hi { (lo, hi) } else { (mlo, mhi) };
    // Headroom for the legend box.
    let hi = if with_legend {
        hi + 0.2 * (hi - lo)
    } else {
        hi
    };
    let (t0, t1) = range(t.iter().copied());
    let step = median_step(&t);
    let max_dx = if step > 0.0 {
        2.5 * step
    } else {
        f64::INFINITY
    };
    let mut caption = format!(
        "{} window, {} to {} s",
        win.name,
        tick(t.first().copied().unwrap_or(0.0)),
        tick(t.last().copied().unwrap_or(0.0))
    );
    if let Some(m) = win.metrics {
        if m.fit_percent.is_finite() && !same {
            caption.push_str(&format!(": one-step fit {:.1} %", m.fit_percent));
        }
        if let Some(s) = m.fit_percent_sim.filter(|s| s.is_finite()) {
            caption.push_str(&format!(
                "{} simulated fit {s:.1} %",
                if m.fit_percent.is_finite() && !same {
                    ","
                } else {
                    ":"
                }
            ));
        }
    }
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, CAPTION_SIZE))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(t0..t1, lo..hi)
        .or_draw()?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(ylabel)
        .x_label_formatter(&|v| tick_in(*v, t1 - t0))
        .y_label_formatter(&|v| tick_in(*v, hi - lo))
        .label_style((FONT, LABEL_SIZE))
        .axis_desc_style((FONT, LABEL_SIZE + 1))
        .light_line_style(BLACK.mix(0.05))
        .bold_line_style(BLACK.mix(0.12))
        .draw()
        .or_draw()?;
    // The model curves first, the measurement last, on top: a good fit must not hide the
    // data it is judged against.
    let mut curves: Vec<(&str, &Vec<f64>, RGBColor, u32)> = Vec::new();
    if let Some(s) = &simulated {
        curves.push((
            if same {
                "simulated (= one-step prediction)"
            } else {
                "simulated"
            },
            s,
            colour(0),
            2,
        ));
    }
    if let Some(p) = &predicted
        && !same
    {
        curves.push(("one-step predicted", p, colour(1), 1));
    }
    curves.push(("measured", &measured, MEASURED, 1));
    for (label, y, c, width) in curves {
        let mut first = true;
        for run in runs(&t, y, max_dx) {
            let anno = chart
                .draw_series(LineSeries::new(
                    clamp_all(&run, lo, hi),
                    c.stroke_width(width),
                ))
                .or_draw()?;
            if first {
                anno.label(label).legend(legend_line(c, 2));
                first = false;
            }
        }
    }
    if with_legend {
        legend(&mut chart)?;
    }
    Ok(())
}
