//! CUSUM over per-step scores, and its threshold calibrated for a target
//! false-alarm rate.
//!
//! S_t = max(0, S_{t−1} + r_t − k): with the allowance k above the clean
//! scores' typical value, S drifts back to 0 on clean data and climbs
//! under a sustained push. An alarm is S_t > h; after an alarm S restarts
//! at 0 (so a clean stream's alarms are a renewal process and their rate
//! per step is what the calibration counts). Steps that are not scored
//! (a layout reset) leave S as it is.

use crate::DetectError;

/// A running CUSUM statistic.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cusum {
    /// S_t.
    pub statistic: f32,
}

impl Cusum {
    /// Adds score `r` with allowance `k`; true when S_t > `h` (an alarm,
    /// after which S restarts at 0).
    pub fn update(&mut self, r: f32, k: f32, h: f32) -> bool {
        self.statistic = (self.statistic + r - k).max(0.0);
        if self.statistic > h {
            self.statistic = 0.0;
            true
        } else {
            false
        }
    }

    /// Starts again (a new episode).
    pub fn reset(&mut self) {
        self.statistic = 0.0;
    }
}

/// The `q`-quantile (0–1) of `values` (nearest rank); refuses an empty or
/// non-finite sample.
pub fn percentile(values: &[f32], q: f64) -> Result<f32, DetectError> {
    if values.is_empty() {
        return Err(DetectError::Fit("no scores to take a percentile of".into()));
    }
    if values.iter().any(|v| !v.is_finite()) {
        return Err(DetectError::Fit("a score is not finite".into()));
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f32::total_cmp);
    let rank = ((q.clamp(0.0, 1.0) * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    Ok(sorted[rank - 1])
}

/// Alarms a CUSUM with (`k`, `h`) raises over `episodes` (score streams,
/// each starting at S = 0).
pub fn false_alarms(episodes: &[Vec<f32>], k: f32, h: f32) -> u64 {
    let mut alarms = 0;
    for scores in episodes {
        let mut cusum = Cusum::default();
        for &r in scores {
            alarms += cusum.update(r, k, h) as u64;
        }
    }
    alarms
}

/// The smallest threshold h whose alarm rate on the clean `episodes` is at
/// most `rate` per step (bisection on h; the rate falls as h grows).
/// The streams should hold many times 1/`rate` steps.
pub fn calibrate_threshold(episodes: &[Vec<f32>], k: f32, rate: f64) -> Result<f32, DetectError> {
    let steps: usize = episodes.iter().map(Vec::len).sum();
    if steps == 0 {
        return Err(DetectError::Fit("no clean steps to calibrate on".into()));
    }
    if !(rate.is_finite() && rate > 0.0) {
        return Err(DetectError::Fit(format!(
            "the target rate must be positive, got {rate}"
        )));
    }
    let allowed = (rate * steps as f64).floor() as u64;
    // An upper bound: no alarm can pass the largest possible S.
    let mut high = episodes
        .iter()
        .map(|e| e.iter().map(|&r| (r - k).max(0.0)).sum::<f32>())
        .fold(1.0f32, f32::max);
    let mut low = 0.0f32;
    for _ in 0..60 {
        let mid = 0.5 * (low + high);
        if false_alarms(episodes, k, mid) <= allowed {
            high = mid;
        } else {
            low = mid;
        }
    }
    Ok(high)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn the_statistic_follows_its_recursion_on_a_synthetic_stream() {
        let mut c = Cusum::default();
        let k = 1.0;
        let stream = [0.5, 0.8, 2.0, 2.5, 0.0, 3.0, 4.0];
        let expected = [0.0, 0.0, 1.0, 2.5, 1.5, 3.5, 0.0];
        let alarms = [false, false, false, false, false, false, true];
        for ((&r, &s), &alarm) in stream.iter().zip(&expected).zip(&alarms) {
            assert_eq!(c.update(r, k, 5.0), alarm);
            assert!((c.statistic - s).abs() < 1e-6, "{} vs {s}", c.statistic);
        }
    }

    #[test]
    fn a_shift_is_caught_within_a_bounded_delay() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let noise = |rng: &mut rand_pcg::Pcg64Mcg| rng.random_range(0.0f32..2.0);
        let clean: Vec<Vec<f32>> = (0..100)
            .map(|_| (0..1000).map(|_| noise(&mut rng)).collect())
            .collect();
        let flat: Vec<f32> = clean.iter().flatten().copied().collect();
        let k = percentile(&flat, 0.99).unwrap();
        let h = calibrate_threshold(&clean, k, 1e-4).unwrap();
        assert!(false_alarms(&clean, k, h) <= 10);
        // A shift of +1.5 in the mean: mean increment about 0.5 above k.
        let mut c = Cusum::default();
        let delay = (0..1000)
            .position(|_| c.update(noise(&mut rng) + 1.5, k, h))
            .expect("the shift is caught");
        assert!(delay < 60, "caught after {delay} steps (h {h})");
    }

    #[test]
    fn percentiles_and_bad_samples() {
        let v: Vec<f32> = (1..=100).map(|i| i as f32).collect();
        assert_eq!(percentile(&v, 0.99).unwrap(), 99.0);
        assert_eq!(percentile(&v, 0.5).unwrap(), 50.0);
        assert!(percentile(&[], 0.5).is_err());
        assert!(percentile(&[1.0, f32::NAN], 0.5).is_err());
        assert!(calibrate_threshold(&[], 1.0, 1e-4).is_err());
    }
}
