//! Open-loop rollouts from the reference start pose, reported the way the
//! calibration data is: displacement in the initial body frame and
//! accumulated (unwrapped) yaw.

use crate::arena::Arena;
use crate::body::{Pose, RobotBody};
use crate::robot::RobotParams;

/// One row of an open-loop rollout.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OpenLoopRow {
    /// Steps taken so far (1 after the first action).
    pub step: u32,
    /// Displacement along the initial heading (m).
    pub forward: f32,
    /// Displacement to the initial left (m).
    pub left: f32,
    /// Accumulated heading change (rad, counter-clockwise positive).
    pub yaw: f32,
    /// World x (m).
    pub x: f32,
    /// World y (m).
    pub y: f32,
    /// World heading (rad, in (-π, π]).
    pub heading: f32,
}

/// The reference start pose: the origin, facing +x, at rest.
pub const START_POSE: Pose = Pose {
    x: 0.0,
    y: 0.0,
    heading: 0.0,
};

/// Steps a robot from [`START_POSE`] through `actions` (each clipped to
/// [-1, 1]; non-finite values must be refused by the caller) and returns one
/// row per step.
pub fn open_loop_rollout(params: RobotParams, actions: &[[f32; 2]]) -> Vec<OpenLoopRow> {
    let mut body = RobotBody::new(params, &Arena::default());
    body.reset_to(START_POSE);
    let (sin0, cos0) = START_POSE.heading.sin_cos();
    let mut yaw = 0.0f32;
    let mut last_heading = START_POSE.heading;
    let mut rows = Vec::with_capacity(actions.len());
    for (i, a) in actions.iter().enumerate() {
        body.step([a[0].clamp(-1.0, 1.0), a[1].clamp(-1.0, 1.0)]);
        let p = body.pose();
        let turn = p.heading - last_heading;
        yaw += turn.sin().atan2(turn.cos());
        last_heading = p.heading;
        let dx = p.x - START_POSE.x;
        let dy = p.y - START_POSE.y;
        rows.push(OpenLoopRow {
            step: i as u32 + 1,
            forward: cos0 * dx + sin0 * dy,
            left: -sin0 * dx + cos0 * dy,
            yaw,
            x: p.x,
            y: p.y,
            heading: p.heading,
        });
    }
    rows
}
