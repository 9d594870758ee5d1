//! Shared drawing helpers: colours, fonts, ranges, tick labels, series extraction.

use plotters::prelude::*;
use serde_json::Value;

use crate::PlotError;

/// The drawing area type every plot draws on.
pub(crate) type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

pub(crate) const FONT: &str = "sans-serif";
pub(crate) const TITLE_SIZE: u32 = 20;
pub(crate) const CAPTION_SIZE: u32 = 15;
pub(crate) const LABEL_SIZE: u32 = 13;

/// Measured data.
pub(crate) const MEASURED: RGBColor = RGBColor(40, 40, 40);
/// Colour cycle for model curves and inputs (matplotlib's tab10, colour-blind friendlier
/// order first).
pub(crate) const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];
/// Band and reference lines.
pub(crate) const BAND: RGBColor = RGBColor(214, 39, 40);

pub(crate) fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Maps any drawing error into ours.
pub(crate) trait OrDraw<T> {
    fn or_draw(self) -> Result<T, PlotError>;
}

impl<T, E: std::fmt::Display> OrDraw<T> for Result<T, E> {
    fn or_draw(self) -> Result<T, PlotError> {
        self.map_err(|e| PlotError::Draw(e.to_string()))
    }
}

/// A tick label with at most four significant digits and no trailing zeros.
pub(crate) fn tick(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.1e}");
    }
    let digits = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
    let s = format!("{v:.digits$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" { "0".into() } else { s }
}

/// A tick label on an axis spanning `span`: values within round-off of zero print as `0`.
pub(crate) fn tick_in(v: f64, span: f64) -> String {
    if v.abs() <= 1e-9 * span.abs() {
        "0".into()
    } else {
        tick(v)
    }
}

/// Tick positions for a log axis over `[lo, hi]`: labelled ones (decades, with 2 and 5 when
/// the range spans under three decades, and 1.5, 3 and 7 under one) and unlabelled grid lines
/// at every integer multiple of a decade.
pub(crate) fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let decades = (hi / lo).log10();
    let mantissas: &[f64] = if decades > 2.5 {
        &[1.0]
    } else if decades > 1.0 {
        &[1.0, 2.0, 5.0]
    } else {
        &[1.0, 1.5, 2.0, 3.0, 5.0, 7.0]
    };
    let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let inside = |v: &f64| *v >= lo * (1.0 - 1e-12) && *v <= hi * (1.0 + 1e-12);
    let mut major = Vec::new();
    let mut minor = Vec::new();
    for k in k0..=k1 {
        let d = 10f64.powi(k);
        major.extend(mantissas.iter().map(|m| m * d).filter(inside));
        minor.extend((1..10).map(|m| m as f64 * d).filter(inside));
    }
    (major, minor)
}

/// Finite min and max of the values, padded by 5 % (a flat or empty set gets a unit span).
pub(crate) fn range(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.05 * span
    } else if lo != 0.0 {
        0.1 * lo.abs()
    } else {
        1.0
    };
    (lo - pad, hi + pad)
}

/// Positive finite min and max for a log axis (a flat set gets a decade around it).
pub(crate) fn log_range(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(l, h), v| (l.min(v), h.max(v)));
    if !lo.is_finite() {
        return None;
    }
    if hi <= lo {
        return Some((lo / 3.0, lo * 3.0));
    }
    Some((lo, hi))
}

/// A numeric array of a series object; `null`s (non-finite values serialised by serde_json)
/// become NaN. `None` when the key is missing or not an array.
pub(crate) fn floats(obj: &Value, key: &str) -> Option<Vec<f64>> {
    obj.get(key)?
        .as_array()
        .map(|a| a.iter().map(|v| v.as_f64().unwrap_or(f64::NAN)).collect())
}

