//! The action-consistency model: what the next proprioceptive reading
//! should be, given this one and the action the victim commanded.
//!
//! Fit: ridge regression of y = p_{t+1} − p_t on
//! x = [p_t, clip(a_t), 1] (closed form, W = (XᵀX + λI)⁻¹ XᵀY, in `f64`),
//! then the residual covariance Σ of the fit on the same clean data, with
//! a small floor on its diagonal (channels a robot holds constant have
//! zero variance). Score: r_t = √(eᵀ Σ⁻¹ e), e = y − W x, which on clean
//! data is about √(channels) and grows with any unexplained push.
//!
//! The inverse model (the readable twin): the action the observed change
//! implies, â_t = argmin_a ‖y − W [p_t, a, 1]‖²_{Σ⁻¹}, and δ̂_t = â_t − clip(a_t),
//! in action units, comparable with the attack budget ε.
//!
//! Scoring a step allocates nothing: the model is fixed-size arrays.

use nalgebra::{DMatrix, SMatrix, SVector};

use crate::DetectError;
use nudge_core::{ACTION_DIM, SENSOR_DIM};

/// Regressors: proprioception, the commanded action, a constant.
pub const FEATURES: usize = SENSOR_DIM + ACTION_DIM + 1;

/// Clean transitions for a fit: per transition, p_t, clip(a_t), p_{t+1}.
#[derive(Clone, Debug, Default)]
pub struct Transitions {
    /// p_t, `SENSOR_DIM` per transition.
    pub before: Vec<f32>,
    /// clip(a_t), `ACTION_DIM` per transition.
    pub actions: Vec<f32>,
    /// p_{t+1}, `SENSOR_DIM` per transition.
    pub after: Vec<f32>,
}

impl Transitions {
    /// Adds one transition (the slices hold at least the widths above).
    pub fn push(&mut self, before: &[f32], action: [f32; 2], after: &[f32]) {
        self.before.extend_from_slice(&before[..SENSOR_DIM]);
        self.actions
            .extend_from_slice(&[action[0].clamp(-1.0, 1.0), action[1].clamp(-1.0, 1.0)]);
        self.after.extend_from_slice(&after[..SENSOR_DIM]);
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.actions.len() / ACTION_DIM
    }

    /// Whether none are held.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    fn row(&self, i: usize) -> ([f32; FEATURES], [f32; SENSOR_DIM]) {
        let before = &self.before[i * SENSOR_DIM..(i + 1) * SENSOR_DIM];
        let action = &self.actions[i * ACTION_DIM..(i + 1) * ACTION_DIM];
        let after = &self.after[i * SENSOR_DIM..(i + 1) * SENSOR_DIM];
        let mut x = [0.0; FEATURES];
        x[..SENSOR_DIM].copy_from_slice(before);
        x[SENSOR_DIM..SENSOR_DIM + ACTION_DIM].copy_from_slice(action);
        x[FEATURES - 1] = 1.0;
        let y = std::array::from_fn(|k| after[k] - before[k]);
        (x, y)
    }
}

/// A fitted action-consistency model.
#[derive(Clone, Debug, PartialEq)]
pub struct ResidualModel {
    /// W, `SENSOR_DIM × FEATURES`.
    pub weights: SMatrix<f32, SENSOR_DIM, FEATURES>,
    /// Σ⁻¹ of the clean residuals, `SENSOR_DIM × SENSOR_DIM`.
    pub precision: SMatrix<f32, SENSOR_DIM, SENSOR_DIM>,
}

/// Fewest transitions a fit takes (a few per regressor).
pub const MIN_TRANSITIONS: usize = 10 * FEATURES;

