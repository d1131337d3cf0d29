//! PPO's gradients against finite differences of its loss, resumption, and
//! refusal of bad fragments.

use nudge_core::Fragment;
use nudge_learner::ppo::{Minibatch, minibatch_grads, minibatch_loss};
use nudge_learner::{Ppo, PpoConfig};
use nudge_policy::{ActorCritic, Architecture};

#[allow(clippy::type_complexity)]
fn setup(
    b: usize,
) -> (
    ActorCritic,
    Vec<f32>,
    Vec<f32>,
    Vec<f32>,
    Vec<f32>,
    Vec<f32>,
) {
    let mut model = ActorCritic::new(
        &Architecture {
            obs_dim: 4,
            act_dim: 2,
            policy_hidden: vec![6, 5],
            value_hidden: vec![7],
        },
        11,
    );
    // A policy last layer away from its tiny init, so the mean gradient matters.
    for w in model.policy.layers[2].weight.iter_mut() {
        *w *= 60.0;
    }
    model.log_std = vec![-0.4, 0.3];
    let f = |i: usize, s: f32| ((i as f32 + 1.0) * s).sin();
    let obs: Vec<f32> = (0..4 * b).map(|i| f(i, 0.77)).collect();
    let actions: Vec<f32> = (0..2 * b).map(|i| f(i, 1.31) * 1.5).collect();
    let advantages: Vec<f32> = (0..b).map(|i| f(i, 2.17)).collect();
    let returns: Vec<f32> = (0..b).map(|i| f(i, 0.53) * 2.0).collect();
    // Old log-probs near the current ones, so some ratios sit inside the
    // clip range and some outside.
    let mut ws = nudge_policy::MlpWorkspace::default();
    let mean = model.policy.forward(&obs, b, &mut ws).to_vec();
    let old: Vec<f32> = (0..b)
        .map(|i| {
            nudge_policy::gaussian_log_prob(
                &actions[i * 2..i * 2 + 2],
                &mean[i * 2..i * 2 + 2],
                &model.log_std,
            ) + 0.3 * f(i, 3.7)
        })
        .collect();
    (model, obs, actions, old, advantages, returns)
}

