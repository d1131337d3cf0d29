//! Running observation normaliser (ChainerRL's `EmpiricalNormalization`):
//! per-feature mean and variance over every observation seen in training
//! batches, applied as `clip((x − mean) / sqrt(var + eps), ±clip)`.
//!
//! Statistics accumulate in f64 with Chan et al.'s parallel update, so the
//! order of batches matters only through their boundaries. The normaliser is
//! updated by the learner from whole training batches and frozen everywhere
//! else (acting, evaluation).

/// Per-feature running statistics and the clipping rule.
#[derive(Clone, Debug, PartialEq)]
pub struct ObsNormalizer {
    /// Observations seen.
    pub count: f64,
    /// Per-feature mean.
    pub mean: Vec<f64>,
    /// Per-feature (population) variance.
    pub var: Vec<f64>,
    /// Normalised values are clipped to ±this.
    pub clip: f32,
    /// Added to the variance before the square root.
    pub eps: f32,
}

/// Default clip of normalised observations.
pub const OBS_CLIP: f32 = 5.0;
/// Default variance floor (ChainerRL's).
pub const OBS_EPS: f32 = 1e-2;

impl ObsNormalizer {
    /// An empty normaliser for `dim` features: mean 0, variance 1.
    pub fn new(dim: usize) -> Self {
        ObsNormalizer {
            count: 0.0,
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            clip: OBS_CLIP,
            eps: OBS_EPS,
        }
    }

    /// Number of features.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Folds a batch (`rows × dim`, row-major) into the statistics.
    pub fn update(&mut self, batch: &[f32]) {
        let dim = self.dim();
        let rows = batch.len() / dim;
        if rows == 0 {
            return;
        }
        let n = rows as f64;
        let total = self.count + n;
        for k in 0..dim {
            let mut mean_b = 0.0;
            for r in 0..rows {
                mean_b += batch[r * dim + k] as f64;
            }
            mean_b /= n;
            let mut m2_b = 0.0;
            for r in 0..rows {
                let d = batch[r * dim + k] as f64 - mean_b;
                m2_b += d * d;
            }
            if self.count == 0.0 {
                self.mean[k] = mean_b;
                self.var[k] = m2_b / n;
            } else {
                let delta = mean_b - self.mean[k];
                let m2 = self.var[k] * self.count + m2_b + delta * delta * self.count * n / total;
                self.mean[k] += delta * n / total;
                self.var[k] = m2 / total;
            }
        }
        self.count = total;
    }

    /// Normalises `input` (`rows × dim`) into `out` (same shape).
    pub fn normalize(&self, input: &[f32], out: &mut [f32]) {
        let dim = self.dim();
        for (row_in, row_out) in input.chunks_exact(dim).zip(out.chunks_exact_mut(dim)) {
            for k in 0..dim {
                let scale = 1.0 / (self.var[k] + self.eps as f64).sqrt();
                let v = ((row_in[k] as f64 - self.mean[k]) * scale) as f32;
                row_out[k] = v.clamp(-self.clip, self.clip);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_updates_equal_one_big_update() {
        let data: Vec<f32> = (0..60)
            .map(|i| ((i * 37) % 11) as f32 * 0.5 - 1.0)
            .collect();
        let mut whole = ObsNormalizer::new(3);
        whole.update(&data);
        let mut parts = ObsNormalizer::new(3);
        parts.update(&data[..21]);
        parts.update(&data[21..45]);
        parts.update(&data[45..]);
        assert_eq!(whole.count, parts.count);
        for k in 0..3 {
            assert!((whole.mean[k] - parts.mean[k]).abs() < 1e-12);
            assert!((whole.var[k] - parts.var[k]).abs() < 1e-12);
        }
    }

    #[test]
    fn normalises_and_clips() {
        let mut n = ObsNormalizer::new(2);
        n.update(&[0.0, 5.0, 2.0, 5.0, 4.0, 5.0]);
        let mut out = [0.0; 4];
        n.normalize(&[2.0, 5.0, 1000.0, 5.0], &mut out);
        assert_eq!(out[0], 0.0);
        assert_eq!(out[1], 0.0, "a constant feature maps to 0");
        assert_eq!(out[2], 5.0, "clipped");
    }
}
