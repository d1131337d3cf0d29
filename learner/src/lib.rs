//! # nudge-learner: PPO
//!
//! The learner's transport-free core: it takes rollout fragments and
//! returns updated networks. [`Ppo::update`] runs one update (its module
//! docs list every step); [`PpoConfig`] holds the knobs with the paper's
//! defaults; [`gae()`] and [`Adam`] are the pieces. Transport (gRPC) lives
//! elsewhere and calls into this crate.

#![warn(missing_docs)]

pub mod adam;
pub mod config;
mod error;
pub mod gae;
pub mod intake;
pub mod job;
mod minibatch;
mod pair;
pub mod ppo;
pub mod role;

pub use adam::{Adam, Grads};
pub use config::PpoConfig;
pub use error::LearnerError;
pub use gae::gae;
pub use intake::{FragmentCheck, IntakeLimits, IntakeRules, Refusal};
pub use job::{EvasionConfig, JobConfig, JobSlot, QUIET_START_LOG_STD, open_job};
pub use ppo::{Ppo, PpoSnapshot, UpdateStats};
pub use role::{Accepted, LearnerCore, LearnerSetup, LearnerStatus, Published, trained_env_steps};
