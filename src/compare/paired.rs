//! Paired statistics of per-patient differences: mean with a 95% t interval, the paired
//! t-test and the Wilcoxon signed-rank test (normal approximation with tie correction, zero
//! differences dropped), both two-sided. The special functions are the textbook ones:
//! log-gamma by Lanczos (g = 7), the regularised incomplete beta by its continued fraction
//! (modified Lentz), and the normal tail by erfc (Numerical Recipes' Chebyshev fit).

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Paired {
    pub n: usize,
    pub mean_diff: f64,
    pub ci95: (f64, f64),
    pub t_p: f64,
    pub wilcoxon_p: f64,
}

fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    let t = x + 7.5;
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Continued fraction of the incomplete beta (modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    let tiny = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < tiny {
        d = tiny;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..500 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        d = if d.abs() < tiny { tiny } else { d };
        c = 1.0 + aa / c;
        c = if c.abs() < tiny { tiny } else { c };
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        d = if d.abs() < tiny { tiny } else { d };
        c = 1.0 + aa / c;
        c = if c.abs() < tiny { tiny } else { c };
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// Regularised incomplete beta I_x(a, b).
pub(crate) fn inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front =
        (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    }
}

/// Two-sided p-value of Student's t with `df` degrees of freedom.
pub(crate) fn t_two_sided_p(t: f64, df: f64) -> f64 {
    if !t.is_finite() {
        return if t.is_nan() { f64::NAN } else { 0.0 };
    }
    inc_beta(df / 2.0, 0.5, df / (df + t * t))
}

/// The t quantile with two-sided tail probability `alpha` (bisection on the CDF).
pub(crate) fn t_critical(alpha: f64, df: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1e3);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_two_sided_p(mid, df) > alpha {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

/// Complementary error function (Chebyshev approximation, relative error < 1.2e-7).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// Two-sided Wilcoxon signed-rank p-value (normal approximation, tie-corrected).
pub(crate) fn wilcoxon_p(diffs: &[f64]) -> f64 {
    let mut nz: Vec<f64> = diffs.iter().copied().filter(|d| *d != 0.0).collect();
    let n = nz.len();
    if n == 0 {
        return 1.0;
    }
    nz.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let (mut w_plus, mut tie_term) = (0.0, 0.0);
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && nz[j + 1].abs() == nz[i].abs() {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        let t = (j - i + 1) as f64;
        tie_term += t * t * t - t;
        for d in &nz[i..=j] {
            if *d > 0.0 {
                w_plus += rank;
            }
        }
        i = j + 1;
    }
    let nf = n as f64;
    let mean = nf * (nf + 1.0) / 4.0;
    let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - tie_term / 48.0;
    if var <= 0.0 {
        return 1.0;
    }
    // Continuity correction towards the mean.
    let z = ((w_plus - mean).abs() - 0.5).max(0.0) / var.sqrt();
    erfc(z / std::f64::consts::SQRT_2).min(1.0)
}

/// All statistics of the differences `b - a` over paired patients.
pub fn paired(diffs: &[f64]) -> Paired {
    let n = diffs.len();
    let mean = crate::stats::mean(diffs);
    let sd = crate::stats::sd(diffs);
    let df = n as f64 - 1.0;
    let se = sd / (n as f64).sqrt();
    let (t_p, ci95) = if n < 2 {
        (f64::NAN, (f64::NAN, f64::NAN))
    } else if se == 0.0 {
        (if mean == 0.0 { 1.0 } else { 0.0 }, (mean, mean))
    } else {
        let tc = t_critical(0.05, df);
        (
            t_two_sided_p(mean / se, df),
            (mean - tc * se, mean + tc * se),
        )
    };
    Paired {
        n,
        mean_diff: mean,
        ci95,
        t_p,
        wilcoxon_p: wilcoxon_p(diffs),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn special_functions_match_known_values() {
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-12);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-12);
        // I_0.5(2, 3) = 11/16.
        assert!((inc_beta(2.0, 3.0, 0.5) - 0.6875).abs() < 1e-12);
        // Student's t: t = 2.228 at df = 10 is the 5% two-sided point; 1.96 for large df.
        assert!((t_critical(0.05, 10.0) - 2.228_138_85).abs() < 1e-6);
        assert!((t_critical(0.05, 1e6) - 1.959_966).abs() < 1e-4);
        assert!((t_two_sided_p(2.0, 5.0) - 0.101_939_9).abs() < 1e-6);
        assert!((erfc(1.0) - 0.157_299_207).abs() < 1e-7);
    }

    #[test]
    fn paired_statistics_of_a_small_sample() {
        // Differences 1..=10: mean 5.5, SD 3.0277, t = 5.7446 (df 9), p = 0.000278.
        let d: Vec<f64> = (1..=10).map(f64::from).collect();
        let p = paired(&d);
        assert!((p.mean_diff - 5.5).abs() < 1e-12);
        assert!((p.t_p - 2.78e-4).abs() < 5e-6, "{}", p.t_p);
        let half = 2.262_157 * 3.027_650 / 10f64.sqrt();
        assert!((p.ci95.0 - (5.5 - half)).abs() < 1e-4);
        // Wilcoxon: all 10 positive, W+ = 55, z = (55 - 27.5 - 0.5)/sqrt(96.25) = 2.752, p = 0.0059.
        assert!((p.wilcoxon_p - 0.005_922).abs() < 2e-5, "{}", p.wilcoxon_p);
        // No difference at all.
        let z = paired(&[0.0; 8]);
        assert_eq!((z.t_p, z.wilcoxon_p), (1.0, 1.0));
    }
}
