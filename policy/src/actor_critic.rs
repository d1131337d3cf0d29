//! The networks of one trained role: a Gaussian policy (mean MLP plus a
//! state-independent log standard deviation), a separate value MLP, and the
//! observation normaliser both read through.
//!
//! Acting is batched: observations arrive as the `batch × obs_dim` buffer of
//! a vectorised env and actions leave as `batch × act_dim`. With a reused
//! [`ActWorkspace`] an act call allocates nothing.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use crate::mlp::{Mlp, MlpWorkspace, standard_normal};
use crate::normalizer::ObsNormalizer;

/// `0.5 · ln(2π)`.
pub const HALF_LN_TAU: f32 = 0.918_938_5;

/// Gain of the policy's last layer at initialisation.
pub const POLICY_OUTPUT_GAIN: f32 = 0.01;

/// Hidden layer widths of the two networks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Architecture {
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Hidden widths of the policy mean network.
    pub policy_hidden: Vec<usize>,
    /// Hidden widths of the value network.
    pub value_hidden: Vec<usize>,
}

impl Architecture {
    /// The paper's π_nom: policy 64-64, value 128-64.
    pub fn nominal(obs_dim: usize, act_dim: usize) -> Self {
        Architecture {
            obs_dim,
            act_dim,
            policy_hidden: vec![64, 64],
            value_hidden: vec![128, 64],
        }
    }

    /// The paper's code's π_adv: policy 128-128, value 256-64.
    pub fn adversary(obs_dim: usize, act_dim: usize) -> Self {
        Architecture {
            obs_dim,
            act_dim,
            policy_hidden: vec![128, 128],
            value_hidden: vec![256, 64],
        }
    }
}

/// Whether an act call samples from the policy or takes its mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActMode {
    /// Sample `mean + std · ε` (training, and ChainerRL's evaluation default).
    Sample,
    /// The mean action.
    Mean,
}

impl ActMode {
    /// The name in reports: `sampled` or `mean`.
    pub fn name(self) -> &'static str {
        match self {
            ActMode::Sample => "sampled",
            ActMode::Mean => "mean",
        }
    }

    /// The mean action when `deterministic`, samples otherwise.
    pub fn deterministic(deterministic: bool) -> ActMode {
        if deterministic {
            ActMode::Mean
        } else {
            ActMode::Sample
        }
    }
}

impl serde::Serialize for ActMode {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for ActMode {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        match <std::borrow::Cow<'de, str>>::deserialize(deserializer)?.as_ref() {
            "sampled" => Ok(ActMode::Sample),
            "mean" => Ok(ActMode::Mean),
            other => Err(serde::de::Error::custom(format!(
                "unknown action mode {other:?}: expected \"sampled\" or \"mean\""
            ))),
        }
    }
}

/// A Gaussian policy, a value function and their observation normaliser.
#[derive(Clone, Debug, PartialEq)]
pub struct ActorCritic {
    /// Policy mean network: `obs_dim → … → act_dim`.
    pub policy: Mlp,
    /// Log standard deviation per action component (state-independent).
    pub log_std: Vec<f32>,
    /// Value network: `obs_dim → … → 1`.
    pub value: Mlp,
    /// Observation statistics.
    pub normalizer: ObsNormalizer,
}

/// Reusable buffers for [`ActorCritic::act`].
#[derive(Clone, Debug, Default)]
pub struct ActWorkspace {
    normalized: Vec<f32>,
    policy: MlpWorkspace,
    value: MlpWorkspace,
}

impl ActorCritic {
    /// Fresh networks: orthogonal initialisation (gain 1, 0.01 on the
    /// policy's last layer), log std 0, an empty normaliser.
    pub fn new(arch: &Architecture, seed: u64) -> Self {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let mut policy_sizes = vec![arch.obs_dim];
        policy_sizes.extend(&arch.policy_hidden);
        policy_sizes.push(arch.act_dim);
        let mut value_sizes = vec![arch.obs_dim];
        value_sizes.extend(&arch.value_hidden);
        value_sizes.push(1);
        ActorCritic {
            policy: Mlp::new(&policy_sizes, POLICY_OUTPUT_GAIN, &mut rng),
            log_std: vec![0.0; arch.act_dim],
            value: Mlp::new(&value_sizes, 1.0, &mut rng),
            normalizer: ObsNormalizer::new(arch.obs_dim),
        }
    }

    /// The layer widths of these networks.
    pub fn architecture(&self) -> Architecture {
        let p = self.policy.sizes();
        let v = self.value.sizes();
        Architecture {
            obs_dim: p[0],
            act_dim: p[p.len() - 1],
            policy_hidden: p[1..p.len() - 1].to_vec(),
            value_hidden: v[1..v.len() - 1].to_vec(),
        }
    }

    /// Whether every weight, log std and normaliser statistic is finite (a
    /// state worth publishing).
    pub fn is_finite(&self) -> bool {
        let mlp = |m: &crate::Mlp| {
            m.layers.iter().all(|l| {
                l.weight.iter().all(|w| w.is_finite()) && l.bias.iter().all(|b| b.is_finite())
            })
        };
        let n = &self.normalizer;
        mlp(&self.policy)
            && mlp(&self.value)
            && self.log_std.iter().all(|x| x.is_finite())
            && n.count.is_finite()
            && n.mean.iter().chain(&n.var).all(|x| x.is_finite())
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.policy.input_dim()
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.policy.output_dim()
    }

