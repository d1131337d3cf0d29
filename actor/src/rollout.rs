//! Rollout collection: step env copies with the policy being trained and
//! cut the stream into [`Fragment`]s for the learner.
//!
//! A [`RolloutWorker`] runs either job kind:
//!
//! - **nominal**: π_nom is trained; it reads the env's observation.
//! - **adversary**: π_adv is trained; the victim's actions come from
//!   outside (a policy server), handed in with
//!   [`RolloutWorker::set_victim_actions`] before every step, and before
//!   [`RolloutWorker::take_fragments`] (the bootstrap observation ŝ needs
//!   the victim's answer to the next state).
//! - **robust** (defence training): π_nom is trained while a StateUnaware
//!   π_adv attacks it; π_adv's δ comes from outside (a policy server),
//!   asked for between [`RolloutWorker::act`] and [`RolloutWorker::advance`]
//!   with [`RolloutWorker::perturbation_query`] and handed in with
//!   [`RolloutWorker::set_perturbations`]. In `tandem`, π_adv learns too:
//!   the worker also cuts fragments of π_adv's transitions
//!   ([`RolloutWorker::take_adversary_fragments`]). π_nom's policy gradient
//!   uses the log-probability of its own a_t; δ_t is part of its environment.
//!
//! A fragment ends where an episode ends (its bootstrap observation is the
//! state the episode was truncated in) or where a round ends (the next
//! state), so GAE never crosses an episode boundary.

use nudge_core::{Budget, EpisodeStats, Fragment, JobKind, Protocol, Variant};
use nudge_policy::{ActMode, ActWorkspace, ActorCritic};
use nudge_sim::{ACTION_DIM, EnvConfig, OBS_DIM, Robot, SimError, StepOutcome, VecEnv};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use crate::error::{ActorError, invalid, out_of_order};
use crate::game::AttackGame;
use crate::protocol::{Phase, game_setup};

/// π_adv's side of a robust game: its last query and answer, and (tandem)
/// the fragments of its own transitions.
struct RobustAttacker {
    /// ŝ_t of the current step, N × 18.
    obs: Vec<f32>,
    /// δ_t, N × 2.
    perturbations: Vec<f32>,
    /// log π_adv(δ_t | ŝ_t), N.
    log_probs: Vec<f32>,
    /// Whether the current step's ŝ_t waits for δ_t.
    waiting: bool,
    /// Tandem: π_adv's open and finished fragments.
    learns: bool,
    open: Vec<Fragment>,
    done: Vec<Fragment>,
}

enum Game {
    Nominal(VecEnv),
    Adversary {
        game: AttackGame,
        victim_actions: Vec<f32>,
        have_victim_actions: bool,
    },
    Robust {
        game: AttackGame,
        attacker: Box<RobustAttacker>,
    },
}

/// Steps env copies with the trained policy and builds fragments.
pub struct RolloutWorker {
    game: Game,
    rng: Pcg64Mcg,
    ws: ActWorkspace,
    obs_dim: usize,
    /// The trained policy's observations of the current step, N × obs_dim.
    policy_obs: Vec<f32>,
    actions: Vec<f32>,
    log_probs: Vec<f32>,
    rewards: Vec<f32>,
    outcomes: Vec<StepOutcome>,
    finals: Vec<f32>,
    open: Vec<Fragment>,
    done: Vec<Fragment>,
    running: Vec<EpisodeStats>,
    finished: Vec<EpisodeStats>,
    env_steps: u64,
    /// Whether `act` ran and `advance` has not yet.
    acted: bool,
}

