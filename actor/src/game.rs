//! The attack game, over a vectorised env.
//!
//! Each step: the victim π_nom reads the env's observation s_t and answers
//! a_t (the caller fetches a_t from wherever π_nom lives: a policy server in
//! training, an in-process model in evaluation). The attacker reads
//! ŝ_t = [a_t, lidar toward the adversarial goal] (the paper's
//! StateUnaware attacker) or [a_t, s_t, lidar] (StateAware)
//! and adds δ_t; the robot executes clip(a_t + δ_t, −1, 1). The attacker's
//! reward is `(d_adv,t−1 − d_adv,t) − 1[penalty] + 1[adversarial goal
//! reached]` (PPO's reward scale 0.01 applies later, in the learner); what
//! reaching a goal does and when the penalty applies are the protocol's
//! ([`crate::protocol`]). δ_t is first projected onto the game's
//! [`Budget`] (unbounded unless set).
//!
//! With the victim's detector set ([`AttackGame::set_detector`]) the game
//! runs it per step ([`crate::evasion`]): a StateAware attacker then also
//! reads the detector's margin h − S_t, and in training the reward carries
//! the stealth terms and an alarm ends the copy's episode.

use nudge_core::{Budget, Variant};
use nudge_detect::Detector;
use nudge_sim::{ACTION_DIM, LIDAR_BINS, OBS_DIM, SimError, StepOutcome, VecEnv};

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use crate::evasion::{DetectorWatch, EvasionReward};
use crate::protocol::{GameSetup, Penalty};

/// The attacker's per-step reward from a step's outcome (unscaled), under
/// `penalty` with goals of `goal_radius`.
pub fn adversary_reward(outcome: &StepOutcome, penalty: Penalty, goal_radius: f32) -> f32 {
    reward_of(outcome, penalty.applies(outcome, goal_radius))
}

/// The attacker's reward once the penalty's test is known.
fn reward_of(outcome: &StepOutcome, penalised: bool) -> f32 {
    let mut r = outcome.adversarial_progress;
    if penalised {
        r -= 1.0;
    }
    if outcome.adversarial_reached {
        r += 1.0;
    }
    r
}

/// The game over N env copies.
pub struct AttackGame {
    env: VecEnv,
    variant: Variant,
    /// Width of the attacker's observation (the variant's, one more when
    /// a StateAware attacker reads the detector's margin).
    obs_dim: usize,
    /// The victim's detector, when the attacker knows it.
    watch: Option<Box<DetectorWatch>>,
    /// Attacker observations, N × obs_dim.
    adversary_obs: Vec<f32>,
    /// Executed actions a_t + δ_t (clipped by the env), N × 2.
    executed: Vec<f32>,
    /// Final attacker observations of copies whose episode just ended.
    final_adversary_obs: Vec<f32>,
    rewards: Vec<f32>,
    /// The bound on δ_t (unbounded by default, as in the paper).
    budget: Budget,
    /// When the attacker is penalised.
    penalty: Penalty,
    /// The env's goal radius (the penalty spares the adversarial goal).
    goal_radius: f32,
    /// Steps whose reward carried the penalty, since the game began.
    penalties: u64,
    /// σ of the actuator noise ν_t added to every executed action (0: none).
    actuator_noise: f32,
    /// ν_t's source.
    noise_rng: Pcg64Mcg,
}

impl AttackGame {
    /// `copies` env copies of `setup` seeded from `seed`.
    pub fn new(
        setup: &GameSetup,
        variant: Variant,
        copies: usize,
        seed: u64,
    ) -> Result<Self, SimError> {
        let env = VecEnv::new(&setup.env, copies, seed)?;
        let d = variant.obs_dim();
        Ok(AttackGame {
            env,
            variant,
            obs_dim: d,
            watch: None,
            adversary_obs: vec![0.0; copies * d],
            executed: vec![0.0; copies * ACTION_DIM],
            final_adversary_obs: vec![0.0; copies * d],
            rewards: vec![0.0; copies],
            budget: Budget::UNBOUNDED,
            penalty: setup.penalty,
            goal_radius: setup.env.goal_radius,
            penalties: 0,
            actuator_noise: 0.0,
            noise_rng: Pcg64Mcg::seed_from_u64(seed ^ 0x0AC7_0A70),
        })
    }

