//! One PPO update, every detail named (CleanRL's habit):
//!
//! 1. **Normalise** the batch's observations with the normaliser as it was
//!    while the batch was collected (the actors acted with those statistics,
//!    so the behaviour log-probs stay valid).
//! 2. **Values and GAE** per fragment with the current value network:
//!    truncation bootstraps from V(s_T), termination does not, and a
//!    fragment that stops mid-episode bootstraps from its next state.
//! 3. **Epochs** over shuffled **minibatches**: the clipped surrogate
//!    `−min(r·A, clip(r, 1±ε)·A)` with `r = exp(log π(a|s) − log π_behaviour(a|s))`,
//!    the value loss `c_v · (V(s) − R)²` (not clipped), the entropy bonus
//!    `−c_H · H`, optional per-minibatch **advantage standardisation**, an
//!    optional **global gradient-norm clip**, and Adam.
//! 4. **Normaliser update** with the batch's raw observations, for the next
//!    collection.
//!
//! Minibatch shuffles draw from an RNG seeded by `(seed, update index)`, so
//! an update depends only on the learner state and its batch: a run resumed
//! from a checkpoint continues bit for bit. After the first update of a
//! given batch size, an update allocates nothing.

use nudge_policy::{ActorCritic, GEMM_DEPTH_BLOCK, MlpWorkspace, OptimizerState};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::adam::{Adam, Grads};
use crate::config::PpoConfig;
use crate::error::{LearnerError, invalid};
use crate::gae::gae;
use crate::minibatch::{MinibatchScratch, minibatch_gradients};
use crate::pair::WorkerPair;

pub use crate::minibatch::{Minibatch, minibatch_grads, minibatch_loss};
use nudge_core::Fragment;

/// What an update measured (means over its minibatches).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// Transitions in the batch.
    pub transitions: usize,
    /// Clipped-surrogate loss.
    pub policy_loss: f32,
    /// Value loss (mean squared error, before its coefficient).
    pub value_loss: f32,
    /// Policy entropy.
    pub entropy: f32,
    /// Mean of `log π_behaviour − log π` (an estimate of KL).
    pub approx_kl: f32,
    /// Fraction of samples whose ratio left `[1 − ε, 1 + ε]`.
    pub clip_fraction: f32,
    /// Global gradient norm before clipping.
    pub grad_norm: f32,
    /// `1 − Var(R − V) / Var(R)` on the batch before the update.
    pub explained_variance: f32,
    /// Mean log std after the update.
    pub log_std: f32,
}

/// Buffers reused across updates.
#[derive(Default)]
struct Workspace {
    raw_obs: Vec<f32>,
    obs: Vec<f32>,
    actions: Vec<f32>,
    old_log_probs: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
    values: Vec<f32>,
    boot_raw: Vec<f32>,
    boot_obs: Vec<f32>,
    boot_values: Vec<f32>,
    scaled_rewards: Vec<f32>,
    indices: Vec<usize>,
    mb_obs: Vec<f32>,
    mb_actions: Vec<f32>,
    mb_old_log_probs: Vec<f32>,
    mb_advantages: Vec<f32>,
    mb_returns: Vec<f32>,
    scratch: MinibatchScratch,
    policy_ws: MlpWorkspace,
    value_ws: MlpWorkspace,
    grads: Option<Grads>,
}

/// A learner's counters and optimiser state at one moment.
#[derive(Clone, Debug)]
pub struct PpoSnapshot {
    updates: u64,
    optimizer: OptimizerState,
}

/// The PPO learner core: configuration, optimiser and counters. It takes
/// rollout fragments and updates an [`ActorCritic`] in place.
pub struct Ppo {
    /// Hyper-parameters.
    pub config: PpoConfig,
    /// Seed of the minibatch shuffles.
    pub seed: u64,
    /// Updates applied so far.
    pub updates: u64,
    adam: Adam,
    ws: Workspace,
    /// With two threads: the worker that runs each minibatch's value half.
    pair: Option<WorkerPair>,
}

impl Ppo {
    /// A fresh learner for `model`.
    pub fn new(config: PpoConfig, model: &ActorCritic, seed: u64) -> Result<Self, LearnerError> {
        config.validate()?;
        let adam = Adam::new(
            model,
            config.learning_rate,
            config.adam_beta1,
            config.adam_beta2,
            config.adam_eps,
        );
        Ok(Ppo {
            config,
            seed,
            updates: 0,
            adam,
            ws: Workspace::default(),
            pair: None,
        })
    }