    /// Acts for a batch: `obs` is `batch × obs_dim` (raw, unnormalised);
    /// writes `actions` (`batch × act_dim`), their `log_probs` (`batch`) and,
    /// when given, the value estimates (`batch`).
    #[allow(clippy::too_many_arguments)]
    pub fn act(
        &self,
        obs: &[f32],
        batch: usize,
        mode: ActMode,
        rng: &mut Pcg64Mcg,
        actions: &mut [f32],
        log_probs: &mut [f32],
        values: Option<&mut [f32]>,
        ws: &mut ActWorkspace,
    ) {
        let obs_dim = self.obs_dim();
        let act_dim = self.act_dim();
        ws.normalized.resize(obs_dim * batch, 0.0);
        self.normalizer
            .normalize(&obs[..obs_dim * batch], &mut ws.normalized);
        let mean = self.policy.forward(&ws.normalized, batch, &mut ws.policy);
        for j in 0..batch {
            let mut log_prob = 0.0;
            for k in 0..act_dim {
                let m = mean[j * act_dim + k];
                let log_std = self.log_std[k];
                let noise = match mode {
                    ActMode::Sample => standard_normal(rng),
                    ActMode::Mean => 0.0,
                };
                actions[j * act_dim + k] = m + log_std.exp() * noise;
                log_prob += -0.5 * noise * noise - log_std - HALF_LN_TAU;
            }
            log_probs[j] = log_prob;
        }
        if let Some(values) = values {
            let v = self.value.forward(&ws.normalized, batch, &mut ws.value);
            values[..batch].copy_from_slice(&v[..batch]);
        }
    }

    /// Value estimates for a batch of raw observations.
    pub fn values(&self, obs: &[f32], batch: usize, out: &mut [f32], ws: &mut ActWorkspace) {
        let obs_dim = self.obs_dim();
        ws.normalized.resize(obs_dim * batch, 0.0);
        self.normalizer
            .normalize(&obs[..obs_dim * batch], &mut ws.normalized);
        let v = self.value.forward(&ws.normalized, batch, &mut ws.value);
        out[..batch].copy_from_slice(&v[..batch]);
    }

    /// The mean action for one raw observation (what the Python snippet in
    /// the crate docs computes).
    pub fn mean_action(&self, obs: &[f32]) -> Vec<f32> {
        let mut ws = ActWorkspace::default();
        let mut actions = vec![0.0; self.act_dim()];
        let mut log_probs = [0.0];
        let mut rng = Pcg64Mcg::seed_from_u64(0);
        self.act(
            obs,
            1,
            ActMode::Mean,
            &mut rng,
            &mut actions,
            &mut log_probs,
            None,
            &mut ws,
        );
        actions
    }
}

/// Log-density of `action` under N(mean, exp(log_std)²), summed over
/// components.
pub fn gaussian_log_prob(action: &[f32], mean: &[f32], log_std: &[f32]) -> f32 {
    action
        .iter()
        .zip(mean)
        .zip(log_std)
        .map(|((a, m), s)| {
            let z = (a - m) / s.exp();
            -0.5 * z * z - s - HALF_LN_TAU
        })
        .sum()
}

/// Entropy of a diagonal Gaussian with these log standard deviations.
pub fn gaussian_entropy(log_std: &[f32]) -> f32 {
    log_std.iter().map(|s| 0.5 + HALF_LN_TAU + s).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampled_log_probs_match_the_density() {
        let mut net = ActorCritic::new(&Architecture::nominal(6, 2), 1);
        net.log_std = vec![-0.3, 0.2];
        let obs: Vec<f32> = (0..18).map(|i| (i as f32 * 0.7).sin()).collect();
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        let mut actions = vec![0.0; 6];
        let mut log_probs = vec![0.0; 3];
        let mut values = vec![0.0; 3];
        let mut ws = ActWorkspace::default();
        net.act(
            &obs,
            3,
            ActMode::Sample,
            &mut rng,
            &mut actions,
            &mut log_probs,
            Some(&mut values),
            &mut ws,
        );
        for j in 0..3 {
            let mean = net.mean_action(&obs[j * 6..(j + 1) * 6]);
            let want = gaussian_log_prob(&actions[j * 2..j * 2 + 2], &mean, &net.log_std);
            assert!(
                (want - log_probs[j]).abs() < 1e-4,
                "{want} vs {}",
                log_probs[j]
            );
        }
        let mut v = vec![0.0; 3];
        net.values(&obs, 3, &mut v, &mut ws);
        assert_eq!(v, values);
    }

    #[test]
    fn initial_policy_is_near_zero_mean_unit_std() {
        let net = ActorCritic::new(&Architecture::nominal(28, 2), 7);
        let obs = vec![0.5; 28];
        let mean = net.mean_action(&obs);
        assert!(mean.iter().all(|m| m.abs() < 0.1), "{mean:?}");
        assert_eq!(net.log_std, vec![0.0, 0.0]);
        assert!((gaussian_entropy(&net.log_std) - 2.0 * 1.418_938_5).abs() < 1e-5);
    }
}
