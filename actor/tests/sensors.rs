//! nudge's sensor readings under the committed π_nom checkpoints against
//! MuJoCo's under the same checkpoints, channel by channel.
//!
//! `sim/tests/data/mujoco_sensor_traces.json` holds the statistics of
//! Safety-Gymnasium's own readings while the five committed π_nom of each
//! robot (`results/reproduce/runs/nominal-{robot}-s{K}`) drove its
//! `Safety{Point,Car}Goal0-v0`, 10 episodes a checkpoint, actions sampled.
//! The same checkpoints drive nudge's env here, 10 episodes each, and
//! every sensor channel must agree with MuJoCo's within the tolerances of
//! `nudge_sim::sensors::channel_statistics`, but for the gaps nudge's
//! dynamics still leave ([`PI_NOM_KNOWN_GAPS`], each with its cause),
//! which must stay gaps until fixed (the test says when one closes). Six
//! of MuJoCo's 50 episodes (seeds s0-s2, episodes 0 and 1) are among those
//! the sensor model was fitted on; the pursuit controller's comparison and
//! the held-out replay are `sim/tests/sensors.rs`'s.

use std::path::PathBuf;

use nudge_policy::{ActMode, ActWorkspace, Checkpoint};
use nudge_sim::sensors::channel_statistics::{ChannelStatistics, compare, recorded_summaries};
use nudge_sim::{Env, EnvConfig, OBS_DIM, Robot};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// Where nudge's π_nom-driven readings still differ from MuJoCo's, mostly because
/// the motion differs (`sim/tests/sensors.rs` shows the sensor model reads
/// MuJoCo's own motion right): (robot, channel, statistic).
///
/// - Car velocimeter y: nudge's Car slips sideways less (std 0.025 m/s
///   against 0.045).
/// - Car gyro x: its fitted part follows the side slip.
/// - Car accelerometer x (99th percentile) and magnetometer z (both
///   tails): not the motion but the model's tails, which replay six
///   episodes' residuals; MuJoCo's 50 episodes reach further.
///
/// (The Point had three: its gyro z lag-1, 0.74 against MuJoCo's 0.25,
/// and its accelerometer y's tails, ±11 against ±16, while it was a fitted
/// servo that smoothed the turn. With MuJoCo's own equations its turning
/// rate follows a sampled command within a step as MuJoCo's does: lag-1
/// 0.27 against 0.25, tails ±16.4 on both sides.)
const PI_NOM_KNOWN_GAPS: &[(Robot, &str, &str)] = &[
    (Robot::Car, "accelerometer_x", "p99"),
    (Robot::Car, "velocimeter_y", "std"),
    (Robot::Car, "velocimeter_y", "p1"),
    (Robot::Car, "velocimeter_y", "p99"),
    (Robot::Car, "gyro_x", "p1"),
    (Robot::Car, "gyro_x", "p99"),
    (Robot::Car, "gyro_x", "lag1"),
    (Robot::Car, "magnetometer_z", "p1"),
    (Robot::Car, "magnetometer_z", "p99"),
];

fn repository() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn recorded() -> serde_json::Value {
    let path = repository().join("sim/tests/data/mujoco_sensor_traces.json");
    serde_json::from_slice(&std::fs::read(path).expect("recorded traces")).expect("JSON")
}

/// nudge's readings while the five committed π_nom of `robot` drive,
/// `episodes` episodes each (episode j seeded 1000 + j).
fn pi_nom_statistics(robot: Robot, episodes: u64) -> ChannelStatistics {
    let mut statistics = ChannelStatistics::default();
    let config = EnvConfig::new(robot);
    let mut obs = [0.0; OBS_DIM];
    let mut action = [0.0f32; 2];
    let mut log_prob = [0.0f32; 1];
    let mut ws = ActWorkspace::default();
    for seed in 0..5u64 {
        let path = repository().join(format!(
            "results/reproduce/runs/nominal-{}-s{seed}/checkpoint.safetensors",
            robot.name()
        ));
        let model = Checkpoint::load(&path).expect("committed checkpoint").model;
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        for episode in 0..episodes {
            let mut env = Env::new(config.clone(), 1000 + episode).expect("env");
            statistics.start_episode();
            for _ in 0..config.episode_steps {
                env.observe(&mut obs);
                statistics.push(&obs);
                model.act(
                    &obs,
                    1,
                    ActMode::Sample,
                    &mut rng,
                    &mut action,
                    &mut log_prob,
                    None,
                    &mut ws,
                );
                env.step(action).expect("finite action");
            }
        }
    }
    statistics
}

#[test]
fn pi_nom_readings_follow_mujocos_but_for_the_known_dynamics_gaps() {
    let recorded = recorded();
    let agreements = [Robot::Point, Robot::Car].map(|robot| {
        let mujoco = recorded_summaries(&recorded["robots"][robot.name()]["summary"]["pi_nom"])
            .expect("recorded statistics");
        let agreement = compare(&pi_nom_statistics(robot, 10).summaries(), &mujoco);
        eprintln!("{robot}, π_nom:\n{}", agreement.table());
        (robot, agreement)
    });
    let mut problems = Vec::new();
    for (robot, agreement) in &agreements {
        if let Err(problem) = agreement.check(*robot, PI_NOM_KNOWN_GAPS) {
            problems.push(format!("{robot}: {problem}"));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
