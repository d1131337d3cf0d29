//! Rollout fragments: what an actor sends the learner.
//!
//! A fragment is a run of consecutive transitions of one env copy within
//! one episode. Only its last transition can end the episode; the actor cuts
//! a fragment at an episode's end or when its share of the update batch is
//! full. `bootstrap_obs` is the observation after the last transition: the
//! next state, or for a truncated episode the state it was cut in (so the
//! learner can bootstrap V(s_T)); for a terminated episode it is unused.

use crate::CoreError;
/// Consecutive transitions of one env copy.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Fragment {
    /// Raw observations, `len × obs_dim`.
    pub obs: Vec<f32>,
    /// Actions taken (before the env's clipping), `len × act_dim`.
    pub actions: Vec<f32>,
    /// Log-probability of each action under the behaviour policy.
    pub log_probs: Vec<f32>,
    /// Rewards, unscaled.
    pub rewards: Vec<f32>,
    /// The last transition ended the episode by termination.
    pub terminated: bool,
    /// The last transition ended the episode by its time limit.
    pub truncated: bool,
    /// Observation after the last transition, `obs_dim`.
    pub bootstrap_obs: Vec<f32>,
    /// Version of the policy that acted.
    pub behaviour_version: u64,
}

impl Fragment {
    /// Transitions held.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether it holds no transition.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Checks sizes and finiteness against the networks' widths; the message
    /// says what is wrong.
    pub fn validate(&self, obs_dim: usize, act_dim: usize) -> Result<(), CoreError> {
        let invalid = |m: String| Err(CoreError::Invalid(m));
        let n = self.rewards.len();
        if n == 0 {
            return invalid("fragment holds no transitions".into());
        }
        if self.obs.len() != n * obs_dim {
            return invalid(format!(
                "fragment has {} observation values for {n} transitions of width {obs_dim}",
                self.obs.len()
            ));
        }
        if self.actions.len() != n * act_dim {
            return invalid(format!(
                "fragment has {} action values for {n} transitions of width {act_dim}",
                self.actions.len()
            ));
        }
        if self.log_probs.len() != n {
            return invalid(format!(
                "fragment has {} log-probs for {n} transitions",
                self.log_probs.len()
            ));
        }
        if self.bootstrap_obs.len() != obs_dim {
            return invalid(format!(
                "bootstrap observation has {} values, expected {obs_dim}",
                self.bootstrap_obs.len()
            ));
        }
        if self.terminated && self.truncated {
            return invalid("a fragment cannot end both terminated and truncated".into());
        }
        for (name, values) in [
            ("observation", &self.obs),
            ("action", &self.actions),
            ("log-prob", &self.log_probs),
            ("reward", &self.rewards),
            ("bootstrap observation", &self.bootstrap_obs),
        ] {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return invalid(format!("{name} value {i} is not finite ({})", values[i]));
            }
        }
        Ok(())
    }
}
