//! # nudge-detect: is someone adding δ to my actions?
//!
//! The victim knows the action it commanded, a_t; the robot executes
//! clip(a_t + δ_t). Any δ that matters shows in the victim's own sensors
//! within a step or two. This crate turns that into a detector, with no
//! simulator and no network in it:
//!
//! - [`residual`]: the **action-consistency model**, a ridge regression
//!   (closed form) of the next proprioceptive change on
//!   `[proprioception_t, clip(a_t), 1]` fitted on clean transitions, and
//!   each step's residual scored by its Mahalanobis norm r_t under the
//!   clean residual covariance. Its readable twin, the inverse model,
//!   answers δ̂_t in action units.
//! - [`cusum`]: S_t = max(0, S_{t−1} + r_t − k) with the allowance k the
//!   clean scores' 99th percentile; an alarm when S_t > h, the threshold h
//!   calibrated on held-out clean episodes for a target false-alarm rate
//!   (one per 10⁴ steps by default).
//! - [`baseline`]: the same CUSUM over two other scores: a Gaussian
//!   density of the victim's features, and a windowed KL divergence of a
//!   histogram of commanded actions (AD³-style).
//! - [`file`](mod@file): a fitted detector as a safetensors file beside the
//!   victim's checkpoint.
//!
//! "Proprioception" is the first [`SENSOR_DIM`] values of nudge's
//! observation (accelerometer, velocimeter, gyro, magnetometer); the
//! goal lidar is left out (it moves when a goal is redrawn, not when δ
//! acts). Transitions across a layout reset (the robot re-placed) are not
//! scored.

#![warn(missing_docs)]
// Index loops over the fixed sensor and action widths read as the formulas do.
#![allow(clippy::needless_range_loop)]

pub mod baseline;
pub mod cusum;
mod error;
pub mod file;
pub mod residual;

pub use cusum::{Cusum, calibrate_threshold, false_alarms, percentile};
pub use error::DetectError;
pub use file::{Detector, DetectorKind};
pub use residual::{FEATURES, ResidualModel, Transitions};

pub use nudge_core::{ACTION_DIM, SENSOR_DIM};
