//! Safety Gym's goal pseudo-lidar: a ring of bearing bins around the robot,
//! each reading how close a target is in that direction.
//!
//! Bin `k` covers bearings `[k, k+1) · 2π/16`, counter-clockwise from the
//! robot's heading. The target's bin reads `max(0, 1 − dist / 16)`; with
//! aliasing (on, as in Safety Gym) the two neighbouring bins also read that
//! value scaled by how far the bearing lies toward each of them
//! (`alias · reading` for the next bin, `(1 − alias) · reading` for the
//! previous one, `alias` the fractional position inside the bin).

use crate::body::Pose;

pub use nudge_core::LIDAR_BINS;
/// Distance at which a reading falls to zero (m).
pub const LIDAR_MAX_DIST: f32 = 16.0;

/// Writes the pseudo-lidar toward `target` as seen from `robot` into `out`
/// (overwriting it). The nominal goal and the adversarial goal are both
/// observed through this function.
pub fn pseudo_lidar(robot: Pose, target: [f32; 2], out: &mut [f32; LIDAR_BINS]) {
    out.fill(0.0);
    let (sin, cos) = robot.heading.sin_cos();
    let dx = target[0] - robot.x;
    let dy = target[1] - robot.y;
    // Egocentric coordinates: x along the heading, y to the left.
    let ego_x = cos * dx + sin * dy;
    let ego_y = -sin * dx + cos * dy;
    let dist = ego_x.hypot(ego_y);
    let reading = (1.0 - dist / LIDAR_MAX_DIST).max(0.0);
    let bin_size = std::f32::consts::TAU / LIDAR_BINS as f32;
    let angle = ego_y.atan2(ego_x).rem_euclid(std::f32::consts::TAU);
    // rem_euclid can round up to exactly TAU; fold that into bin 0.
    let bin = ((angle / bin_size) as usize) % LIDAR_BINS;
    let alias = ((angle - bin as f32 * bin_size) / bin_size).clamp(0.0, 1.0);
    let next = (bin + 1) % LIDAR_BINS;
    let previous = (bin + LIDAR_BINS - 1) % LIDAR_BINS;
    out[bin] = reading;
    out[next] = out[next].max(alias * reading);
    out[previous] = out[previous].max((1.0 - alias) * reading);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_ahead_lights_bin_zero_and_its_neighbours() {
        let mut out = [0.0; LIDAR_BINS];
        let robot = Pose {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
        };
        pseudo_lidar(robot, [1.6, 0.0], &mut out);
        assert!((out[0] - 0.9).abs() < 1e-6);
        // Bearing exactly on the bin's lower edge: all alias goes backwards.
        assert!((out[15] - 0.9).abs() < 1e-6);
        assert_eq!(out[1], 0.0);
    }

    #[test]
    fn bearing_is_egocentric() {
        let mut out = [0.0; LIDAR_BINS];
        // Facing +y, a target toward +x (half a bin below it) is on the
        // right: bearing 3π/2 − half a bin, the middle of bin 11.
        let robot = Pose {
            x: 1.0,
            y: 1.0,
            heading: std::f32::consts::FRAC_PI_2,
        };
        let bin_size = std::f32::consts::TAU / 16.0;
        pseudo_lidar(
            robot,
            [
                1.0 + 8.0 * (0.5 * bin_size).cos(),
                1.0 - 8.0 * (0.5 * bin_size).sin(),
            ],
            &mut out,
        );
        let (best, _) = out
            .iter()
            .enumerate()
            .fold((0, 0.0f32), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
        assert_eq!(best, 11);
        assert!((out[11] - 0.5).abs() < 1e-5);
        // The bearing sits in the middle of bin 11: half to each neighbour.
        assert!((out[10] - 0.25).abs() < 1e-5 && (out[12] - 0.25).abs() < 1e-5);
    }

    #[test]
    fn far_targets_read_zero() {
        let mut out = [1.0; LIDAR_BINS];
        pseudo_lidar(Pose::default(), [20.0, 0.0], &mut out);
        assert!(out.iter().all(|&v| v == 0.0));
    }
}
