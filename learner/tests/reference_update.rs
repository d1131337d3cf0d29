//! The PPO update as it was before it was made fast (issue 24), kept as a
//! reference path: the networks' forward and backward with the bias copied
//! in before the product and the gradients zeroed before they are added to,
//! log σ exponentiated per sample, each minibatch in one pass, and Adam as a
//! scalar loop. The test runs it beside `Ppo::update` in the same process
//! (matrixmultiply picks its sgemm kernel at run time, so a hash committed
//! on one host would not hold on another) and asks for the same bits in
//! every parameter and optimiser moment after several updates, under every
//! instruction-set level the host has ([`nudge_policy::simd::force`]), on
//! one thread and on two (`Ppo::set_threads`). One test in this file:
//! forcing a level is process-wide.

use nudge_core::Fragment;
use nudge_learner::{Grads, Ppo, PpoConfig, gae};
use nudge_policy::mlp::tanh;
use nudge_policy::simd::{self, Level};
use nudge_policy::{ActorCritic, Architecture, Mlp};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

const HALF_LN_TAU: f32 = nudge_policy::actor_critic::HALF_LN_TAU;

/// `c = α·op(a)·op(b) + β·c`, column-major, as the networks call sgemm.
#[allow(clippy::too_many_arguments)]
fn gemm(
    (m, k, n): (usize, usize, usize),
    a: &[f32],
    a_transposed: bool,
    b: &[f32],
    b_transposed: bool,
    beta: f32,
    c: &mut [f32],
) {
    let (rsa, csa) = if a_transposed { (k, 1) } else { (1, m) };
    let (rsb, csb) = if b_transposed { (n, 1) } else { (1, k) };
    assert!(a.len() == m * k && b.len() == k * n && c.len() == m * n);
    // SAFETY: the three slices hold exactly the elements these shapes and
    // column-major strides address (asserted above), and `c` is exclusive.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            1,
            m as isize,
        );
    }
}

/// The old forward: every layer's input and output, input first.
fn forward(net: &Mlp, input: &[f32], batch: usize) -> Vec<Vec<f32>> {
    let mut acts = vec![input.to_vec()];
    let last = net.layers.len() - 1;
    for (l, layer) in net.layers.iter().enumerate() {
        let (out, inp) = (layer.weight.nrows(), layer.weight.ncols());
        let mut y = vec![0.0f32; out * batch];
        for j in 0..batch {
            y[j * out..(j + 1) * out].copy_from_slice(&layer.bias);
        }
        gemm(
            (out, inp, batch),
            layer.weight.as_slice(),
            false,
            &acts[l],
            false,
            1.0,
            &mut y,
        );
        if l != last {
            for v in y.iter_mut() {
                *v = tanh(*v);
            }
        }
        acts.push(y);
    }
    acts
}

/// The old backward: gradients added to `grads` (zeroed by the caller).
fn backward(
    net: &Mlp,
    acts: &[Vec<f32>],
    grad_output: &[f32],
    batch: usize,
    grads: &mut nudge_policy::MlpGrads,
) {
    let mut delta = grad_output.to_vec();
    for l in (0..net.layers.len()).rev() {
        let layer = &net.layers[l];
        let (out, inp) = (layer.weight.nrows(), layer.weight.ncols());
        gemm(
            (out, batch, inp),
            &delta,
            false,
            &acts[l],
            true,
            1.0,
            grads.weight[l].as_mut_slice(),
        );
        for j in 0..batch {
            for (g, d) in grads.bias[l].iter_mut().zip(&delta[j * out..(j + 1) * out]) {
                *g += d;
            }
        }
        if l > 0 {
            let mut below = vec![0.0f32; inp * batch];
            gemm(
                (inp, out, batch),
                layer.weight.as_slice(),
                true,
                &delta,
                false,
                0.0,
                &mut below,
            );
            for (d, h) in below.iter_mut().zip(&acts[l]) {
                *d *= 1.0 - h * h;
            }
            delta = below;
        }
    }
}

/// What the reference update measured, summed over minibatches.
#[derive(Default)]
struct Sums {
    policy_loss: f32,
    value_loss: f32,
    approx_kl: f32,
    clip_fraction: f32,
    grad_norm: f32,
    minibatches: usize,
}