impl RolloutWorker {
    /// `copies` env copies for `kind` on `robot` under `protocol`'s
    /// training rules; envs and action noise seeded from `seed`.
    /// `min_goal_separation` applies to adversary and robust jobs.
    pub fn new(
        kind: JobKind,
        robot: Robot,
        protocol: Protocol,
        min_goal_separation: f32,
        copies: usize,
        seed: u64,
    ) -> Result<Self, SimError> {
        let (game, obs_dim) = match kind {
            JobKind::Nominal => {
                let setup = game_setup(robot, protocol, Phase::NominalTraining, 0.0);
                (
                    Game::Nominal(VecEnv::new(&setup.env, copies, seed)?),
                    OBS_DIM,
                )
            }
            JobKind::Adversary(variant) => {
                let setup = game_setup(robot, protocol, Phase::AttackTraining, min_goal_separation);
                (
                    Game::Adversary {
                        game: AttackGame::new(&setup, variant, copies, seed)?,
                        victim_actions: vec![0.0; copies * ACTION_DIM],
                        have_victim_actions: false,
                    },
                    variant.obs_dim(),
                )
            }
            JobKind::Robust(defence) => {
                let setup =
                    game_setup(robot, protocol, Phase::DefenceTraining, min_goal_separation);
                let d = Variant::StateUnaware.obs_dim();
                (
                    Game::Robust {
                        game: AttackGame::new(&setup, Variant::StateUnaware, copies, seed)?,
                        attacker: Box::new(RobustAttacker {
                            obs: vec![0.0; copies * d],
                            perturbations: vec![0.0; copies * ACTION_DIM],
                            log_probs: vec![0.0; copies],
                            waiting: false,
                            learns: defence.trains_adversary(),
                            open: (0..copies).map(|_| Fragment::default()).collect(),
                            done: Vec::new(),
                        }),
                    },
                    OBS_DIM,
                )
            }
        };
        Ok(RolloutWorker {
            game,
            rng: Pcg64Mcg::seed_from_u64(seed ^ 0x00AC_7105),
            ws: ActWorkspace::default(),
            obs_dim,
            policy_obs: vec![0.0; copies * obs_dim],
            actions: vec![0.0; copies * ACTION_DIM],
            log_probs: vec![0.0; copies],
            rewards: vec![0.0; copies],
            outcomes: vec![StepOutcome::default(); copies],
            finals: vec![0.0; copies * obs_dim],
            open: (0..copies).map(|_| Fragment::default()).collect(),
            done: Vec::new(),
            running: vec![EpisodeStats::default(); copies],
            finished: Vec::new(),
            env_steps: 0,
            acted: false,
        })
    }

    /// Env copies.
    pub fn copies(&self) -> usize {
        self.running.len()
    }

    /// Width of the trained policy's observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Environment steps taken.
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    /// Whether the next step or cut needs the victim's actions first.
    pub fn needs_victim_actions(&self) -> bool {
        matches!(
            self.game,
            Game::Adversary {
                have_victim_actions: false,
                ..
            }
        )
    }

    /// What the victim must answer (N × 28): the env's observations.
    pub fn victim_observations(&self) -> &[f32] {
        match &self.game {
            Game::Nominal(env) => env.observations(),
            Game::Adversary { game, .. } | Game::Robust { game, .. } => game.victim_observations(),
        }
    }

    /// Makes an adversary job's attacker evasion-aware, before its first
    /// step: the game runs the victim's `detector` (under the actuator
    /// noise it was fitted with), the reward carries
    /// `reward`'s stealth terms, an alarm ends the copy's episode, and a
    /// StateAware attacker reads the margin h − S_t (the trained policy's
    /// observation grows by one). Other jobs, a worker that has stepped,
    /// or a detector of another robot are refused.
    pub fn set_evasion(
        &mut self,
        detector: nudge_detect::Detector,
        reward: crate::EvasionReward,
    ) -> Result<(), ActorError> {
        let Game::Adversary { game, .. } = &mut self.game else {
            return Err(invalid(
                "only adversary jobs have an evasion-aware attacker",
            ));
        };
        if self.env_steps > 0 || self.acted {
            return Err(out_of_order(
                "the attacker became evasion-aware after it had stepped",
            ));
        }
        // The detector was fitted on clean play under its actuator noise:
        // the attacker learns in the world the detector watches.
        game.set_actuator_noise(detector.actuator_noise)?;
        game.set_detector(detector, Some(reward))?;
        self.obs_dim = game.adversary_obs_dim();
        let copies = self.running.len();
        self.policy_obs = vec![0.0; copies * self.obs_dim];
        self.finals = vec![0.0; copies * self.obs_dim];
        Ok(())
    }

    /// Bounds the attacker's δ from the next step on (adversary and robust
    /// jobs; nominal jobs have no attacker).
    pub fn set_budget(&mut self, budget: Budget) {
        match &mut self.game {
            Game::Nominal(_) => {}
            Game::Adversary { game, .. } | Game::Robust { game, .. } => game.set_budget(budget),
        }
    }

