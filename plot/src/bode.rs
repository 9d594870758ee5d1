//! Bode magnitude and phase with the coherence beneath: the fitted model's response drawn over
//! the measured one (`series.frequency_response`, one series per input), or the model's own
//! response alone for models without a measured one.

use plotters::coord::ranged1d::ValueFormatter;
use plotters::prelude::*;
use sysid_core::{FitReport, Model};
use sysid_export::response::{self, C64};

use crate::draw::{
    Area, BAND, FONT, LABEL_SIZE, MEASURED, OrDraw, colour, floats, legend, legend_line, log_range,
    log_ticks, range, tick, tick_in, titled,
};
use crate::fit::short;
use crate::{PlotError, PlotOptions};

/// Points of a model curve.
const CURVE_POINTS: usize = 300;

struct Line {
    label: String,
    colour: RGBAColor,
    width: u32,
    w: Vec<f64>,
    mag_db: Vec<f64>,
    phase_deg: Vec<f64>,
    coherence: Option<Vec<f64>>,
}

/// Input index of a `frequency_response[_uN]` key.
fn input_of(key: &str) -> Option<usize> {
    let rest = key.strip_prefix("frequency_response")?;
    if rest.is_empty() {
        return Some(0);
    }
    let n: usize = rest.strip_prefix("_u")?.parse().ok()?;
    n.checked_sub(1)
}

fn input_name(report: &FitReport, i: usize) -> String {
    report
        .data
        .inputs
        .get(i)
        .cloned()
        .unwrap_or_else(|| format!("u{}", i + 1))
}

fn measured(report: &FitReport) -> Result<Vec<(usize, Line)>, PlotError> {
    let mut out = Vec::new();
    let multi = report.data.inputs.len() > 1;
    for (key, v) in &report.series {
        let Some(i) = input_of(key) else { continue };
        let bad = |reason: &str| PlotError::BadSeries {
            series: key.clone(),
            reason: reason.to_string(),
        };
        let w = floats(v, "w").ok_or_else(|| bad("it has no `w` array"))?;
        let mag = floats(v, "mag_db").ok_or_else(|| bad("it has no `mag_db` array"))?;
        let ph = floats(v, "phase_deg").ok_or_else(|| bad("it has no `phase_deg` array"))?;
        if mag.len() != w.len() || ph.len() != w.len() {
            return Err(bad("`w`, `mag_db` and `phase_deg` differ in length"));
        }
        let coh = floats(v, "coherence").filter(|c| c.len() == w.len());
        let label = if multi {
            format!("measured, {}", short(&input_name(report, i), 20))
        } else {
            "measured".to_string()
        };
        out.push((
            i,
            Line {
                label,
                colour: if multi {
                    colour(i).mix(0.6)
                } else {
                    MEASURED.to_rgba()
                },
                width: 1,
                w,
                mag_db: mag,
                phase_deg: ph,
                coherence: coh,
            },
        ));
    }
    if out.is_empty()
        && let Model::FrequencyResponse(fr) = &report.model
    {
        out.push((
            0,
            Line {
                label: "measured".into(),
                colour: MEASURED.to_rgba(),
                width: 1,
                w: fr.w.clone(),
                mag_db: fr.mag_db.clone(),
                phase_deg: fr.phase_deg.clone(),
                coherence: Some(fr.coherence.clone()).filter(|c| c.len() == fr.w.len()),
            },
        ));
    }
    Ok(out)
}

