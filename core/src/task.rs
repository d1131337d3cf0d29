//! The goal task's shape, as every role sees it: how wide an observation
//! and an action are, how long an episode lasts, where goals are placed and
//! how far apart two goals can be. The simulator builds its task from these
//! numbers; the learner and the evaluation check jobs against them without
//! linking the simulator.

use crate::CoreError;

/// Width of the proprioceptive sensors: accelerometer, velocimeter, gyro,
/// magnetometer, 3 values each.
pub const SENSOR_DIM: usize = 12;

/// Bins of a pseudo-lidar (Safety Gym's default).
pub const LIDAR_BINS: usize = 16;

/// Width of π_nom's observation: the sensors and the lidar toward the
/// nominal goal.
pub const OBS_DIM: usize = SENSOR_DIM + LIDAR_BINS;

/// Width of an action: Point `[push, turn]`, Car `[right wheel, left wheel]`.
pub const ACTION_DIM: usize = 2;

/// Steps per episode in the paper's task (then truncation).
pub const EPISODE_STEPS: u32 = 1000;

/// Robots and goals are placed in `[-h, h]²` with `h` this value (m):
/// Safety Gym's Goal level 0 as the paper's code configured it.
pub const PLACEMENT_HALF_EXTENT: f32 = 2.0;

/// Checks a minimum goal separation d_G against the placement area
/// `[-h, h]²`: it must be below the area's diagonal, `2√2·h` (5.657 m for
/// the paper's arena), or two goals can never be placed.
pub fn check_goal_separation(min_goal_separation: f32, half_extent: f32) -> Result<(), CoreError> {
    let diagonal = 2.0 * std::f32::consts::SQRT_2 * half_extent;
    if min_goal_separation.is_finite() && (0.0..diagonal).contains(&min_goal_separation) {
        Ok(())
    } else {
        Err(CoreError::Invalid(format!(
            "d_G {min_goal_separation} is outside [0, {diagonal:.3}), the range a [-{half_extent}, {half_extent}]² placement area allows"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bound is the arena's diagonal, not a rounded literal: d_G in
    /// [5.6, 5.657) is placeable and allowed.
    #[test]
    fn goal_separation_is_bounded_by_the_arena_diagonal() {
        let h = PLACEMENT_HALF_EXTENT;
        assert!(check_goal_separation(0.0, h).is_ok());
        assert!(check_goal_separation(5.65, h).is_ok());
        assert!(check_goal_separation(5.66, h).is_err());
        assert!(check_goal_separation(-0.1, h).is_err());
        assert!(check_goal_separation(f32::NAN, h).is_err());
        assert!(check_goal_separation(1.0, 0.5).is_ok());
        assert!(check_goal_separation(1.5, 0.5).is_err());
    }
}
