//! # nudge-actor: the attack game, rollouts and the evaluation protocol
//!
//! [`game`] is the attack game, and [`protocol`] the rules of the
//! study's two protocols (paper-code, paper-text) it is played by;
//! [`evasion`] the victim's detector as the game runs it for an attacker
//! that knows it; [`rollout`] steps env copies with the
//! policy being trained (π_nom, or π_adv against a victim whose actions
//! come from outside) and cuts the stream into fragments for the learner;
//! [`round`] drives one fragment round as questions for the frozen policy,
//! with no network;
//! [`detection`] fits a detector on a victim's clean episodes and measures it
//! against an attack, through that same evaluation;
//! [`evaluate`] holds the one evaluation protocol every verb and service
//! uses, and [`report`] its one report; [`trajectory`] what it shows step
//! by step (observers, and the trajectory file's writer). The words it shares with the learner (jobs, budgets, fragments,
//! episode statistics) come from `nudge-core`.

#![warn(missing_docs)]

pub mod detection;
mod error;
pub mod evaluate;
pub mod evasion;
pub mod game;
pub mod protocol;
pub mod report;
pub mod rollout;
pub mod round;
pub mod trajectory;

pub use error::ActorError;
pub use evaluate::{
    AttackEvaluation, Attacker, Controller, NominalReport, PAPER_SEPARATIONS, evaluate_nominal,
    evaluate_nominal_observed,
};
pub use evasion::EvasionReward;
pub use game::{AttackGame, adversary_reward};
pub use protocol::{GameSetup, Penalty, Phase, game_setup};
pub use report::{AttackerChoice, Baseline, EvaluationReport, Measure, SeparationResult, Summary};
pub use rollout::{NominalCollector, RolloutWorker};
pub use round::{Query, Round, RoundOutput, RoundStep};