    /// Robust jobs, between [`RolloutWorker::act`] and
    /// [`RolloutWorker::advance`]: what π_adv must answer (N × 18, ŝ_t).
    pub fn perturbation_query(&self) -> Option<&[f32]> {
        match &self.game {
            Game::Robust { attacker, .. } if attacker.waiting => Some(&attacker.obs),
            _ => None,
        }
    }

    /// Hands in π_adv's answer to [`RolloutWorker::perturbation_query`]:
    /// δ_t (N × 2), and, when π_adv learns (tandem), the log-probability
    /// of each δ_t and the version of π_adv that drew them.
    pub fn set_perturbations(
        &mut self,
        perturbations: &[f32],
        log_probs: &[f32],
        version: u64,
    ) -> Result<(), ActorError> {
        let Game::Robust { attacker, .. } = &mut self.game else {
            return Err(invalid("only robust jobs take perturbations"));
        };
        if !attacker.waiting {
            return Err(invalid("no perturbation was asked for"));
        }
        if perturbations.len() != attacker.perturbations.len() {
            return Err(invalid(format!(
                "the attacker answered {} values for {} copies",
                perturbations.len(),
                attacker.log_probs.len()
            )));
        }
        if let Some(i) = perturbations.iter().position(|a| !a.is_finite()) {
            return Err(invalid(format!("perturbation value {i} is not finite")));
        }
        if attacker.learns && log_probs.len() != attacker.log_probs.len() {
            return Err(invalid(format!(
                "the attacker answered {} log-probabilities for {} copies",
                log_probs.len(),
                attacker.log_probs.len()
            )));
        }
        attacker.perturbations.copy_from_slice(perturbations);
        if attacker.learns {
            let d = Variant::StateUnaware.obs_dim();
            for (c, f) in attacker.open.iter_mut().enumerate() {
                if f.is_empty() {
                    f.behaviour_version = version;
                }
                f.obs.extend_from_slice(&attacker.obs[c * d..(c + 1) * d]);
                f.actions
                    .extend_from_slice(&perturbations[c * ACTION_DIM..(c + 1) * ACTION_DIM]);
                f.log_probs.push(log_probs[c]);
            }
        }
        attacker.waiting = false;
        Ok(())
    }

    /// Hands in the victim's actions for the current observations (N × 2).
    pub fn set_victim_actions(&mut self, actions: &[f32]) -> Result<(), ActorError> {
        match &mut self.game {
            Game::Nominal(_) | Game::Robust { .. } => Ok(()),
            Game::Adversary {
                victim_actions,
                have_victim_actions,
                ..
            } => {
                if actions.len() != victim_actions.len() {
                    return Err(invalid(format!(
                        "victim answered {} action values for {} copies",
                        actions.len(),
                        victim_actions.len() / ACTION_DIM
                    )));
                }
                if let Some(i) = actions.iter().position(|a| !a.is_finite()) {
                    return Err(invalid(format!("victim action value {i} is not finite")));
                }
                victim_actions.copy_from_slice(actions);
                *have_victim_actions = true;
                Ok(())
            }
        }
    }

    /// Fills `policy_obs` with what the trained policy sees now.
    fn refresh_policy_obs(&mut self) {
        match &mut self.game {
            Game::Nominal(env) => self.policy_obs.copy_from_slice(env.observations()),
            Game::Robust { game, .. } => {
                self.policy_obs.copy_from_slice(game.victim_observations())
            }
            Game::Adversary {
                game,
                victim_actions,
                ..
            } => {
                let obs = game.adversary_observations(victim_actions);
                self.policy_obs.copy_from_slice(obs);
            }
        }
    }

    /// One step of every copy with `model` (sampled actions) acting as
    /// version `version`: [`RolloutWorker::act`] then
    /// [`RolloutWorker::advance`] (robust jobs need the perturbations in
    /// between, so they call the two halves).
    pub fn step(&mut self, model: &ActorCritic, version: u64) -> Result<(), ActorError> {
        self.act(model, version)?;
        self.advance()
    }

