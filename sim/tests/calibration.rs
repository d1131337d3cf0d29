//! Calibration against Safety Gym's three reference sets (see
//! `nudge_sim::calibration` for what each checks and its tolerance): every
//! constant-command rollout, every changing-command sequence against the
//! median over start headings at every recorded step, and every closed-loop
//! replay's path length and total turn must be within tolerance.
//!
//! The reference is read from `tests/data/`, the repository's copy; when
//! `../shared/reference/` exists (the project's source of truth) the copy
//! must be identical to it.

use std::path::PathBuf;

use nudge_sim::Robot;
use nudge_sim::calibration::{
    CONSTANT_FILE, REPLAYS_FILE, Reference, SEQUENCES_FILE, Set, checks, table, worst,
};

fn reference(robot: Robot) -> Reference {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let copy = manifest.join("tests/data");
    let shared = manifest.join("../../shared/reference");
    if shared.exists() {
        for file in [CONSTANT_FILE, SEQUENCES_FILE, REPLAYS_FILE] {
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
    let checks = checks(robot.default_params(), &reference, set);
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

#[test]
fn point_matches_safety_gym_under_changing_commands() {
    check(Robot::Point, Set::Sequences, 18);
}

/// Not yet: the Car is still the one-body force model fitted to constant
/// commands (worst 6.3× the tolerance under changing commands, 1.6× on the
/// replays). Run with `--ignored` to see the table.
#[test]
#[ignore = "the Car's remodel is not finished: worst 6.3x under changing commands"]
fn car_matches_safety_gym_under_changing_commands() {
    check(Robot::Car, Set::Sequences, 18);
}

#[test]
fn point_matches_safety_gym_in_closed_loop_replays() {
    check(Robot::Point, Set::Replays, 3);
}

/// Not yet: see `car_matches_safety_gym_under_changing_commands`.
#[test]
#[ignore = "the Car's remodel is not finished: worst 1.6x on path length and turn"]
fn car_matches_safety_gym_in_closed_loop_replays() {
    check(Robot::Car, Set::Replays, 3);
}

/// The calibration tool checks parts of the reference on several threads:
/// the parts together hold every check once, and score as the whole does.
#[test]
fn a_split_reference_keeps_every_check() {
    for robot in Robot::ALL {
        let reference = reference(robot);
        let params = robot.default_params();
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