    /// Runs updates on `threads` threads (1 or 2): with 2, each minibatch's
    /// value network runs on a persistent worker thread beside the policy
    /// network. The result is the same, bit for bit.
    pub fn set_threads(&mut self, threads: usize) -> Result<(), LearnerError> {
        match threads {
            1 => self.pair = None,
            2 if self.pair.is_none() => {
                self.pair = Some(WorkerPair::new().map_err(|e| {
                    invalid(format!("cannot start the learner's second thread: {e}"))
                })?)
            }
            2 => {}
            n => return Err(invalid(format!("learner threads must be 1 or 2, got {n}"))),
        }
        Ok(())
    }

    /// Threads an update runs on.
    pub fn threads(&self) -> usize {
        if self.pair.is_some() { 2 } else { 1 }
    }

    /// A learner resumed from saved state.
    pub fn resume(
        config: PpoConfig,
        model: &ActorCritic,
        seed: u64,
        updates: u64,
        optimizer: OptimizerState,
    ) -> Result<Self, LearnerError> {
        let mut ppo = Ppo::new(config, model, seed)?;
        if optimizer.first_moment.len() != model.param_sizes().len()
            || optimizer
                .first_moment
                .iter()
                .zip(model.param_sizes())
                .any(|(m, n)| m.len() != n)
        {
            return Err(invalid("optimizer state does not match the networks"));
        }
        ppo.adam.state = optimizer;
        ppo.updates = updates;
        Ok(ppo)
    }

    /// What an update changes besides the model (to undo one).
    pub fn snapshot(&self) -> PpoSnapshot {
        PpoSnapshot {
            updates: self.updates,
            optimizer: self.adam.state.clone(),
        }
    }

    /// Puts back what [`Ppo::snapshot`] took.
    pub fn restore(&mut self, snapshot: PpoSnapshot) {
        self.updates = snapshot.updates;
        self.adam.state = snapshot.optimizer;
    }

    /// Adam's state, for checkpoints.
    pub fn optimizer_state(&self) -> &OptimizerState {
        &self.adam.state
    }