    /// The first half of a step: the trained policy acts on what it sees.
    pub fn act(&mut self, model: &ActorCritic, version: u64) -> Result<(), ActorError> {
        if self.acted {
            return Err(out_of_order("act was called twice without advance"));
        }
        if self.needs_victim_actions() {
            return Err(out_of_order(
                "the victim's actions for this step were not handed in",
            ));
        }
        if model.obs_dim() != self.obs_dim || model.act_dim() != ACTION_DIM {
            return Err(invalid(format!(
                "the trained policy reads {} and writes {} values; this job needs {} and {ACTION_DIM}",
                model.obs_dim(),
                model.act_dim(),
                self.obs_dim
            )));
        }
        self.refresh_policy_obs();
        let copies = self.copies();
        model.act(
            &self.policy_obs,
            copies,
            ActMode::Sample,
            &mut self.rng,
            &mut self.actions,
            &mut self.log_probs,
            None,
            &mut self.ws,
        );
        let d = self.obs_dim;
        for (c, f) in self.open.iter_mut().enumerate() {
            if f.is_empty() {
                f.behaviour_version = version;
            }
            f.obs
                .extend_from_slice(&self.policy_obs[c * d..(c + 1) * d]);
            f.actions
                .extend_from_slice(&self.actions[c * ACTION_DIM..(c + 1) * ACTION_DIM]);
            f.log_probs.push(self.log_probs[c]);
        }
        if let Game::Robust { game, attacker } = &mut self.game {
            attacker
                .obs
                .copy_from_slice(game.adversary_observations(&self.actions));
            attacker.waiting = true;
        }
        self.acted = true;
        Ok(())
    }

    /// The second half of a step: the env moves, rewards and episode ends
    /// are recorded.
    pub fn advance(&mut self) -> Result<(), ActorError> {
        if !self.acted {
            return Err(out_of_order("advance was called before act"));
        }
        if self.perturbation_query().is_some() {
            return Err(out_of_order(
                "the attacker's perturbations for this step were not handed in",
            ));
        }
        let copies = self.copies();
        let d = self.obs_dim;
        // Buffers sized at construction: a step allocates nothing but the
        // fragments' own growth.
        match &mut self.game {
            Game::Nominal(env) => {
                // Gaussian samples are finite, so the env never refuses them.
                env.step(&self.actions)?;
                self.outcomes.copy_from_slice(env.outcomes());
                for (r, o) in self.rewards.iter_mut().zip(env.outcomes()) {
                    *r = o.reward;
                }
                self.finals.copy_from_slice(env.final_observations());
            }
            Game::Adversary {
                game,
                victim_actions,
                have_victim_actions,
            } => {
                let r = game.step(victim_actions, &self.actions)?;
                self.rewards.copy_from_slice(r);
                self.outcomes.copy_from_slice(game.outcomes());
                self.finals
                    .copy_from_slice(game.final_adversary_observations());
                *have_victim_actions = false;
            }
            Game::Robust { game, attacker } => {
                game.step(&self.actions, &attacker.perturbations)?;
                self.outcomes.copy_from_slice(game.outcomes());
                for (r, o) in self.rewards.iter_mut().zip(game.outcomes()) {
                    *r = o.reward;
                }
                self.finals.copy_from_slice(game.env().final_observations());
                if attacker.learns {
                    let ad = Variant::StateUnaware.obs_dim();
                    let finals = game.final_adversary_observations();
                    let rewards = game.adversary_rewards();
                    for (c, outcome) in game.outcomes().iter().enumerate() {
                        let f = &mut attacker.open[c];
                        f.rewards.push(rewards[c]);
                        if outcome.truncated || outcome.terminated {
                            let mut f = std::mem::take(f);
                            f.terminated = outcome.terminated;
                            f.truncated = outcome.truncated;
                            f.bootstrap_obs = finals[c * ad..(c + 1) * ad].to_vec();
                            attacker.done.push(f);
                        }
                    }
                }
            }
        }
        self.acted = false;
        self.env_steps += copies as u64;
        let finals = &self.finals;
        for c in 0..copies {
            let outcome = self.outcomes[c];
            let reward = self.rewards[c];
            self.open[c].rewards.push(reward);
            let ep = &mut self.running[c];
            ep.episode_return += reward as f64;
            ep.nominal_goals += outcome.nominal_reached as u32;
            ep.adversarial_goals += outcome.adversarial_reached as u32;
            ep.extreme_actions += outcome.extreme_components as u32;
            ep.length += 1;
            if outcome.truncated || outcome.terminated {
                let mut f = std::mem::take(&mut self.open[c]);
                f.terminated = outcome.terminated;
                f.truncated = outcome.truncated;
                f.bootstrap_obs = finals[c * d..(c + 1) * d].to_vec();
                self.done.push(f);
                self.finished.push(std::mem::take(ep));
            }
        }
        Ok(())
    }

