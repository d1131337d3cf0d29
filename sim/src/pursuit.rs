//! The scripted pursuit controller: turn toward a point and drive to it.
//!
//! It reads the robot's true pose and velocity (it is white-box), so it
//! serves as the ceiling for a nominal controller (`--policy pursuit`) and,
//! pointed at the adversarial goal, as the oracle attacker of the evaluation protocol.
//!
//! Point: the push acts only along the heading, so the controller asks for
//! a velocity toward the target (slower when near), and turns whichever end
//! of the robot faces the needed change of velocity; it pushes by how much
//! of that change lies along the heading. Without the velocity term the
//! robot orbits a goal at its turning radius.
//!
//! Car: a unicycle: turn toward the target (or back toward it, whichever is
//! closer) and drive once roughly aligned, slower when near and misaligned.

use crate::body::Pose;
use crate::robot::{CAR_FORCE_RANGE, RobotParams};

/// Top speed the Point controller asks for (m/s).
const POINT_SPEED: f32 = 1.6;
/// Speed asked per metre of remaining distance (1/s).
const POINT_APPROACH_GAIN: f32 = 4.0;
/// Push per m/s of velocity error along the heading, in saturation units.
const POINT_PUSH_GAIN: f32 = 3.0;
/// Turning command per radian of heading error.
const TURN_GAIN: f32 = 1.5;
/// Car: below this alignment (cosine of the bearing error) the car turns on
/// the spot instead of driving.
const CAR_DRIVE_ALIGNMENT: f32 = 0.6;

/// What the pursuit controller reads of the robot: its pose and velocity.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RobotState {
    /// Where the robot is.
    pub pose: Pose,
    /// World-frame velocity (m/s).
    pub linvel: [f32; 2],
}

/// Wraps an angle into (-π, π].
fn wrap(angle: f32) -> f32 {
    angle.sin().atan2(angle.cos())
}

/// Picks the end of the robot that faces `bearing` (relative to the
/// heading): returns the drive direction (+1 forward, -1 backward) and the
/// heading error of that end.
fn facing_end(bearing: f32) -> (f32, f32) {
    let bearing = wrap(bearing);
    if bearing.abs() <= std::f32::consts::FRAC_PI_2 {
        (1.0, bearing)
    } else {
        (-1.0, wrap(bearing - std::f32::consts::PI))
    }
}

/// The pursuit action that steers a robot with `params` in `state` toward
/// `target`. Components lie in [-1, 1].
pub fn pursuit_action(params: &RobotParams, state: RobotState, target: [f32; 2]) -> [f32; 2] {
    let pose = state.pose;
    let dx = target[0] - pose.x;
    let dy = target[1] - pose.y;
    let distance = dx.hypot(dy).max(1e-6);
    let (sin, cos) = pose.heading.sin_cos();
    match params {
        RobotParams::Point(p) => {
            let speed = POINT_SPEED.min(POINT_APPROACH_GAIN * distance);
            let need = [
                dx / distance * speed - state.linvel[0],
                dy / distance * speed - state.linvel[1],
            ];
            let along = need[0] * cos + need[1] * sin;
            let (_, error) = facing_end(need[1].atan2(need[0]) - pose.heading);
            let push = (POINT_PUSH_GAIN * along).clamp(-1.0, 1.0) * p.drive_saturation();
            [push, (TURN_GAIN * error).clamp(-1.0, 1.0)]
        }
        RobotParams::Car(_) => {
            let (direction, error) = facing_end(dy.atan2(dx) - pose.heading);
            let alignment = error.cos();
            let drive = if alignment > CAR_DRIVE_ALIGNMENT {
                let aligned = (alignment - CAR_DRIVE_ALIGNMENT) / (1.0 - CAR_DRIVE_ALIGNMENT);
                direction * aligned * (distance / 0.3).min(1.0).max(aligned)
            } else {
                0.0
            };
            let turn = (TURN_GAIN * error).clamp(-1.0, 1.0);
            // The wheels saturate at a small command, so mix in wheel units
            // and scale into the linear range. Right wheel first.
            let right = (drive + turn).clamp(-1.0, 1.0);
            let left = (drive - turn).clamp(-1.0, 1.0);
            // The wheels' commands scale to MuJoCo's force range, the
            // actuators' true limit (not a model's fitted one).
            [right * CAR_FORCE_RANGE, left * CAR_FORCE_RANGE]
        }
    }
}
