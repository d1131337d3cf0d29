//! The coverage simulation behind the figures in [`super`]'s doc: synthetic
//! seeds drawn with a known mean (or ratio, or correlation), 2,000
//! replications per case, a fixed RNG seed; the share of intervals that
//! hold the truth.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::*;

const REPLICATIONS: usize = 2000;
const SIMULATION_SEED: u64 = 0xc0fe_4a6e;
const EPISODES_PER_SEED: usize = 10;

/// One standard normal draw (Box–Muller).
fn normal(rng: &mut Pcg64Mcg) -> f64 {
    let u: f64 = 1.0 - rng.random::<f64>();
    let v: f64 = rng.random::<f64>();
    (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
}

/// Probability that a skewed seed's attacker failed.
const FAILURE: f64 = 0.2;
/// A failed seed's mean, and a working one's.
const FAILED_MEAN: f64 = 0.3;
const WORKING_MEAN: f64 = 8.0;

/// One seed's mean adversarial goals: normal around 8, or (skewed) near 0
/// with probability [`FAILURE`].
fn seed_mean(rng: &mut Pcg64Mcg, skewed: bool) -> f64 {
    if skewed && rng.random::<f64>() < FAILURE {
        (FAILED_MEAN + 0.2 * normal(rng)).max(0.0)
    } else {
        WORKING_MEAN + 1.5 * normal(rng)
    }
}

/// The share of [`REPLICATIONS`] where `interval` of a fresh draw holds
/// `truth`.
fn coverage(
    rng: &mut Pcg64Mcg,
    truth: f64,
    mut interval: impl FnMut(&mut Pcg64Mcg) -> Option<Interval>,
) -> f64 {
    let held = (0..REPLICATIONS)
        .filter(|_| interval(rng).is_some_and(|i| i.contains(truth)))
        .count();
    held as f64 / REPLICATIONS as f64
}

/// Coverage of [`seed_mean_interval`] over `seeds` seeds of ten episodes
/// each (episodes normal around their seed's mean, sd 1.2).
fn mean_coverage(seeds: usize, skewed: bool) -> f64 {
    let truth = if skewed {
        FAILURE * FAILED_MEAN + (1.0 - FAILURE) * WORKING_MEAN
    } else {
        WORKING_MEAN
    };
    let mut rng = Pcg64Mcg::seed_from_u64(SIMULATION_SEED);
    coverage(&mut rng, truth, |rng| {
        let groups: Vec<Vec<f64>> = (0..seeds)
            .map(|_| {
                let m = seed_mean(rng, skewed);
                (0..EPISODES_PER_SEED)
                    .map(|_| m + 1.2 * normal(rng))
                    .collect()
            })
            .collect();
        let slices: Vec<&[f64]> = groups.iter().map(Vec::as_slice).collect();
        seed_mean_interval(&slices)
    })
}

/// Coverage of [`paired_ratio`]'s interval: per seed, the undefended
/// π_nom's adversarial goals y (normal around 8, or failed) and a defended
/// one's x = θ·y + noise, θ = 0.5 (a cut of 50 %), so mean x / mean y = θ.
fn ratio_coverage(seeds: usize, skewed: bool) -> f64 {
    const THETA: f64 = 0.5;
    let mut rng = Pcg64Mcg::seed_from_u64(SIMULATION_SEED);
    coverage(&mut rng, THETA, |rng| {
        let pairs: Vec<(f64, f64)> = (0..seeds)
            .map(|_| {
                let y = seed_mean(rng, skewed);
                (THETA * y + 1.0 * normal(rng), y)
            })
            .collect();
        paired_ratio(&pairs).and_then(|r| r.interval)
    })
}

/// Coverage of [`pearson_interval`] over `n` bivariate normal points with
/// correlation ρ = −0.5.
fn correlation_coverage(n: usize) -> f64 {
    const RHO: f64 = -0.5;
    let mut rng = Pcg64Mcg::seed_from_u64(SIMULATION_SEED);
    coverage(&mut rng, RHO, |rng| {
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let (a, b) = (normal(rng), normal(rng));
            xs.push(a);
            ys.push(RHO * a + (1.0 - RHO * RHO).sqrt() * b);
        }
        pearson_interval(pearson(&xs, &ys)?, n)
    })
}

/// t on normal seed means is exact. Measured: 94.6 % at 5 seeds, 95.3 % at 10.
#[test]
fn the_seed_mean_interval_covers_95_percent_of_normal_seeds() {
    for seeds in [5, 10] {
        let c = mean_coverage(seeds, false);
        println!("mean, normal seeds, {seeds} seeds: {c:.3}");
        assert!((0.93..=0.97).contains(&c), "{seeds} seeds: {c}");
    }
}

/// With a seed that fails one time in five the seed means are far from
/// normal, and the t interval covers less than 95 %: a third of the draws
/// of five seeds (0.8⁵) hold no failed seed at all, their interval lies
/// around 8 and holds the mixture's 6.46 only when it is wide enough.
/// Measured: 85.7 % at 5 seeds, 90.5 % at 10.
#[test]
fn the_seed_mean_interval_undercovers_when_attackers_fail() {
    let (five, ten) = (mean_coverage(5, true), mean_coverage(10, true));
    println!("mean, skewed seeds: 5 seeds {five:.3}, 10 seeds {ten:.3}");
    assert!((five - 0.857).abs() < 0.02, "{five}");
    assert!((ten - 0.905).abs() < 0.02, "{ten}");
}

/// Fieller's interval is exact for normal pairs, and the skewed
/// denominators (a failed attacker: y near 0) widen it rather than bias it.
#[test]
fn the_paired_ratio_interval_covers_95_percent() {
    for (seeds, skewed, measured) in [
        (5, false, 0.947),
        (10, false, 0.952),
        (5, true, 0.959),
        (10, true, 0.948),
    ] {
        let c = ratio_coverage(seeds, skewed);
        println!("ratio, skewed {skewed}, {seeds} seeds: {c:.3}");
        assert!(
            (0.93..=0.97).contains(&c),
            "{seeds} seeds, skewed {skewed}: {c}"
        );
        assert!(
            (c - measured).abs() < 0.02,
            "{seeds} seeds, skewed {skewed}: {c}"
        );
    }
}

/// Measured: 95.8 % at 5 points, 96.1 % at 10.
#[test]
fn fisher_z_covers_95_percent_of_correlations() {
    for n in [5, 10] {
        let c = correlation_coverage(n);
        println!("correlation, {n} points: {c:.3}");
        assert!((0.93..=0.97).contains(&c), "{n} points: {c}");
    }
}
