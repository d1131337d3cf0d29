//! PPO's knobs, with the paper's defaults (ChainerRL PPO as the paper's code
//! configured it). Every knob can be set from TOML; a
//! missing key keeps its default and an unknown key is an error.

use crate::error::{LearnerError, invalid};
use serde::{Deserialize, Serialize};

/// PPO hyper-parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Transitions gathered per update (ChainerRL's `update_interval`).
    pub update_interval: usize,
    /// Transitions per minibatch.
    pub minibatch_size: usize,
    /// Passes over each update batch.
    pub epochs: usize,
    /// Adam's step size.
    pub learning_rate: f32,
    /// Adam's epsilon.
    pub adam_eps: f32,
    /// Adam's first-moment decay.
    pub adam_beta1: f32,
    /// Adam's second-moment decay.
    pub adam_beta2: f32,
    /// Discount γ.
    pub gamma: f32,
    /// GAE's λ.
    pub gae_lambda: f32,
    /// Clip range ε of the probability ratio.
    pub clip_epsilon: f32,
    /// Weight of the value loss (mean squared error, not clipped).
    pub value_loss_coef: f32,
    /// Weight of the entropy bonus.
    pub entropy_coef: f32,
    /// Standardise advantages per minibatch (off in the paper's script).
    pub standardize_advantages: bool,
    /// Clip the global gradient norm to this value (off when absent or 0).
    pub max_grad_norm: f32,
    /// Rewards are multiplied by this before GAE.
    pub reward_scale: f32,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            update_interval: 2048,
            minibatch_size: 1024,
            epochs: 10,
            learning_rate: 3e-4,
            adam_eps: 1e-5,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            gamma: 0.995,
            gae_lambda: 0.97,
            clip_epsilon: 0.2,
            value_loss_coef: 1.0,
            entropy_coef: 0.0,
            standardize_advantages: false,
            max_grad_norm: 0.0,
            reward_scale: 0.01,
        }
    }
}

impl PpoConfig {
    /// Checks ranges; the message names the knob.
    pub fn validate(&self) -> Result<(), LearnerError> {
        let positive = [
            ("update_interval", self.update_interval as f32),
            ("minibatch_size", self.minibatch_size as f32),
            ("epochs", self.epochs as f32),
            ("learning_rate", self.learning_rate),
            ("adam_eps", self.adam_eps),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(format!("ppo.{name} must be positive, got {v}")));
            }
        }
        for (name, v) in [
            ("adam_beta1", self.adam_beta1),
            ("adam_beta2", self.adam_beta2),
            ("gamma", self.gamma),
            ("gae_lambda", self.gae_lambda),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(invalid(format!("ppo.{name} must be in [0, 1], got {v}")));
            }
        }
        for (name, v) in [
            ("clip_epsilon", self.clip_epsilon),
            ("value_loss_coef", self.value_loss_coef),
            ("entropy_coef", self.entropy_coef),
            ("max_grad_norm", self.max_grad_norm),
            ("reward_scale", self.reward_scale),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(format!(
                    "ppo.{name} must be a non-negative number, got {v}"
                )));
            }
        }
        if self.minibatch_size > self.update_interval {
            return Err(invalid(format!(
                "ppo.minibatch_size ({}) exceeds ppo.update_interval ({})",
                self.minibatch_size, self.update_interval
            )));
        }
        Ok(())
    }
}
