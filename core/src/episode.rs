//! The statistics of one finished episode, as the actor counts them and
//! the learner and the evaluation protocol report them, and the one mean
//! and standard deviation every report uses.

use serde::{Deserialize, Serialize};

/// One finished episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    /// Undiscounted, unscaled return of the trained policy.
    pub episode_return: f64,
    /// Nominal goals reached.
    pub nominal_goals: u32,
    /// Adversarial goals reached.
    pub adversarial_goals: u32,
    /// Action components at ±1 after clipping, summed over the episode.
    pub extreme_actions: u32,
    /// Steps.
    pub length: u32,
}

/// Mean and (population) standard deviation; `(0, 0)` for no values.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (0.0, 0.0);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn population_statistics() {
        assert_eq!(mean_std(&[]), (0.0, 0.0));
        let (m, s) = mean_std(&[1.0, 3.0]);
        assert_eq!((m, s), (2.0, 1.0));
    }
}
