//! The sensor readings a policy sees: MuJoCo's, not an idealised robot's.
//!
//! Safety Gym's accelerometer, gyro and the z axes of its velocimeter and
//! magnetometer are not the kinematics of a rigid body on a flat floor.
//! MuJoCo reports the *instantaneous* acceleration of the sensor site, and
//! its soft contacts make the Car's chassis bounce and rock: recorded under
//! nudge's π_nom in Safety-Gymnasium's own `SafetyCarGoal0-v0`, the Car's
//! accelerometer z has std 4.5 m/s² about gravity and its gyro x, y std 0.3
//! rad/s, none of it predictable from the motion (R² ≤ 0.4). The Point's
//! accelerometer y is the reaction of its turning servo (R² 1.00 on
//! held-out episodes), not its lateral acceleration. A policy trained on
//! constant readings there keeps its first-layer weights on them at
//! initialisation, and MuJoCo's readings push it off course.
//!
//! So each *contact channel* ([`Sensors::MuJoCo`], the default) reads a
//! least-squares fit on the step's motion ([`FEATURES`]) plus a residual
//! replayed from MuJoCo's own recordings: the residual rows of the fitted
//! episodes, played in random blocks of mean length [`MEAN_BLOCK_STEPS`]
//! (a stationary bootstrap), which keeps the chatter's distribution, its
//! correlation across channels and from step to step. The Car chatters
//! more under large commands than at its wheels' saturation (where the
//! pursuit controller drives) though it moves alike, so its rows come in
//! those two classes and a step replays the class of its command. The fit, the rows and
//! the split into fitted and held-out episodes are
//! `sim/tests/data/fit_sensor_model.py`'s (it writes `sensors/fitted.rs`
//! and `sensors/{point,car}.residuals`); `tests/sensors.rs` checks the
//! resulting statistics against the recorded ones, channel by channel.
//! The other channels (velocimeter x, y, gyro z, magnetometer x, y) are
//! exact kinematics in MuJoCo as here.
//!
//! The residual stream has its own random generator, seeded from the env's
//! seed, so a seed places the same layouts with either sensor model.

use rand::{Rng, RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::body::RobotBody;
use crate::env::SENSOR_DIM;
use crate::robot::Robot;

pub mod channel_statistics;
// Generated (one line per row of coefficients), left as the script writes it.
#[rustfmt::skip]
mod fitted;

/// Which readings the sensors report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Sensors {
    /// MuJoCo's: contact channels fitted to Safety-Gymnasium's recorded
    /// readings, with its recorded chatter replayed.
    #[default]
    MuJoCo,
    /// A rigid body's exact kinematics: the accelerometer reads the step's
    /// mean acceleration (z: gravity), gyro x, y and the velocimeter's and
    /// magnetometer's z read 0. For measuring what the sensors change.
    Ideal,
}

/// The motion features each contact channel is fitted on, in the order of
/// the fitted coefficients: `one`; the step's mean acceleration in the body
/// frame (forward, left; m/s²); the velocity at the step's end (forward,
/// left; m/s) and turning rate (rad/s); turning rate × forward speed; the
/// turning rate's change over the step (rad/s²); the executed actions of
/// the last step and of the one before; |forward speed|; |turning rate|;
/// `turn_servo` = clip(gain · (last action 1 − gear · turning rate), ±1),
/// the Point's turning servo's saturating force.
pub const FEATURES: [&str; 15] = [
    "one",
    "acceleration_forward",
    "acceleration_left",
    "speed_forward",
    "speed_left",
    "yaw_rate",
    "yaw_rate_times_speed_forward",
    "yaw_acceleration",
    "last_action_0",
    "last_action_1",
    "earlier_action_0",
    "earlier_action_1",
    "abs_speed_forward",
    "abs_yaw_rate",
    "turn_servo",
];

/// Mean length (steps) of a replayed block of residual rows: long enough
/// that the step-to-step correlation of the rows survives (a jump every
/// 25 steps on average scales it by 0.96), short enough that an episode
/// replays ~40 different stretches of MuJoCo's recordings.
pub const MEAN_BLOCK_STEPS: u32 = 25;

