//! One logged channel over time (the web page's quick look at a log).

use plotters::prelude::*;

use crate::PlotError;
use crate::PlotOptions;
use crate::draw::{
    CAPTION_SIZE, FONT, LABEL_SIZE, MEASURED, OrDraw, median_step, range, runs, tick, tick_in,
    titled,
};
use crate::fit::short;

pub(crate) fn draw(
    time: &[f64],
    values: &[f64],
    name: &str,
    unit: &str,
    opts: &PlotOptions,
) -> Result<String, PlotError> {
    if time.len() != values.len() {
        return Err(PlotError::BadSeries {
            series: name.to_string(),
            reason: format!("{} times for {} values", time.len(), values.len()),
        });
    }
    let label = if unit.trim().is_empty() {
        short(name, 40)
    } else {
        format!("{} ({})", short(name, 40), short(unit, 15))
    };
    let (t0, t1) = range(time.iter().copied());
    let (lo, hi) = range(values.iter().copied());
    let step = median_step(time);
    let max_dx = if step > 0.0 {
        5.0 * step
    } else {
        f64::INFINITY
    };
    let (w, h) = opts.size();
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let body = titled(&root, &format!("{name} over time"))?;
        let caption = format!(
            "{} samples, {} to {} s",
            values.len(),
            tick(time.first().copied().unwrap_or(0.0)),
            tick(time.last().copied().unwrap_or(0.0))
        );
        let mut chart = ChartBuilder::on(&body)
            .caption(caption, (FONT, CAPTION_SIZE))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(t0..t1, lo..hi)
            .or_draw()?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(label)
            .x_label_formatter(&|v| tick_in(*v, t1 - t0))
            .y_label_formatter(&|v| tick_in(*v, hi - lo))
            .label_style((FONT, LABEL_SIZE))
            .axis_desc_style((FONT, LABEL_SIZE + 1))
            .light_line_style(BLACK.mix(0.05))
            .bold_line_style(BLACK.mix(0.12))
            .draw()
            .or_draw()?;
        for run in runs(time, values, max_dx) {
            chart
                .draw_series(LineSeries::new(run, MEASURED.stroke_width(1)))
                .or_draw()?;
        }
        root.present().or_draw()?;
    }
    Ok(buf)
}
