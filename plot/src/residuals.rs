//! Residual autocorrelation (lags 1..max_lag) and cross-correlation with each input (lags
//! -max_lag..max_lag) as stems, with the 95 % bands the report's tests use (METHODS.md 5).

use plotters::prelude::*;
use sysid_core::{FitReport, ResidualTests};

use crate::draw::{
    Area, BAND, CAPTION_SIZE, FONT, LABEL_SIZE, OrDraw, colour, legend, legend_line, tick, tick_in,
    titled,
};
use crate::fit::short;
use crate::{PlotError, PlotOptions};

struct Panel<'a> {
    caption: String,
    ydesc: &'static str,
    lags: Vec<f64>,
    values: &'a [f64],
    band: f64,
    band_label: String,
    colour: RGBColor,
}

pub(crate) fn draw(report: &FitReport, opts: &PlotOptions) -> Result<String, PlotError> {
    let Some(r) = &report.residuals else {
        return Err(PlotError::NoSeries {
            kind: crate::PlotKind::Residuals,
            reason: "the report has no residual tests".into(),
        });
    };
    let panels = panels(report, r)?;
    let (w, h) = opts.size();
    // Keep each panel at least 180 px tall when there are many inputs.
    let h = h.max(180 * panels.len() as u32 + 40);
    let title = short(
        &format!(
            "Residuals of {} ({}): one-step prediction errors on the estimation window",
            short(&report.data.output, 30),
            report.estimator
        ),
        100,
    );
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let body = titled(&root, &title)?;
        for (area, p) in body.split_evenly((panels.len(), 1)).iter().zip(&panels) {
            draw_panel(area, p)?;
        }
        root.present().or_draw()?;
    }
    Ok(buf)
}

fn panels<'a>(report: &FitReport, r: &'a ResidualTests) -> Result<Vec<Panel<'a>>, PlotError> {
    let lag = r.autocorr.len();
    let verdict = |ok: bool, yes: &str, no: &str| if ok { yes } else { no }.to_string();
    let mut out = vec![Panel {
        caption: format!(
            "Autocorrelation: {} (Ljung-Box Q = {} {} {})",
            verdict(r.autocorr_ok, "white", "not white"),
            tick(r.ljung_box_q),
            if r.autocorr_ok { "<=" } else { ">" },
            tick(r.ljung_box_limit)
        ),
        ydesc: "r_e(k) (-)",
        lags: (1..=lag).map(|k| k as f64).collect(),
        values: &r.autocorr,
        band: r.bound_95,
        band_label: format!("95 % band (±{})", tick(r.bound_95)),
        colour: colour(0),
    }];
    for (i, c) in r.crosscorr.iter().enumerate() {
        if c.len() != 2 * lag + 1 {
            return Err(PlotError::BadSeries {
                series: "residuals.crosscorr".into(),
                reason: format!(
                    "input {} has {} lags, expected {} for max_lag {lag}",
                    i + 1,
                    c.len(),
                    2 * lag + 1
                ),
            });
        }
        let name = report
            .data
            .inputs
            .get(i)
            .cloned()
            .unwrap_or_else(|| format!("u{}", i + 1));
        let stat = r.crosscorr_stat.get(i).copied().unwrap_or(f64::NAN);
        let ok = stat <= r.crosscorr_limit;
        let band = r.crosscorr_bound_95.get(i).copied().unwrap_or(r.bound_95);
        out.push(Panel {
            caption: format!(
                "Cross-correlation with {}: {} (S = {} {} {})",
                short(&name, 40),
                verdict(ok, "independent", "correlated"),
                tick(stat),
                if ok { "<=" } else { ">" },
                tick(r.crosscorr_limit)
            ),
            ydesc: "r_eu(k) (-)",
            lags: (0..=2 * lag).map(|k| k as f64 - lag as f64).collect(),
            values: c,
            band,
            band_label: format!("95 % band (±{}, Bartlett)", tick(band)),
            colour: colour(1 + i),
        });
    }
    Ok(out)
}

fn draw_panel(area: &Area<'_>, p: &Panel<'_>) -> Result<(), PlotError> {
    let x0 = p.lags.first().copied().unwrap_or(0.0) - 1.0;
    let x1 = p.lags.last().copied().unwrap_or(1.0) + 1.0;
    let m = p
        .values
        .iter()
        .filter(|v| v.is_finite())
        .fold(p.band.abs(), |m, v| m.max(v.abs()))
        .max(1e-12)
        * 1.15;
    let mut chart = ChartBuilder::on(area)
        .caption(&p.caption, (FONT, CAPTION_SIZE))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, -m..m)
        .or_draw()?;
    chart
        .configure_mesh()
        .x_desc("lag (samples)")
        .y_desc(p.ydesc)
        .x_label_formatter(&|v| tick_in(*v, x1 - x0))
        .y_label_formatter(&|v| tick_in(*v, 2.0 * m))
        .label_style((FONT, LABEL_SIZE))
        .axis_desc_style((FONT, LABEL_SIZE + 1))
        .light_line_style(BLACK.mix(0.05))
        .bold_line_style(BLACK.mix(0.12))
        .draw()
        .or_draw()?;
    let c = p.colour;
    let stems: Vec<(f64, f64)> = p
        .lags
        .iter()
        .zip(p.values)
        .filter(|(_, v)| v.is_finite())
        .map(|(k, v)| (*k, *v))
        .collect();
    chart
        .draw_series(
            stems
                .iter()
                .map(|(k, v)| PathElement::new(vec![(*k, 0.0), (*k, *v)], c.stroke_width(2))),
        )
        .or_draw()?
        .label(p.ydesc.trim_end_matches(" (-)"))
        .legend(legend_line(c, 2));
    chart
        .draw_series(
            stems
                .iter()
                .map(|(k, v)| Circle::new((*k, *v), 3, c.filled())),
        )
        .or_draw()?;
    chart
        .draw_series(LineSeries::new(vec![(x0, 0.0), (x1, 0.0)], BLACK.mix(0.5)))
        .or_draw()?;
    for (i, b) in [p.band, -p.band].into_iter().enumerate() {
        let anno = chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, b), (x1, b)],
                6,
                4,
                BAND.stroke_width(1),
            ))
            .or_draw()?;
        if i == 0 {
            anno.label(p.band_label.clone())
                .legend(legend_line(BAND, 1));
        }
    }
    legend(&mut chart)
}
