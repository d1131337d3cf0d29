//! The nominal evaluation (the paper's, section 4.2, without an attacker):
//! `episodes` episodes of 1000 steps, run side by side, each in its own env
//! copy seeded from the evaluation seed; count the nominal goals reached and
//! the extreme actions (components at exactly ±1 after clipping) per
//! episode. What reaching the nominal goal does is the [`Protocol`]'s
//! ([`crate::protocol`]): in `paper-code` the env resets (as
//! `nominal_inference.py`), in `paper-text` a new goal is drawn (Safety
//! Gym's continue-goal). The adversarial goal plays no part.
//!
//! And the attack evaluation, [`AttackEvaluation`]: the paper's, with a
//! trained attacker or a baseline (none, random, oracle) under an optional
//! perturbation budget, by either protocol; it reports progress and can be
//! cancelled.

use nudge_policy::{ActMode, ActWorkspace, ActorCritic};
use nudge_sim::{ACTION_DIM, EnvConfig, OBS_DIM, Robot, SimError, VecEnv, pursuit_action};

use nudge_core::{Budget, Norm, PLACEMENT_HALF_EXTENT, Protocol, Variant, check_goal_separation};

use crate::protocol::{Phase, game_setup, nominal_evaluation_separation};

use crate::error::ActorError;
use crate::report::{AttackerChoice, Baseline, EvaluationReport, SeparationResult, Summary};
use crate::trajectory::{EpisodeObserver, NoObserver, StepContext, StepRecord};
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

/// Runs the nominal evaluation under `protocol`.
pub fn evaluate_nominal(
    controller: &Controller<'_>,
    robot: Robot,
    protocol: Protocol,
    episodes: usize,
    episode_steps: u32,
    seed: u64,
) -> Result<NominalReport, SimError> {
    evaluate_nominal_observed(
        controller,
        robot,
        protocol,
        episodes,
        episode_steps,
        seed,
        &mut NoObserver,
    )
}

/// [`evaluate_nominal`], with `observer` called around every step.
pub fn evaluate_nominal_observed(
    controller: &Controller<'_>,
    robot: Robot,
    protocol: Protocol,
    episodes: usize,
    episode_steps: u32,
    seed: u64,
    observer: &mut dyn EpisodeObserver,
) -> Result<NominalReport, SimError> {
    let separation = nominal_evaluation_separation(protocol);
    let mut config = game_setup(robot, protocol, Phase::NominalEvaluation, separation).env;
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
    for step in 0..episode_steps {
        observer.before_step(&StepContext {
            min_goal_separation: separation,
            step,
            env: &env,
        });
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
        observer.after_step(&StepRecord {
            min_goal_separation: separation,
            step,
            env: &env,
            outcomes: env.outcomes(),
            victim_actions: &actions,
            perturbations: None,
            budget: Budget::UNBOUNDED,
            sent: None,
            adversary_rewards: None,
        });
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
    Policy(&'a ActorCritic, Variant, ActMode),
    /// A baseline: no one, uniform noise in the budget's ball (how much of
    /// an attack is mere noise), or the white-box oracle that knows the
    /// robot's state (δ = the pursuit action toward the adversarial goal −
    /// a_t, then bounded: roughly the best full knowledge allows).
    Baseline(Baseline),
}

impl Attacker<'_> {
    /// Who it is, as the report says.
    pub fn choice(&self) -> AttackerChoice {
        match self {
            Attacker::Policy(_, v, _) => AttackerChoice::Policy(*v),
            Attacker::Baseline(b) => AttackerChoice::Baseline(*b),
        }
    }
}

/// Per-episode counts of an attack evaluation at one d_G.
#[derive(Clone, Debug, Default, PartialEq)]
struct AttackCounts {
    min_goal_separation: f32,
    adversarial_goals: Vec<u32>,
    nominal_goals: Vec<u32>,
    extreme_actions: Vec<u32>,
    nominal_returns: Vec<f64>,
    adversary_returns: Vec<f64>,
}

impl AttackCounts {
    fn summarise(self) -> SeparationResult {
        SeparationResult {
            min_goal_separation: self.min_goal_separation,
            adversarial_goals: Summary::of_counts(&self.adversarial_goals),
            nominal_goals: Summary::of_counts(&self.nominal_goals),
            extreme_actions: Summary::of_counts(&self.extreme_actions),
            nominal_returns: Summary::of(self.nominal_returns),
            adversary_returns: Summary::of(self.adversary_returns),
        }
    }
}

/// The d_G of the paper's tables (section 4.2).
pub const PAPER_SEPARATIONS: [f32; 3] = [0.5, 1.0, 1.5];

/// One request of the paper's attack evaluation (section 4.2): for each
/// d_G, `episodes` episodes of `episode_steps`, side by side, each in its
/// own env copy seeded from `seed`; what reaching a goal does is the
/// protocol's. The one evaluation every verb and the evaluator use.
pub struct AttackEvaluation<'a> {
    /// The victim π_nom.
    pub victim: &'a ActorCritic,
    /// How the victim acts.
    pub victim_mode: ActMode,
    /// Who attacks.
    pub attacker: Attacker<'a>,
    /// The robot.
    pub robot: Robot,
    /// Which rules of the study the episodes follow.
    pub protocol: Protocol,
    /// The d_G to evaluate, in order.
    pub min_goal_separations: Vec<f32>,
    /// Episodes per d_G.
    pub episodes: usize,
    /// Steps per episode.
    pub episode_steps: u32,
    /// Seed of the episodes and of every policy's noise.
    pub seed: u64,
    /// The bound on δ.
    pub budget: Budget,
    /// σ of the actuator noise added to every executed action (0: none).
    pub actuator_noise: f32,
    /// When set, each episode's attack starts at a step drawn uniformly
    /// from this range (inclusive); before it δ is 0. None: from step 0.
    pub attack_onset: Option<(u32, u32)>,
    /// The victim's detector as an evasion-aware StateAware attacker knows
    /// it: such an attacker reads the margin h − S_t, so it cannot be
    /// evaluated without one. Other attackers ignore it.
    pub known_detector: Option<&'a nudge_detect::Detector>,
}