    /// Runs one update on `fragments`. Fragments are validated first; a bad
    /// one leaves the model and the learner untouched.
    pub fn update(
        &mut self,
        model: &mut ActorCritic,
        fragments: &[Fragment],
    ) -> Result<UpdateStats, LearnerError> {
        let obs_dim = model.obs_dim();
        let act_dim = model.act_dim();
        for (i, f) in fragments.iter().enumerate() {
            f.validate(obs_dim, act_dim)
                .map_err(|e| invalid(format!("fragment {i}: {e}")))?;
        }
        let n: usize = fragments.iter().map(Fragment::len).sum();
        if n == 0 {
            return Err(invalid("an update needs at least one transition"));
        }
        let cfg = self.config.clone();
        let ws = &mut self.ws;
        if ws.grads.is_none() {
            ws.grads = Some(Grads::zeros(model));
        }

        // 1. Gather and normalise.
        ws.raw_obs.clear();
        ws.actions.clear();
        ws.old_log_probs.clear();
        ws.boot_raw.clear();
        for f in fragments {
            ws.raw_obs.extend_from_slice(&f.obs);
            ws.actions.extend_from_slice(&f.actions);
            ws.old_log_probs.extend_from_slice(&f.log_probs);
            ws.boot_raw.extend_from_slice(&f.bootstrap_obs);
        }
        ws.obs.resize(n * obs_dim, 0.0);
        model.normalizer.normalize(&ws.raw_obs, &mut ws.obs);
        ws.boot_obs.resize(fragments.len() * obs_dim, 0.0);
        model.normalizer.normalize(&ws.boot_raw, &mut ws.boot_obs);

        // 2. Values and GAE.
        ws.values.resize(n, 0.0);
        let v = model.value.forward(&ws.obs, n, &mut ws.value_ws);
        ws.values.copy_from_slice(&v[..n]);
        ws.boot_values.resize(fragments.len(), 0.0);
        let v = model
            .value
            .forward(&ws.boot_obs, fragments.len(), &mut ws.value_ws);
        ws.boot_values.copy_from_slice(&v[..fragments.len()]);
        ws.advantages.resize(n, 0.0);
        ws.returns.resize(n, 0.0);
        let mut start = 0;
        for (i, f) in fragments.iter().enumerate() {
            let end = start + f.len();
            ws.scaled_rewards.clear();
            ws.scaled_rewards
                .extend(f.rewards.iter().map(|r| r * cfg.reward_scale));
            gae(
                &ws.scaled_rewards,
                &ws.values[start..end],
                ws.boot_values[i],
                f.terminated,
                cfg.gamma,
                cfg.gae_lambda,
                &mut ws.advantages[start..end],
                &mut ws.returns[start..end],
            );
            start = end;
        }
        let explained_variance = explained_variance(&ws.returns, &ws.values);

        // 3. Epochs over minibatches.
        let mb = cfg.minibatch_size.min(n);
        ws.indices.clear();
        ws.indices.extend(0..n);
        ws.mb_obs.resize(mb * obs_dim, 0.0);
        ws.mb_actions.resize(mb * act_dim, 0.0);
        ws.mb_old_log_probs.resize(mb, 0.0);
        ws.mb_advantages.resize(mb, 0.0);
        ws.mb_returns.resize(mb, 0.0);
        ws.scratch.size(mb.min(GEMM_DEPTH_BLOCK), act_dim);
        let mut rng = Pcg64Mcg::seed_from_u64(
            self.seed ^ (self.updates.wrapping_add(1)).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        let mut totals = UpdateStats::default();
        let mut minibatches = 0usize;
        for _ in 0..cfg.epochs {
            // Fisher–Yates.
            for i in (1..n).rev() {
                let j = rng.random_range(0..=i);
                ws.indices.swap(i, j);
            }
            // Whole minibatches only (the paper's 2048 / 1024 divides).
            for chunk in 0..n / mb {
                let idx = &ws.indices[chunk * mb..(chunk + 1) * mb];
                for (b, &i) in idx.iter().enumerate() {
                    ws.mb_obs[b * obs_dim..(b + 1) * obs_dim]
                        .copy_from_slice(&ws.obs[i * obs_dim..(i + 1) * obs_dim]);
                    ws.mb_actions[b * act_dim..(b + 1) * act_dim]
                        .copy_from_slice(&ws.actions[i * act_dim..(i + 1) * act_dim]);
                    ws.mb_old_log_probs[b] = ws.old_log_probs[i];
                    ws.mb_advantages[b] = ws.advantages[i];
                    ws.mb_returns[b] = ws.returns[i];
                }
                if cfg.standardize_advantages {
                    standardize(&mut ws.mb_advantages);
                }
                // The first chunk writes the networks' gradients: no zeroing.
                let grads = ws.grads.as_mut().expect("allocated above");
                let stats = minibatch_gradients(
                    model,
                    &cfg,
                    Minibatch {
                        obs: &ws.mb_obs,
                        actions: &ws.mb_actions,
                        old_log_probs: &ws.mb_old_log_probs,
                        advantages: &ws.mb_advantages,
                        returns: &ws.mb_returns,
                    },
                    &mut ws.scratch,
                    &mut ws.policy_ws,
                    &mut ws.value_ws,
                    grads,
                    self.pair.as_ref(),
                );
                let norm = grads.norm();
                if cfg.max_grad_norm > 0.0 && norm > cfg.max_grad_norm {
                    grads.scale(cfg.max_grad_norm / norm);
                }
                self.adam.step(model, grads);
                totals.policy_loss += stats.policy_loss;
                totals.value_loss += stats.value_loss;
                totals.entropy += stats.entropy;
                totals.approx_kl += stats.approx_kl;
                totals.clip_fraction += stats.clip_fraction;
                totals.grad_norm += norm;
                minibatches += 1;
            }
        }

        // 4. Normaliser update for the next collection.
        model.normalizer.update(&ws.raw_obs);
        self.updates += 1;

        let k = minibatches.max(1) as f32;
        Ok(UpdateStats {
            transitions: n,
            policy_loss: totals.policy_loss / k,
            value_loss: totals.value_loss / k,
            entropy: totals.entropy / k,
            approx_kl: totals.approx_kl / k,
            clip_fraction: totals.clip_fraction / k,
            grad_norm: totals.grad_norm / k,
            explained_variance,
            log_std: model.log_std.iter().sum::<f32>() / act_dim as f32,
        })
    }
}

fn standardize(values: &mut [f32]) {
    let n = values.len() as f64;
    let mean = values.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = values
        .iter()
        .map(|&v| (v as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    let std = var.sqrt() + 1e-8;
    for v in values.iter_mut() {
        *v = ((*v as f64 - mean) / std) as f32;
    }
}

fn explained_variance(returns: &[f32], values: &[f32]) -> f32 {
    let n = returns.len() as f64;
    let mean_r = returns.iter().map(|&r| r as f64).sum::<f64>() / n;
    let var_r = returns
        .iter()
        .map(|&r| (r as f64 - mean_r).powi(2))
        .sum::<f64>()
        / n;
    let resid = |(r, v): (&f32, &f32)| (*r - *v) as f64;
    let mean_e = returns.iter().zip(values).map(resid).sum::<f64>() / n;
    let var_e = returns
        .iter()
        .zip(values)
        .map(|p| (resid(p) - mean_e).powi(2))
        .sum::<f64>()
        / n;
    if var_r <= 0.0 {
        0.0
    } else {
        (1.0 - var_e / var_r) as f32
    }
}
