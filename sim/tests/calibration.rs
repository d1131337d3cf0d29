//! Calibration against Safety Gym's three reference sets (see
//! `nudge_sim::calibration` for what each checks and its tolerance): every
//! constant-command rollout, every changing-command sequence against the
//! median over start headings at every recorded step, and every closed-loop
//! replay's path length and total turn must be within tolerance.
//!
//! The reference is read from `tests/data/`, the repository's copy; when
//! `../shared/reference/` exists (the project's source of truth) the copies
//! of its files must be identical to it. The constant commands from 8
//! headings were recorded here (`tests/data/record_constant_headings.py`);
//! their first heading must agree with Safety Gym's own recording.

use std::path::PathBuf;

use nudge_sim::calibration::{
    CONSTANT_FILE, REPLAYS_FILE, Reference, SEQUENCES_FILE, SINGLE_HEADING_FILE, Set, checks,
    table, worst,
};
use nudge_sim::{Robot, RobotParams};

fn reference(robot: Robot) -> Reference {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let copy = manifest.join("tests/data");
    let shared = manifest.join("../../shared/reference");
    if shared.exists() {
        for file in [SINGLE_HEADING_FILE, SEQUENCES_FILE, REPLAYS_FILE] {
            let source = std::fs::read(shared.join(file)).expect("shared reference");
            let in_repo = std::fs::read(copy.join(file)).expect("repository copy");
            assert!(
                source == in_repo,
                "tests/data/{file} differs from ../shared/reference: refresh the copy"
            );
        }
    }
    Reference::load(&copy, robot).unwrap_or_else(|e| panic!("{e}"))
}

fn check(robot: Robot, set: Set, least_cases: usize) {
    let reference = reference(robot);
    let checks = checks(RobotParams::calibrated(robot), &reference, set);
    let cases = checks
        .iter()
        .map(|c| c.case.as_str())
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    assert!(
        cases >= least_cases,
        "the reference holds only {cases} {robot} {} cases",
        set.name()
    );
    let report = table(&checks);
    eprintln!("{robot}\n{report}");
    let failures: Vec<_> = checks.iter().filter(|c| c.ratio() > 1.0).collect();
    let worst = worst(&checks, set).expect("checks");
    assert!(
        failures.is_empty(),
        "{robot} {}: {} values outside tolerance, worst {:.2}× ({} {}):\n{report}",
        set.name(),
        failures.len(),
        worst.ratio(),
        worst.case,
        worst.quantity
    );
}

#[test]
fn point_matches_safety_gym_under_constant_commands() {
    check(Robot::Point, Set::Constant, 11);
}

#[test]
fn car_matches_safety_gym_under_constant_commands() {
    check(Robot::Car, Set::Constant, 11);
}

/// The Point is not fitted (its constants and equations are MuJoCo's), so
/// every shared set is held out for it; it keeps a margin on each: no
/// check past 0.8 of its tolerance.
#[test]
fn point_keeps_a_margin_on_every_shared_set() {
    let reference = reference(Robot::Point);
    let params = RobotParams::calibrated(Robot::Point);
    for set in [Set::Constant, Set::Sequences, Set::Replays] {
        let checks = checks(params, &reference, set);
        let worst = worst(&checks, set).expect("checks");
        assert!(
            worst.ratio() <= 0.8,
            "point {}: worst {:.3} of tolerance ({} {}), past 0.8:\n{}",
            set.name(),
            worst.ratio(),
            worst.case,
            worst.quantity,
            table(&checks)
        );
    }
}

#[test]
fn point_matches_safety_gym_under_changing_commands() {
    check(Robot::Point, Set::Sequences, 18);
}

/// The Car's margin here is thin: a minimax fit left four checks at 0.997
/// to 0.998 of their tolerance (`held-random-5-0` yaw at step 300,
/// `large-gaussian-0` forward at step 50, `sine-13-19` forward at step 100,
/// `sine-30-11` yaw at step 150).
#[test]
fn car_matches_safety_gym_under_changing_commands() {
    check(Robot::Car, Set::Sequences, 18);
}

#[test]
fn point_matches_safety_gym_in_closed_loop_replays() {
    check(Robot::Point, Set::Replays, 3);
}

#[test]
fn car_matches_safety_gym_in_closed_loop_replays() {
    check(Robot::Car, Set::Replays, 3);
}