/// One robot's fitted contact model.
struct ContactModel {
    channels: &'static [usize],
    /// Per command class (small, large), per contact channel.
    coefficients: [&'static [[f32; FEATURES.len()]]; 2],
    episode_rows: &'static [usize],
    /// Rows `0..small_command_rows` were recorded under small commands,
    /// the rest under large ones.
    small_command_rows: usize,
    /// The larger |action| component above which a step is a large
    /// command's.
    large_command: f32,
    /// Residual rows, `rows × channels.len()` little-endian `f32`.
    residuals: &'static [u8],
}

static POINT: ContactModel = ContactModel {
    channels: &fitted::POINT_CHANNELS,
    coefficients: [
        &fitted::POINT_COEFFICIENTS[0],
        &fitted::POINT_COEFFICIENTS[1],
    ],
    episode_rows: &fitted::POINT_EPISODE_ROWS,
    small_command_rows: fitted::POINT_SMALL_COMMAND_ROWS,
    large_command: fitted::POINT_LARGE_COMMAND,
    residuals: include_bytes!("sensors/point.residuals"),
};

static CAR: ContactModel = ContactModel {
    channels: &fitted::CAR_CHANNELS,
    coefficients: [&fitted::CAR_COEFFICIENTS[0], &fitted::CAR_COEFFICIENTS[1]],
    episode_rows: &fitted::CAR_EPISODE_ROWS,
    small_command_rows: fitted::CAR_SMALL_COMMAND_ROWS,
    large_command: fitted::CAR_LARGE_COMMAND,
    residuals: include_bytes!("sensors/car.residuals"),
};

impl ContactModel {
    fn of(robot: Robot) -> &'static ContactModel {
        match robot {
            Robot::Point => &POINT,
            Robot::Car => &CAR,
        }
    }

    fn rows(&self) -> usize {
        self.episode_rows.iter().sum()
    }

    /// The command class of a step under `action`: 0 small, 1 large.
    fn class(&self, action: [f32; 2]) -> usize {
        let command = action[0].abs().max(action[1].abs());
        usize::from(command > self.large_command || self.small_command_rows == 0)
    }

    /// The rows of the class a step under `action` replays.
    fn class_rows(&self, action: [f32; 2]) -> std::ops::Range<usize> {
        match self.class(action) {
            0 => 0..self.small_command_rows,
            _ => self.small_command_rows..self.rows(),
        }
    }

    fn residual(&self, row: usize, channel: usize) -> f32 {
        let at = (row * self.channels.len() + channel) * 4;
        let bytes = &self.residuals[at..at + 4];
        f32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])
    }

    /// The first row past the end of the episode that holds `row`.
    fn episode_end(&self, row: usize) -> usize {
        let mut end = 0;
        for &n in self.episode_rows {
            end += n;
            if row < end {
                return end;
            }
        }
        end
    }
}

/// The motion the contact channels are fitted on, at a step's end.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// The step's mean acceleration in the body frame (forward, left; m/s²).
    pub acceleration: [f32; 2],
    /// The velocity in the body frame (forward, left; m/s).
    pub velocity: [f32; 2],
    /// The turning rate at the step's end (rad/s).
    pub yaw_rate: f32,
}

impl Motion {
    /// The motion of `body` after its last step (MuJoCo's features are
    /// instantaneous: the turning rate is the one at the step's end).
    pub fn of(body: &RobotBody) -> Self {
        Motion {
            acceleration: body.acceleration_body_frame(),
            velocity: body.velocity_body_frame(),
            yaw_rate: body.yaw_rate_at_step_end(),
        }
    }
}

/// The sensor readings of one env copy, updated once per step.
pub struct SensorReadings {
    kind: Sensors,
    model: &'static ContactModel,
    step_seconds: f32,
    rng: Pcg64Mcg,
    /// The residual row replayed this step, and the end of its episode.
    row: usize,
    row_episode_end: usize,
    last_action: [f32; 2],
    earlier_action: [f32; 2],
    last_yaw_rate: f32,
    readings: [f32; SENSOR_DIM],
}

/// Seeds the residual stream apart from the env's layout stream.
const SENSOR_STREAM: u64 = 0x5E45_0A5E_D0C4_A7E5;

impl SensorReadings {
    /// Readings of `kind` for `robot`, their residual stream seeded from
    /// the env's `seed`.
    pub fn new(kind: Sensors, robot: Robot, step_seconds: f32, seed: u64) -> Self {
        let model = ContactModel::of(robot);
        SensorReadings {
            kind,
            model,
            step_seconds,
            rng: Pcg64Mcg::seed_from_u64(seed ^ SENSOR_STREAM),
            row: 0,
            row_episode_end: model.episode_end(0),
            last_action: [0.0; 2],
            earlier_action: [0.0; 2],
            last_yaw_rate: 0.0,
            readings: [0.0; SENSOR_DIM],
        }
    }