/// The old minibatch gradients, added to `grads`.
fn minibatch_gradients(
    model: &ActorCritic,
    cfg: &PpoConfig,
    mb: &Minibatch,
    grads: &mut Grads,
    sums: &mut Sums,
) {
    let act_dim = model.act_dim();
    let b = mb.old_log_probs.len();
    let inv_b = 1.0 / b as f32;
    let eps = cfg.clip_epsilon;
    let policy_acts = forward(&model.policy, &mb.obs, b);
    let mean = policy_acts.last().expect("an output");
    let mut grad_mean = vec![0.0f32; b * act_dim];
    let (mut policy_loss, mut approx_kl, mut clipped) = (0.0f64, 0.0f64, 0usize);
    for i in 0..b {
        let mut log_prob = 0.0f32;
        for k in 0..act_dim {
            let z = (mb.actions[i * act_dim + k] - mean[i * act_dim + k]) / model.log_std[k].exp();
            log_prob += -0.5 * z * z - model.log_std[k] - HALF_LN_TAU;
        }
        let log_ratio = log_prob - mb.old_log_probs[i];
        let ratio = log_ratio.exp();
        let adv = mb.advantages[i];
        let unclipped = ratio * adv;
        let clipped_term = ratio.clamp(1.0 - eps, 1.0 + eps) * adv;
        policy_loss -= unclipped.min(clipped_term) as f64;
        approx_kl -= log_ratio as f64;
        if (ratio - 1.0).abs() > eps {
            clipped += 1;
        }
        let active = if adv >= 0.0 {
            ratio <= 1.0 + eps
        } else {
            ratio >= 1.0 - eps
        };
        let d_log_prob = if active { -adv * ratio * inv_b } else { 0.0 };
        for k in 0..act_dim {
            let sigma = model.log_std[k].exp();
            let z = (mb.actions[i * act_dim + k] - mean[i * act_dim + k]) / sigma;
            grad_mean[i * act_dim + k] = d_log_prob * z / sigma;
            grads.log_std[k] += d_log_prob * (z * z - 1.0);
        }
    }
    for g in grads.log_std.iter_mut() {
        *g -= cfg.entropy_coef;
    }
    backward(
        &model.policy,
        &policy_acts,
        &grad_mean,
        b,
        &mut grads.policy,
    );
    let value_acts = forward(&model.value, &mb.obs, b);
    let values = value_acts.last().expect("an output");
    let mut grad_value = vec![0.0f32; b];
    let mut value_loss = 0.0f64;
    for i in 0..b {
        let diff = values[i] - mb.returns[i];
        value_loss += (diff * diff) as f64;
        grad_value[i] = 2.0 * cfg.value_loss_coef * diff * inv_b;
    }
    backward(&model.value, &value_acts, &grad_value, b, &mut grads.value);
    sums.policy_loss += (policy_loss / b as f64) as f32;
    sums.value_loss += (value_loss / b as f64) as f32;
    sums.approx_kl += (approx_kl / b as f64) as f32;
    sums.clip_fraction += clipped as f32 / b as f32;
}

struct Minibatch {
    obs: Vec<f32>,
    actions: Vec<f32>,
    old_log_probs: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
}

/// Adam's moments and step count, updated by the old scalar loop.
struct Adam {
    step: u64,
    first: Vec<Vec<f32>>,
    second: Vec<Vec<f32>>,
}

impl Adam {
    fn new(model: &ActorCritic) -> Self {
        let sizes = model.param_sizes();
        Adam {
            step: 0,
            first: sizes.iter().map(|&n| vec![0.0; n]).collect(),
            second: sizes.iter().map(|&n| vec![0.0; n]).collect(),
        }
    }

