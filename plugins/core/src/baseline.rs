//! The input-free model every fit must beat: an AR model of the output with an intercept,
//! `y(k) = c + sum_{i=1..n} phi_i y(k-i) + e(k)`, fitted by least squares (QR) on the rows of
//! every segment that have `n` past samples. Its one-step prediction fit is the report's
//! `baseline_fit_percent` (see [`crate::metrics`]): a model whose prediction does not beat it
//! carries no information about its input, whatever its own fit.

use nalgebra::{DMatrix, DVector};

use crate::dataset::Dataset;

/// A fitted input-free AR model.
#[derive(Debug, Clone, PartialEq)]
pub struct ArBaseline {
    /// `phi_1..phi_n`.
    pub coef: Vec<f64>,
    /// The intercept `c`.
    pub intercept: f64,
}

impl ArBaseline {
    /// Fits AR(`order`) with an intercept to the output of `ds`, segment by segment. `None`
    /// when the data are too short for the order or the solve is degenerate.
    pub fn fit(ds: &Dataset, order: usize) -> Option<Self> {
        let rows = ds.rows_with_history(order);
        let m: usize = rows.iter().map(|r| r.len()).sum();
        let d = order + 1;
        if m <= d {
            return None;
        }
        let y = &ds.output;
        let mut x = DMatrix::<f64>::zeros(m, d);
        let mut t = DVector::<f64>::zeros(m);
        let mut i = 0;
        for r in &rows {
            for k in r.clone() {
                x[(i, 0)] = 1.0;
                for j in 1..=order {
                    x[(i, j)] = y[k - j];
                }
                t[i] = y[k];
                i += 1;
            }
        }
        // Column scaling keeps the solve accurate on signals with large offsets.
        let scale: Vec<f64> = (0..d)
            .map(|j| x.column(j).amax().max(f64::MIN_POSITIVE))
            .collect();
        for (j, s) in scale.iter().enumerate() {
            x.column_mut(j).scale_mut(1.0 / s);
        }
        let svd = x.svd(true, true);
        let top = svd.singular_values.max();
        if !(top.is_finite() && top > 0.0) {
            return None;
        }
        let theta = svd.solve(&t, 1e-12 * top).ok()?;
        let theta: Vec<f64> = theta.iter().zip(&scale).map(|(v, s)| v / s).collect();
        if theta.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some(ArBaseline {
            intercept: theta[0],
            coef: theta[1..].to_vec(),
        })
    }

    /// The order `n`.
    pub fn order(&self) -> usize {
        self.coef.len()
    }

    /// One-step predictions of `y`; the first `n` samples are the measured ones.
    pub fn predict(&self, y: &[f64]) -> Vec<f64> {
        let n = self.order();
        (0..y.len())
            .map(|k| {
                if k < n {
                    y[k]
                } else {
                    self.intercept
                        + self
                            .coef
                            .iter()
                            .enumerate()
                            .map(|(j, c)| c * y[k - 1 - j])
                            .sum::<f64>()
                }
            })
            .collect()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::signal::Rng;

    #[test]
    fn an_ar_process_with_an_offset_is_recovered() {
        let mut rng = Rng::new(5);
        let e = rng.white(5000, 0.1);
        let mut y = vec![3.0; 5000];
        for k in 2..5000 {
            y[k] = 0.6 + 1.2 * y[k - 1] - 0.4 * y[k - 2] + e[k];
        }
        let ds = Dataset::new(0.1, vec![], y, vec![], "y".into()).unwrap();
        let b = ArBaseline::fit(&ds, 2).unwrap();
        assert!((b.coef[0] - 1.2).abs() < 0.02, "{b:?}");
        assert!((b.coef[1] + 0.4).abs() < 0.02, "{b:?}");
        assert!((b.intercept - 0.6).abs() < 0.05, "{b:?}");
    }

    #[test]
    fn too_few_samples_give_no_baseline() {
        let ds = Dataset::new(0.1, vec![], vec![1.0, 2.0, 3.0], vec![], "y".into()).unwrap();
        assert!(ArBaseline::fit(&ds, 2).is_none());
    }
}