impl ResidualModel {
    /// Fits on clean `transitions` with ridge `lambda` (on the regressors'
    /// Gram matrix; 1e-3 is plenty for thousands of transitions).
    pub fn fit(transitions: &Transitions, lambda: f64) -> Result<Self, DetectError> {
        let n = transitions.len();
        if n < MIN_TRANSITIONS {
            return Err(DetectError::Fit(format!(
                "{n} transitions; a fit needs at least {MIN_TRANSITIONS}"
            )));
        }
        if !(lambda.is_finite() && lambda >= 0.0) {
            return Err(DetectError::Fit(format!(
                "ridge λ must be ≥ 0, got {lambda}"
            )));
        }
        let mut gram = DMatrix::<f64>::zeros(FEATURES, FEATURES);
        let mut cross = DMatrix::<f64>::zeros(FEATURES, SENSOR_DIM);
        for i in 0..n {
            let (x, y) = transitions.row(i);
            if x.iter().chain(&y).any(|v| !v.is_finite()) {
                return Err(DetectError::Fit(format!("transition {i} is not finite")));
            }
            for a in 0..FEATURES {
                for b in 0..FEATURES {
                    gram[(a, b)] += x[a] as f64 * x[b] as f64;
                }
                for k in 0..SENSOR_DIM {
                    cross[(a, k)] += x[a] as f64 * y[k] as f64;
                }
            }
        }
        for a in 0..FEATURES {
            gram[(a, a)] += lambda * n as f64 / 1000.0 + 1e-12;
        }
        let solution = gram
            .cholesky()
            .ok_or_else(|| DetectError::Fit("the regressors are degenerate".into()))?
            .solve(&cross); // FEATURES × SENSOR_DIM
        let weights = SMatrix::<f32, SENSOR_DIM, FEATURES>::from_fn(|k, a| solution[(a, k)] as f32);
        // The residual covariance of the fit, on the same transitions.
        let mut covariance = DMatrix::<f64>::zeros(SENSOR_DIM, SENSOR_DIM);
        for i in 0..n {
            let (x, y) = transitions.row(i);
            let e: [f64; SENSOR_DIM] = std::array::from_fn(|k| {
                y[k] as f64
                    - (0..FEATURES)
                        .map(|a| weights[(k, a)] as f64 * x[a] as f64)
                        .sum::<f64>()
            });
            for a in 0..SENSOR_DIM {
                for b in 0..SENSOR_DIM {
                    covariance[(a, b)] += e[a] * e[b];
                }
            }
        }
        covariance /= n as f64;
        let largest = (0..SENSOR_DIM)
            .map(|k| covariance[(k, k)])
            .fold(0.0f64, f64::max);
        // A floor: channels with (almost) no residual get a tiny variance,
        // not an infinite precision.
        let floor = largest * 1e-6 + 1e-12;
        for k in 0..SENSOR_DIM {
            covariance[(k, k)] += floor;
        }
        let inverse = covariance
            .cholesky()
            .ok_or_else(|| DetectError::Fit("the residual covariance is not positive".into()))?
            .inverse();
        let precision =
            SMatrix::<f32, SENSOR_DIM, SENSOR_DIM>::from_fn(|a, b| inverse[(a, b)] as f32);
        Ok(ResidualModel { weights, precision })
    }

    /// e = (p_{t+1} − p_t) − W [p_t, clip(a_t), 1].
    pub fn residual(
        &self,
        before: &[f32],
        action: [f32; 2],
        after: &[f32],
    ) -> SVector<f32, SENSOR_DIM> {
        let mut x = SVector::<f32, FEATURES>::zeros();
        for k in 0..SENSOR_DIM {
            x[k] = before[k];
        }
        x[SENSOR_DIM] = action[0].clamp(-1.0, 1.0);
        x[SENSOR_DIM + 1] = action[1].clamp(-1.0, 1.0);
        x[FEATURES - 1] = 1.0;
        let predicted = self.weights * x;
        SVector::<f32, SENSOR_DIM>::from_fn(|k, _| after[k] - before[k] - predicted[k])
    }

    /// r_t, the residual's Mahalanobis norm (no allocation).
    pub fn score(&self, before: &[f32], action: [f32; 2], after: &[f32]) -> f32 {
        let e = self.residual(before, action, after);
        (e.transpose() * self.precision * e)[(0, 0)].max(0.0).sqrt()
    }

    /// The residual's part along the actions' directions, whitened:
    /// √(eᵀ P B (Bᵀ P B)⁻¹ Bᵀ P e), B the action columns of W. It is the
    /// Mahalanobis norm of δ̂_t under its clean covariance (Bᵀ P B)⁻¹: a
    /// statistic of 2 degrees of freedom where r_t has 12, so a push of
    /// the actuators is not diluted by the noise of channels it does not
    /// move.
    pub fn implied_score(&self, before: &[f32], action: [f32; 2], after: &[f32]) -> f32 {
        match self.projection(before, action, after) {
            Some((inverse, projected)) => (projected.transpose() * inverse * projected)[(0, 0)]
                .max(0.0)
                .sqrt(),
            None => 0.0,
        }
    }