#[test]
fn ppo_loss_gradient_matches_finite_differences() {
    let b = 12;
    let (model, obs, actions, old, adv, ret) = setup(b);
    let cfg = PpoConfig {
        entropy_coef: 0.05,
        value_loss_coef: 0.7,
        ..PpoConfig::default()
    };
    let batch = Minibatch {
        obs: &obs,
        actions: &actions,
        old_log_probs: &old,
        advantages: &adv,
        returns: &ret,
    };
    let grads = minibatch_grads(&model, &cfg, batch);
    let names = model.param_names();
    let eps = 1e-3f32;
    let mut worst = (0.0f64, String::new());
    let mut checked = 0;
    for (t, name) in names.iter().enumerate() {
        let len = grads.tensor(t).len();
        for k in 0..len {
            let perturbed = |delta: f32| {
                let mut m = model.clone();
                let mut i = 0;
                m.for_each_param_mut(|p| {
                    if i == t {
                        p[k] += delta;
                    }
                    i += 1;
                });
                minibatch_loss(&m, &cfg, batch)
            };
            let numeric = (perturbed(eps) - perturbed(-eps)) / (2.0 * eps as f64);
            let analytic = grads.tensor(t)[k] as f64;
            // f32 forward passes leave ~1e-4 of noise in a finite difference, hence
            // the absolute floor.
            let err = (numeric - analytic).abs() / (1e-2 + numeric.abs().max(analytic.abs()));
            // Kinks of the clip make a few finite differences straddle a
            // branch; those are rare and show up as isolated large errors.
            if err > worst.0 {
                worst = (
                    err,
                    format!("{name}[{k}]: numeric {numeric:.6}, analytic {analytic:.6}"),
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 100);
    assert!(
        worst.0 < 2e-2,
        "worst relative error {:.4} at {}",
        worst.0,
        worst.1
    );
}

fn fragment(seed: usize, len: usize, truncated: bool) -> Fragment {
    let f = |i: usize, s: f32| ((i as f32 + seed as f32 * 13.0 + 1.0) * s).sin();
    Fragment {
        obs: (0..len * 4).map(|i| f(i, 0.41)).collect(),
        actions: (0..len * 2).map(|i| f(i, 0.93)).collect(),
        log_probs: (0..len).map(|i| -1.8 - 0.1 * f(i, 0.2)).collect(),
        rewards: (0..len).map(|i| f(i, 0.61) * 10.0).collect(),
        terminated: false,
        truncated,
        bootstrap_obs: (0..4).map(|i| f(i, 0.17)).collect(),
        behaviour_version: 0,
    }
}

fn small_config() -> PpoConfig {
    PpoConfig {
        update_interval: 64,
        minibatch_size: 32,
        epochs: 3,
        ..PpoConfig::default()
    }
}

#[test]
fn resumed_learner_continues_bit_identically() {
    let arch = Architecture {
        obs_dim: 4,
        act_dim: 2,
        policy_hidden: vec![8, 8],
        value_hidden: vec![8],
    };
    let batches: Vec<Vec<Fragment>> = (0..4)
        .map(|u| vec![fragment(u * 2, 40, true), fragment(u * 2 + 1, 24, false)])
        .collect();

    let mut straight_model = ActorCritic::new(&arch, 3);
    let mut straight = Ppo::new(small_config(), &straight_model, 9).unwrap();
    for batch in &batches {
        straight.update(&mut straight_model, batch).unwrap();
    }

    let mut model = ActorCritic::new(&arch, 3);
    let mut first = Ppo::new(small_config(), &model, 9).unwrap();
    for batch in &batches[..2] {
        first.update(&mut model, batch).unwrap();
    }
    // Through the checkpoint format, as a restarted learner would.
    let ckpt = nudge_policy::Checkpoint {
        meta: nudge_policy::CheckpointMeta::default(),
        model: model.clone(),
        optimizer: Some(first.optimizer_state().clone()),
    };
    let bytes = ckpt.to_bytes().unwrap();
    let back = nudge_policy::Checkpoint::from_bytes(&bytes, "mem").unwrap();
    let mut resumed_model = back.model;
    let mut resumed = Ppo::resume(
        small_config(),
        &resumed_model,
        9,
        first.updates,
        back.optimizer.unwrap(),
    )
    .unwrap();
    for batch in &batches[2..] {
        resumed.update(&mut resumed_model, batch).unwrap();
    }
    assert_eq!(resumed_model, straight_model);
}

#[test]
fn bad_fragments_are_refused_and_change_nothing() {
    let arch = Architecture {
        obs_dim: 4,
        act_dim: 2,
        policy_hidden: vec![8],
        value_hidden: vec![8],
    };
    let mut model = ActorCritic::new(&arch, 1);
    let before = model.clone();
    let mut ppo = Ppo::new(small_config(), &model, 0).unwrap();
    let mut nan = fragment(0, 40, false);
    nan.rewards[7] = f32::NAN;
    let mut short = fragment(1, 40, false);
    short.obs.pop();
    let mut both = fragment(2, 40, true);
    both.terminated = true;
    for (bad, words) in [
        (nan, "reward value 7"),
        (short, "observation values"),
        (both, "both"),
    ] {
        let e = ppo
            .update(&mut model, &[fragment(5, 30, false), bad])
            .unwrap_err()
            .to_string();
        assert!(e.contains("fragment 1") && e.contains(words), "{e}");
    }
    assert_eq!(model, before);
    assert_eq!(ppo.updates, 0);
}

#[test]
fn config_reads_toml_with_defaults_and_refuses_unknown_keys() {
    let cfg: PpoConfig = toml::from_str("learning_rate = 1e-3\nepochs = 4").unwrap();
    assert_eq!(cfg.epochs, 4);
    assert_eq!(cfg.gamma, 0.995);
    assert!(toml::from_str::<PpoConfig>("learning_rat = 1").is_err());
    let bad = PpoConfig {
        minibatch_size: 4096,
        ..PpoConfig::default()
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("minibatch_size")
    );
}
