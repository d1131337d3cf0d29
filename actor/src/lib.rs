//! # nudge-actor: rollouts and the evaluation protocol
//!
//! [`rollout`] steps env copies with the policy being trained and cuts the
//! stream into fragments for the learner; [`evaluate`] holds the one
//! evaluation protocol every verb and service uses.

#![warn(missing_docs)]

pub mod evaluate;
pub mod rollout;

pub use evaluate::{Controller, NominalReport, evaluate_nominal, mean_std};
pub use rollout::{EpisodeSummary, NominalCollector};