/// The calibration tool checks parts of the reference on several threads:
/// the parts together hold every check once, and score as the whole does.
#[test]
fn a_split_reference_keeps_every_check() {
    for robot in Robot::ALL {
        let reference = reference(robot);
        let params = RobotParams::calibrated(robot);
        let whole = nudge_sim::calibration::all_checks(params, &reference);
        let parts: Vec<_> = nudge_sim::calibration::split(&reference, 3)
            .iter()
            .flat_map(|part| nudge_sim::calibration::all_checks(params, part))
            .collect();
        assert_eq!(whole.len(), parts.len(), "{robot}");
        let key = |c: &nudge_sim::calibration::Check| format!("{} {}", c.case, c.quantity);
        let mut a: Vec<String> = whole.iter().map(key).collect();
        let mut b: Vec<String> = parts.iter().map(key).collect();
        a.sort();
        b.sort();
        assert_eq!(a, b, "{robot}");
        let (w, p) = (
            nudge_sim::calibration::score(&whole, [1.0; 3]),
            nudge_sim::calibration::score(&parts, [1.0; 3]),
        );
        assert!(
            (w - p).abs() <= 1e-9 * w.abs().max(1.0),
            "{robot}: {w} vs {p}"
        );
    }
}

/// The constant commands recorded here from 8 headings are Safety Gym's:
/// their first heading (reset seed 1) agrees with Safety Gym's own
/// single-heading recording, value by value, to 1 % or 0.015 (m or rad).
#[test]
fn the_recorded_constant_commands_agree_with_safety_gyms_recording() {
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let read = |file: &str| -> serde_json::Value {
        let text = std::fs::read_to_string(data.join(file)).expect("reference file");
        serde_json::from_str(&text).expect("reference JSON")
    };
    let single = read(SINGLE_HEADING_FILE);
    let recorded = read(CONSTANT_FILE);
    let single = single["rollouts"].as_object().expect("rollouts");
    assert_eq!(single.len(), 22, "11 commands per robot");
    let mut compared = 0;
    for (name, rows) in single {
        let run = &recorded["rollouts"][name]["runs"][0];
        assert_eq!(run["reset_seed"], 1, "{name}: the first run is heading 1");
        let recorded_rows = run["rows"].as_array().expect("rows");
        for row in rows.as_array().expect("rows") {
            let step = &row["step"];
            let other = recorded_rows
                .iter()
                .find(|r| &r["step"] == step)
                .unwrap_or_else(|| panic!("{name}: no step {step} recorded"));
            for quantity in ["forward", "left", "yaw"] {
                let want = row[quantity].as_f64().expect("number");
                let got = other[quantity].as_f64().expect("number");
                assert!(
                    (got - want).abs() <= (0.01 * want.abs()).max(0.015),
                    "{name} {quantity} at step {step}: recorded {got:.4}, Safety Gym {want:.4}"
                );
                compared += 1;
            }
        }
    }
    assert_eq!(compared, 22 * 10 * 3);
}

/// Each robot beyond the data it was fitted to: the command shapes of
/// `mujoco_{robot}_shapes.json` (recorded in MuJoCo by
/// `docs/studies/car-dynamics/record.py`, the held-out part of its split:
/// holds, pulses of 1 to 20 steps, ramps, per-step Gaussian commands,
/// flips, sines and interior commands from 8 headings, and the 20
/// closed-loop traces' actions replayed), checked as the changing commands
/// and the replays are.
///
/// The Point, MuJoCo's own equations, matches every one; the Car's force
/// model does not yet (issue 26; the figures are in `docs/closed-loop.md`).
/// This test holds the line where it is: per set, the number of cases
/// within tolerance must not fall, and the test fails when it rises too,
/// so that the figures below are raised with the fix that raises them.
fn held_out_shapes_hold_their_recorded_figures(robot: Robot, figures: [(Set, usize, usize); 2]) {
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let shapes = Reference::load_shapes(&data, robot).unwrap_or_else(|e| panic!("{e}"));
    let params = RobotParams::calibrated(robot);
    for (set, recorded, cases) in figures {
        let checks = checks(params, &shapes, set);
        let mut worst_by_case = std::collections::BTreeMap::<&str, f32>::new();
        for c in &checks {
            let worst = worst_by_case.entry(c.case.as_str()).or_insert(0.0);
            *worst = worst.max(c.ratio());
        }
        assert_eq!(worst_by_case.len(), cases, "{robot} {} cases", set.name());
        let within = worst_by_case.values().filter(|r| **r <= 1.0).count();
        let report = table(&checks);
        eprintln!("{robot}\n{report}");
        assert!(
            within >= recorded,
            "{robot} held-out {}: {within} of {cases} cases within tolerance, fewer than the {recorded} recorded:\n{report}",
            set.name()
        );
        assert!(
            within <= recorded,
            "{robot} held-out {}: {within} of {cases} cases within tolerance, more than the {recorded} recorded: raise the figure",
            set.name()
        );
    }
}

#[test]
fn car_on_held_out_command_shapes_holds_its_recorded_figures() {
    held_out_shapes_hold_their_recorded_figures(
        Robot::Car,
        [(Set::Sequences, 20, 53), (Set::Replays, 6, 20)],
    );
}

#[test]
fn point_on_held_out_command_shapes_holds_its_recorded_figures() {
    held_out_shapes_hold_their_recorded_figures(
        Robot::Point,
        [(Set::Sequences, 53, 53), (Set::Replays, 20, 20)],
    );
}
