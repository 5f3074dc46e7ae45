//! Descriptive statistics used by summaries and reports (one definition: SD with n - 1).

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Describe {
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation (n - 1); NaN for fewer than two values.
    pub sd: f64,
    pub min: f64,
    pub median: f64,
    pub max: f64,
}

pub fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Sample standard deviation (n - 1); NaN for fewer than two values.
pub fn sd(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return f64::NAN;
    }
    let m = mean(xs);
    (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
}

/// The `q`-quantile of ascending `sorted` values by linear interpolation between order
/// statistics (numpy's default, Hyndman and Fan's type 7); NaN for no values. The one
/// quantile of the crate (figures, benchmarks, tests).
pub(crate) fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// The 5, 50 and 95 % of `values` (sorted in place): a 90 % interval and its median.
pub(crate) fn p05_p50_p95(values: &mut [f64]) -> [f64; 3] {
    values.sort_by(f64::total_cmp);
    [0.05, 0.5, 0.95].map(|q| quantile_sorted(values, q))
}

pub fn describe(xs: &[f64]) -> Describe {
    let mut sorted = xs.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let median = if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    };
    Describe {
        n,
        mean: mean(xs),
        sd: sd(xs),
        min: sorted.first().copied().unwrap_or(f64::NAN),
        median,
        max: sorted.last().copied().unwrap_or(f64::NAN),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn describe_small_sample() {
        let d = describe(&[4.0, 1.0, 3.0, 2.0]);
        assert_eq!(
            (d.n, d.mean, d.median, d.min, d.max),
            (4, 2.5, 2.5, 1.0, 4.0)
        );
        assert!((d.sd - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!(sd(&[1.0]).is_nan());
    }
}
