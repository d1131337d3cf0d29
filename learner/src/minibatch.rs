//! One minibatch of a PPO update: its clipped-surrogate and value-loss
//! gradients, in two independent halves (the policy network and log σ; the
//! value network) that [`minibatch_gradients`] runs one after the other or
//! on two threads, and a loss computed independently of them for gradient
//! checks.

use nudge_policy::{ActorCritic, GEMM_DEPTH_BLOCK, GradMode, Mlp, MlpGrads, MlpWorkspace};

use crate::adam::Grads;
use crate::config::PpoConfig;
use crate::pair::WorkerPair;
use crate::ppo::UpdateStats;

/// `0.5 · ln(2π)`.
const HALF_LN_TAU: f32 = nudge_policy::actor_critic::HALF_LN_TAU;

/// One minibatch's inputs (`obs` is `size × obs_dim`, `actions`
/// `size × act_dim`, the rest `size`; `size` is `old_log_probs.len()`).
#[derive(Clone, Copy, Debug)]
pub struct Minibatch<'a> {
    /// Normalised observations.
    pub obs: &'a [f32],
    /// Actions taken.
    pub actions: &'a [f32],
    /// Behaviour log-probabilities.
    pub old_log_probs: &'a [f32],
    /// Advantages.
    pub advantages: &'a [f32],
    /// Value targets.
    pub returns: &'a [f32],
}

impl Minibatch<'_> {
    /// Samples in the minibatch.
    pub fn size(&self) -> usize {
        self.old_log_probs.len()
    }
}

/// Per-sample buffers of one chunk of a minibatch.
#[derive(Default)]
pub(crate) struct MinibatchScratch {
    /// dLoss/dμ, `chunk × act_dim`.
    grad_mean: Vec<f32>,
    /// dLoss/dV, `chunk`.
    grad_value: Vec<f32>,
    /// σ = exp(log σ), computed once per minibatch.
    sigma: Vec<f32>,
}

impl MinibatchScratch {
    pub(crate) fn size(&mut self, chunk: usize, act_dim: usize) {
        self.grad_mean.resize(chunk * act_dim, 0.0);
        self.grad_value.resize(chunk, 0.0);
        self.sigma.resize(act_dim, 0.0);
    }
}

/// The chunks of a minibatch of `b` samples: (index, first sample, size,
/// whether its backward writes or adds to the gradients).
///
/// The networks see a minibatch in chunks of [`GEMM_DEPTH_BLOCK`] samples,
/// so that each chunk's activations stay in cache; the first chunk writes
/// the gradients and the others add to them, which sums them in the order
/// one pass over the whole minibatch would (see `nudge_policy::mlp`), bit
/// for bit.
fn chunks(b: usize) -> impl Iterator<Item = (usize, usize, GradMode)> {
    (0..b)
        .step_by(GEMM_DEPTH_BLOCK)
        .enumerate()
        .map(move |(i, start)| {
            let mode = if i == 0 {
                GradMode::Overwrite
            } else {
                GradMode::Accumulate
            };
            (start, GEMM_DEPTH_BLOCK.min(b - start), mode)
        })
}

/// What the policy half of a minibatch measured.
#[derive(Default)]
struct PolicyTerms {
    policy_loss: f64,
    approx_kl: f64,
    clipped: usize,
}

/// The policy half of a minibatch: the clipped surrogate's gradient with
/// respect to the mean network's parameters (written into `grads`) and to
/// log σ (written into `log_std_grads`, with the entropy bonus).
#[allow(clippy::too_many_arguments)]
fn policy_gradients(
    model: &ActorCritic,
    cfg: &PpoConfig,
    batch: Minibatch<'_>,
    grad_mean: &mut [f32],
    sigma: &mut [f32],
    ws: &mut MlpWorkspace,
    grads: &mut MlpGrads,
    log_std_grads: &mut [f32],
) -> PolicyTerms {
    let act_dim = model.act_dim();
    let obs_dim = model.obs_dim();
    let b = batch.size();
    let inv_b = 1.0 / b as f32;
    let eps = cfg.clip_epsilon;
    for (s, l) in sigma.iter_mut().zip(&model.log_std) {
        *s = l.exp();
    }
    log_std_grads.fill(0.0);
    let mut terms = PolicyTerms::default();
    for (start, n, mode) in chunks(b) {
        let obs = &batch.obs[start * obs_dim..(start + n) * obs_dim];
        let mean = model.policy.forward(obs, n, ws);
        for i in 0..n {
            let s = start + i;
            let mut log_prob = 0.0f32;
            for k in 0..act_dim {
                let z = (batch.actions[s * act_dim + k] - mean[i * act_dim + k]) / sigma[k];
                log_prob += -0.5 * z * z - model.log_std[k] - HALF_LN_TAU;
            }
            let log_ratio = log_prob - batch.old_log_probs[s];
            let ratio = log_ratio.exp();
            let adv = batch.advantages[s];
            let unclipped = ratio * adv;
            let clipped_term = ratio.clamp(1.0 - eps, 1.0 + eps) * adv;
            terms.policy_loss -= unclipped.min(clipped_term) as f64;
            terms.approx_kl -= log_ratio as f64;
            if (ratio - 1.0).abs() > eps {
                terms.clipped += 1;
            }
            // d(−min(rA, clip(r)A))/d log π: the unclipped branch carries
            // the gradient while the ratio has not left the trust region in
            // A's direction.
            let active = if adv >= 0.0 {
                ratio <= 1.0 + eps
            } else {
                ratio >= 1.0 - eps
            };
            let d_log_prob = if active { -adv * ratio * inv_b } else { 0.0 };
            for k in 0..act_dim {
                let z = (batch.actions[s * act_dim + k] - mean[i * act_dim + k]) / sigma[k];
                // ∂log π/∂μ = z/σ, ∂log π/∂log σ = z² − 1.
                grad_mean[i * act_dim + k] = d_log_prob * z / sigma[k];
                log_std_grads[k] += d_log_prob * (z * z - 1.0);
            }
        }
        model
            .policy
            .backward_with(&grad_mean[..n * act_dim], ws, grads, mode);
    }
    // ∂H/∂log σ = 1 for each component.
    for g in log_std_grads.iter_mut() {
        *g -= cfg.entropy_coef;
    }
    terms
}

