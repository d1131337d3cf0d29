//! # nudge-sim: Safety Gym's Point-Goal and Car-Goal on rapier2d
//!
//! Pure, synchronous environments that behave like Safety Gym's Goal level 0
//! (the level the paper attacks) and run two orders of magnitude faster.
//! Each robot is one rapier2d rigid body (rapier resolves wall contacts)
//! moved as [`body`] computes: the Point by MuJoCo's own equations of
//! `point.xml`, integrated as MuJoCo integrates them, the Car by forces
//! where its contacts are, whose constants are fitted to MuJoCo's recorded
//! response ([`robot`]). Both are checked against MuJoCo's recordings
//! ([`calibration`]): constant commands, changing commands and closed-loop
//! replays, and command shapes held out of every fit.
//!
//! One env step lasts as long as Safety Gym's: 0.02 s for the Point and
//! 0.04 s for the Car ([`Robot::step_seconds`]: ten MuJoCo frames of each
//! robot's own timestep), and the sensors report SI units over it.
//!
//! ## The task
//!
//! Goals are placed in `[-2, 2]²` with Safety Gym's keep-outs ([`goals`]);
//! a goal is met within 0.3 m. The nominal reward is
//! `(d_{t-1} − d_t) + 1[met]`; by default meeting the nominal goal draws a
//! new one. Every episode also carries an **adversarial goal**, placed the
//! same way and (by default) at least `min_goal_separation` (d_G) from the
//! nominal goal; each step reports the distance to both goals and whether
//! each was reached ([`StepOutcome`]). Episodes end after 1000 steps. What
//! reaching a goal does, how layouts are placed and how the time limit
//! ends an episode are [`GoalRules`] (the study's two protocols set them
//! differently).
//!
//! ## Observation layout (`OBS_DIM` = 28 `f32`, body frame)
//!
//! | index | sensor | components | units |
//! | --- | --- | --- | --- |
//! | 0–2 | accelerometer | x (forward), y (left), z (about 9.81, gravity) | m/s² |
//! | 3–5 | velocimeter | x, y, z (Point: 0) | m/s |
//! | 6–8 | gyro | x, y (Point: 0), z (turning rate) | rad/s |
//! | 9–11 | magnetometer | x, y, z (Point: 0); world field (0, −0.5) | a.u. |
//!
//! The readings are MuJoCo's ([`sensors`]): where MuJoCo's contacts make a
//! channel chatter (the Car's accelerometer, gyro x, y, velocimeter and
//! magnetometer z) or read something other than the rigid body's
//! kinematics (the Point's accelerometer y: its turning servo's reaction),
//! it reads a fit on the motion plus MuJoCo's own recorded residuals;
//! [`Sensors::Ideal`] gives the exact kinematics instead.
//! | 12–27 | nominal-goal pseudo-lidar | bins 0–15 by bearing, counter-clockwise from the heading | 1 − d/16 |
//!
//! The same lidar toward any point is [`pseudo_lidar`] (the attacker sees
//! the adversarial goal through it). Actions are 2 `f32` in [-1, 1]:
//! Point `[push, turn]`, Car `[right wheel, left wheel]`; values outside are
//! clipped, and non-finite values are refused with [`SimError`].
//!
//! ## Vectorised envs and determinism
//!
//! [`VecEnv`] steps N copies over `N × 28` observation and `N × 2` action
//! buffers, resets copies whose episode ended, and allocates nothing per
//! step. A seed and a sequence of actions determine every observation,
//! reward and pose bit for bit; copy `i` of a `VecEnv` seeded `s` is the
//! single [`Env`] seeded [`copy_seed`]`(s, i)`.

#![warn(missing_docs)]

pub mod arena;
pub mod body;
pub mod calibration;
pub mod car_model;
mod env;
mod error;
pub mod goal_rules;
pub mod goals;
pub mod lidar;
pub mod open_loop;
pub mod pursuit;
pub mod render;
pub mod robot;
pub mod sensors;
mod vec_env;

pub use arena::{Arena, Pillar};
pub use body::{Pose, RobotBody};
pub use env::{ACTION_DIM, Env, EnvConfig, OBS_DIM, SENSOR_DIM, StepOutcome};
pub use error::SimError;
pub use goal_rules::{
    AdversarialReached, GoalOrder, GoalRules, NominalReached, Placement, TimeLimit,
};
pub use lidar::{LIDAR_BINS, LIDAR_MAX_DIST, pseudo_lidar};
pub use pursuit::{RobotState, pursuit_action};
pub use robot::{
    CarDynamics, CarParams, FRAMES_PER_STEP, PointParams, Robot, RobotParams, dynamics_revision,
};
pub use sensors::Sensors;
pub use vec_env::{VecEnv, copy_seed};