/// Splits `(x, y)` pairs into runs of finite points, also breaking where `x` jumps by more than
/// `max_dx` (a gap in the record), so a line is never drawn across missing data.
pub(crate) fn runs(x: &[f64], y: &[f64], max_dx: f64) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for (xv, yv) in x.iter().zip(y) {
        if !(xv.is_finite() && yv.is_finite()) {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            continue;
        }
        if let Some((px, _)) = cur.last()
            && xv - px > max_dx
        {
            out.push(std::mem::take(&mut cur));
        }
        cur.push((*xv, *yv));
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Values clamped into `[lo, hi]` so a diverging curve stays inside its panel.
pub(crate) fn clamp_all(v: &[(f64, f64)], lo: f64, hi: f64) -> Vec<(f64, f64)> {
    v.iter().map(|(x, y)| (*x, y.clamp(lo, hi))).collect()
}

/// The median spacing of `x` (0 for fewer than two points).
pub(crate) fn median_step(x: &[f64]) -> f64 {
    let mut d: Vec<f64> = x
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// A legend line sample.
pub(crate) fn legend_line<C: Color + Copy>(
    c: C,
    width: u32,
) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(width))
}

/// Draws the series labels box in the upper right.
pub(crate) fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<(), PlotError> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((FONT, LABEL_SIZE))
        .draw()
        .or_draw()
}

/// Average advance of a sans-serif glyph as a share of the font size (a little above the
/// 0.5-0.55 of Latin text, so mixed symbols fit too).
const GLYPH_WIDTH: f64 = 0.6;

/// How many title characters fit across `width` pixels with a margin on both sides.
pub(crate) fn title_chars(width: u32) -> usize {
    ((f64::from(width) - 2.0 * f64::from(TITLE_SIZE)) / (GLYPH_WIDTH * f64::from(TITLE_SIZE)))
        .floor()
        .max(10.0) as usize
}

/// Fills the document white and writes the title, shortened with `…` to the width of the
/// plot (a centred title that is too long would be clipped at both ends); returns the area
/// below it.
pub(crate) fn titled<'a>(root: &Area<'a>, title: &str) -> Result<Area<'a>, PlotError> {
    root.fill(&WHITE).or_draw()?;
    let fitted = crate::fit::short(title, title_chars(root.dim_in_pixel().0));
    root.titled(&fitted, (FONT, TITLE_SIZE)).or_draw()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn titles_are_shortened_to_the_width_of_the_plot() {
        assert_eq!(title_chars(800), 63);
        let mut svg = String::new();
        {
            let root = plotters::prelude::SVGBackend::with_string(&mut svg, (400, 300))
                .into_drawing_area();
            let long = format!("Bode: IMU/GyrX / {}", "0.25*RCOU/Ch2 + ".repeat(8));
            titled(&root, &long).unwrap();
        }
        let text = svg.split("<text").nth(1).unwrap_or_default();
        let text = text.split('>').nth(1).unwrap_or_default();
        let text = text.split('<').next().unwrap_or_default().trim();
        assert!(text.starts_with("Bode: IMU/GyrX"), "{text}");
        assert!(text.ends_with('…'), "{text}");
        assert!(text.chars().count() <= title_chars(400), "{text}");
    }

    #[test]
    fn ticks_are_short_and_exact_enough() {
        assert_eq!(tick(0.30000000000000004), "0.3");
        assert_eq!(tick(-12.5), "-12.5");
        assert_eq!(tick(1500.0), "1500");
        assert_eq!(tick(2e-5), "2.0e-5");
        assert_eq!(tick(0.0), "0");
    }

    #[test]
    fn runs_break_at_gaps_and_non_finite_values() {
        let x = [0.0, 1.0, 2.0, 10.0, 11.0, 12.0];
        let y = [1.0, 2.0, f64::NAN, 3.0, 4.0, 5.0];
        let r = runs(&x, &y, 2.0);
        assert_eq!(r.len(), 2);
        assert_eq!(r[0], vec![(0.0, 1.0), (1.0, 2.0)]);
        assert_eq!(r[1].len(), 3);
    }

    #[test]
    fn ranges_pad_and_survive_flat_or_empty_data() {
        assert_eq!(range([0.0, 10.0]), (-0.5, 10.5));
        assert_eq!(range([f64::NAN]), (-1.0, 1.0));
        let (lo, hi) = range([2.0, 2.0]);
        assert!(lo < 2.0 && hi > 2.0);
    }
}