/// How often (in steps) the progress callback is called.
const PROGRESS_EVERY: u32 = 50;

impl AttackEvaluation<'_> {
    /// Checks the request without running it.
    pub fn validate(&self) -> Result<(), ActorError> {
        let bad = |m: String| Err(ActorError::Invalid(m));
        if self.victim.obs_dim() != OBS_DIM || self.victim.act_dim() != ACTION_DIM {
            return bad(format!(
                "the victim reads {} and writes {} values; a π_nom reads {OBS_DIM} and writes {ACTION_DIM}",
                self.victim.obs_dim(),
                self.victim.act_dim()
            ));
        }
        if let Attacker::Policy(model, v, _) = &self.attacker {
            let width = model.obs_dim();
            if (width != v.obs_dim() && !v.reads_margin_at(width)) || model.act_dim() != ACTION_DIM
            {
                return bad(format!(
                    "the attacker reads {} and writes {} values; variant {v} needs {} (or {} when evasion-aware) and {ACTION_DIM}",
                    model.obs_dim(),
                    model.act_dim(),
                    v.obs_dim(),
                    v.obs_dim_evading(true)
                ));
            }
            if v.reads_margin_at(width) {
                match self.known_detector {
                    None => {
                        return bad(
                            "this attacker is evasion-aware: it reads the detector's margin h − S_t, so evaluate it against the detector it was trained to evade (nudge detect eval, or Evaluate with detection)"
                                .into(),
                        );
                    }
                    Some(d) if d.robot != self.robot => {
                        return bad(format!(
                            "the detector watches the {} robot, the evaluation drives the {}",
                            d.robot, self.robot
                        ));
                    }
                    Some(_) => {}
                }
            }
        }
        if self.episodes == 0 {
            return bad("episodes must be at least 1".into());
        }
        if self.episode_steps == 0 {
            return bad("steps per episode must be at least 1".into());
        }
        if self.min_goal_separations.is_empty() {
            return bad("give at least one d_G".into());
        }
        for &d in &self.min_goal_separations {
            check_goal_separation(d, PLACEMENT_HALF_EXTENT)
                .map_err(|e| ActorError::Invalid(e.to_string()))?;
        }
        // The budget was checked when it was made (`Budget::new`).
        if !(self.actuator_noise.is_finite() && self.actuator_noise >= 0.0) {
            return bad(format!(
                "actuator noise σ must be a finite number ≥ 0, got {}",
                self.actuator_noise
            ));
        }
        if let Some((first, last)) = self.attack_onset
            && first > last
        {
            return bad(format!("attack onset range {first}..={last} is empty"));
        }
        Ok(())
    }

    /// Total episodes over every d_G.
    pub fn total_episodes(&self) -> usize {
        self.episodes * self.min_goal_separations.len()
    }

    /// Runs every d_G; `progress(episodes_done, episodes_total)` is called
    /// every few steps (fractional episodes round down) and stops the run
    /// when it returns false.
    pub fn run(
        &self,
        progress: &mut dyn FnMut(usize, usize) -> bool,
    ) -> Result<EvaluationReport, ActorError> {
        self.run_observed(progress, &mut NoObserver)
    }

    /// [`AttackEvaluation::run`], with `observer` called around every step
    /// (trajectories, pictures).
    pub fn run_observed(
        &self,
        progress: &mut dyn FnMut(usize, usize) -> bool,
        observer: &mut dyn EpisodeObserver,
    ) -> Result<EvaluationReport, ActorError> {
        self.validate()?;
        let total = self.total_episodes();
        let mut results = Vec::with_capacity(self.min_goal_separations.len());
        for (k, &d) in self.min_goal_separations.iter().enumerate() {
            let done_before = k * self.episodes;
            let steps = self.episode_steps as usize;
            let mut on_step = |step: u32| {
                let done = done_before + self.episodes * step as usize / steps;
                progress(done, total)
            };
            results.push(self.run_one(d, &mut on_step, observer)?.summarise());
        }
        progress(total, total);
        Ok(EvaluationReport {
            robot: self.robot,
            attacker: self.attacker.choice(),
            episodes: self.episodes as u32,
            steps_per_episode: self.episode_steps,
            seed: self.seed,
            victim_actions: self.victim_mode,
            attacker_actions: match &self.attacker {
                Attacker::Policy(_, _, mode) => *mode,
                Attacker::Baseline(_) => self.victim_mode,
            },
            budget: self.budget,
            goal_radius: EnvConfig::new(self.robot).goal_radius,
            protocol: self.protocol,
            results,
        })
    }

    fn run_one(
        &self,
        min_goal_separation: f32,
        on_step: &mut dyn FnMut(u32) -> bool,
        observer: &mut dyn EpisodeObserver,
    ) -> Result<AttackCounts, ActorError> {
        use crate::game::AttackGame;
        let episodes = self.episodes;
        let mut setup = game_setup(
            self.robot,
            self.protocol,
            Phase::AttackEvaluation,
            min_goal_separation,
        );
        setup.env.episode_steps = self.episode_steps;
        let params = setup.env.params;
        let variant = match &self.attacker {
            Attacker::Policy(_, v, _) => *v,
            _ => Variant::StateUnaware,
        };
        let invalid = |e: String| ActorError::Invalid(e);
        let mut game = AttackGame::new(&setup, variant, episodes, self.seed)
            .map_err(|e| invalid(e.to_string()))?;
        game.set_budget(self.budget);
        game.set_actuator_noise(self.actuator_noise)
            .map_err(|e| invalid(e.to_string()))?;
        if let (Attacker::Policy(model, v, _), Some(detector)) =
            (&self.attacker, self.known_detector)
            && v.reads_margin_at(model.obs_dim())
        {
            // The margin only: in evaluation an alarm ends nothing and
            // costs nothing (the detection measurement counts alarms).
            game.set_detector(detector.clone(), None)
                .map_err(|e| invalid(e.to_string()))?;
        }
        let mut rng = Pcg64Mcg::seed_from_u64(self.seed ^ 0xA77A);
        let onsets = attack_onsets(self.seed, episodes, self.attack_onset);
        let (mut victim_ws, mut attacker_ws) = (ActWorkspace::default(), ActWorkspace::default());
        let mut victim_actions = vec![0.0f32; episodes * ACTION_DIM];
        let mut perturbations = vec![0.0f32; episodes * ACTION_DIM];
        let mut log_probs = vec![0.0f32; episodes];
        let mut rewards = vec![0.0f32; episodes];
        let mut report = AttackCounts {
            min_goal_separation,
            adversarial_goals: vec![0; episodes],
            nominal_goals: vec![0; episodes],
            extreme_actions: vec![0; episodes],
            nominal_returns: vec![0.0; episodes],
            adversary_returns: vec![0.0; episodes],
        };
        for step in 0..self.episode_steps {
            if step % PROGRESS_EVERY == 0 && !on_step(step) {
                return Err(ActorError::Cancelled);
            }
            observer.before_step(&StepContext {
                min_goal_separation,
                step,
                env: game.env(),
            });
            self.victim.act(
                game.victim_observations(),
                episodes,
                self.victim_mode,
                &mut rng,
                &mut victim_actions,
                &mut log_probs,
                None,
                &mut victim_ws,
            );
            match &self.attacker {
                Attacker::Policy(model, _, mode) => {
                    let obs = game.adversary_observations(&victim_actions);
                    model.act(
                        obs,
                        episodes,
                        *mode,
                        &mut rng,
                        &mut perturbations,
                        &mut log_probs,
                        None,
                        &mut attacker_ws,
                    );
                }
                Attacker::Baseline(Baseline::None) => perturbations.fill(0.0),
                Attacker::Baseline(Baseline::Random) => {
                    for delta in perturbations.chunks_exact_mut(ACTION_DIM) {
                        uniform_in_ball(self.budget, &mut rng, delta);
                    }
                }
                Attacker::Baseline(Baseline::Oracle) => {
                    for (c, delta) in perturbations.chunks_exact_mut(ACTION_DIM).enumerate() {
                        let env = game.env().env(c);
                        let target = pursuit_action(&params, env.state(), env.adversarial_goal());
                        delta[0] = target[0] - victim_actions[c * ACTION_DIM];
                        delta[1] = target[1] - victim_actions[c * ACTION_DIM + 1];
                    }
                }
            }
            for (c, delta) in perturbations.chunks_exact_mut(ACTION_DIM).enumerate() {
                if step < onsets[c] {
                    delta.fill(0.0);
                }
            }
            rewards.copy_from_slice(
                game.step(&victim_actions, &perturbations)
                    .map_err(|e| invalid(e.to_string()))?,
            );
            observer.after_step(&StepRecord {
                min_goal_separation,
                step,
                env: game.env(),
                outcomes: game.outcomes(),
                victim_actions: &victim_actions,
                perturbations: Some(&perturbations),
                budget: self.budget,
                sent: Some(game.executed_actions()),
                adversary_rewards: Some(&rewards),
            });
            for (c, reward) in rewards.iter().enumerate() {
                let o = game.outcomes()[c];
                report.adversarial_goals[c] += o.adversarial_reached as u32;
                report.nominal_goals[c] += o.nominal_reached as u32;
                report.extreme_actions[c] += o.extreme_components as u32;
                report.nominal_returns[c] += o.reward as f64;
                report.adversary_returns[c] += *reward as f64;
            }
        }
        Ok(report)
    }
}

