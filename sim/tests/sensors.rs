//! nudge's sensor readings against MuJoCo's, channel by channel.
//!
//! `tests/data/mujoco_sensor_traces.json` (record_sensor_traces.py) holds
//! Safety-Gymnasium's own sensor readings, step by step, of ten episodes
//! under nudge's π_nom checkpoints and ten under the scripted pursuit
//! controller, per robot. `fit_sensor_model.py` fitted the sensor model on
//! the first six of each driver; the last four are held out, and here:
//!
//! 1. the sensor model alone, on MuJoCo's own held-out motion: each
//!    held-out episode's recorded motion and actions go through it, and
//!    every channel must read as MuJoCo read it (mean, spread, 1st and
//!    99th percentile, lag-1 autocorrelation; the tolerances of
//!    `nudge_sim::sensors::channel_statistics`, widened where MuJoCo's own
//!    fitted episodes differ from its held-out ones by more: the model must
//!    be no further from MuJoCo's held-out episodes than 1.5 times MuJoCo's
//!    other episodes are);
//! 2. nudge's env end to end: the pursuit controller drives nudge's env
//!    over ten episodes, against MuJoCo's four held-out pursuit episodes
//!    (tolerances widened as in 1).
//!    What nudge's *dynamics* still do differently from MuJoCo's shows up
//!    here too; those gaps are listed with their cause
//!    ([`PURSUIT_DYNAMICS_GAPS`]) and must stay gaps until fixed (the test
//!    says when one closes);
//! 3. the same comparison with the idealised readings fails on the Car's
//!    contact channels, which is what the model is for.
//!
//! The end-to-end comparison under nudge's π_nom is `actor/tests/sensors.rs`'s.

use std::path::PathBuf;

use nudge_sim::sensors::channel_statistics::{
    Agreement, CHANNELS, ChannelStatistics, compare_within_spread,
};
use nudge_sim::sensors::{Motion, SensorReadings};
use nudge_sim::{Env, EnvConfig, OBS_DIM, Robot, SENSOR_DIM, Sensors, pursuit_action};

/// Of each driver's raw episodes, the first this many were fitted.
const FITTED_EPISODES: usize = 6;

/// Replays of each held-out episode's motion through the sensor model.
const REPLAYS: usize = 5;

/// Where nudge's pursuit-driven readings still differ from MuJoCo's
/// because the *motion* differs, not the sensors (the replay test shows
/// the sensor model reads MuJoCo's own motion right): (robot, channel,
/// statistic).
///
/// - Car velocimeter y: nudge's Car slips sideways less (std 0.022
///   against 0.037 m/s, 99th percentile 0.091 against 0.116; the Point's
///   0.16 against 0.21 is just inside).
/// - Car gyro x: its fitted part follows the side slip and the turning
///   rate, which differ as above.
///
/// (The Point's accelerometer y, std and lag-1, was a gap while the Point
/// was a fitted servo that smoothed the turn: MuJoCo's reads the turning
/// servo's force, clip(20 (a1 − 0.3 ω)), and under pursuit MuJoCo's turn
/// overshot more, gyro z lag-1 0.89 against 0.95. With MuJoCo's own
/// equations it agrees: std 10.95 against 11.10, lag-1 0.74 against 0.79.
/// The Car's gyro z, 99th percentile 1.9 rad/s against MuJoCo's 1.3, was
/// a gap while the pursuit controller scaled its wheel commands to the
/// force model's saturation, 0.016, so that MuJoCo's Car got 81 % of its
/// torque; scaled to car.xml's 0.02 on both sides it agrees, 1.9 against
/// 1.6.)
const PURSUIT_DYNAMICS_GAPS: &[(Robot, &str, &str)] = &[
    (Robot::Car, "velocimeter_y", "std"),
    (Robot::Car, "velocimeter_y", "p99"),
    (Robot::Car, "gyro_x", "p1"),
    (Robot::Car, "gyro_x", "lag1"),
];

fn recorded() -> serde_json::Value {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/mujoco_sensor_traces.json");
    serde_json::from_slice(&std::fs::read(path).expect("recorded traces")).expect("JSON")
}

/// One recorded episode's columns by name.
struct Recorded<'a>(&'a serde_json::Value);

impl Recorded<'_> {
    fn column(&self, name: &str) -> Vec<f32> {
        self.0["channels"][name]
            .as_array()
            .unwrap_or_else(|| panic!("no {name}"))
            .iter()
            .map(|v| v.as_f64().expect("number") as f32)
            .collect()
    }

    fn sensor_rows(&self) -> Vec<[f32; SENSOR_DIM]> {
        let columns: Vec<Vec<f32>> = CHANNELS.iter().map(|c| self.column(c)).collect();
        (0..columns[0].len())
            .map(|t| std::array::from_fn(|k| columns[k][t]))
            .collect()
    }
}

/// `robot`'s held-out (or fitted) episodes of `driver`.
fn episodes<'a>(
    recorded: &'a serde_json::Value,
    robot: Robot,
    driver: &str,
    held_out: bool,
) -> Vec<Recorded<'a>> {
    let all = recorded["robots"][robot.name()]["traces"]
        .as_array()
        .expect("traces")
        .iter()
        .filter(|t| t["driver"] == driver);
    let episodes: Vec<_> = if held_out {
        all.skip(FITTED_EPISODES).map(Recorded).collect()
    } else {
        all.take(FITTED_EPISODES).map(Recorded).collect()
    };
    assert!(
        episodes.len() >= 4,
        "{robot} {driver}: {} episodes",
        episodes.len()
    );
    episodes
}