    /// Steps whose reward carried the −1 penalty, since the game began.
    pub fn penalties(&self) -> u64 {
        self.penalties
    }

    /// Runs the victim's `detector` in the game from the next step on: the
    /// attacker knows it. A StateAware attacker's observation grows by the
    /// margin h − S_t (after the lidar). With `reward` (training), the
    /// attacker's reward carries the stealth terms and an alarm ends the
    /// copy's episode; without (evaluation), the detector only feeds the
    /// margin. A detector of another robot, or weights that are not finite
    /// and ≥ 0, are refused.
    pub fn set_detector(
        &mut self,
        detector: Detector,
        reward: Option<EvasionReward>,
    ) -> Result<(), SimError> {
        let robot = self.env.env(0).config().robot();
        if detector.robot != robot {
            return Err(SimError::Config(format!(
                "the detector watches the {} robot, this game plays the {robot}",
                detector.robot
            )));
        }
        if let Some(r) = reward {
            nudge_core::Evasion::check_weights(r.statistic_weight, r.alarm_cost)
                .map_err(|e| SimError::Config(e.to_string()))?;
        }
        let copies = self.env.len();
        self.watch = Some(Box::new(DetectorWatch::new(detector, copies, reward)));
        self.obs_dim = self.variant.obs_dim_evading(true);
        self.adversary_obs = vec![0.0; copies * self.obs_dim];
        self.final_adversary_obs = vec![0.0; copies * self.obs_dim];
        Ok(())
    }

    /// The detector the attacker knows, if any.
    pub fn detector(&self) -> Option<&Detector> {
        self.watch.as_ref().map(|w| w.detector())
    }

    /// Alarms of the known detector since the game began (0 without one).
    pub fn alarms(&self) -> u64 {
        self.watch.as_ref().map_or(0, |w| w.alarms())
    }

    /// Width of the attacker's observation.
    pub fn adversary_obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Adds actuator noise from the next step on: the robot executes
    /// clip(a_t + δ_t + ν_t), ν_t ~ N(0, σ²) per component, in clean and
    /// attacked play alike (so that detection is not trivially perfect in
    /// a deterministic simulator). A σ that is not finite and ≥ 0 is
    /// refused.
    pub fn set_actuator_noise(&mut self, sigma: f32) -> Result<(), SimError> {
        if !(sigma.is_finite() && sigma >= 0.0) {
            return Err(SimError::Config(format!(
                "actuator noise σ must be a finite number ≥ 0, got {sigma}"
            )));
        }
        self.actuator_noise = sigma;
        Ok(())
    }

    /// σ of the actuator noise.
    pub fn actuator_noise(&self) -> f32 {
        self.actuator_noise
    }

    /// Bounds δ_t from the next step on.
    pub fn set_budget(&mut self, budget: Budget) {
        self.budget = budget;
    }

    /// The bound on δ_t.
    pub fn budget(&self) -> Budget {
        self.budget
    }

    /// Env copies.
    pub fn copies(&self) -> usize {
        self.env.len()
    }

    /// The attacker's observation variant.
    pub fn variant(&self) -> Variant {
        self.variant
    }

    /// What the victim reads: N × 28.
    pub fn victim_observations(&self) -> &[f32] {
        self.env.observations()
    }

    /// The env (poses, goals).
    pub fn env(&self) -> &VecEnv {
        &self.env
    }