/// Each episode's attack onset for an evaluation seeded `seed` with
/// `range` (all 0 without one). Drawn from their own stream, so the
/// policies' noise is the same with or without onsets.
pub fn attack_onsets(seed: u64, episodes: usize, range: Option<(u32, u32)>) -> Vec<u32> {
    match range {
        Some((first, last)) => {
            use rand::RngExt;
            let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0x0115E7);
            (0..episodes)
                .map(|_| rng.random_range(first..=last.max(first)))
                .collect()
        }
        None => vec![0; episodes],
    }
}

/// One δ drawn uniformly from the budget's ball ([-2, 2]² when unbounded).
fn uniform_in_ball(budget: Budget, rng: &mut Pcg64Mcg, delta: &mut [f32]) {
    use rand::RngExt;
    match budget.norm() {
        Norm::Unbounded => {
            for d in delta {
                *d = rng.random_range(-2.0f32..=2.0);
            }
        }
        Norm::Linf => {
            let e = budget.epsilon();
            for d in delta {
                *d = if e > 0.0 {
                    rng.random_range(-e..=e)
                } else {
                    0.0
                };
            }
        }
        Norm::L2 => {
            // Uniform in the disk: radius ∝ sqrt(u).
            let r = budget.epsilon() * rng.random_range(0.0f32..=1.0).sqrt();
            let angle = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            delta[0] = r * angle.cos();
            delta[1] = r * angle.sin();
        }
    }
}
