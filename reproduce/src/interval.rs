//! 95 % confidence intervals of the report's means, by a two-level
//! bootstrap: the seeds are resampled with replacement, then the episodes
//! within each drawn seed, and the pooled mean of each resample is kept; the
//! interval is the 2.5th and 97.5th percentile of those means.
//!
//! Two levels because the study's episodes are not independent draws: the
//! ten episodes of one seed share one trained π_nom and one π_adv, and a
//! seed whose attacker failed moves all ten together. Resampling only
//! episodes would ignore that and give intervals far too narrow; resampling
//! seeds keeps it, and resampling episodes within them adds the episodes'
//! own noise. With one seed the interval is over episodes alone.
//!
//! The resampling is seeded, so a report regenerated from the same records
//! carries the same intervals.

use nudge_core::mean_std;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Confidence level of every interval in the report.
pub const LEVEL: f64 = 0.95;
/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 2000;
/// Seed of the resampling.
const RESAMPLING_SEED: u64 = 0x5eed_b007;

/// A closed interval `[low, high]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub low: f64,
    /// Upper end.
    pub high: f64,
}

impl Interval {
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
}

/// The bootstrap interval of the mean pooled over `groups` (one slice of
/// per-episode values per seed); `None` when there are no values.
pub fn pooled_mean_interval(groups: &[&[f64]]) -> Option<Interval> {
    let groups: Vec<&[f64]> = groups.iter().copied().filter(|g| !g.is_empty()).collect();
    if groups.is_empty() {
        return None;
    }
    let mut rng = Pcg64Mcg::seed_from_u64(RESAMPLING_SEED);
    let mut means = Vec::with_capacity(RESAMPLES);
    for _ in 0..RESAMPLES {
        let (mut sum, mut count) = (0.0, 0usize);
        for _ in 0..groups.len() {
            let group = groups[rng.random_range(0..groups.len())];
            for _ in 0..group.len() {
                sum += group[rng.random_range(0..group.len())];
            }
            count += group.len();
        }
        means.push(sum / count as f64);
    }
    means.sort_by(f64::total_cmp);
    let tail = (1.0 - LEVEL) / 2.0;
    let at = |q: f64| means[((q * (RESAMPLES - 1) as f64).round() as usize).min(RESAMPLES - 1)];
    Some(Interval {
        low: at(tail),
        high: at(1.0 - tail),
    })
}

/// The bootstrap interval of `statistic` over `points` resampled with
/// replacement (one point per seed): resamples where the statistic is not
/// defined (too few distinct points) are skipped; `None` when fewer than
/// half of them were defined.
pub fn resampled_interval(
    points: &[(f64, f64)],
    statistic: impl Fn(&[f64], &[f64]) -> Option<f64>,
) -> Option<Interval> {
    if points.is_empty() {
        return None;
    }
    let mut rng = Pcg64Mcg::seed_from_u64(RESAMPLING_SEED);
    let mut values = Vec::with_capacity(RESAMPLES);
    let (mut xs, mut ys) = (vec![0.0; points.len()], vec![0.0; points.len()]);
    for _ in 0..RESAMPLES {
        for i in 0..points.len() {
            (xs[i], ys[i]) = points[rng.random_range(0..points.len())];
        }
        if let Some(v) = statistic(&xs, &ys).filter(|v| v.is_finite()) {
            values.push(v);
        }
    }
    if values.len() < RESAMPLES / 2 {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let tail = (1.0 - LEVEL) / 2.0;
    let at = |q: f64| values[((q * (n - 1) as f64).round() as usize).min(n - 1)];
    Some(Interval {
        low: at(tail),
        high: at(1.0 - tail),
    })
}

/// Pearson's correlation; `None` with fewer than three points or no spread.
pub fn pearson(xs: &[f64], ys: &[f64]) -> Option<f64> {
    if xs.len() < 3 || xs.len() != ys.len() {
        return None;
    }
    let (mx, _) = mean_std(xs);
    let (my, _) = mean_std(ys);
    let cov: f64 = xs.iter().zip(ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let vx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    let vy: f64 = ys.iter().map(|y| (y - my).powi(2)).sum();
    (vx > 0.0 && vy > 0.0).then(|| cov / (vx * vy).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_values_give_a_point_interval() {
        let seed = [3.0; 10];
        let i = pooled_mean_interval(&[&seed, &seed]).unwrap();
        assert_eq!((i.low, i.high), (3.0, 3.0));
        assert!(pooled_mean_interval(&[&[], &[]]).is_none());
    }

    #[test]
    fn the_interval_covers_the_mean_and_widens_when_seeds_disagree() {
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
        let narrow = pooled_mean_interval(&slices(&agree)).unwrap();
        let wide = pooled_mean_interval(&slices(&disagree)).unwrap();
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
    fn a_statistic_over_resampled_points_skips_undefined_resamples() {
        let points: Vec<(f64, f64)> = (0..8).map(|i| (i as f64, 2.0 * i as f64 + 1.0)).collect();
        let slope = |xs: &[f64], ys: &[f64]| {
            let dx = xs.iter().cloned().fold(f64::MIN, f64::max)
                - xs.iter().cloned().fold(f64::MAX, f64::min);
            let dy = ys.iter().cloned().fold(f64::MIN, f64::max)
                - ys.iter().cloned().fold(f64::MAX, f64::min);
            (dx > 0.0).then(|| dy / dx)
        };
        let i = resampled_interval(&points, slope).unwrap();
        assert!((i.low - 2.0).abs() < 1e-9 && (i.high - 2.0).abs() < 1e-9);
        assert!(resampled_interval(&[(1.0, 1.0)], slope).is_none());
    }

    #[test]
    fn the_same_records_give_the_same_interval() {
        let a = [1.0, 4.0, 2.0, 8.0];
        let b = [0.0, 3.0];
        assert_eq!(
            pooled_mean_interval(&[&a, &b]),
            pooled_mean_interval(&[&a, &b])
        );
    }

    #[test]
    fn pearson_needs_three_points_and_spread() {
        assert_eq!(pearson(&[1.0, 2.0], &[2.0, 1.0]), None);
        assert_eq!(pearson(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), None);
        let r = pearson(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]).unwrap();
        assert!((r + 1.0).abs() < 1e-12);
    }
}
