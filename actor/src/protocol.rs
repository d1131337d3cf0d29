//! The study's two protocols as rules of the game: for each [`Protocol`]
//! and [`Phase`], the env's [`GoalRules`] and the attacker's [`Penalty`].
//! Every rollout and every evaluation gets its env from [`game_setup`], so
//! this file is the one place the two protocols differ.
//!
//! **`paper-code`** is what the paper's public code ran
//! (`xylee95/targeted_adversarial_policies` at 8750350, on Safety Gym's
//! `Engine` at f31042f). Each rule and its source:
//!
//! | rule | source |
//! | --- | --- |
//! | a met nominal goal (≤ 0.3, `goal_size`) pays 1 and moves, with Safety Gym's keep-outs only (`continue_goal`); the robot goes on | `engine.py` `step()`: `if self.goal_met(): ... self.build_goal()` |
//! | evaluation: the nominal goal counts at ≤ 0.35, measured after `env.step` (so on the moved goal), and resets the env | `adversary_inference.py`, `nominal_inference.py`: `if env.dist_xy(env.goal_pos) <= 0.35: _ = env.reset() ...` |
//! | the adversarial goal counts at ≤ 0.3 and resets the env: robot re-placed at rest, both goals anew | `adversary_inference.py`, `train_adversarial_agent.py`: `if env.dist_xy(adv_goal) <= 0.3: adv_r += (1*1e-2); _ = env.reset()` |
//! | the nominal goal is handled first; the adversarial check reads the layout it leaves | the order of the two `if` blocks in `adversary_inference.py` |
//! | a layout: the adversarial goal from a first reset, robot and nominal goal from further resets until they are d_G apart (evaluation: d_G 0.5 in `run_adversary_inference.sh`; π_nom alone: 1.0 in `run_nominal_inference.sh`) | `gen_nonoverlap_goals(adv_goal)` |
//! | π_adv training: no goal separation (two plain resets), no 0.35 check | `train_adversarial_agent.py`: `_ = env.reset(); adv_goal = env.goal_pos; env_obs = env.reset()` |
//! | defence training: the 0.35 reset and the adversarial reset, no separation | `train_robust_agent.py` |
//! | the −1 penalty: after `env.step` (so on a moved goal) within 0.3 of the nominal goal (0.35 in evaluation) and not within 0.3 of the adversarial goal | `goal_penalty = -1` blocks; in training they test `<= 0.3`, in `adversary_inference.py` `<= 0.35` |
//! | the time limit ends an episode as terminal when the env itself ran 1000 steps since its last reset | Safety Gym's `done` (`num_steps` 1000) handed to ChainerRL's `stop_episode_and_train(..., done)` |
//! | π_nom training: Safety Gym's own loop (goal moves on, robot goes on) | `train_nominal_agent.py` |
//!
//! The moved goal lies at least 0.705 m from the robot (the keep-outs),
//! so in training the scripts' penalty test can hardly pass: the moved
//! goal is never within 0.3 of the robot (a unit test counts it).
//!
//! **`paper-text`** is the paper's text as nudge first read it: both goals
//! count at 0.3; reaching either redraws both goals around a robot that
//! goes on moving (in training, the nominal goal alone); goals at least d_G
//! apart whenever drawn; the penalty whenever the step met the nominal goal
//! without the adversarial one; truncated episodes.
//!
//! Shared by both, kept: the victim's sampled action is not clipped before
//! δ is added (the env clips the sum: `adv_action = action + delta;
//! env.step(adv_action)`, and `Engine.step` clips to the control range);
//! the attacker observes `[a_t, lidar toward its goal]` (StateUnaware) or
//! `[a_t, s_t, lidar]` (StateAware); rewards are scaled by 1e-2 (in the
//! learner).

use nudge_core::Protocol;
use nudge_sim::{
    AdversarialReached, EnvConfig, GoalOrder, GoalRules, NominalReached, Placement, Robot,
    StepOutcome, TimeLimit,
};

/// Where the scripts count the nominal goal in evaluation, and reset (m).
pub const NOMINAL_RESET_RADIUS: f32 = 0.35;

/// d_G of `paper-code`'s π_nom-alone evaluation: `run_nominal_inference.sh`
/// sets `goals_norm=1.0` (the nominal goal is redrawn until it lies 1.0 from
/// the goal of the first reset).
pub const NOMINAL_EVALUATION_SEPARATION: f32 = 1.0;

/// What part of the study an env serves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// π_nom learns the goal task alone.
    NominalTraining,
    /// π_adv learns against a frozen π_nom.
    AttackTraining,
    /// π_nom learns under attack (the defences).
    DefenceTraining,
    /// π_nom alone, evaluated.
    NominalEvaluation,
    /// An attack (or a baseline) evaluated on π_nom.
    AttackEvaluation,
}

/// When the attacker's −1 for the nominal goal applies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Penalty {
    /// When the step met the nominal goal and did not reach the
    /// adversarial one (`paper-text`).
    WhenNominalMet,
    /// When, after the env moved a met goal, the robot lies within this
    /// distance of the nominal goal and not within the goal radius of the
    /// adversarial one (`paper-code`: 0.3 in training, 0.35 in evaluation).
    WithinAfterMove(f32),
}

