//! Student's t distribution, as far as the report's intervals need it: its
//! upper tail through the regularized incomplete beta function, and its
//! quantile by inverting that tail. No crate: the continued fraction of the
//! incomplete beta (modified Lentz) and Lanczos' log gamma, both accurate
//! to about 1e-14, then bisection, so the quantile is exact to the last
//! digits the report prints (and the same on every machine).

/// The natural log of Γ(x), for x > 0 (Lanczos, g = 7, nine terms).
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const COEFFICIENTS: [f64; 9] = [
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
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut sum = COEFFICIENTS[0];
    for (i, c) in COEFFICIENTS.iter().enumerate().skip(1) {
        sum += c / (x + i as f64);
    }
    let t = x + G + 0.5;
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + sum.ln()
}

/// The continued fraction of the incomplete beta function (modified
/// Lentz), converging for x < (a + 1) / (a + b + 2).
fn beta_continued_fraction(a: f64, b: f64, x: f64) -> f64 {
    const EPSILON: f64 = 1e-15;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=500 {
        let m = m as f64;
        let m2 = 2.0 * m;
        // Even step.
        h *= lentz_step(m * (b - m) * x / ((qam + m2) * (a + m2)), &mut c, &mut d);
        // Odd step.
        let step = lentz_step(
            -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)),
            &mut c,
            &mut d,
        );
        h *= step;
        if (step - 1.0).abs() < EPSILON {
            break;
        }
    }
    h
}

/// What the modified Lentz method keeps its running terms away from.
const TINY: f64 = 1e-300;

/// One step of the modified Lentz method with coefficient `aa`: updates
/// the running `c` and `d` (kept away from zero) and returns the factor
/// the fraction's value is multiplied by.
fn lentz_step(aa: f64, c: &mut f64, d: &mut f64) -> f64 {
    *d = 1.0 + aa * *d;
    if d.abs() < TINY {
        *d = TINY;
    }
    *c = 1.0 + aa / *c;
    if c.abs() < TINY {
        *c = TINY;
    }
    *d = 1.0 / *d;
    *d * *c
}

/// The regularized incomplete beta function I_x(a, b), for a, b > 0.
pub fn regularized_incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front =
        (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_continued_fraction(a, b, x) / a
    } else {
        1.0 - front * beta_continued_fraction(b, a, 1.0 - x) / b
    }
}

/// P(T > t) for Student's t with `df` degrees of freedom, t ≥ 0.
pub fn upper_tail(t: f64, df: f64) -> f64 {
    0.5 * regularized_incomplete_beta(df / 2.0, 0.5, df / (df + t * t))
}

/// The `p` quantile of Student's t with `df` > 0 degrees of freedom
/// (`p` in (0, 1)): the t with P(T ≤ t) = p.
pub fn quantile(p: f64, df: f64) -> f64 {
    if p < 0.5 {
        return -quantile(1.0 - p, df);
    }
    let tail = 1.0 - p;
    if tail >= 0.5 {
        return 0.0;
    }
    let mut high = 1.0;
    while upper_tail(high, df) > tail && high < 1e12 {
        high *= 2.0;
    }
    let mut low = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (low + high);
        if upper_tail(mid, df) > tail {
            low = mid;
        } else {
            high = mid;
        }
        if high - low <= 1e-13 * high {
            break;
        }
    }
    0.5 * (low + high)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Published two-sided 95 % (and other) critical values of t.
    #[test]
    fn quantiles_match_the_published_tables() {
        let known = [
            (0.975, 1.0, 12.706_204_7),
            (0.975, 2.0, 4.302_652_7),
            (0.975, 4.0, 2.776_445_1),
            (0.975, 9.0, 2.262_157_2),
            (0.975, 19.0, 2.093_024_1),
            (0.975, 30.0, 2.042_272_5),
            (0.975, 1000.0, 1.962_339_1),
            (0.995, 5.0, 4.032_142_8),
            (0.95, 10.0, 1.812_461_1),
            (0.9, 3.0, 1.637_744_4),
        ];
        for (p, df, t) in known {
            let q = quantile(p, df);
            assert!((q - t).abs() < 1e-6, "t_({p}, {df}) = {q}, tables say {t}");
            assert!((quantile(1.0 - p, df) + t).abs() < 1e-6, "symmetric");
        }
        assert_eq!(quantile(0.5, 4.0), 0.0);
        // Many degrees of freedom: the normal's 1.959964.
        assert!((quantile(0.975, 1e7) - 1.959_964).abs() < 1e-5);
    }

    #[test]
    fn the_tail_is_a_distribution() {
        assert!((upper_tail(0.0, 5.0) - 0.5).abs() < 1e-14);
        // One degree of freedom is Cauchy: P(T > 1) = 1/4.
        assert!((upper_tail(1.0, 1.0) - 0.25).abs() < 1e-12);
        assert!(upper_tail(50.0, 3.0) < 1e-4);
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-12);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-12);
        assert_eq!(regularized_incomplete_beta(2.0, 3.0, 0.0), 0.0);
        assert_eq!(regularized_incomplete_beta(2.0, 3.0, 1.0), 1.0);
        // I_x(1, 1) = x.
        assert!((regularized_incomplete_beta(1.0, 1.0, 0.3) - 0.3).abs() < 1e-12);
    }
}
