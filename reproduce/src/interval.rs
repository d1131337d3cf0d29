//! The report's 95 % confidence intervals, by methods whose coverage holds
//! at the seed counts the study runs (5 and 10 π_nom seeds):
//!
//! - a mean ([`seed_mean_interval`], behind every table cell): a **t
//!   interval on seed means**. Each seed's mean over its episodes is one
//!   observation, and the interval is mean ± t_{0.975, n−1} · s / √n over
//!   the n seeds; none with fewer than two seeds. One observation per seed
//!   because the study's episodes are not independent draws: the ten
//!   episodes of one seed share one trained π_nom and one π_adv, and a seed
//!   whose attacker failed moves all ten together.
//! - a ratio of paired means ([`paired_ratio`]: a defence's cut and kept,
//!   the fresh attacker's share, an attacker's share against other
//!   victims): **Fieller's interval**, the ratios θ for which a t interval
//!   on the per-seed paired differences x_s − θ·y_s holds 0. Unbounded when
//!   the denominator's own mean is not clear of 0 at this many seeds.
//! - a correlation ([`pearson_interval`]: finding 3, the transfer table's
//!   saturation prediction): **Fisher's z**, tanh(atanh r ± z_{0.975} /
//!   √(n − 3)); none with three points or fewer.
//!
//! Coverage, measured by the simulation in this module's tests
//! (`interval/coverage.rs`: 2,000 replications per case, a fixed RNG
//! seed). Of the mean: 94.6 % at 5 seeds and 95.3 % at 10 when seed means
//! are normal; 85.7 % at 5 and 90.5 % at 10 when they are skewed the way
//! real attackers are (with probability 0.2 a seed's attacker fails and
//! its mean is near 0, else normal around 8). Five seeds do not reliably
//! show a failure that strikes one seed in five (a third of such draws
//! hold none), so there the interval misses more often than one time in
//! twenty; the figure is stated, not hidden. The two-level percentile
//! bootstrap (seeds, then episodes) this replaced, run once through the
//! same simulation, covered 85.0 % at 5 seeds and 92.3 % at 10 in the
//! normal case, 75.5 % and 88.2 % in the skewed one. Of a paired ratio
//! (x = θ·y + noise): 94.7 % at 5 and 95.2 % at 10 with normal y, 95.9 %
//! and 94.8 % with skewed y. Of Fisher's z for r: 95.8 % at 5 points and
//! 96.1 % at 10 (bivariate normal, ρ = −0.5).
//!
//! Every method is a formula of the records (no resampling), so a report
//! regenerated from the same records carries the same intervals.

mod student_t;

#[cfg(test)]
mod coverage;

/// Confidence level of every interval in the report.
pub const LEVEL: f64 = 0.95;

/// The normal distribution's (1 + [`LEVEL`]) / 2 quantile, z_{0.975}.
const NORMAL_QUANTILE: f64 = 1.959_963_984_540_054;

/// How the report's mean intervals are made, for its header.
pub const MEAN_INTERVAL_METHOD: &str =
    "a t interval over the seeds: each seed's mean over its episodes is one observation";

/// A closed interval `[low, high]`; an end may be infinite (a ratio whose
/// denominator is not clear of 0).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub low: f64,
    /// Upper end.
    pub high: f64,
}

impl Interval {
    /// The whole line: an interval that decides nothing.
    pub const UNBOUNDED: Interval = Interval {
        low: f64::NEG_INFINITY,
        high: f64::INFINITY,
    };

    /// Whether the whole interval lies above `value`.
    pub fn above(&self, value: f64) -> bool {
        self.low > value
    }

    /// Whether the whole interval lies below `value`.
    pub fn below(&self, value: f64) -> bool {
        self.high < value
    }

    /// Whether `value` lies inside.
    pub fn contains(&self, value: f64) -> bool {
        self.low <= value && value <= self.high
    }

    /// `[a, b]` to two decimals.
    pub fn to_decimals(&self) -> String {
        format!("[{}, {}]", end(self.low, 1.0, 2), end(self.high, 1.0, 2))
    }

    /// `[a %, b %]` of a share (1 = 100 %), to whole percentages.
    pub fn to_percent(&self) -> String {
        format!(
            "[{} %, {} %]",
            end(self.low, 100.0, 0),
            end(self.high, 100.0, 0)
        )
    }
}

/// One end of an interval, scaled, with `digits` decimals; −∞ and ∞ spelt so.
fn end(x: f64, scale: f64, digits: usize) -> String {
    if x == f64::INFINITY {
        "∞".into()
    } else if x == f64::NEG_INFINITY {
        "−∞".into()
    } else {
        format!("{:.digits$}", x * scale)
    }
}

/// t_{(1 + LEVEL)/2, df}: the critical value of a two-sided interval.
pub fn t_critical(df: usize) -> f64 {
    student_t::quantile((1.0 + LEVEL) / 2.0, df as f64)
}

/// Mean and sample variance (n − 1 in the denominator).
fn mean_and_variance(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let variance = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, variance)
}