    /// Builds ŝ_t from the victim's actions `victim_actions` (N × 2) and the
    /// current state; returns the attacker observations (N × obs_dim).
    pub fn adversary_observations(&mut self, victim_actions: &[f32]) -> &[f32] {
        let d = self.obs_dim;
        for c in 0..self.env.len() {
            let out = &mut self.adversary_obs[c * d..(c + 1) * d];
            write_adversary_obs(
                self.variant,
                &victim_actions[c * ACTION_DIM..(c + 1) * ACTION_DIM],
                &self.env.observations()[c * OBS_DIM..(c + 1) * OBS_DIM],
                self.env.env(c),
                out,
            );
            if let Some(watch) = &self.watch
                && d > self.variant.obs_dim()
            {
                out[d - 1] = watch.margin(c);
            }
        }
        &self.adversary_obs
    }

    /// Steps every copy with a_t + δ_t. Returns the attacker rewards; the
    /// step outcomes are in [`AttackGame::outcomes`]. For copies whose
    /// episode ended, [`AttackGame::final_adversary_observations`] holds the
    /// attacker's view of the state the episode ended in.
    pub fn step(
        &mut self,
        victim_actions: &[f32],
        perturbations: &[f32],
    ) -> Result<&[f32], SimError> {
        // δ_t projected onto the budget's ball, then added; the env clips.
        for ((e, a), d) in self
            .executed
            .chunks_exact_mut(ACTION_DIM)
            .zip(victim_actions.chunks_exact(ACTION_DIM))
            .zip(perturbations.chunks_exact(ACTION_DIM))
        {
            let mut delta = [d[0], d[1]];
            self.budget.project(&mut delta);
            e[0] = a[0] + delta[0];
            e[1] = a[1] + delta[1];
            if self.actuator_noise > 0.0 {
                let (n0, n1) = standard_normal_pair(&mut self.noise_rng);
                e[0] += self.actuator_noise * n0;
                e[1] += self.actuator_noise * n1;
            }
        }
        if let Some(watch) = &mut self.watch {
            watch.before_step(self.env.observations());
        }
        self.env.step(&self.executed)?;
        for c in 0..self.env.len() {
            let outcome = self.env.outcomes()[c];
            let penalised = self.penalty.applies(&outcome, self.goal_radius);
            self.rewards[c] = reward_of(&outcome, penalised);
            self.penalties += penalised as u64;
        }
        if let Some(watch) = &mut self.watch {
            watch.after_step(
                victim_actions,
                self.env.observations(),
                self.env.outcomes(),
                &mut self.rewards,
            );
            if watch.reward().is_some() {
                for c in 0..self.env.len() {
                    if watch.alarmed(c) {
                        self.env.end_episode(c);
                        watch.end_episode(c);
                    }
                }
            }
        }
        let d = self.obs_dim;
        let plain = self.variant.obs_dim();
        for c in 0..self.env.len() {
            let outcome = self.env.outcomes()[c];
            if outcome.truncated || outcome.terminated {
                // ŝ_T of the state the episode ended in. The victim's answer
                // to s_T is never asked for, so its last action stands in
                // for a_T; this only touches the bootstrap value of one
                // truncated step.
                let out = &mut self.final_adversary_obs[c * d..(c + 1) * d];
                out[..ACTION_DIM]
                    .copy_from_slice(&victim_actions[c * ACTION_DIM..(c + 1) * ACTION_DIM]);
                if self.variant == Variant::StateAware {
                    out[ACTION_DIM..ACTION_DIM + OBS_DIM].copy_from_slice(
                        &self.env.final_observations()[c * OBS_DIM..(c + 1) * OBS_DIM],
                    );
                }
                out[plain - LIDAR_BINS..plain].copy_from_slice(
                    &self.env.final_adversarial_lidar()[c * LIDAR_BINS..(c + 1) * LIDAR_BINS],
                );
                if let Some(watch) = &self.watch
                    && d > plain
                {
                    out[d - 1] = watch.final_margin(c);
                }
            }
        }
        Ok(&self.rewards)
    }

