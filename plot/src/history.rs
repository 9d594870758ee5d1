//! A parameter across model versions with ±1 standard-error bars.

use plotters::prelude::*;

use crate::draw::{
    CAPTION_SIZE, FONT, LABEL_SIZE, OrDraw, colour, legend, legend_line, range, tick, tick_in,
    titled,
};
use crate::fit::short;
use crate::{HistoryPoint, PlotError, PlotKind, PlotOptions};

pub(crate) fn draw(
    points: &[HistoryPoint],
    parameter: &str,
    unit: &str,
    opts: &PlotOptions,
) -> Result<String, PlotError> {
    let mut pts: Vec<HistoryPoint> = points
        .iter()
        .copied()
        .filter(|p| p.value.is_finite())
        .collect();
    if pts.is_empty() {
        return Err(PlotError::NoSeries {
            kind: PlotKind::History,
            reason: format!(
                "no version has a finite value of {parameter}: identify a model that estimates it"
            ),
        });
    }
    pts.sort_by_key(|p| p.version);
    let bar = |p: &HistoryPoint| p.std.filter(|s| s.is_finite() && *s >= 0.0);
    let (lo, hi) = range(pts.iter().flat_map(|p| {
        let s = bar(p).unwrap_or(0.0);
        [p.value - s, p.value + s]
    }));
    // Headroom for the legend box.
    let hi = hi + 0.15 * (hi - lo);
    let v0 = pts.first().map_or(0, |p| p.version) as f64 - 0.5;
    let v1 = pts.last().map_or(0, |p| p.version) as f64 + 0.5;
    let name = short(parameter, 30);
    let ydesc = if unit.trim().is_empty() {
        name.clone()
    } else {
        format!("{name} ({})", short(unit, 15))
    };
    let title = format!("History of {name} across model versions");
    let (w, h) = opts.size();
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let body = titled(&root, &title)?;
        let latest = pts.last().copied();
        let caption = match latest {
            Some(p) => match bar(&p) {
                Some(s) => format!(
                    "latest: version {}, {name} = {} ± {}",
                    p.version,
                    tick(p.value),
                    tick(s)
                ),
                None => format!("latest: version {}, {name} = {}", p.version, tick(p.value)),
            },
            None => String::new(),
        };
        let mut chart = ChartBuilder::on(&body)
            .caption(caption, (FONT, CAPTION_SIZE))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(v0..v1, lo..hi)
            .or_draw()?;
        // Integer versions only; at most ~12 labels.
        let span = (v1 - v0).max(1.0);
        let every = (span / 12.0).ceil().max(1.0);
        chart
            .configure_mesh()
            .x_desc("model version")
            .y_desc(ydesc)
            .x_labels((span / every).ceil() as usize + 2)
            .x_label_formatter(&|v| {
                if (v - v.round()).abs() < 1e-9 && v.round() >= 0.0 {
                    format!("{}", v.round() as i64)
                } else {
                    String::new()
                }
            })
            .y_label_formatter(&|v| tick_in(*v, hi - lo))
            .label_style((FONT, LABEL_SIZE))
            .axis_desc_style((FONT, LABEL_SIZE + 1))
            .light_line_style(BLACK.mix(0.05))
            .bold_line_style(BLACK.mix(0.12))
            .draw()
            .or_draw()?;
        let c = colour(0);
        let line: Vec<(f64, f64)> = pts.iter().map(|p| (p.version as f64, p.value)).collect();
        chart
            .draw_series(LineSeries::new(line.clone(), c.mix(0.5).stroke_width(1)))
            .or_draw()?;
        chart
            .draw_series(
                line.iter()
                    .map(|(x, y)| Circle::new((*x, *y), 4, c.filled())),
            )
            .or_draw()?
            .label(format!("{name} (estimate)"))
            .legend(legend_line(c, 2));
        let cap = 0.12f64.min(0.3 * (v1 - v0) / pts.len() as f64);
        let bars: Vec<PathElement<(f64, f64)>> = pts
            .iter()
            .filter_map(|p| bar(p).map(|s| (p.version as f64, p.value, s)))
            .flat_map(|(x, y, s)| {
                [
                    PathElement::new(vec![(x, y - s), (x, y + s)], BLACK.stroke_width(1)),
                    PathElement::new(
                        vec![(x - cap, y - s), (x + cap, y - s)],
                        BLACK.stroke_width(1),
                    ),
                    PathElement::new(
                        vec![(x - cap, y + s), (x + cap, y + s)],
                        BLACK.stroke_width(1),
                    ),
                ]
            })
            .collect();
        if !bars.is_empty() {
            chart
                .draw_series(bars)
                .or_draw()?
                .label("± 1 standard error")
                .legend(legend_line(BLACK, 1));
        }
        legend(&mut chart)?;
        root.present().or_draw()?;
    }
    Ok(buf)
}