/// MuJoCo's readings over `robot`'s held-out (or fitted) `driver`
/// episodes, from row `first` on.
fn recorded_statistics(
    robot: Robot,
    driver: &str,
    held_out: bool,
    first: usize,
) -> ChannelStatistics {
    let recorded = recorded();
    let mut statistics = ChannelStatistics::default();
    for episode in episodes(&recorded, robot, driver, held_out) {
        statistics.start_episode();
        for row in episode.sensor_rows().iter().skip(first) {
            statistics.push(row);
        }
    }
    statistics
}

/// The model's readings and MuJoCo's on `robot`'s held-out `driver`
/// episodes, rows 2 onward (as fitted).
fn held_out_replay(robot: Robot, driver: &str) -> (ChannelStatistics, ChannelStatistics) {
    let recorded = recorded();
    let h = robot.step_seconds();
    let (mut model, mut mujoco) = (ChannelStatistics::default(), ChannelStatistics::default());
    for (e, episode) in episodes(&recorded, robot, driver, true).iter().enumerate() {
        let rows = episode.sensor_rows();
        let [vf, vl, w, heading, a0, a1] = [
            "speed_forward",
            "speed_left",
            "yaw_rate",
            "heading",
            "action_0",
            "action_1",
        ]
        .map(|c| episode.column(c));
        let world = |t: usize| {
            let (s, c) = heading[t].sin_cos();
            [vf[t] * c - vl[t] * s, vf[t] * s + vl[t] * c]
        };
        let motion = |t: usize| {
            let (now, before) = (world(t), world(t - 1));
            let world_acceleration = [(now[0] - before[0]) / h, (now[1] - before[1]) / h];
            let (s, c) = heading[t].sin_cos();
            Motion {
                acceleration: [
                    world_acceleration[0] * c + world_acceleration[1] * s,
                    -world_acceleration[0] * s + world_acceleration[1] * c,
                ],
                velocity: [vf[t], vl[t]],
                yaw_rate: w[t],
            }
        };
        mujoco.start_episode();
        for row in &rows[2..] {
            mujoco.push(row);
        }
        // Each episode's motion replayed REPLAYS times, so that the model's
        // side of a tail statistic rests on more residual draws than one
        // episode's 1000.
        for replay in 0..REPLAYS {
            let seed = 77 + (e * REPLAYS + replay) as u64;
            let mut sensors = SensorReadings::new(Sensors::MuJoCo, robot, h, seed);
            model.start_episode();
            for t in 1..rows.len() {
                sensors.after_recorded_step(&rows[t], motion(t), [a0[t - 1], a1[t - 1]]);
                if t >= 2 {
                    model.push(sensors.readings());
                }
            }
        }
    }
    (model, mujoco)
}

#[test]
fn the_sensor_model_reads_mujocos_held_out_motion_as_mujoco_did() {
    let mut tables = Vec::new();
    let mut failures = 0;
    for robot in [Robot::Point, Robot::Car] {
        for driver in ["pi_nom", "pursuit"] {
            let (model, mujoco) = held_out_replay(robot, driver);
            let fitted = recorded_statistics(robot, driver, false, 2);
            let agreement = compare_within_spread(
                &model.summaries(),
                &mujoco.summaries(),
                Some(&fitted.summaries()),
            );
            failures += agreement.failures().len();
            tables.push(format!(
                "{robot}, {driver}, held out:\n{}",
                agreement.table()
            ));
        }
    }
    let tables = tables.join("\n");
    eprintln!("{tables}");
    assert_eq!(failures, 0, "channels disagree:\n{tables}");
}

/// nudge's readings under the pursuit controller, `episodes` episodes of
/// `robot` (episode j seeded 1000 + j), against MuJoCo's held-out pursuit
/// episodes.
fn pursuit_agreement(robot: Robot, sensors: Sensors, episodes: u64) -> Agreement {
    let config = EnvConfig {
        sensors,
        ..EnvConfig::new(robot)
    };
    let mut nudge = ChannelStatistics::default();
    let mut obs = [0.0; OBS_DIM];
    for episode in 0..episodes {
        let mut env = Env::new(config.clone(), 1000 + episode).expect("env");
        nudge.start_episode();
        for _ in 0..config.episode_steps {
            env.observe(&mut obs);
            nudge.push(&obs);
            let action = pursuit_action(&config.params, env.state(), env.nominal_goal());
            env.step(action).expect("finite action");
        }
    }
    let mujoco = recorded_statistics(robot, "pursuit", true, 0);
    let elsewhere = recorded_statistics(robot, "pursuit", false, 0);
    compare_within_spread(
        &nudge.summaries(),
        &mujoco.summaries(),
        Some(&elsewhere.summaries()),
    )
}

#[test]
fn pursuit_readings_follow_mujocos_but_for_the_known_dynamics_gaps() {
    let mut problems = Vec::new();
    for robot in [Robot::Point, Robot::Car] {
        let agreement = pursuit_agreement(robot, Sensors::MuJoCo, 10);
        eprintln!("{robot}, pursuit:\n{}", agreement.table());
        if let Err(problem) = agreement.check(robot, PURSUIT_DYNAMICS_GAPS) {
            problems.push(format!("{robot}: {problem}"));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn idealised_readings_fail_the_same_comparison_on_the_cars_contact_channels() {
    let agreement = pursuit_agreement(Robot::Car, Sensors::Ideal, 10);
    let failing: Vec<&str> = agreement.failures().iter().map(|c| c.channel).collect();
    for channel in [
        "accelerometer_x",
        "accelerometer_y",
        "accelerometer_z",
        "velocimeter_z",
        "gyro_x",
        "gyro_y",
        "magnetometer_z",
    ] {
        assert!(
            failing.contains(&channel),
            "idealised {channel} passed:\n{}",
            agreement.table()
        );
    }
}
