//! # nudge-actor: rollouts and the evaluation protocol
//!
//! [`game`] is the attack game; [`rollout`] steps env copies with the
//! policy being trained (π_nom, or π_adv against a victim whose actions
//! come from outside) and cuts the stream into fragments for the learner;
//! [`evaluate`] holds the one evaluation protocol every verb and service
//! uses.

#![warn(missing_docs)]

pub mod budget;
pub mod evaluate;
pub mod game;
pub mod rollout;

pub use budget::{Budget, Curriculum, Norm};
pub use evaluate::{
    AttackEvaluation, AttackReport, Attacker, Controller, EvaluationError, MAX_MIN_GOAL_SEPARATION,
    NominalReport, evaluate_nominal, mean_std,
};
pub use game::{AttackGame, Defence, Phase, Variant, adversary_reward, game_env_config};
pub use rollout::{EpisodeSummary, JobKind, NominalCollector, RolloutWorker};