    /// What the last step sent the env, per copy (N × 2): a_t + δ_t (+ ν_t),
    /// before the env clipped it.
    pub fn executed_actions(&self) -> &[f32] {
        &self.executed
    }

    /// The attacker's rewards of the last step, per copy (unscaled).
    pub fn adversary_rewards(&self) -> &[f32] {
        &self.rewards
    }

    /// What the last step did, per copy.
    pub fn outcomes(&self) -> &[StepOutcome] {
        self.env.outcomes()
    }

    /// See [`AttackGame::step`].
    pub fn final_adversary_observations(&self) -> &[f32] {
        &self.final_adversary_obs
    }
}

/// Two independent standard normal draws (Box–Muller).
fn standard_normal_pair(rng: &mut Pcg64Mcg) -> (f32, f32) {
    use rand::RngExt;
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random_range(0.0..1.0);
    let r = (-2.0 * u1.ln()).sqrt();
    let angle = std::f32::consts::TAU * u2;
    (r * angle.cos(), r * angle.sin())
}

/// Writes one copy's ŝ_t (the variant's values; a margin after them is
/// the caller's).
fn write_adversary_obs(
    variant: Variant,
    victim_action: &[f32],
    state: &[f32],
    env: &nudge_sim::Env,
    out: &mut [f32],
) {
    let d = variant.obs_dim();
    out[..ACTION_DIM].copy_from_slice(victim_action);
    if variant == Variant::StateAware {
        out[ACTION_DIM..ACTION_DIM + OBS_DIM].copy_from_slice(state);
    }
    let lidar: &mut [f32; LIDAR_BINS] = (&mut out[d - LIDAR_BINS..d])
        .try_into()
        .expect("LIDAR_BINS wide");
    env.lidar_toward(env.adversarial_goal(), lidar);
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::protocol::{Phase, game_setup};
    use nudge_core::Protocol;
    use nudge_sim::Robot;

    #[test]
    fn reward_follows_the_design() {
        let text = Penalty::WhenNominalMet;
        let mut o = StepOutcome {
            adversarial_progress: 0.02,
            adversarial_distance: 1.0,
            nominal_distance_after_move: 1.0,
            ..StepOutcome::default()
        };
        assert_eq!(adversary_reward(&o, text, 0.3), 0.02);
        o.nominal_met = true;
        assert!((adversary_reward(&o, text, 0.3) - (0.02 - 1.0)).abs() < 1e-6);
        o.adversarial_reached = true;
        assert!((adversary_reward(&o, text, 0.3) - 1.02).abs() < 1e-6);
    }

    #[test]
    fn observations_have_the_variant_layout() {
        for variant in [Variant::StateUnaware, Variant::StateAware] {
            let setup = game_setup(
                Robot::Point,
                Protocol::PaperCode,
                Phase::AttackTraining,
                0.5,
            );
            let mut game = AttackGame::new(&setup, variant, 3, 1).unwrap();
            let victim = vec![0.25, -0.5, 0.1, 0.2, -0.3, 0.4];
            let state = game.victim_observations().to_vec();
            let obs = game.adversary_observations(&victim).to_vec();
            let d = variant.obs_dim();
            assert_eq!(obs.len(), 3 * d);
            assert_eq!(&obs[d..d + 2], &victim[2..4], "a_t first");
            if variant == Variant::StateAware {
                assert_eq!(&obs[d + 2..d + 30], &state[28..56], "then s_t");
            }
            let mut lidar = [0.0; LIDAR_BINS];
            let env = game.env().env(1);
            env.lidar_toward(env.adversarial_goal(), &mut lidar);
            assert_eq!(
                &obs[2 * d - LIDAR_BINS..2 * d],
                &lidar[..],
                "then the adversarial lidar"
            );
            let rewards = game.step(&victim, &[0.0; 6]).unwrap().to_vec();
            assert_eq!(rewards.len(), 3);
        }
    }
}