/// The value half of a minibatch: the squared error's gradient with respect
/// to the value network's parameters (written into `grads`); returns the
/// summed squared error.
fn value_gradients(
    value: &Mlp,
    cfg: &PpoConfig,
    batch: Minibatch<'_>,
    grad_value: &mut [f32],
    ws: &mut MlpWorkspace,
    grads: &mut MlpGrads,
) -> f64 {
    let obs_dim = value.input_dim();
    let b = batch.size();
    let inv_b = 1.0 / b as f32;
    let mut squared_error = 0.0f64;
    for (start, n, mode) in chunks(b) {
        let obs = &batch.obs[start * obs_dim..(start + n) * obs_dim];
        let values = value.forward(obs, n, ws);
        for i in 0..n {
            let diff = values[i] - batch.returns[start + i];
            squared_error += (diff * diff) as f64;
            grad_value[i] = 2.0 * cfg.value_loss_coef * diff * inv_b;
        }
        value.backward_with(&grad_value[..n], ws, grads, mode);
    }
    squared_error
}

/// Loss terms and gradients of one minibatch, written into `grads`: the
/// policy half and the value half, on two threads when `pair` is given
/// (they read the same minibatch and write disjoint gradients).
#[allow(clippy::too_many_arguments)]
pub(crate) fn minibatch_gradients(
    model: &ActorCritic,
    cfg: &PpoConfig,
    batch: Minibatch<'_>,
    scratch: &mut MinibatchScratch,
    policy_ws: &mut MlpWorkspace,
    value_ws: &mut MlpWorkspace,
    grads: &mut Grads,
    pair: Option<&WorkerPair>,
) -> UpdateStats {
    let b = batch.size();
    scratch.size(b.min(GEMM_DEPTH_BLOCK), model.act_dim());
    let MinibatchScratch {
        grad_mean,
        grad_value,
        sigma,
    } = scratch;
    let Grads {
        policy,
        log_std,
        value,
    } = grads;
    let mut policy_half = || {
        policy_gradients(
            model, cfg, batch, grad_mean, sigma, policy_ws, policy, log_std,
        )
    };
    let mut squared_error = 0.0f64;
    let mut value_half =
        || squared_error = value_gradients(&model.value, cfg, batch, grad_value, value_ws, value);
    let terms = match pair {
        Some(pair) => pair.join(&mut policy_half, value_half),
        None => {
            let terms = policy_half();
            value_half();
            terms
        }
    };
    // Entropy of a diagonal Gaussian: Σ (log σ + ½ + ½ ln 2π).
    let entropy: f32 = model.log_std.iter().map(|s| s + 0.5 + HALF_LN_TAU).sum();
    UpdateStats {
        transitions: b,
        policy_loss: (terms.policy_loss / b as f64) as f32,
        value_loss: (squared_error / b as f64) as f32,
        entropy,
        approx_kl: (terms.approx_kl / b as f64) as f32,
        clip_fraction: terms.clipped as f32 / b as f32,
        ..UpdateStats::default()
    }
}

/// The full PPO loss of a minibatch, computed independently of the
/// gradient code (for gradient checks): policy + c_v · value − c_H · entropy.
pub fn minibatch_loss(model: &ActorCritic, cfg: &PpoConfig, batch: Minibatch<'_>) -> f64 {
    let b = batch.size();
    let act_dim = model.act_dim();
    let mut ws = MlpWorkspace::default();
    let mean = model.policy.forward(batch.obs, b, &mut ws).to_vec();
    let mut loss = 0.0f64;
    let eps = cfg.clip_epsilon;
    for i in 0..b {
        let logp = nudge_policy::gaussian_log_prob(
            &batch.actions[i * act_dim..(i + 1) * act_dim],
            &mean[i * act_dim..(i + 1) * act_dim],
            &model.log_std,
        );
        let ratio = (logp - batch.old_log_probs[i]).exp();
        let adv = batch.advantages[i];
        loss -= (ratio * adv).min(ratio.clamp(1.0 - eps, 1.0 + eps) * adv) as f64 / b as f64;
    }
    let values = model.value.forward(batch.obs, b, &mut ws).to_vec();
    for (v, r) in values.iter().zip(batch.returns) {
        let d = (v - r) as f64;
        loss += cfg.value_loss_coef as f64 * d * d / b as f64;
    }
    loss - cfg.entropy_coef as f64 * nudge_policy::gaussian_entropy(&model.log_std) as f64
}

/// The gradients [`crate::Ppo::update`] would apply for one minibatch (for tests).
pub fn minibatch_grads(model: &ActorCritic, cfg: &PpoConfig, batch: Minibatch<'_>) -> Grads {
    let mut grads = Grads::zeros(model);
    minibatch_gradients(
        model,
        cfg,
        batch,
        &mut MinibatchScratch::default(),
        &mut MlpWorkspace::default(),
        &mut MlpWorkspace::default(),
        &mut grads,
        None,
    );
    grads
}
