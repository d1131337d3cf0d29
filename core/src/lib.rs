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
//! - [`fragment`]: the rollout [`Fragment`] an actor sends the learner;
//! - [`episode`]: the statistics of one finished episode, [`EpisodeStats`];
//! - [`store`]: a run's folder ([`StoreLayout`]: which file is where) and
//!   the one record the learner writes there per update ([`MetricsRow`]).
//!
//! Every enum here parses with [`std::str::FromStr`] and prints with
//! [`std::fmt::Display`]; files and the command line use those names, the
//! wire protocol its own enums.

#![warn(missing_docs)]

pub mod budget;
pub mod episode;
pub mod fragment;
pub mod job;
pub mod store;

pub use budget::{Budget, BudgetPlan, Curriculum, Norm};
pub use episode::{EpisodeStats, mean_std};
pub use fragment::Fragment;
pub use job::{ActorJob, Defence, FrozenPolicy, JobKind, Variant};
pub use nudge_sim::Robot;
pub use store::{Metric, MetricsRow, StoreLayout, StoreLock};