/// The model's response for each input: over the measured band where there is one, over a
/// grid covering its dynamics otherwise; the phase shifted by whole turns onto the measured.
fn model_lines(report: &FitReport, meas: &[(usize, Line)]) -> Vec<Line> {
    let model = &report.model;
    if matches!(model, Model::FrequencyResponse(_)) {
        return Vec::new();
    }
    let multi = report.data.inputs.len() > 1;
    let mut out = Vec::new();
    for i in 0..response::n_inputs(model) {
        let m = meas.iter().find(|(j, _)| *j == i).map(|(_, l)| l);
        let band = m.and_then(|l| log_range(l.w.iter().copied()));
        let grid = match band {
            Some((lo, hi)) => response::logspace(lo, hi, CURVE_POINTS),
            None => response::log_grid(model, CURVE_POINTS),
        };
        let h: Vec<C64> = match grid
            .iter()
            .map(|w| response::evaluate(model, i, *w))
            .collect::<Result<Vec<_>, _>>()
        {
            Ok(h) => h,
            Err(_) => continue,
        };
        let (mag, mut ph) = response::bode(&h);
        // Whole turns onto the measured phase at its first finite point (the grid starts at
        // the lowest measured frequency).
        if let (Some(l), Some(p0)) = (m, ph.first().copied())
            && let Some(k) = (0..l.w.len()).find(|k| l.w[*k] > 0.0 && l.phase_deg[*k].is_finite())
        {
            let offset = 360.0 * ((l.phase_deg[k] - p0) / 360.0).round();
            ph.iter_mut().for_each(|v| *v += offset);
        }
        let label = match (multi, m.is_some()) {
            (true, _) => format!("model, {}", short(&input_name(report, i), 20)),
            (false, true) => format!("fitted model ({})", report.estimator),
            (false, false) => format!("model ({})", report.estimator),
        };
        out.push(Line {
            label,
            colour: colour(i).to_rgba(),
            width: 2,
            w: grid,
            mag_db: mag,
            phase_deg: ph,
            coherence: None,
        });
    }
    out
}

pub(crate) fn draw(report: &FitReport, opts: &PlotOptions) -> Result<String, PlotError> {
    let meas = measured(report)?;
    let models = model_lines(report, &meas);
    let mut lines: Vec<&Line> = meas.iter().map(|(_, l)| l).collect();
    lines.extend(models.iter());
    let all_w = lines.iter().flat_map(|l| l.w.iter().copied());
    let Some((w0, w1)) = log_range(all_w) else {
        return Err(PlotError::BadSeries {
            series: "frequency_response".into(),
            reason: "no positive finite frequency to plot".into(),
        });
    };
    let coherent: Vec<&Line> = lines
        .iter()
        .copied()
        .filter(|l| l.coherence.is_some())
        .collect();
    let inputs = report
        .data
        .inputs
        .iter()
        .map(|s| short(s, 30))
        .collect::<Vec<_>>()
        .join(", ");
    let what = if meas.is_empty() {
        "model response (no measured response in this report)"
    } else {
        "measured response and fitted model"
    };
    let title = short(
        &format!(
            "Bode: {} / {inputs}, {what}",
            short(&report.data.output, 30)
        ),
        100,
    );
    let (w, h) = opts.size();
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let body = titled(&root, &title)?;
        let bh = body.dim_in_pixel().1 as i32;
        let (mag_area, rest) = if coherent.is_empty() {
            body.split_vertically(bh * 55 / 100)
        } else {
            body.split_vertically(bh * 40 / 100)
        };
        let (phase_area, coh_area) = if coherent.is_empty() {
            (rest, None)
        } else {
            let (p, c) = rest.split_vertically(bh * 34 / 100);
            (p, Some(c))
        };
        panel(
            &mag_area,
            &lines,
            (w0, w1),
            |l| &l.mag_db,
            "magnitude (dB)",
            true,
        )?;
        panel(
            &phase_area,
            &lines,
            (w0, w1),
            |l| &l.phase_deg,
            "phase (deg)",
            false,
        )?;
        if let Some(c) = coh_area {
            let threshold = report
                .series
                .get("frequency_response")
                .and_then(|v| v["coherence_threshold"].as_f64());
            coherence_panel(&c, &coherent, (w0, w1), threshold)?;
        }
        root.present().or_draw()?;
    }
    Ok(buf)
}

