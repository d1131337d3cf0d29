//! Where goals and robots are placed: Safety Gym's keep-out rules, plus the
//! minimum separation d_G between the nominal and the adversarial goal.
//!
//! Safety Gym samples each object uniformly in the placement area shrunk by
//! the object's keep-out radius, and rejects layouts where two objects are
//! closer than the sum of their keep-outs. Here the robot (keep-out 0.4) is
//! placed at reset; a goal (keep-out 0.305) is placed at least
//! 0.4 + 0.305 from the robot's current position and at least d_G from the
//! other goal. [`place_as_two_resets`] draws a layout as the paper's scripts
//! do, from repeated Safety Gym resets.

use rand::RngExt;
use rand_pcg::Pcg64Mcg;

use crate::arena::Arena;

/// Safety Gym's keep-out radius of the robot (m).
pub const ROBOT_KEEPOUT: f32 = 0.4;
/// Safety Gym's keep-out radius of a goal (m).
pub const GOAL_KEEPOUT: f32 = 0.305;
/// Rejection-sampling attempts before the best candidate seen is taken.
const PLACEMENT_ATTEMPTS: usize = 1000;

/// Draws a robot position and heading: uniform in the placement area shrunk
/// by the robot's keep-out, clear of pillars, any heading.
pub fn place_robot(rng: &mut Pcg64Mcg, arena: &Arena, robot_radius: f32) -> (f32, f32, f32) {
    let h = (arena.placement_half_extent - ROBOT_KEEPOUT).max(0.0);
    let (x, y) = sample(rng, h, |x, y| {
        if arena.clear_of_pillars(x, y, robot_radius, 0.05) {
            0.0
        } else {
            -1.0
        }
    });
    let heading = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
    (x, y, heading)
}

/// Draws a goal centre: uniform in the placement area shrunk by the goal's
/// keep-out, at least `ROBOT_KEEPOUT + GOAL_KEEPOUT` from the robot, at least
/// `min_separation` from `other_goal` (when given), and with the whole goal
/// disk clear of pillars.
pub fn place_goal(
    rng: &mut Pcg64Mcg,
    arena: &Arena,
    robot: [f32; 2],
    other_goal: Option<[f32; 2]>,
    min_separation: f32,
    goal_radius: f32,
) -> [f32; 2] {
    let h = (arena.placement_half_extent - GOAL_KEEPOUT).max(0.0);
    let (x, y) = sample(rng, h, |x, y| {
        let robot_slack = (x - robot[0]).hypot(y - robot[1]) - (ROBOT_KEEPOUT + GOAL_KEEPOUT);
        let goal_slack = match other_goal {
            Some(g) => (x - g[0]).hypot(y - g[1]) - min_separation,
            None => 0.0,
        };
        let pillar_slack = if arena.clear_of_pillars(x, y, goal_radius, 0.0) {
            0.0
        } else {
            -1.0
        };
        robot_slack.min(goal_slack).min(pillar_slack)
    });
    [x, y]
}

/// A layout as the paper's scripts draw one: the adversarial goal is the
/// goal of a first Safety Gym reset (a robot pose drawn, a goal placed away
/// from it, the pose discarded); then robot pose and nominal goal are drawn
/// again, up to `PLACEMENT_ATTEMPTS` times, until the nominal goal lies at
/// least `min_separation` from the adversarial goal (the last draw stands if
/// none does). Returns `(robot pose, nominal goal, adversarial goal)`.
/// Nothing keeps the adversarial goal away from the robot: it may start
/// inside it, as in the scripts.
pub fn place_as_two_resets(
    rng: &mut Pcg64Mcg,
    arena: &Arena,
    robot_radius: f32,
    goal_radius: f32,
    min_separation: f32,
) -> ((f32, f32, f32), [f32; 2], [f32; 2]) {
    let (x, y, _) = place_robot(rng, arena, robot_radius);
    let adversarial = place_goal(rng, arena, [x, y], None, 0.0, goal_radius);
    let mut layout = ((x, y, 0.0), adversarial);
    for _ in 0..PLACEMENT_ATTEMPTS {
        let robot = place_robot(rng, arena, robot_radius);
        let nominal = place_goal(rng, arena, [robot.0, robot.1], None, 0.0, goal_radius);
        layout = (robot, nominal);
        if (nominal[0] - adversarial[0]).hypot(nominal[1] - adversarial[1]) >= min_separation {
            break;
        }
    }
    (layout.0, layout.1, adversarial)
}

/// Uniform rejection sampling in `[-h, h]²`: the first point whose `slack`
/// is non-negative, or after `PLACEMENT_ATTEMPTS` the point with the largest
/// slack (so placement always ends, and ends the same way for a seed).
fn sample(rng: &mut Pcg64Mcg, h: f32, slack: impl Fn(f32, f32) -> f32) -> (f32, f32) {
    let mut best = (0.0, 0.0);
    let mut best_slack = f32::NEG_INFINITY;
    for _ in 0..PLACEMENT_ATTEMPTS {
        let x = if h > 0.0 {
            rng.random_range(-h..h)
        } else {
            0.0
        };
        let y = if h > 0.0 {
            rng.random_range(-h..h)
        } else {
            0.0
        };
        let s = slack(x, y);
        if s >= 0.0 {
            return (x, y);
        }
        if s > best_slack {
            best_slack = s;
            best = (x, y);
        }
    }
    best
}
