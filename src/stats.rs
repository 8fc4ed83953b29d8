//! Confidence intervals over repeated runs (`compare --seeds N`): the Student-t interval on a
//! mean, and the same on the log of paired ratios (a geometric mean with its interval). The
//! t quantile is computed here by inverting the t distribution's tail, written with the
//! regularized incomplete beta function, by bisection (no statistics crate). Also Pearson's
//! chi-square statistic and its upper tail (the incomplete gamma function), which the tests
//! of every sampler's density use.

use serde::Serialize;

/// The confidence level of every interval `compare` reports.
pub const CONFIDENCE: f64 = 0.95;

/// A mean over `n` runs with its two-sided [`CONFIDENCE`] interval: `lo`/`hi` are `None`
/// when there is no interval (fewer than two finite values).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Interval {
    /// The mean (for a ratio: the geometric mean); NaN when no value is finite.
    pub mean: f64,
    /// Lower end of the interval.
    pub lo: Option<f64>,
    /// Upper end of the interval.
    pub hi: Option<f64>,
    /// Number of finite values it was computed from.
    pub n: usize,
}

impl Interval {
    /// One value, no interval.
    pub fn single(x: f64) -> Interval {
        Interval::of(&[x])
    }

    /// The mean of the finite `values` and its Student-t interval,
    /// `mean ± t_{0.975, n−1} · s / √n` (`s` the sample standard deviation). With one value
    /// the mean is that value exactly and there is no interval.
    pub fn of(values: &[f64]) -> Interval {
        let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        let n = v.len();
        if n == 0 {
            return Interval { mean: f64::NAN, lo: None, hi: None, n };
        }
        let mean = v.iter().sum::<f64>() / n as f64;
        if n == 1 {
            return Interval { mean, lo: None, hi: None, n };
        }
        let half = half_width(&v, mean);
        Interval { mean, lo: Some(mean - half), hi: Some(mean + half), n }
    }

    /// The ratio `a / b` of two quantities measured in paired runs (`a[k]` and `b[k]` share
    /// run `k`): the geometric mean of the per-run ratios, with the interval
    /// `exp(mean ± t · s / √n)` of their logs. A side with one value (a run that did not
    /// depend on the seed) is paired with every value of the other. One pair: its ratio
    /// exactly (0 included), no interval. With several, pairs whose ratio is not finite and
    /// positive (no logarithm) are left out.
    pub fn ratio(a: &[f64], b: &[f64]) -> Interval {
        let n = if a.is_empty() || b.is_empty() {
            0
        } else if a.len() == 1 || b.len() == 1 {
            a.len().max(b.len())
        } else {
            a.len().min(b.len())
        };
        let pick = |v: &[f64], k: usize| if v.len() == 1 { v[0] } else { v[k] };
        if n == 1 {
            return Interval::single(a[0] / b[0]);
        }
        let ratios: Vec<f64> = (0..n).map(|k| pick(a, k) / pick(b, k)).filter(|r| r.is_finite() && *r > 0.0).collect();
        match ratios.len() {
            0 => Interval { mean: f64::NAN, lo: None, hi: None, n: 0 },
            1 => Interval::single(ratios[0]),
            m => {
                let logs: Vec<f64> = ratios.iter().map(|r| r.ln()).collect();
                let mean = logs.iter().sum::<f64>() / m as f64;
                let half = half_width(&logs, mean);
                Interval { mean: mean.exp(), lo: Some((mean - half).exp()), hi: Some((mean + half).exp()), n: m }
            }
        }
    }

    /// Whether there is an interval (at least two values).
    pub fn has_interval(&self) -> bool {
        self.lo.is_some()
    }

    /// `hi − lo`, 0 without an interval.
    pub fn width(&self) -> f64 {
        match (self.lo, self.hi) {
            (Some(lo), Some(hi)) => hi - lo,
            _ => 0.0,
        }
    }
}

/// `t_{(1+CONFIDENCE)/2, n−1} · s / √n` of `v` (n ≥ 2) around its mean.
fn half_width(v: &[f64], mean: f64) -> f64 {
    let n = v.len() as f64;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
    t_quantile(0.5 + CONFIDENCE / 2.0, n - 1.0) * (var / n).sqrt()
}