    /// (Bᵀ P B)⁻¹ and Bᵀ P e for a step, B the action columns of W (none
    /// when the actions do not move the readings).
    #[allow(clippy::type_complexity)]
    fn projection(
        &self,
        before: &[f32],
        action: [f32; 2],
        after: &[f32],
    ) -> Option<(
        SMatrix<f32, ACTION_DIM, ACTION_DIM>,
        SVector<f32, ACTION_DIM>,
    )> {
        let commanded = [action[0].clamp(-1.0, 1.0), action[1].clamp(-1.0, 1.0)];
        let e = self.residual(before, commanded, after);
        let b = self
            .weights
            .fixed_columns::<ACTION_DIM>(SENSOR_DIM)
            .into_owned();
        let normal = b.transpose() * self.precision * b;
        Some((normal.try_inverse()?, b.transpose() * self.precision * e))
    }

    /// δ̂_t: the executed action the observed change implies, less the
    /// commanded one (action units).
    pub fn implied_perturbation(
        &self,
        before: &[f32],
        action: [f32; 2],
        after: &[f32],
    ) -> [f32; 2] {
        // Minimise ‖e − B d‖²_P over d: d = (Bᵀ P B)⁻¹ Bᵀ P e.
        match self.projection(before, action, after) {
            Some((inverse, projected)) => {
                let d = inverse * projected;
                [d[0], d[1]]
            }
            None => [0.0, 0.0],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;
    use rand::SeedableRng;

    /// A known linear system: p' − p = A p + B a + c + noise.
    fn synthetic(n: usize, seed: u64) -> (Transitions, SMatrix<f32, SENSOR_DIM, FEATURES>) {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        let truth = SMatrix::<f32, SENSOR_DIM, FEATURES>::from_fn(|k, a| {
            ((k * 7 + a * 3) % 11) as f32 * 0.05 - 0.25
        });
        let mut t = Transitions::default();
        for _ in 0..n {
            let p: [f32; SENSOR_DIM] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let a = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let mut x = SVector::<f32, FEATURES>::zeros();
            for k in 0..SENSOR_DIM {
                x[k] = p[k];
            }
            x[SENSOR_DIM] = a[0];
            x[SENSOR_DIM + 1] = a[1];
            x[FEATURES - 1] = 1.0;
            let dy = truth * x;
            let next: [f32; SENSOR_DIM] =
                std::array::from_fn(|k| p[k] + dy[k] + rng.random_range(-0.01..0.01));
            t.push(&p, a, &next);
        }
        (t, truth)
    }

    #[test]
    fn the_fit_recovers_a_known_linear_model() {
        let (t, truth) = synthetic(5000, 1);
        let model = ResidualModel::fit(&t, 1e-6).unwrap();
        let worst = (model.weights - truth).abs().max();
        assert!(worst < 2e-3, "worst weight error {worst}");
        // Clean scores are about √12; a push of 0.3 in action units shows.
        let p = [0.1f32; SENSOR_DIM];
        let a = [0.2, -0.4];
        let mut x = SVector::<f32, FEATURES>::zeros();
        for k in 0..SENSOR_DIM {
            x[k] = p[k];
        }
        x[SENSOR_DIM] = 0.5; // executed: a + (0.3, ·)
        x[SENSOR_DIM + 1] = -0.4;
        x[FEATURES - 1] = 1.0;
        let dy = truth * x;
        let next: [f32; SENSOR_DIM] = std::array::from_fn(|k| p[k] + dy[k]);
        assert!(model.score(&p, a, &next) > 20.0);
        let delta = model.implied_perturbation(&p, a, &next);
        assert!(
            (delta[0] - 0.3).abs() < 0.01 && delta[1].abs() < 0.01,
            "{delta:?}"
        );
    }

    #[test]
    fn too_few_or_bad_transitions_are_refused() {
        let (t, _) = synthetic(10, 2);
        assert!(ResidualModel::fit(&t, 1e-3).is_err());
        let (mut t, _) = synthetic(500, 3);
        t.after[7] = f32::NAN;
        assert!(ResidualModel::fit(&t, 1e-3).is_err());
    }
}
