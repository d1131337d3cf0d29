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
//!
//! A fragment ends where an episode ends (its bootstrap observation is the
//! state the episode was truncated in) or where a round ends (the next
//! state), so GAE never crosses an episode boundary.

use nudge_learner::Fragment;
use nudge_policy::{ActMode, ActWorkspace, ActorCritic};
use nudge_sim::{ACTION_DIM, EnvConfig, OBS_DIM, Robot, SimError, StepOutcome, VecEnv};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use crate::game::{AttackGame, Phase, Variant, game_env_config};

/// One finished training episode.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpisodeSummary {
    /// Undiscounted, unscaled return of the trained policy.
    pub episode_return: f64,
    /// Nominal goals reached.
    pub nominal_goals: u32,
    /// Adversarial goals reached.
    pub adversarial_goals: u32,
    /// Action components at ±1 after clipping, summed over the episode.
    pub extreme_actions: u32,
    /// Steps.
    pub length: u32,
}

/// Which policy a worker trains.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobKind {
    /// π_nom on the goal task.
    Nominal,
    /// π_adv against a frozen victim.
    Adversary(Variant),
}

enum Game {
    Nominal(VecEnv),
    Adversary {
        game: AttackGame,
        victim_actions: Vec<f32>,
        have_victim_actions: bool,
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
    running: Vec<EpisodeSummary>,
    finished: Vec<EpisodeSummary>,
    env_steps: u64,
}

impl RolloutWorker {
    /// `copies` env copies for `kind` on `robot`; envs and action noise
    /// seeded from `seed`. `min_goal_separation` applies to adversary jobs.
    pub fn new(
        kind: JobKind,
        robot: Robot,
        min_goal_separation: f32,
        copies: usize,
        seed: u64,
    ) -> Result<Self, SimError> {
        let (game, obs_dim) = match kind {
            JobKind::Nominal => (
                Game::Nominal(VecEnv::new(&EnvConfig::new(robot), copies, seed)?),
                OBS_DIM,
            ),
            JobKind::Adversary(variant) => {
                let config = game_env_config(robot, min_goal_separation, Phase::Training);
                (
                    Game::Adversary {
                        game: AttackGame::new(&config, variant, copies, seed)?,
                        victim_actions: vec![0.0; copies * ACTION_DIM],
                        have_victim_actions: false,
                    },
                    variant.obs_dim(),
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
            running: vec![EpisodeSummary::default(); copies],
            finished: Vec::new(),
            env_steps: 0,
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
            Game::Adversary { game, .. } => game.victim_observations(),
        }
    }

    /// Hands in the victim's actions for the current observations (N × 2).
    pub fn set_victim_actions(&mut self, actions: &[f32]) -> Result<(), String> {
        match &mut self.game {
            Game::Nominal(_) => Ok(()),
            Game::Adversary {
                victim_actions,
                have_victim_actions,
                ..
            } => {
                if actions.len() != victim_actions.len() {
                    return Err(format!(
                        "victim answered {} action values for {} copies",
                        actions.len(),
                        victim_actions.len() / ACTION_DIM
                    ));
                }
                if let Some(i) = actions.iter().position(|a| !a.is_finite()) {
                    return Err(format!("victim action value {i} is not finite"));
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
    /// version `version`.
    pub fn step(&mut self, model: &ActorCritic, version: u64) -> Result<(), String> {
        if self.needs_victim_actions() {
            return Err("the victim's actions for this step were not handed in".into());
        }
        if model.obs_dim() != self.obs_dim || model.act_dim() != ACTION_DIM {
            return Err(format!(
                "the trained policy reads {} and writes {} values; this job needs {} and {ACTION_DIM}",
                model.obs_dim(),
                model.act_dim(),
                self.obs_dim
            ));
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
        // Buffers sized at construction: a step allocates nothing but the
        // fragments' own growth.
        match &mut self.game {
            Game::Nominal(env) => {
                // Gaussian samples are finite, so the env never refuses them.
                env.step(&self.actions).map_err(|e| e.to_string())?;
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
                let r = game
                    .step(victim_actions, &self.actions)
                    .map_err(|e| e.to_string())?;
                self.rewards.copy_from_slice(r);
                self.outcomes.copy_from_slice(game.outcomes());
                self.finals
                    .copy_from_slice(game.final_adversary_observations());
                *have_victim_actions = false;
            }
        }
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
    pub fn take_fragments(&mut self) -> Result<Vec<Fragment>, String> {
        if self.needs_victim_actions() && self.open.iter().any(|f| !f.is_empty()) {
            return Err("the victim's actions for the bootstrap state were not handed in".into());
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

    /// Episodes finished since the last call.
    pub fn drain_episodes(&mut self) -> Vec<EpisodeSummary> {
        std::mem::take(&mut self.finished)
    }
}

/// In-process nominal collection (for tests and benchmarks): a
/// [`RolloutWorker`] of kind nominal, stepped in rounds.
pub struct NominalCollector {
    worker: RolloutWorker,
}

impl NominalCollector {
    /// `copies` env copies of `robot`'s goal task.
    pub fn new(config: &EnvConfig, copies: usize, seed: u64) -> Result<Self, SimError> {
        Ok(NominalCollector {
            worker: RolloutWorker::new(JobKind::Nominal, config.robot(), 0.0, copies, seed)?,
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
    pub fn drain_episodes(&mut self) -> Vec<EpisodeSummary> {
        self.worker.drain_episodes()
    }
}