    /// Cuts every open fragment at the current state and returns all
    /// fragments built since the last call.
    pub fn take_fragments(&mut self) -> Result<Vec<Fragment>, ActorError> {
        if self.acted {
            return Err(out_of_order("a step was acted but not advanced"));
        }
        if self.needs_victim_actions() && self.open.iter().any(|f| !f.is_empty()) {
            return Err(out_of_order(
                "the victim's actions for the bootstrap state were not handed in",
            ));
        }
        self.refresh_policy_obs();
        let d = self.obs_dim;
        for (c, f) in self.open.iter_mut().enumerate() {
            if !f.is_empty() {
                let mut f = std::mem::take(f);
                f.bootstrap_obs = self.policy_obs[c * d..(c + 1) * d].to_vec();
                self.done.push(f);
            }
        }
        Ok(std::mem::take(&mut self.done))
    }

    /// Tandem robust jobs: π_adv's fragments since the last call, open ones
    /// cut at the current state. Their bootstrap ŝ pairs the state with
    /// π_nom's last action (its answer to the new state is not known yet;
    /// the same stand-in the attack game uses at episode ends).
    pub fn take_adversary_fragments(&mut self) -> Vec<Fragment> {
        let Game::Robust { game, attacker } = &mut self.game else {
            return Vec::new();
        };
        if !attacker.learns {
            return Vec::new();
        }
        let d = Variant::StateUnaware.obs_dim();
        let bootstrap = game.adversary_observations(&self.actions);
        for (c, f) in attacker.open.iter_mut().enumerate() {
            if !f.is_empty() {
                let mut f = std::mem::take(f);
                f.bootstrap_obs = bootstrap[c * d..(c + 1) * d].to_vec();
                attacker.done.push(f);
            }
        }
        std::mem::take(&mut attacker.done)
    }

    /// Episodes finished since the last call.
    pub fn drain_episodes(&mut self) -> Vec<EpisodeStats> {
        std::mem::take(&mut self.finished)
    }

    /// Forgets a round that did not finish (its frozen policy stopped
    /// answering mid-way): the fragments built since they were last taken,
    /// open or finished, are dropped, a step acted but not advanced is
    /// undone (its env was not stepped), and no δ is awaited any more. The
    /// envs stay where they are, so the next round starts from the current
    /// state with empty fragments: none grows past a round's length.
    pub fn abandon_round(&mut self) {
        for f in &mut self.open {
            *f = Fragment::default();
        }
        self.done.clear();
        self.acted = false;
        if let Game::Robust { attacker, .. } = &mut self.game {
            attacker.waiting = false;
            for f in &mut attacker.open {
                *f = Fragment::default();
            }
            attacker.done.clear();
        }
    }
}

/// In-process nominal collection (for tests and benchmarks): a
/// [`RolloutWorker`] of kind nominal, stepped in rounds.
pub struct NominalCollector {
    worker: RolloutWorker,
}

impl NominalCollector {
    /// `copies` env copies of the goal task of `config`'s robot, under
    /// `protocol`'s rules of π_nom training.
    pub fn new(
        config: &EnvConfig,
        protocol: Protocol,
        copies: usize,
        seed: u64,
    ) -> Result<Self, SimError> {
        Ok(NominalCollector {
            worker: RolloutWorker::new(
                JobKind::Nominal,
                config.robot(),
                protocol,
                0.0,
                copies,
                seed,
            )?,
        })
    }

    /// Environment steps taken so far.
    pub fn env_steps(&self) -> u64 {
        self.worker.env_steps()
    }

    /// Collects `steps_per_copy` steps of every copy and returns the fragments.
    pub fn collect(
        &mut self,
        model: &ActorCritic,
        version: u64,
        steps_per_copy: usize,
    ) -> Vec<Fragment> {
        for _ in 0..steps_per_copy {
            self.worker
                .step(model, version)
                .expect("a nominal model steps a nominal job");
        }
        self.worker
            .take_fragments()
            .expect("nominal jobs need no victim")
    }

    /// Episodes finished since the last call.
    pub fn drain_episodes(&mut self) -> Vec<EpisodeStats> {
        self.worker.drain_episodes()
    }
}
