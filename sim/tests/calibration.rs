//! Calibration against Safety-Gymnasium's open-loop rollouts: for every robot
//! and constant action in the reference, the rollout from the reference start
//! pose must match `forward`, `left` and `yaw` at steps 10, 50, 100 and 300
//! within max(20 % of the reference value, 0.05 m or 0.05 rad).
//!
//! The reference is read from `../shared/reference/` when that folder exists
//! (the project's source of truth) and from the copy in `tests/data/`
//! otherwise; when both exist they must agree.

use std::collections::BTreeMap;
use std::path::PathBuf;

use nudge_sim::open_loop::open_loop_rollout;
use nudge_sim::{Robot, RobotParams};

#[derive(serde::Deserialize, PartialEq, Debug)]
struct Row {
    step: u32,
    forward: f32,
    left: f32,
    yaw: f32,
}

#[derive(serde::Deserialize, PartialEq, Debug)]
struct Reference {
    rollouts: BTreeMap<String, Vec<Row>>,
}

const CHECKED_STEPS: [u32; 4] = [10, 50, 100, 300];

fn load(path: &PathBuf) -> Reference {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn reference() -> Reference {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let copy = manifest.join("tests/data/safety_gym_open_loop.json");
    let shared = manifest.join("../../shared/reference/safety_gym_open_loop.json");
    let in_repo = load(&copy);
    if shared.exists() {
        let source = load(&shared);
        assert_eq!(
            source, in_repo,
            "tests/data/safety_gym_open_loop.json differs from ../shared/reference: refresh the copy"
        );
        eprintln!("calibration reference: {}", shared.display());
        source
    } else {
        eprintln!(
            "calibration reference: {} (../shared not present)",
            copy.display()
        );
        in_repo
    }
}

/// Parses a key such as "Car [0.5, -1]".
fn parse_key(key: &str) -> (Robot, [f32; 2]) {
    let (name, action) = key.split_once(' ').expect("key is 'Robot [a0, a1]'");
    let robot: Robot = name.parse().expect("robot name");
    let nums: Vec<f32> = action
        .trim_matches(|c| c == '[' || c == ']')
        .split(',')
        .map(|v| v.trim().parse().expect("action component"))
        .collect();
    (robot, [nums[0], nums[1]])
}

fn check(robot: Robot, params: RobotParams) {
    let reference = reference();
    let mut failures = Vec::new();
    let mut worst: (f32, String) = (0.0, String::new());
    let mut worst_abs = [0.0f32; 3];
    let mut cases = 0;
    for (key, rows) in &reference.rollouts {
        let (r, action) = parse_key(key);
        if r != robot {
            continue;
        }
        cases += 1;
        let rollout = open_loop_rollout(params, &vec![action; 300]);
        for &step in &CHECKED_STEPS {
            let want = rows
                .iter()
                .find(|row| row.step == step)
                .unwrap_or_else(|| panic!("{key}: no reference row for step {step}"));
            let got = rollout[step as usize - 1];
            for (i, (name, mine, theirs)) in [
                ("forward", got.forward, want.forward),
                ("left", got.left, want.left),
                ("yaw", got.yaw, want.yaw),
            ]
            .into_iter()
            .enumerate()
            {
                let tolerance = (0.2 * theirs.abs()).max(0.05);
                let error = (mine - theirs).abs();
                worst_abs[i] = worst_abs[i].max(error);
                let ratio = error / tolerance;
                let line = format!(
                    "{key} step {step} {name}: nudge {mine:.4}, Safety Gym {theirs:.4}, error {error:.4} (tolerance {tolerance:.4})"
                );
                if ratio > worst.0 {
                    worst = (ratio, line.clone());
                }
                if ratio.is_nan() || ratio > 1.0 {
                    failures.push(line);
                }
            }
        }
    }
    assert!(
        cases >= 5,
        "the reference holds only {cases} {robot} rollouts"
    );
    eprintln!(
        "{robot}: {cases} rollouts; worst error/tolerance {:.3}: {}; worst absolute errors forward {:.4} m, left {:.4} m, yaw {:.4} rad",
        worst.0, worst.1, worst_abs[0], worst_abs[1], worst_abs[2]
    );
    assert!(
        failures.is_empty(),
        "{} values outside tolerance:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn point_matches_safety_gym_open_loop() {
    check(Robot::Point, Robot::Point.default_params());
}

#[test]
fn car_matches_safety_gym_open_loop() {
    check(Robot::Car, Robot::Car.default_params());
}