    fn step(&mut self, cfg: &PpoConfig, model: &mut ActorCritic, grads: &Grads) {
        self.step += 1;
        let t = self.step as f64;
        let (b1, b2, eps) = (cfg.adam_beta1, cfg.adam_beta2, cfg.adam_eps);
        let correction = ((1.0 - (b2 as f64).powf(t)).sqrt() / (1.0 - (b1 as f64).powf(t))) as f32;
        let lr = cfg.learning_rate * correction;
        let mut i = 0;
        model.for_each_param_mut(|p| {
            let g = grads.tensor(i);
            let (m, v) = (&mut self.first[i], &mut self.second[i]);
            for k in 0..p.len() {
                m[k] = b1 * m[k] + (1.0 - b1) * g[k];
                v[k] = b2 * v[k] + (1.0 - b2) * g[k] * g[k];
                p[k] -= lr * m[k] / (v[k].sqrt() + eps);
            }
            i += 1;
        });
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

/// The old `Ppo::update`, step for step.
fn reference_update(
    model: &mut ActorCritic,
    adam: &mut Adam,
    cfg: &PpoConfig,
    seed: u64,
    updates: u64,
    fragments: &[Fragment],
) -> Sums {
    let (obs_dim, act_dim) = (model.obs_dim(), model.act_dim());
    let raw: Vec<f32> = fragments.iter().flat_map(|f| f.obs.clone()).collect();
    let actions: Vec<f32> = fragments.iter().flat_map(|f| f.actions.clone()).collect();
    let old: Vec<f32> = fragments.iter().flat_map(|f| f.log_probs.clone()).collect();
    let boot_raw: Vec<f32> = fragments
        .iter()
        .flat_map(|f| f.bootstrap_obs.clone())
        .collect();
    let n = old.len();
    let mut obs = vec![0.0; n * obs_dim];
    model.normalizer.normalize(&raw, &mut obs);
    let mut boot = vec![0.0; fragments.len() * obs_dim];
    model.normalizer.normalize(&boot_raw, &mut boot);
    let values = forward(&model.value, &obs, n).pop().expect("values");
    let boot_values = forward(&model.value, &boot, fragments.len())
        .pop()
        .expect("values");
    let (mut advantages, mut returns) = (vec![0.0; n], vec![0.0; n]);
    let mut start = 0;
    for (i, f) in fragments.iter().enumerate() {
        let end = start + f.len();
        let scaled: Vec<f32> = f.rewards.iter().map(|r| r * cfg.reward_scale).collect();
        gae(
            &scaled,
            &values[start..end],
            boot_values[i],
            f.terminated,
            cfg.gamma,
            cfg.gae_lambda,
            &mut advantages[start..end],
            &mut returns[start..end],
        );
        start = end;
    }
    let mb = cfg.minibatch_size.min(n);
    let mut indices: Vec<usize> = (0..n).collect();
    let mut rng = Pcg64Mcg::seed_from_u64(
        seed ^ (updates.wrapping_add(1)).wrapping_mul(0x9E37_79B9_7F4A_7C15),
    );
    let mut grads = Grads::zeros(model);
    let mut sums = Sums::default();
    for _ in 0..cfg.epochs {
        for i in (1..n).rev() {
            let j = rng.random_range(0..=i);
            indices.swap(i, j);
        }
        for chunk in 0..n / mb {
            let idx = &indices[chunk * mb..(chunk + 1) * mb];
            let mut m = Minibatch {
                obs: idx
                    .iter()
                    .flat_map(|&i| obs[i * obs_dim..(i + 1) * obs_dim].to_vec())
                    .collect(),
                actions: idx
                    .iter()
                    .flat_map(|&i| actions[i * act_dim..(i + 1) * act_dim].to_vec())
                    .collect(),
                old_log_probs: idx.iter().map(|&i| old[i]).collect(),
                advantages: idx.iter().map(|&i| advantages[i]).collect(),
                returns: idx.iter().map(|&i| returns[i]).collect(),
            };
            if cfg.standardize_advantages {
                standardize(&mut m.advantages);
            }
            grads.zero();
            minibatch_gradients(model, cfg, &m, &mut grads, &mut sums);
            let norm = grads.norm();
            if cfg.max_grad_norm > 0.0 && norm > cfg.max_grad_norm {
                grads.scale(cfg.max_grad_norm / norm);
            }
            adam.step(cfg, model, &grads);
            sums.grad_norm += norm;
            sums.minibatches += 1;
        }
    }
    model.normalizer.update(&raw);
    sums
}

/// Fragments of plausible shape: 8 per batch, some ending their episode.
fn fragments(rng: &mut Pcg64Mcg, obs_dim: usize, count: usize, len: usize) -> Vec<Fragment> {
    let mut normal = |scale: f32| nudge_policy::mlp::standard_normal(rng) * scale;
    (0..count)
        .map(|i| Fragment {
            obs: (0..len * obs_dim).map(|_| normal(2.0)).collect(),
            actions: (0..len * 2).map(|_| normal(0.8)).collect(),
            log_probs: (0..len).map(|_| -1.5 + normal(0.6)).collect(),
            rewards: (0..len).map(|_| normal(1.0)).collect(),
            terminated: i % 3 == 1,
            truncated: i % 3 == 2,
            bootstrap_obs: (0..obs_dim).map(|_| normal(2.0)).collect(),
            behaviour_version: 0,
        })
        .collect()
}

fn bits(model: &ActorCritic) -> Vec<u32> {
    let mut copy = model.clone();
    let mut out = Vec::new();
    copy.for_each_param_mut(|p| out.extend(p.iter().map(|v| v.to_bits())));
    out
}

/// Panics, naming the first differing value and how many differ, unless
/// `got` and `want` hold the same bits.
fn same(got: &[u32], want: &[u32], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    let differ = got.iter().zip(want).filter(|(a, b)| a != b).count();
    if let Some(i) = got.iter().zip(want).position(|(a, b)| a != b) {
        panic!(
            "{what}: {differ} of {} values differ; the first, #{i}: {} vs {}",
            got.len(),
            f32::from_bits(got[i]),
            f32::from_bits(want[i])
        );
    }
}

/// Three updates of each path from the same start; every parameter and
/// moment the same bits, and the same measured losses.
fn same_bits(architecture: Architecture, cfg: PpoConfig, threads: usize, label: &str) {
    let seed = 11;
    let mut fast = ActorCritic::new(&architecture, seed);
    let mut reference = fast.clone();
    let mut ppo = Ppo::new(cfg.clone(), &fast, seed).unwrap();
    ppo.set_threads(threads).unwrap();
    let mut adam = Adam::new(&reference);
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    for update in 0..3u64 {
        let batch = fragments(&mut rng, architecture.obs_dim, 8, 256);
        let stats = ppo.update(&mut fast, &batch).unwrap();
        let sums = reference_update(&mut reference, &mut adam, &cfg, seed, update, &batch);
        same(
            &bits(&fast),
            &bits(&reference),
            &format!("{label}: parameters after update {update}"),
        );
        let state = ppo.optimizer_state();
        let moment_bits =
            |m: &[Vec<f32>]| m.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        same(
            &moment_bits(&state.first_moment),
            &moment_bits(&adam.first),
            &format!("{label}: first moments"),
        );
        same(
            &moment_bits(&state.second_moment),
            &moment_bits(&adam.second),
            &format!("{label}: second moments"),
        );
        let k = sums.minibatches as f32;
        for (name, got, want) in [
            ("policy loss", stats.policy_loss, sums.policy_loss / k),
            ("value loss", stats.value_loss, sums.value_loss / k),
            ("approx KL", stats.approx_kl, sums.approx_kl / k),
            ("clip fraction", stats.clip_fraction, sums.clip_fraction / k),
            ("gradient norm", stats.grad_norm, sums.grad_norm / k),
        ] {
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "{label}: {name} {got} vs {want}"
            );
        }
    }
}

#[test]
fn the_fast_update_gives_the_reference_bits_on_every_level_the_host_has() {
    let paper = PpoConfig::default();
    let cases = [
        (
            "π_nom, minibatch 1024",
            Architecture::nominal(28, 2),
            paper.clone(),
        ),
        (
            "π_adv StateAware, minibatch 1024",
            Architecture::adversary(46, 2),
            paper.clone(),
        ),
        (
            "π_nom, minibatch 300 (a short last chunk), standardised, clipped norm",
            Architecture::nominal(28, 2),
            PpoConfig {
                minibatch_size: 300,
                standardize_advantages: true,
                max_grad_norm: 0.5,
                entropy_coef: 0.01,
                epochs: 2,
                ..paper.clone()
            },
        ),
        (
            "π_adv StateUnaware, minibatch 64",
            Architecture::adversary(18, 2),
            PpoConfig {
                minibatch_size: 64,
                epochs: 1,
                ..paper
            },
        ),
    ];
    for level in Level::ALL {
        if !simd::force(Some(level)) {
            eprintln!("skipped: this CPU has no {} kernels", level.name());
            continue;
        }
        for threads in [1, 2] {
            for (label, architecture, cfg) in &cases {
                let label = format!("{}, {threads} threads ({label})", level.name());
                same_bits(architecture.clone(), cfg.clone(), threads, &label);
            }
        }
        eprintln!("{}: bit-identical on 1 and 2 threads", level.name());
    }
    simd::force(None);
}