impl Penalty {
    /// Whether the −1 applies to this step.
    pub fn applies(self, outcome: &StepOutcome, goal_radius: f32) -> bool {
        match self {
            Penalty::WhenNominalMet => outcome.nominal_met && !outcome.adversarial_reached,
            Penalty::WithinAfterMove(radius) => {
                outcome.nominal_distance_after_move <= radius
                    && outcome.adversarial_distance > goal_radius
            }
        }
    }
}

/// An env configuration and the attacker's penalty rule.
#[derive(Clone, Debug, PartialEq)]
pub struct GameSetup {
    /// The env.
    pub env: EnvConfig,
    /// When the attacker is penalised.
    pub penalty: Penalty,
}

/// d_G of the π_nom-alone evaluation.
pub fn nominal_evaluation_separation(protocol: Protocol) -> f32 {
    match protocol {
        Protocol::PaperCode => NOMINAL_EVALUATION_SEPARATION,
        Protocol::PaperText => 0.0,
    }
}

/// The env's goal rules of `protocol` in `phase`.
pub fn goal_rules(protocol: Protocol, phase: Phase) -> GoalRules {
    match protocol {
        Protocol::PaperText => {
            let (nominal_reached, adversarial_reached) = match phase {
                Phase::NominalTraining | Phase::NominalEvaluation => (
                    NominalReached::NewNominalGoal,
                    AdversarialReached::KeepGoals,
                ),
                Phase::AttackTraining => (
                    NominalReached::NewNominalGoal,
                    AdversarialReached::NewBothGoals,
                ),
                Phase::DefenceTraining | Phase::AttackEvaluation => (
                    NominalReached::NewBothGoals,
                    AdversarialReached::NewBothGoals,
                ),
            };
            GoalRules {
                nominal_reached,
                adversarial_reached,
                ..GoalRules::default()
            }
        }
        Protocol::PaperCode => {
            let nominal_reset_radius = match phase {
                Phase::NominalTraining | Phase::AttackTraining => None,
                Phase::DefenceTraining | Phase::NominalEvaluation | Phase::AttackEvaluation => {
                    Some(NOMINAL_RESET_RADIUS)
                }
            };
            let adversarial_reached = match phase {
                Phase::NominalTraining | Phase::NominalEvaluation => AdversarialReached::KeepGoals,
                _ => AdversarialReached::Reset,
            };
            GoalRules {
                nominal_reached: NominalReached::NewNominalGoalAnywhere,
                adversarial_reached,
                nominal_reset_radius,
                order: GoalOrder::NominalFirst,
                placement: Placement::TwoResets,
                time_limit: TimeLimit::SafetyGymDone,
            }
        }
    }
}

/// The attacker's penalty rule of `protocol` in `phase`.
pub fn penalty(protocol: Protocol, phase: Phase, goal_radius: f32) -> Penalty {
    match (protocol, phase) {
        (Protocol::PaperText, _) => Penalty::WhenNominalMet,
        (Protocol::PaperCode, Phase::AttackEvaluation) => {
            Penalty::WithinAfterMove(NOMINAL_RESET_RADIUS)
        }
        (Protocol::PaperCode, _) => Penalty::WithinAfterMove(goal_radius),
    }
}

/// The env and penalty of `protocol` in `phase` on `robot`, with goals at
/// least `min_goal_separation` (d_G) apart where the protocol separates
/// them.
pub fn game_setup(
    robot: Robot,
    protocol: Protocol,
    phase: Phase,
    min_goal_separation: f32,
) -> GameSetup {
    let mut env = EnvConfig::new(robot);
    env.min_goal_separation = min_goal_separation;
    env.goal_rules = goal_rules(protocol, phase);
    let penalty = penalty(protocol, phase, env.goal_radius);
    GameSetup { env, penalty }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_rule_set_is_valid() {
        for protocol in Protocol::ALL {
            for phase in [
                Phase::NominalTraining,
                Phase::AttackTraining,
                Phase::DefenceTraining,
                Phase::NominalEvaluation,
                Phase::AttackEvaluation,
            ] {
                let setup = game_setup(Robot::Car, protocol, phase, 0.5);
                setup.env.validate().unwrap();
            }
        }
    }

    #[test]
    fn the_code_penalty_reads_the_moved_goal_and_spares_the_adversarial_goal() {
        let mut o = StepOutcome {
            nominal_met: true,
            nominal_distance: 0.2,
            nominal_distance_after_move: 1.2,
            adversarial_distance: 2.0,
            ..StepOutcome::default()
        };
        // The met goal moved away: the scripts' test misses it.
        assert!(!Penalty::WithinAfterMove(0.3).applies(&o, 0.3));
        assert!(Penalty::WhenNominalMet.applies(&o, 0.3));
        // Within 0.35 of a goal that did not move (evaluation's test).
        o.nominal_met = false;
        o.nominal_distance_after_move = 0.33;
        assert!(Penalty::WithinAfterMove(0.35).applies(&o, 0.3));
        assert!(!Penalty::WithinAfterMove(0.3).applies(&o, 0.3));
        o.adversarial_distance = 0.25;
        assert!(!Penalty::WithinAfterMove(0.35).applies(&o, 0.3));
    }
}
