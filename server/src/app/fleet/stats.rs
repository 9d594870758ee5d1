//! Fleet statistics of one parameter: mean, sample standard deviation and robust outliers.
//!
//! Outliers are judged against the median and the median absolute deviation scaled to a
//! normal standard deviation (`MAD * 1.4826`), so one wild vehicle cannot widen the band that
//! should catch it, as it would with the mean and standard deviation. When more than half the
//! vehicles agree exactly the MAD is 0; the sample standard deviation is the spread then.

/// `MAD * 1.4826` estimates the standard deviation of normally distributed values.
const MAD_TO_STD: f64 = 1.4826;
/// A value further than this many spreads from the median is an outlier.
const OUTLIER_SPREADS: f64 = 3.0;
/// With fewer values than this there is no basis for calling one an outlier.
const MIN_FOR_OUTLIERS: usize = 3;

/// Statistics of one parameter across vehicles.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Stats {
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (divisor `n - 1`; 0 for one value).
    pub std: f64,
    /// Number of values.
    pub count: usize,
    /// Indices (into the input) of the outliers.
    pub outliers: Vec<usize>,
}

fn median(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

fn sorted(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    v
}

/// The statistics of `values`; `None` when there are none. Callers pass finite values only.
pub(super) fn summarize(values: &[f64]) -> Option<Stats> {
    let count = values.len();
    if count == 0 {
        return None;
    }
    let n = count as f64;
    let mean = values.iter().sum::<f64>() / n;
    let std = if count > 1 {
        (values.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    let mut outliers = Vec::new();
    if count >= MIN_FOR_OUTLIERS {
        let med = median(&sorted(values.iter().copied()));
        let mad = median(&sorted(values.iter().map(|x| (x - med).abs())));
        let spread = if mad > 0.0 { MAD_TO_STD * mad } else { std };
        if spread > 0.0 {
            outliers = (0..count)
                .filter(|&i| (values[i] - med).abs() > OUTLIER_SPREADS * spread)
                .collect();
        }
    }
    Some(Stats {
        mean,
        std,
        count,
        outliers,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn one_wild_vehicle_of_five_is_an_outlier_of_the_median_and_mad() {
        // median 1.05; |x - median| = 0.05 0.05 0.15 0 0.95 -> MAD 0.05, spread 0.07413,
        // band 3 * 0.07413 = 0.2224: only 2.0 (0.95 away) is outside.
        // mean 6.05 / 5 = 1.21; sample std sqrt(0.802 / 4) = 0.447772263544762.
        let s = summarize(&[1.0, 1.1, 0.9, 1.05, 2.0]).unwrap();
        assert!((s.mean - 1.21).abs() < 1e-12);
        assert!((s.std - 0.447_772_263_544_762_24).abs() < 1e-12);
        assert_eq!((s.count, s.outliers), (5, vec![4]));
    }

    #[test]
    fn the_standard_deviation_is_the_spread_when_most_values_agree_exactly() {
        // Nine 1s and a 5: MAD 0, so the spread is the sample std sqrt(14.4 / 9) = 1.2649;
        // |5 - 1| = 4 > 3 * 1.2649 = 3.795.
        let mut v = vec![1.0; 9];
        v.push(5.0);
        let s = summarize(&v).unwrap();
        assert!((s.std - 1.264_911_064_067_351_8).abs() < 1e-12);
        assert_eq!(s.outliers, vec![9]);
        // All equal: no spread at all, no outliers.
        assert!(summarize(&[2.0; 4]).unwrap().outliers.is_empty());
    }

    #[test]
    fn fewer_than_three_values_have_no_outliers() {
        let s = summarize(&[1.0, 100.0]).unwrap();
        assert!(s.outliers.is_empty());
        assert_eq!(summarize(&[3.0]).unwrap().std, 0.0);
        assert_eq!(summarize(&[]), None);
    }
}