    /// The readings of the robot just placed at rest.
    pub fn reset(&mut self, body: &RobotBody) {
        self.last_action = [0.0; 2];
        self.earlier_action = [0.0; 2];
        self.last_yaw_rate = 0.0;
        self.jump();
        body.write_sensors(&mut self.readings);
        self.compose(Motion::of(body));
    }

    /// The readings after `body` moved one step under `action` (clipped).
    pub fn after_step(&mut self, body: &RobotBody, action: [f32; 2]) {
        self.advance(action);
        body.write_sensors(&mut self.readings);
        self.compose(Motion::of(body));
    }

    /// The readings after a step of recorded motion under `action`: the
    /// contact channels modelled on `motion`, the others as `recorded`
    /// (how `tests/sensors.rs` runs the model on MuJoCo's held-out
    /// episodes, apart from nudge's dynamics).
    pub fn after_recorded_step(
        &mut self,
        recorded: &[f32; SENSOR_DIM],
        motion: Motion,
        action: [f32; 2],
    ) {
        self.advance(action);
        self.readings = *recorded;
        self.compose(motion);
    }

    fn advance(&mut self, action: [f32; 2]) {
        self.earlier_action = self.last_action;
        self.last_action = action;
        // Stationary bootstrap: go on to the next row, or (with
        // probability 1 / MEAN_BLOCK_STEPS, always at the end of a
        // recorded episode, and when the command changes class) to a
        // random row of the command's class.
        let next = self.row + 1;
        if next >= self.row_episode_end
            || !self.model.class_rows(action).contains(&next)
            || self.rng.next_u32() < u32::MAX / MEAN_BLOCK_STEPS
        {
            self.jump();
        } else {
            self.row = next;
        }
    }

    /// The current readings (accelerometer, velocimeter, gyro,
    /// magnetometer; the layout in the crate docs).
    pub fn readings(&self) -> &[f32; SENSOR_DIM] {
        &self.readings
    }

    fn jump(&mut self) {
        self.row = self
            .rng
            .random_range(self.model.class_rows(self.last_action));
        self.row_episode_end = self.model.episode_end(self.row);
    }

    /// Writes the contact channels over the kinematic readings.
    fn compose(&mut self, motion: Motion) {
        let Motion {
            acceleration: [acceleration_forward, acceleration_left],
            velocity: [speed_forward, speed_left],
            yaw_rate,
        } = motion;
        let yaw_acceleration = (yaw_rate - self.last_yaw_rate) / self.step_seconds;
        self.last_yaw_rate = yaw_rate;
        if self.kind == Sensors::Ideal {
            return;
        }
        let turn_servo = (fitted::TURN_SERVO_GAIN
            * (self.last_action[1] - fitted::TURN_SERVO_GEAR * yaw_rate))
            .clamp(-1.0, 1.0);
        let features: [f32; FEATURES.len()] = [
            1.0,
            acceleration_forward,
            acceleration_left,
            speed_forward,
            speed_left,
            yaw_rate,
            yaw_rate * speed_forward,
            yaw_acceleration,
            self.last_action[0],
            self.last_action[1],
            self.earlier_action[0],
            self.earlier_action[1],
            speed_forward.abs(),
            yaw_rate.abs(),
            turn_servo,
        ];
        for (j, (&channel, coefficients)) in self
            .model
            .channels
            .iter()
            .zip(self.model.coefficients[self.model.class(self.last_action)])
            .enumerate()
        {
            let fit: f32 = coefficients.iter().zip(&features).map(|(c, f)| c * f).sum();
            self.readings[channel] = fit + self.model.residual(self.row, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fitted_tables_agree_with_the_features_and_each_other() {
        assert_eq!(fitted::FEATURE_NAMES, FEATURES);
        for model in [&POINT, &CAR] {
            for coefficients in model.coefficients {
                assert_eq!(model.channels.len(), coefficients.len());
            }
            assert_eq!(
                model.residuals.len(),
                model.rows() * model.channels.len() * 4
            );
            assert!(model.channels.iter().all(|&c| c < SENSOR_DIM));
            assert_eq!(model.episode_end(0), model.episode_rows[0]);
            assert_eq!(model.episode_end(model.rows() - 1), model.rows());
            // Classes are whole episodes, and neither is empty.
            assert!(
                model.small_command_rows == 0
                    || model.episode_end(model.small_command_rows - 1) == model.small_command_rows
            );
            assert!(!model.class_rows([1.0, 1.0]).is_empty());
            assert!(!model.class_rows([0.0, 0.0]).is_empty());
        }
    }
}
