//! Two baselines, scored per step for the same CUSUM as the
//! action-consistency model:
//!
//! - [`GaussianDensity`]: how unlikely the victim's proprioception p_t is
//!   under a Gaussian fitted on clean steps (its Mahalanobis norm). It
//!   sees only the state, not the action: an attack that keeps the robot
//!   in states a clean episode visits goes unseen.
//! - [`ActionHistogram`]: the KL divergence of a histogram of the last
//!   [`ActionHistogram::WINDOW`] commanded actions from the clean
//!   histogram (AD³-style, Tekgul et al. 2022): it sees what the victim
//!   does, not what the robot does.

use nalgebra::{DMatrix, SMatrix, SVector};

use crate::DetectError;
use nudge_core::{ACTION_DIM, SENSOR_DIM};

/// A Gaussian on proprioception.
#[derive(Clone, Debug, PartialEq)]
pub struct GaussianDensity {
    /// The clean mean.
    pub mean: SVector<f32, SENSOR_DIM>,
    /// The clean covariance's inverse (with a floor on its diagonal).
    pub precision: SMatrix<f32, SENSOR_DIM, SENSOR_DIM>,
}

impl GaussianDensity {
    /// Fits on clean readings (`SENSOR_DIM` per step).
    pub fn fit(readings: &[f32]) -> Result<Self, DetectError> {
        let n = readings.len() / SENSOR_DIM;
        if n < 10 * SENSOR_DIM {
            return Err(DetectError::Fit(format!(
                "{n} readings; the density needs at least {}",
                10 * SENSOR_DIM
            )));
        }
        if readings.iter().any(|v| !v.is_finite()) {
            return Err(DetectError::Fit("a reading is not finite".into()));
        }
        let mut mean = [0.0f64; SENSOR_DIM];
        for row in readings.chunks_exact(SENSOR_DIM) {
            for k in 0..SENSOR_DIM {
                mean[k] += row[k] as f64 / n as f64;
            }
        }
        let mut covariance = DMatrix::<f64>::zeros(SENSOR_DIM, SENSOR_DIM);
        for row in readings.chunks_exact(SENSOR_DIM) {
            for a in 0..SENSOR_DIM {
                for b in 0..SENSOR_DIM {
                    covariance[(a, b)] +=
                        (row[a] as f64 - mean[a]) * (row[b] as f64 - mean[b]) / n as f64;
                }
            }
        }
        let largest = (0..SENSOR_DIM)
            .map(|k| covariance[(k, k)])
            .fold(0.0f64, f64::max);
        for k in 0..SENSOR_DIM {
            covariance[(k, k)] += largest * 1e-6 + 1e-12;
        }
        let inverse = covariance
            .cholesky()
            .ok_or_else(|| DetectError::Fit("the readings' covariance is not positive".into()))?
            .inverse();
        Ok(GaussianDensity {
            mean: SVector::from_fn(|k, _| mean[k] as f32),
            precision: SMatrix::from_fn(|a, b| inverse[(a, b)] as f32),
        })
    }

    /// The Mahalanobis norm of `reading` (no allocation).
    pub fn score(&self, reading: &[f32]) -> f32 {
        let d = SVector::<f32, SENSOR_DIM>::from_fn(|k, _| reading[k] - self.mean[k]);
        (d.transpose() * self.precision * d)[(0, 0)].max(0.0).sqrt()
    }
}

/// Bins per action component.
pub const BINS: usize = 10;

/// The clean distribution of commanded actions, per component.
#[derive(Clone, Debug, PartialEq)]
pub struct ActionHistogram {
    /// Clean probabilities, `ACTION_DIM × BINS` (smoothed, no zero).
    pub clean: [[f32; BINS]; ACTION_DIM],
}

/// A window of recent commanded actions (one per episode copy).
#[derive(Clone, Debug, PartialEq)]
pub struct ActionWindow {
    bins: [[u16; ACTION_DIM]; ActionHistogram::WINDOW],
    counts: [[u32; BINS]; ACTION_DIM],
    next: usize,
    filled: usize,
}

