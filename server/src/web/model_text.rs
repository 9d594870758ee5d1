//! The model page's words: the model as an equation or transfer function (what the CLI's fit
//! table prints), and readable labels for the estimator-specific metrics keys.

use sysid_core::{FitReport, Model};

use super::html::{esc, num};

/// A polynomial in `x` from coefficients of rising powers of `x^-1` (`[1, a1, a2]` ->
/// `1 + a1 q^-1 + a2 q^-2`), zero terms left out.
fn backward(coef: &[f64], var: &str) -> String {
    let mut s = String::new();
    for (i, c) in coef.iter().enumerate() {
        if *c == 0.0 {
            continue;
        }
        let term = match i {
            0 => num(c.abs()),
            _ => format!("{}·{var}<sup>−{i}</sup>", num(c.abs())),
        };
        if s.is_empty() {
            if *c < 0.0 {
                s.push('−');
            }
        } else {
            s.push_str(if *c < 0.0 { " − " } else { " + " });
        }
        s.push_str(&term);
    }
    if s.is_empty() { "0".into() } else { s }
}

/// A polynomial in `s` from coefficients in descending powers.
fn descending(coef: &[f64]) -> String {
    let n = coef.len();
    let mut s = String::new();
    for (i, c) in coef.iter().enumerate() {
        if *c == 0.0 {
            continue;
        }
        let p = n - 1 - i;
        let mag = num(c.abs());
        let term = match p {
            0 => mag,
            1 => format!("{mag}·s"),
            _ => format!("{mag}·s<sup>{p}</sup>"),
        };
        if s.is_empty() {
            if *c < 0.0 {
                s.push('−');
            }
        } else {
            s.push_str(if *c < 0.0 { " − " } else { " + " });
        }
        s.push_str(&term);
    }
    if s.is_empty() { "0".into() } else { s }
}

/// The model of `r` as HTML (`<p id="equation">` lines).
pub(crate) fn equation(r: &FitReport) -> String {
    let inputs = &r.data.inputs;
    let input = |i: usize| esc(inputs.get(i).map_or("u", String::as_str));
    let output = esc(&r.data.output);
    let mut b = String::from("<div id=\"equation\">");
    match &r.model {
        Model::Polynomial(p) if p.a == p.c && p.a.len() > 1 => {
            b.push_str(
                "<p>Output error: y(k) = Σ B<sub>i</sub>(q)/F(q) u<sub>i</sub>(k) + e(k)</p>",
            );
            b.push_str(&format!("<p>F(q) = {}</p>", backward(&p.a, "q")));
            for (i, bi) in p.b.iter().enumerate() {
                b.push_str(&format!(
                    "<p>B(q) for {} = {}</p>",
                    input(i),
                    backward(bi, "q")
                ));
            }
        }
        Model::Polynomial(p) => {
            b.push_str(&format!(
                "<p>A(q) y(k) = Σ B<sub>i</sub>(q) u<sub>i</sub>(k) + C(q) e(k), y = {output}, \
                 T<sub>s</sub> = {} s</p>",
                num(p.sample_time)
            ));
            b.push_str(&format!("<p>A(q) = {}</p>", backward(&p.a, "q")));
            for (i, bi) in p.b.iter().enumerate() {
                b.push_str(&format!(
                    "<p>B(q) for {} = {}</p>",
                    input(i),
                    backward(bi, "q")
                ));
            }
            if p.c.len() > 1 {
                b.push_str(&format!("<p>C(q) = {}</p>", backward(&p.c, "q")));
            }
        }
        Model::TransferFunction(tf) => {
            let delay = if tf.delay != 0.0 {
                format!(" · e<sup>−{} s</sup>", num(tf.delay))
            } else {
                String::new()
            };
            for (i, n) in tf.num.iter().enumerate() {
                b.push_str(&format!(
                    "<p>{output} / {} = ({}) / ({}){delay}</p>",
                    input(i),
                    descending(n),
                    descending(&tf.den)
                ));
            }
        }
        Model::Physical(p) => {
            b.push_str(&format!(
                "<p>{} template: {}</p>",
                esc(&p.template),
                esc(&p.equation)
            ));
        }
        Model::FrequencyResponse(f) => {
            b.push_str(&format!(
                "<p>A frequency response at {} frequencies (no parametric model).</p>",
                f.w.len()
            ));
        }
    }
    b.push_str("</div>");
    b
}

/// A readable label for an estimator's metrics key (`coherence_mean` -> `mean coherence`);
/// unknown keys get their underscores replaced.
pub(crate) fn label(key: &str) -> String {
    let known = match key {
        "cost" => "fit cost J (NAVFIT)",
        "cost_verdict" => "fit cost verdict",
        "coherence_mean" => "mean coherence in the band",
        "fit_band_min" => "fit band, low end (rad/s)",
        "fit_band_max" => "fit band, high end (rad/s)",
        "band_source" => "fit band chosen by",
        "coherent_band_min" => "coherent band, low end (rad/s)",
        "coherent_band_max" => "coherent band, high end (rad/s)",
        "response_method" => "frequency response from",
        "reference" => "closed-loop reference",
        "noise_variance" => "noise variance",
        "rows" => "regression rows",
        "loss" => "loss (error variance)",
        "loss_whitened" => "loss of the whitened pass",
        _ => "",
    };
    if known.is_empty() {
        key.replace('_', " ")
    } else {
        known.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomials_print_with_signs_and_powers() {
        let a = backward(&[1.0, -1.5, 0.7], "q");
        assert!(
            a.starts_with("1.000 − 1.500·q<sup>−1</sup> + 0.7000·q<sup>−2</sup>"),
            "{a}"
        );
        let d = descending(&[1.0, 0.0, 4.0]);
        assert_eq!(d, "1.000·s<sup>2</sup> + 4.000");
        assert_eq!(label("coherence_mean"), "mean coherence in the band");
        assert_eq!(label("some_new_key"), "some new key");
    }
}