fn mesh<X, Y>(
    chart: &mut ChartContext<'_, SVGBackend<'_>, Cartesian2d<X, Y>>,
    ydesc: &str,
    yspan: f64,
    ylabels: usize,
) -> Result<(), PlotError>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .x_desc("frequency (rad/s)")
        .y_desc(ydesc)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick_in(*v, yspan))
        .y_labels(ylabels)
        .label_style((FONT, LABEL_SIZE))
        .axis_desc_style((FONT, LABEL_SIZE + 1))
        .light_line_style(BLACK.mix(0.05))
        .bold_line_style(BLACK.mix(0.12))
        .draw()
        .or_draw()
}

fn points(w: &[f64], v: &[f64]) -> Vec<(f64, f64)> {
    w.iter()
        .zip(v)
        .filter(|(w, v)| w.is_finite() && **w > 0.0 && v.is_finite())
        .map(|(w, v)| (*w, *v))
        .collect()
}

fn panel(
    area: &Area<'_>,
    lines: &[&Line],
    (w0, w1): (f64, f64),
    values: impl Fn(&Line) -> &Vec<f64>,
    ydesc: &str,
    with_legend: bool,
) -> Result<(), PlotError> {
    let (lo, hi) = range(lines.iter().flat_map(|l| values(l).iter().copied()));
    let (major, minor) = log_ticks(w0, w1);
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(
            (w0..w1)
                .log_scale()
                .with_key_points(major)
                .with_light_points(minor),
            lo..hi,
        )
        .or_draw()?;
    mesh(&mut chart, ydesc, hi - lo, 8)?;
    for l in lines {
        let pts = points(&l.w, values(l));
        let anno = chart
            .draw_series(LineSeries::new(pts, l.colour.stroke_width(l.width)))
            .or_draw()?;
        anno.label(l.label.clone())
            .legend(legend_line(l.colour, l.width.max(2)));
    }
    if with_legend {
        legend(&mut chart)?;
    }
    Ok(())
}

fn coherence_panel(
    area: &Area<'_>,
    lines: &[&Line],
    (w0, w1): (f64, f64),
    threshold: Option<f64>,
) -> Result<(), PlotError> {
    let (major, minor) = log_ticks(w0, w1);
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(
            (w0..w1)
                .log_scale()
                .with_key_points(major)
                .with_light_points(minor),
            0.0..1.05,
        )
        .or_draw()?;
    mesh(&mut chart, "coherence (-)", 1.05, 3)?;
    // The fit's coherence threshold (freq's `coherence_min`), dashed: points below it were
    // not fitted.
    let threshold = threshold.filter(|t| t.is_finite() && *t > 0.0 && *t < 1.05);
    if let Some(th) = threshold {
        chart
            .draw_series(DashedLineSeries::new(
                [(w0, th), (w1, th)],
                6,
                4,
                BAND.stroke_width(1),
            ))
            .or_draw()?
            .label(format!("threshold {}", tick(th)))
            .legend(legend_line(BAND.to_rgba(), 1));
    }
    for l in lines {
        if let Some(c) = &l.coherence {
            chart
                .draw_series(LineSeries::new(
                    points(&l.w, c),
                    l.colour.stroke_width(l.width),
                ))
                .or_draw()?;
        }
    }
    if threshold.is_some() {
        legend(&mut chart)?;
    }
    Ok(())
}

/// The dryer record and the fit the integration tests use.
#[cfg(test)]
#[path = "../../tests/support/fit_reports.rs"]
mod fit_reports;

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::fit_reports as common;
    use super::*;

    #[test]
    fn fitted_phase_starts_on_the_same_turn_as_the_measured_phase() {
        let r = common::fit(&common::dryer(), &["u"], "freq", &[], false);
        let meas = measured(&r).unwrap();
        let models = model_lines(&r, &meas);
        let (m, f) = (&meas[0].1, &models[0]);
        assert_eq!(f.w[0], m.w[0]);
        // The dryer fits well at low frequency: the curves agree there within a few degrees,
        // not just modulo 360.
        assert!(
            (f.phase_deg[0] - m.phase_deg[0]).abs() < 20.0,
            "{} vs {}",
            f.phase_deg[0],
            m.phase_deg[0]
        );
        assert!((f.mag_db[0] - m.mag_db[0]).abs() < 3.0);
    }
}
