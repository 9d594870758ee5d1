//! CIA parameter trajectories: each estimate against time in its own panel (their scales
//! differ by orders of magnitude), with the final estimate and its ±2 standard-error band.

use plotters::prelude::*;
use serde_json::Value;
use sysid_core::FitReport;

use crate::draw::{
    Area, BAND, CAPTION_SIZE, FONT, LABEL_SIZE, OrDraw, colour, floats, range, tick, tick_in,
    titled,
};
use crate::fit::short;
use crate::{PlotError, PlotOptions};

/// Parameters in the report's order (then any others in the series, by name).
fn names(report: &FitReport, tr: &serde_json::Map<String, Value>) -> Vec<String> {
    let mut out: Vec<String> = report
        .parameters
        .iter()
        .map(|p| p.name.clone())
        .filter(|n| tr.contains_key(n))
        .collect();
    for k in tr.keys() {
        if k != "t" && !out.contains(k) {
            out.push(k.clone());
        }
    }
    out
}

pub(crate) fn draw(report: &FitReport, opts: &PlotOptions) -> Result<String, PlotError> {
    let bad = |reason: String| PlotError::BadSeries {
        series: "trajectories".into(),
        reason,
    };
    let tr = report
        .series
        .get("trajectories")
        .and_then(Value::as_object)
        .ok_or_else(|| bad("it is not an object of arrays".into()))?;
    let t = floats(&Value::Object(tr.clone()), "t").ok_or_else(|| bad("it has no `t`".into()))?;
    let names = names(report, tr);
    if names.is_empty() {
        return Err(bad("it holds no parameter".into()));
    }
    let cols = if names.len() <= 4 { 1 } else { 2 };
    let rows = names.len().div_ceil(cols);
    let (w, h) = opts.size();
    let h = h.max(130 * rows as u32 + 40);
    let title = short(
        &format!(
            "Parameter trajectories ({}): {} from {}; dashed: final value ± 2 std",
            report.estimator,
            short(&report.data.output, 30),
            report.data.inputs.join(", ")
        ),
        100,
    );
    let obj = Value::Object(tr.clone());
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let body = titled(&root, &title)?;
        let areas = body.split_evenly((rows, cols));
        for (i, (area, name)) in areas.iter().zip(&names).enumerate() {
            let v = floats(&obj, name).ok_or_else(|| bad(format!("`{name}` is not an array")))?;
            if v.len() != t.len() {
                return Err(bad(format!(
                    "`{name}` has {} values for {} times",
                    v.len(),
                    t.len()
                )));
            }
            let p = report.parameters.iter().find(|p| &p.name == name);
            draw_panel(
                area,
                name,
                &t,
                &v,
                p.map(|p| p.value),
                p.and_then(|p| p.std),
                colour(i),
            )?;
        }
        root.present().or_draw()?;
    }
    Ok(buf)
}

fn draw_panel(
    area: &Area<'_>,
    name: &str,
    t: &[f64],
    v: &[f64],
    last: Option<f64>,
    std: Option<f64>,
    c: RGBColor,
) -> Result<(), PlotError> {
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(v)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
        .collect();
    let band = match (last, std) {
        (Some(x), Some(s)) if s.is_finite() => vec![x - 2.0 * s, x + 2.0 * s],
        _ => Vec::new(),
    };
    let (lo, hi) = range(pts.iter().map(|p| p.1).chain(last).chain(band.clone()));
    let (t0, t1) = range(t.iter().copied());
    let caption = match (last, std) {
        (Some(x), Some(s)) => format!("{} = {} ± {}", short(name, 20), tick(x), tick(s)),
        (Some(x), None) => format!("{} = {}", short(name, 20), tick(x)),
        _ => short(name, 20),
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, CAPTION_SIZE))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(64)
        .build_cartesian_2d(t0..t1, lo..hi)
        .or_draw()?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(short(name, 20))
        .x_label_formatter(&|v| tick_in(*v, t1 - t0))
        .y_label_formatter(&|v| tick_in(*v, hi - lo))
        .label_style((FONT, LABEL_SIZE))
        .axis_desc_style((FONT, LABEL_SIZE + 1))
        .light_line_style(BLACK.mix(0.05))
        .bold_line_style(BLACK.mix(0.12))
        .x_labels(6)
        .y_labels(5)
        .draw()
        .or_draw()?;
    chart
        .draw_series(LineSeries::new(pts, c.stroke_width(2)))
        .or_draw()?;
    if let Some(x) = last {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(t0, x), (t1, x)],
                6,
                4,
                BLACK.mix(0.6).stroke_width(1),
            ))
            .or_draw()?;
    }
    for b in &band {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(t0, *b), (t1, *b)],
                3,
                3,
                BAND.mix(0.7).stroke_width(1),
            ))
            .or_draw()?;
    }
    Ok(())
}