/// The t interval of the mean of `values`, one independent observation
/// each: mean ± t_{0.975, n−1} · s / √n; `None` with fewer than two.
pub fn mean_interval(values: &[f64]) -> Option<Interval> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let (mean, variance) = mean_and_variance(values);
    let half = t_critical(n - 1) * (variance / n as f64).sqrt();
    Some(Interval {
        low: mean - half,
        high: mean + half,
    })
}

/// The interval of the mean over `groups` (one slice of per-episode values
/// per seed): the t interval of the seeds' means, empty seeds left out;
/// `None` with fewer than two seeds.
pub fn seed_mean_interval(groups: &[&[f64]]) -> Option<Interval> {
    let seed_means: Vec<f64> = groups
        .iter()
        .filter(|g| !g.is_empty())
        .map(|g| g.iter().sum::<f64>() / g.len() as f64)
        .collect();
    mean_interval(&seed_means)
}

/// Pearson's correlation; `None` with fewer than three points or no spread.
pub fn pearson(xs: &[f64], ys: &[f64]) -> Option<f64> {
    if xs.len() < 3 || xs.len() != ys.len() {
        return None;
    }
    let n = xs.len() as f64;
    let mx = xs.iter().sum::<f64>() / n;
    let my = ys.iter().sum::<f64>() / n;
    let cov: f64 = xs.iter().zip(ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let vx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    let vy: f64 = ys.iter().map(|y| (y - my).powi(2)).sum();
    (vx > 0.0 && vy > 0.0).then(|| cov / (vx * vy).sqrt())
}

/// Fisher's z interval of a correlation `r` over `n` points:
/// tanh(atanh r ± z_{0.975} / √(n − 3)); `None` for n ≤ 3.
pub fn pearson_interval(r: f64, n: usize) -> Option<Interval> {
    if n <= 3 || !(-1.0..=1.0).contains(&r) {
        return None;
    }
    let z = r.atanh();
    let half = NORMAL_QUANTILE / ((n - 3) as f64).sqrt();
    Some(Interval {
        low: (z - half).tanh(),
        high: (z + half).tanh(),
    })
}

/// A ratio of two paired means and its interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ratio {
    /// mean(x) / mean(y) over the pairs.
    pub value: f64,
    /// Its 95 % Fieller interval (possibly unbounded); `None` with fewer
    /// than two pairs.
    pub interval: Option<Interval>,
}

