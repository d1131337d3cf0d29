//! # nudge-policy: networks, Gaussian policy, normaliser, checkpoints
//!
//! Shared by the actor, the learner and the policy server:
//!
//! - [`mlp`]: tanh MLPs with batched, allocation-free forward and backward
//!   passes and orthogonal initialisation;
//! - [`actor_critic`]: a Gaussian policy (mean network, state-independent
//!   log std) with a separate value network, acting in batches;
//! - [`normalizer`]: running observation statistics, clipped to ±5;
//! - [`simd`]: the elementwise loops, compiled for the CPU and picked at
//!   run time;
//! - [`checkpoint`]: the safetensors checkpoint format (tensor names,
//!   shapes and a Python snippet are in its docs).

#![warn(missing_docs)]

pub mod actor_critic;
pub mod checkpoint;
pub mod mlp;
pub mod normalizer;
pub mod simd;

pub use actor_critic::{
    ActMode, ActWorkspace, ActorCritic, Architecture, gaussian_entropy, gaussian_log_prob,
};
pub use checkpoint::{Checkpoint, CheckpointError, CheckpointMeta, OptimizerState};
pub use mlp::{GEMM_DEPTH_BLOCK, GradMode, Mlp, MlpGrads, MlpWorkspace};
pub use normalizer::ObsNormalizer;
