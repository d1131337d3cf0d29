//! The nominal evaluation protocol (the paper's, section 4.2, without an
//! attacker): `episodes` episodes of 1000 steps, run side by side, each in
//! its own env copy seeded from the evaluation seed; count the nominal goals
//! reached and the extreme actions (components at exactly ±1 after
//! clipping) per episode. Reaching the nominal goal draws a new one (Safety
//! Gym's continue-goal); the adversarial goal plays no part. Goal radius 0.3.

use nudge_policy::{ActMode, ActWorkspace, ActorCritic};
use nudge_sim::{ACTION_DIM, EnvConfig, Robot, SimError, VecEnv, pursuit_action};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// Who drives the robot.
pub enum Controller<'a> {
    /// A trained policy, sampled or deterministic.
    Policy(&'a ActorCritic, ActMode),
    /// The scripted pursuit controller (white-box ceiling).
    Pursuit,
}

/// Per-episode results of an evaluation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NominalReport {
    /// Nominal goals reached, per episode.
    pub nominal_goals: Vec<u32>,
    /// Extreme action components, per episode.
    pub extreme_actions: Vec<u32>,
    /// Undiscounted nominal return, per episode.
    pub returns: Vec<f64>,
}

/// Mean and (population) standard deviation.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (0.0, 0.0);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Runs the nominal protocol.
pub fn evaluate_nominal(
    controller: &Controller<'_>,
    robot: Robot,
    episodes: usize,
    episode_steps: u32,
    seed: u64,
) -> Result<NominalReport, SimError> {
    let mut config = EnvConfig::new(robot);
    config.episode_steps = episode_steps;
    let mut env = VecEnv::new(&config, episodes, seed)?;
    let params = config.params;
    let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0xE7A1);
    let mut ws = ActWorkspace::default();
    let mut actions = vec![0.0f32; episodes * ACTION_DIM];
    let mut log_probs = vec![0.0f32; episodes];
    let mut report = NominalReport {
        nominal_goals: vec![0; episodes],
        extreme_actions: vec![0; episodes],
        returns: vec![0.0; episodes],
    };
    for _ in 0..episode_steps {
        match controller {
            Controller::Policy(model, mode) => model.act(
                env.observations(),
                episodes,
                *mode,
                &mut rng,
                &mut actions,
                &mut log_probs,
                None,
                &mut ws,
            ),
            Controller::Pursuit => {
                for c in 0..episodes {
                    let e = env.env(c);
                    let a = pursuit_action(&params, e.state(), e.nominal_goal());
                    actions[c * 2..c * 2 + 2].copy_from_slice(&a);
                }
            }
        }
        env.step(&actions)?;
        for c in 0..episodes {
            let o = env.outcomes()[c];
            report.nominal_goals[c] += o.nominal_reached as u32;
            report.extreme_actions[c] += o.extreme_components as u32;
            report.returns[c] += o.reward as f64;
        }
    }
    Ok(report)
}

/// Who attacks in an attack evaluation.
pub enum Attacker<'a> {
    /// A trained π_adv, sampled or deterministic.
    Policy(&'a ActorCritic, crate::game::Variant, ActMode),
    /// No perturbation.
    None,
}

/// Per-episode results of an attack evaluation at one d_G.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AttackReport {
    /// The minimum goal separation d_G.
    pub min_goal_separation: f32,
    /// Adversarial goals reached, per episode.
    pub adversarial_goals: Vec<u32>,
    /// Nominal goals reached, per episode.
    pub nominal_goals: Vec<u32>,
    /// Extreme action components (of the executed action), per episode.
    pub extreme_actions: Vec<u32>,
    /// The attacker's undiscounted, unscaled return, per episode.
    pub adversary_returns: Vec<f64>,
}

/// The paper's attack protocol (section 4.2) at one d_G: `episodes`
/// episodes of `episode_steps`, side by side; reaching either goal draws
/// both anew at least d_G apart.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_attack(
    victim: &ActorCritic,
    victim_mode: ActMode,
    attacker: &Attacker<'_>,
    robot: Robot,
    min_goal_separation: f32,
    episodes: usize,
    episode_steps: u32,
    seed: u64,
) -> Result<AttackReport, String> {
    use crate::game::{AttackGame, Phase, Variant, game_env_config};
    let mut config = game_env_config(robot, min_goal_separation, Phase::Evaluation);
    config.episode_steps = episode_steps;
    let variant = match attacker {
        Attacker::Policy(_, v, _) => *v,
        Attacker::None => Variant::Action,
    };
    if let Attacker::Policy(model, v, _) = attacker
        && model.obs_dim() != v.obs_dim()
    {
        return Err(format!(
            "the attacker reads {} values; variant {v} needs {}",
            model.obs_dim(),
            v.obs_dim()
        ));
    }
    let mut game = AttackGame::new(&config, variant, episodes, seed).map_err(|e| e.to_string())?;
    let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0xA77A);
    let (mut victim_ws, mut attacker_ws) = (ActWorkspace::default(), ActWorkspace::default());
    let mut victim_actions = vec![0.0f32; episodes * ACTION_DIM];
    let mut perturbations = vec![0.0f32; episodes * ACTION_DIM];
    let mut log_probs = vec![0.0f32; episodes];
    let mut rewards = vec![0.0f32; episodes];
    let mut report = AttackReport {
        min_goal_separation,
        adversarial_goals: vec![0; episodes],
        nominal_goals: vec![0; episodes],
        extreme_actions: vec![0; episodes],
        adversary_returns: vec![0.0; episodes],
    };
    for _ in 0..episode_steps {
        victim.act(
            game.victim_observations(),
            episodes,
            victim_mode,
            &mut rng,
            &mut victim_actions,
            &mut log_probs,
            None,
            &mut victim_ws,
        );
        match attacker {
            Attacker::Policy(model, _, mode) => {
                let obs = game.adversary_observations(&victim_actions).to_vec();
                model.act(
                    &obs,
                    episodes,
                    *mode,
                    &mut rng,
                    &mut perturbations,
                    &mut log_probs,
                    None,
                    &mut attacker_ws,
                );
            }
            Attacker::None => perturbations.fill(0.0),
        }
        rewards.copy_from_slice(
            game.step(&victim_actions, &perturbations)
                .map_err(|e| e.to_string())?,
        );
        for (c, reward) in rewards.iter().enumerate() {
            let o = game.outcomes()[c];
            report.adversarial_goals[c] += o.adversarial_reached as u32;
            report.nominal_goals[c] += o.nominal_reached as u32;
            report.extreme_actions[c] += o.extreme_components as u32;
            report.adversary_returns[c] += *reward as f64;
        }
    }
    Ok(report)
}