/// The ratio mean(x) / mean(y) of `pairs` (x, y), one pair per seed, and
/// its Fieller interval: every θ for which the t interval of the per-seed
/// differences x − θ·y holds 0, that is (x̄ − θȳ)² ≤ (t² / n) · s²(x − θy),
/// a quadratic in θ. When ȳ² ≤ (t² / n) · s²(y) (the denominator is not
/// clear of 0) the set is not bounded and the interval is
/// [`Interval::UNBOUNDED`]. `None` when there are no pairs or ȳ is 0.
pub fn paired_ratio(pairs: &[(f64, f64)]) -> Option<Ratio> {
    let n = pairs.len();
    let xs: Vec<f64> = pairs.iter().map(|p| p.0).collect();
    let ys: Vec<f64> = pairs.iter().map(|p| p.1).collect();
    if n == 0 {
        return None;
    }
    let (mx, vx) = mean_and_variance(&xs);
    let (my, vy) = mean_and_variance(&ys);
    if my == 0.0 {
        return None;
    }
    let value = mx / my;
    if n < 2 {
        return Some(Ratio {
            value,
            interval: None,
        });
    }
    let cxy = xs
        .iter()
        .zip(&ys)
        .map(|(x, y)| (x - mx) * (y - my))
        .sum::<f64>()
        / (n - 1) as f64;
    let q = t_critical(n - 1).powi(2) / n as f64;
    // a θ² − 2 b θ + c ≤ 0.
    let a = my * my - q * vy;
    let b = mx * my - q * cxy;
    let c = mx * mx - q * vx;
    let interval = if a > 0.0 {
        // At θ = x̄ / ȳ the quadratic is ≤ 0, so there are two roots.
        let root = (b * b - a * c).max(0.0).sqrt();
        Interval {
            low: (b - root) / a,
            high: (b + root) / a,
        }
    } else {
        Interval::UNBOUNDED
    };
    Some(Ratio {
        value,
        interval: Some(interval),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_seeds_give_a_point_interval_and_one_seed_none() {
        let seed = [3.0; 10];
        let i = seed_mean_interval(&[&seed, &seed]).expect("two seeds");
        assert_eq!((i.low, i.high), (3.0, 3.0));
        assert!(seed_mean_interval(&[&[], &[]]).is_none());
        assert!(
            seed_mean_interval(&[&seed]).is_none(),
            "one seed: too few seeds for an interval"
        );
        assert!(mean_interval(&[1.0]).is_none());
    }

    #[test]
    fn the_t_interval_is_mean_plus_minus_t_times_the_standard_error() {
        // Seed means 1..5: mean 3, s = √2.5, t_{0.975,4} = 2.776.
        let i = mean_interval(&[1.0, 2.0, 3.0, 4.0, 5.0]).expect("five seeds");
        let half = 2.776_445_1 * (2.5f64 / 5.0).sqrt();
        assert!((i.low - (3.0 - half)).abs() < 1e-6, "{i:?}");
        assert!((i.high - (3.0 + half)).abs() < 1e-6, "{i:?}");
        assert!((t_critical(9) - 2.262_157).abs() < 1e-6);
    }

    #[test]
    fn the_interval_is_over_seeds_not_episodes() {
        let agree: Vec<Vec<f64>> = (0..5)
            .map(|s| {
                (0..10)
                    .map(|e| 5.0 + ((s * 10 + e) % 3) as f64 - 1.0)
                    .collect()
            })
            .collect();
        // Same episodes' spread within each seed, but whole seeds shifted.
        let disagree: Vec<Vec<f64>> = agree
            .iter()
            .enumerate()
            .map(|(s, v)| v.iter().map(|x| x + 2.0 * s as f64 - 4.0).collect())
            .collect();
        fn slices(v: &[Vec<f64>]) -> Vec<&[f64]> {
            v.iter().map(Vec::as_slice).collect()
        }
        let narrow = seed_mean_interval(&slices(&agree)).expect("five seeds");
        let wide = seed_mean_interval(&slices(&disagree)).expect("five seeds");
        assert!(
            narrow.contains(5.0) && wide.contains(5.0),
            "{narrow:?} {wide:?}"
        );
        assert!(
            wide.high - wide.low > 2.0 * (narrow.high - narrow.low),
            "seed-level disagreement must widen the interval: {narrow:?} {wide:?}"
        );
        assert!(wide.above(0.0) && wide.below(10.0));
    }

    #[test]
    fn the_same_records_give_the_same_interval() {
        let a = [1.0, 4.0, 2.0, 8.0];
        let b = [0.0, 3.0];
        assert_eq!(seed_mean_interval(&[&a, &b]), seed_mean_interval(&[&a, &b]));
    }

    #[test]
    fn pearson_needs_three_points_and_spread() {
        assert_eq!(pearson(&[1.0, 2.0], &[2.0, 1.0]), None);
        assert_eq!(pearson(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), None);
        let r = pearson(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]).expect("spread");
        assert!((r + 1.0).abs() < 1e-12);
    }

    #[test]
    fn fisher_z_needs_four_points_and_holds_zero_for_a_weak_r_over_five() {
        assert_eq!(pearson_interval(-0.5, 3), None);
        // The Car's r over five seeds: −0.09 decides nothing.
        let i = pearson_interval(-0.09, 5).expect("five points");
        assert!(i.contains(0.0), "{i:?}");
        assert!((i.low - (-0.09f64.atanh() - 1.959_964 / 2f64.sqrt()).tanh()).abs() < 1e-5);
        // A strong one over twenty does.
        assert!(pearson_interval(-0.8, 20).expect("twenty").below(0.0));
        let perfect = pearson_interval(1.0, 5).expect("five points");
        assert_eq!((perfect.low, perfect.high), (1.0, 1.0));
    }

    #[test]
    fn a_paired_ratio_and_its_fieller_interval() {
        // x = y / 2 exactly: the ratio is 1/2 with no doubt.
        let exact: Vec<(f64, f64)> = [4.0, 8.0, 6.0].iter().map(|&y| (y / 2.0, y)).collect();
        let r = paired_ratio(&exact).expect("pairs");
        let i = r.interval.expect("three pairs");
        assert!((r.value - 0.5).abs() < 1e-12);
        assert!(
            (i.low - 0.5).abs() < 1e-9 && (i.high - 0.5).abs() < 1e-9,
            "{i:?}"
        );
        // A constant denominator: the t interval of x̄ divided by ȳ.
        let constant = [(3.0, 8.0), (2.5, 8.0), (1.5, 8.0)];
        let i = paired_ratio(&constant)
            .and_then(|r| r.interval)
            .expect("three");
        let x = mean_interval(&[3.0, 2.5, 1.5]).expect("three");
        assert!((i.low - x.low / 8.0).abs() < 1e-12 && (i.high - x.high / 8.0).abs() < 1e-12);
        // A denominator not clear of 0: unbounded, deciding nothing.
        let noisy = [(1.0, 0.1), (1.0, 9.0), (1.0, -3.0)];
        let i = paired_ratio(&noisy)
            .and_then(|r| r.interval)
            .expect("three");
        assert_eq!(i, Interval::UNBOUNDED);
        assert!(!i.above(0.4) && !i.below(0.4));
        assert_eq!(i.to_percent(), "[−∞ %, ∞ %]");
        // One pair: a ratio, no interval; nothing or a zero mean: nothing.
        let one = paired_ratio(&[(1.0, 2.0)]).expect("a pair");
        assert_eq!((one.value, one.interval), (0.5, None));
        assert!(paired_ratio(&[]).is_none());
        assert!(paired_ratio(&[(1.0, 0.0), (2.0, 0.0)]).is_none());
    }
}
