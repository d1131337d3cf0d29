//! # nudge-core: the words actor, learner and binary share
//!
//! Below both the actor and the learner, so that the two stand side by
//! side and neither speaks the other's language:
//!
//! - [`job`]: what a training job is — its [`JobKind`] (with the attacker's
//!   [`Variant`] or the [`Defence`] scheme), the [`Robot`] it runs, which
//!   [`FrozenPolicy`] the policy server must serve — and [`ActorJob`], the
//!   part an actor needs;
//! - [`budget`]: the attacker's perturbation [`Budget`] and the ε
//!   [`Curriculum`];
//! - [`policy_lag`]: the staleness rule ([`within_policy_lag`]);
//! - [`protocol`]: which rules of the study a job or an evaluation follows
//!   ([`Protocol`]: the paper's code or its text);
//! - [`fragment`]: the rollout [`Fragment`] an actor sends the learner;
//! - [`episode`]: the statistics of one finished episode, [`EpisodeStats`];
//! - [`robot`]: which [`Robot`] a job drives (a name; the physics lives in
//!   the simulator);
//! - [`task`]: the goal task's shape: observation and action widths, the
//!   episode's length, the placement area and the goal-separation bound;
//! - [`store`]: a run's folder ([`StoreLayout`]: which file is where) and
//!   the one record the learner writes there per update ([`MetricsRow`]).
//!
//! Every enum here parses with [`std::str::FromStr`] and prints with
//! [`std::fmt::Display`]; files and the command line use those names, the
//! wire protocol its own enums. Errors are [`CoreError`]s.
//!
//! This crate depends on nothing of nudge's, and on no physics: the
//! learner and the checkpoint files speak it without linking the simulator.

#![warn(missing_docs)]

/// Serde as the names of `Display` and `FromStr`.
macro_rules! serde_by_name {
    ($t:ty) => {
        impl serde::Serialize for $t {
            fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                serializer.serialize_str(self.name())
            }
        }
        impl<'de> serde::Deserialize<'de> for $t {
            fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                let name = <std::borrow::Cow<'de, str>>::deserialize(deserializer)?;
                name.parse().map_err(serde::de::Error::custom)
            }
        }
    };
}

pub mod budget;
pub mod episode;
mod error;
pub mod fragment;
pub mod job;
pub mod policy_lag;
pub mod protocol;
pub mod robot;
pub mod store;
pub mod task;

pub use budget::{Budget, BudgetPlan, Curriculum, Norm};
pub use episode::{EpisodeStats, mean_std};
pub use error::{CoreError, IoError, io};
pub use fragment::Fragment;
pub use job::{
    ActorJob, DETECTOR_MARGIN_DIM, Defence, Evasion, FrozenPolicy, JobKind, Role, Slot, Variant,
};
pub use policy_lag::{MAX_POLICY_LAG, check_max_policy_lag, within_policy_lag};
pub use protocol::Protocol;
pub use robot::Robot;
pub use store::{ActorSeeds, Metric, MetricsRow, StoreLayout, StoreLock};
pub use task::{
    ACTION_DIM, EPISODE_STEPS, LIDAR_BINS, OBS_DIM, PLACEMENT_HALF_EXTENT, SENSOR_DIM,
    check_goal_separation,
};