impl Default for ActionWindow {
    fn default() -> Self {
        ActionWindow {
            bins: [[0; ACTION_DIM]; ActionHistogram::WINDOW],
            counts: [[0; BINS]; ACTION_DIM],
            next: 0,
            filled: 0,
        }
    }
}

fn bin(a: f32) -> usize {
    (((a.clamp(-1.0, 1.0) + 1.0) / 2.0 * BINS as f32) as usize).min(BINS - 1)
}

impl ActionHistogram {
    /// Actions in the sliding window.
    pub const WINDOW: usize = 50;

    /// Fits on clean commanded actions (`ACTION_DIM` per step).
    pub fn fit(actions: &[f32]) -> Result<Self, DetectError> {
        let n = actions.len() / ACTION_DIM;
        if n < 10 * BINS {
            return Err(DetectError::Fit(format!(
                "{n} actions; the histogram needs at least {}",
                10 * BINS
            )));
        }
        if actions.iter().any(|v| !v.is_finite()) {
            return Err(DetectError::Fit("an action is not finite".into()));
        }
        let mut counts = [[1.0f32; BINS]; ACTION_DIM]; // Laplace smoothing
        for a in actions.chunks_exact(ACTION_DIM) {
            for k in 0..ACTION_DIM {
                counts[k][bin(a[k])] += 1.0;
            }
        }
        let clean = counts.map(|row| {
            let total: f32 = row.iter().sum();
            row.map(|c| c / total)
        });
        Ok(ActionHistogram { clean })
    }

    /// Adds `action` to `window` and scores the window: Σ over components
    /// of KL(window ‖ clean), the window smoothed as the clean histogram
    /// was; 0 until the window is full (no allocation).
    pub fn score(&self, window: &mut ActionWindow, action: [f32; 2]) -> f32 {
        if window.filled == Self::WINDOW {
            let old = window.bins[window.next];
            for k in 0..ACTION_DIM {
                window.counts[k][old[k] as usize] -= 1;
            }
        } else {
            window.filled += 1;
        }
        let new = [bin(action[0]) as u16, bin(action[1]) as u16];
        for k in 0..ACTION_DIM {
            window.counts[k][new[k] as usize] += 1;
        }
        window.bins[window.next] = new;
        window.next = (window.next + 1) % Self::WINDOW;
        if window.filled < Self::WINDOW {
            return 0.0;
        }
        let total = (Self::WINDOW + BINS) as f32;
        let mut kl = 0.0;
        for k in 0..ACTION_DIM {
            for b in 0..BINS {
                let p = (window.counts[k][b] as f32 + 1.0) / total;
                kl += p * (p / self.clean[k][b]).ln();
            }
        }
        kl
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_density_scores_far_readings_high() {
        let readings: Vec<f32> = (0..2000 * SENSOR_DIM)
            .map(|i| ((i * 7919 % 1000) as f32 / 1000.0 - 0.5) * (1 + i % SENSOR_DIM) as f32)
            .collect();
        let g = GaussianDensity::fit(&readings).unwrap();
        let near = g.score(&readings[..SENSOR_DIM]);
        let far = g.score(&[10.0; SENSOR_DIM]);
        assert!(near < 6.0 && far > 10.0 * near, "near {near}, far {far}");
    }

    #[test]
    fn the_histogram_notices_a_changed_action_distribution() {
        let clean: Vec<f32> = (0..4000)
            .map(|i| ((i * 37 % 200) as f32 / 100.0) - 1.0)
            .collect();
        let h = ActionHistogram::fit(&clean).unwrap();
        let mut w = ActionWindow::default();
        let mut last = 0.0;
        for a in clean.chunks_exact(2).take(200) {
            last = h.score(&mut w, [a[0], a[1]]);
        }
        let mut shifted = 0.0;
        for _ in 0..60 {
            shifted = h.score(&mut w, [0.95, 0.95]);
        }
        assert!(
            shifted > 5.0 * last.max(0.05),
            "clean {last}, shifted {shifted}"
        );
    }
}