/// The quantile `t_{p, df}` of Student's t distribution with `df > 0` degrees of freedom,
/// for `p ∈ (0, 1)`: the `t` with `P(T ≤ t) = p` (e.g. `t_{0.975, 2} = 4.302653`). Found by
/// bisection on the upper tail `P(T > t) = I_{df/(df+t²)}(df/2, 1/2) / 2`, to a relative
/// 10⁻¹³; NaN outside the domain.
pub fn t_quantile(p: f64, df: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && df > 0.0) {
        return f64::NAN;
    }
    if p == 0.5 {
        return 0.0;
    }
    if p < 0.5 {
        return -t_quantile(1.0 - p, df);
    }
    let tail = 1.0 - p;
    let upper = |t: f64| 0.5 * inc_beta(df / 2.0, 0.5, df / (df + t * t));
    let (mut lo, mut hi) = (0.0, 1.0);
    while upper(hi) > tail {
        lo = hi;
        hi *= 2.0;
        if hi > 1e300 {
            return f64::INFINITY;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if upper(mid) > tail {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Smallest magnitude a term of a continued fraction evaluated by Lentz's method may take.
const LENTZ_TINY: f64 = 1e-300;

/// `x`, or [`LENTZ_TINY`] when it is (nearly) zero: Lentz's method divides by these terms.
fn off_zero(x: f64) -> f64 {
    if x.abs() < LENTZ_TINY {
        LENTZ_TINY
    } else {
        x
    }
}

/// Upper tail `P(X² ≥ x)` of the chi-square distribution with `dof` degrees of freedom,
/// `Q(dof/2, x/2)` by the series or continued fraction of the incomplete gamma function.
pub fn chi2_p_value(x: f64, dof: f64) -> f64 {
    let (a, x) = (dof / 2.0, x / 2.0);
    if x <= 0.0 {
        return 1.0;
    }
    let ln_gamma_a = ln_gamma(a);
    if x < a + 1.0 {
        let (mut sum, mut term, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        1.0 - sum * (-x + a * x.ln() - ln_gamma_a).exp()
    } else {
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / LENTZ_TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = off_zero(an * d + b);
            c = off_zero(b + an / c);
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        (-x + a * x.ln() - ln_gamma_a).exp() * h
    }
}

/// Pearson's chi-square of observed counts against expected counts; bins with expected
/// count below 5 are pooled into one. Returns `(statistic, degrees of freedom)`; a count in
/// a bin expected to be empty makes the statistic infinite (p = 0).
pub fn chi2(observed: &[f64], expected: &[f64]) -> (f64, f64) {
    let (mut stat, mut bins) = (0.0, 0usize);
    let (mut pool_o, mut pool_e) = (0.0, 0.0);
    for (&o, &e) in observed.iter().zip(expected) {
        if e <= 0.0 && o > 0.0 {
            return (f64::INFINITY, (expected.len().max(2) - 1) as f64);
        }
        if e < 5.0 {
            pool_o += o;
            pool_e += e;
        } else {
            stat += (o - e) * (o - e) / e;
            bins += 1;
        }
    }
    if pool_e > 0.0 {
        stat += (pool_o - pool_e) * (pool_o - pool_e) / pool_e.max(1e-300);
        bins += 1;
    }
    (stat, (bins.max(2) - 1) as f64)
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, nine coefficients: ≈ 15 significant digits).
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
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
        // Reflection: Γ(x) Γ(1 − x) = π / sin(πx).
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + G + 0.5;
    let sum = C[1..].iter().enumerate().fold(C[0], |s, (i, c)| s + c / (x + i as f64 + 1.0));
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + sum.ln()
}

/// The regularized incomplete beta function `I_x(a, b)`, by its continued fraction
/// (modified Lentz), on the side of `x` where it converges fast.
fn inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front = (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_fraction(a, b, x) / a
    } else {
        1.0 - front * beta_fraction(b, a, 1.0 - x) / b
    }
}

/// The continued fraction of `I_x(a, b)` (Numerical Recipes' `betacf`).
fn beta_fraction(a: f64, b: f64, x: f64) -> f64 {
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 / off_zero(1.0 - qab * x / qap);
    let mut h = d;
    for m in 1..100_000 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = off_zero(1.0 + aa * d);
        c = off_zero(1.0 + aa / c);
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = off_zero(1.0 + aa * d);
        c = off_zero(1.0 + aa / c);
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi2_p_value_matches_tables() {
        // Critical values: P(X² ≥ 3.841 | 1 dof) = 0.05, P(X² ≥ 18.307 | 10) = 0.05, P(≥ 23.209 | 10) = 0.01.
        assert!((chi2_p_value(3.841, 1.0) - 0.05).abs() < 1e-3);
        assert!((chi2_p_value(18.307, 10.0) - 0.05).abs() < 1e-3);
        assert!((chi2_p_value(23.209, 10.0) - 0.01).abs() < 1e-3);
        assert!((chi2_p_value(100.0, 100.0) - 0.4813).abs() < 2e-3);
    }

    #[test]
    fn t_quantiles_match_tables() {
        // qt(0.975, df), six decimals.
        let table = [
            (1.0, 12.706205),
            (2.0, 4.302653),
            (3.0, 3.182446),
            (4.0, 2.776445),
            (5.0, 2.570582),
            (9.0, 2.262157),
            (10.0, 2.228139),
            (20.0, 2.085963),
            (30.0, 2.042272),
            (60.0, 2.000298),
            (100.0, 1.983972),
            (120.0, 1.979930),
            (1000.0, 1.962339),
        ];
        for (df, q) in table {
            let t = t_quantile(0.975, df);
            assert!((t - q).abs() < 2e-6, "t_(0.975, {df}) = {t}, table {q}");
        }
        assert!((t_quantile(0.975, 1e7) - 1.959964).abs() < 1e-6, "the normal limit");
        assert_eq!(t_quantile(0.5, 3.0), 0.0);
        assert!((t_quantile(0.025, 4.0) + 2.776445).abs() < 2e-6, "symmetric");
        assert!(t_quantile(1.0, 3.0).is_nan() && t_quantile(0.9, 0.0).is_nan());
    }

    #[test]
    fn t_quantiles_match_closed_forms() {
        // df = 1 (Cauchy): tan(π(p − ½)); df = 2: (2p − 1)·√(2 / (4p(1 − p))).
        for k in 1..200 {
            let p = k as f64 / 200.0;
            let cauchy = (std::f64::consts::PI * (p - 0.5)).tan();
            let two = (2.0 * p - 1.0) * (2.0 / (4.0 * p * (1.0 - p))).sqrt();
            assert!((t_quantile(p, 1.0) - cauchy).abs() < 1e-9 * cauchy.abs().max(1.0), "df 1, p {p}");
            assert!((t_quantile(p, 2.0) - two).abs() < 1e-9 * two.abs().max(1.0), "df 2, p {p}");
        }
    }

    /// The t density integrated numerically (Simpson) up to the quantile gives back 0.975 for
    /// every df in 1..=1000: the quantile is within 10⁻⁶ of the true one.
    #[test]
    fn t_quantiles_invert_the_integrated_density_for_every_df_to_1000() {
        for df in 1..=1000 {
            let nu = df as f64;
            let q = t_quantile(0.975, nu);
            let ln_c = ln_gamma((nu + 1.0) / 2.0) - ln_gamma(nu / 2.0) - 0.5 * (nu * std::f64::consts::PI).ln();
            let pdf = |t: f64| (ln_c - (nu + 1.0) / 2.0 * (1.0 + t * t / nu).ln()).exp();
            let m = 4000;
            let h = q / m as f64;
            let simpson: f64 = (0..=m)
                .map(|i| {
                    pdf(i as f64 * h)
                        * if i == 0 || i == m {
                            1.0
                        } else if i % 2 == 1 {
                            4.0
                        } else {
                            2.0
                        }
                })
                .sum();
            let cdf = 0.5 + simpson * h / 3.0;
            let err = (cdf - 0.975).abs() / pdf(q);
            assert!(err < 1e-6, "df {df}: t = {q}, P(T ≤ t) = {cdf}, quantile off by ≈ {err}");
        }
    }

    #[test]
    fn ln_gamma_is_accurate() {
        // Γ(n) = (n − 1)!, Γ(½) = √π.
        let mut fact = 1.0f64;
        for n in 1..30 {
            assert!((ln_gamma(n as f64) - fact.ln()).abs() < 1e-12 * fact.ln().abs().max(1.0), "n {n}");
            fact *= n as f64;
        }
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
    }

    #[test]
    fn intervals_of_means_and_ratios() {
        let i = Interval::of(&[1.0, 2.0, 3.0]);
        // mean 2, s = 1, half-width t_(0.975, 2) / √3.
        let half = 4.302653 / 3f64.sqrt();
        assert_eq!((i.mean, i.n), (2.0, 3));
        assert!((i.lo.unwrap() - (2.0 - half)).abs() < 1e-5 && (i.hi.unwrap() - (2.0 + half)).abs() < 1e-5);
        let one = Interval::of(&[0.1 + 0.2]);
        assert_eq!((one.mean, one.lo, one.hi, one.n), (0.1 + 0.2, None, None, 1), "one value: itself, no interval");
        assert!(Interval::of(&[f64::NAN]).mean.is_nan());
        assert_eq!(Interval::of(&[1.0, f64::NAN, 3.0]).n, 2, "non-finite values are left out");
        // Ratios 2, 8 → geometric mean 4; logs ln 2, 3 ln 2: mean 2 ln 2, s = √2 ln 2.
        let r = Interval::ratio(&[2.0, 8.0], &[1.0, 1.0]);
        let half = 12.706205 * (2f64.sqrt() * 2f64.ln()) / 2f64.sqrt();
        assert!((r.mean - 4.0).abs() < 1e-12);
        assert!((r.lo.unwrap() - (2.0 * 2f64.ln() - half).exp()).abs() < 1e-4 * r.lo.unwrap());
        assert!((r.hi.unwrap() / (2.0 * 2f64.ln() + half).exp() - 1.0).abs() < 1e-5);
        // A single run on one side is paired with every run of the other.
        assert_eq!(Interval::ratio(&[2.0, 2.0, 2.0], &[4.0]).n, 3);
        assert_eq!(Interval::ratio(&[3.0], &[4.0]).mean, 0.75, "one pair: the plain ratio");
        assert_eq!(Interval::ratio(&[0.0], &[4.0]).mean, 0.0, "one pair: the plain ratio, 0 too");
        assert_eq!(Interval::ratio(&[], &[4.0]).n, 0);
    }
}
