//! How far nudge's robots are from Safety Gym's: the three reference sets
//! recorded in MuJoCo, the rollouts that replay them here, and one error per
//! checked value measured against that value's tolerance.
//!
//! | set | what MuJoCo recorded | checked | tolerance |
//! | --- | --- | --- | --- |
//! | constant | one command held for 300 steps, from 8 start headings | forward, left, yaw against the median over headings at steps 10, 50, 100, 300 | max(20 % of the median, 0.05, half the spread over headings) |
//! | sequences | 18 changing command sequences per robot, from 8 start headings | forward, left, yaw against the median over headings at every recorded step | max(20 % of the median, 0.05, half the spread over headings) |
//! | replays | 1000 steps a π_nom drove the MuJoCo robot | path length and total absolute turn | 10 % |
//!
//! Forward and left are the displacement of the body origin in the initial
//! body frame (m), yaw the accumulated heading change (rad). The Car's
//! response in MuJoCo depends on its start heading (its pyramidal friction
//! cone is not round), which is a numerical artefact, not physics; nudge's
//! robots are the same from every heading, so the constant commands and
//! the sequences are compared with the median over headings and allowed
//! half their spread. (Safety Gym's own constant-command recording,
//! [`SINGLE_HEADING_FILE`], is from one heading, 0.92 rad; from the other
//! seven MuJoCo's Car lies up to 6.5 times the tolerance away from it, so
//! no heading-free model can match it. [`CONSTANT_FILE`] holds the same
//! commands recorded from the 8 headings of the sequences with MuJoCo 2.3.3
//! and the robots' own model files, by `tests/data/record_constant_headings.py`;
//! its heading-1 runs agree with Safety Gym's to 0.011.)
//!
//! The calibration test (`tests/calibration.rs`) asserts every ratio is at
//! most 1; the calibration tool (`examples/calibrate.rs`) fits the robots'
//! constants by minimising [`objective`] over all three sets and prints
//! [`table`].

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use crate::SimError;
use crate::open_loop::{OpenLoopRow, open_loop_rollout};
use crate::robot::{Robot, RobotParams};

/// File names of the three sets, in the reference folder.
pub const CONSTANT_FILE: &str = "safety_gym_constant_headings.json";
/// Safety Gym's own constant-command recording, from one start heading: the
/// reference [`CONSTANT_FILE`]'s first heading is checked against.
pub const SINGLE_HEADING_FILE: &str = "safety_gym_open_loop.json";
/// See [`CONSTANT_FILE`].
pub const SEQUENCES_FILE: &str = "safety_gym_sequences.json";
/// See [`CONSTANT_FILE`].
pub const REPLAYS_FILE: &str = "safety_gym_replays.json";

/// Steps checked in the constant-command set.
pub const CONSTANT_STEPS: [u32; 4] = [10, 50, 100, 300];
/// Relative tolerance of the constant and sequence sets.
pub const RELATIVE_TOLERANCE: f32 = 0.2;
/// Absolute tolerance floor of the constant and sequence sets (m or rad).
pub const ABSOLUTE_TOLERANCE: f32 = 0.05;
/// Relative tolerance of the replays' path length and total turn.
pub const REPLAY_TOLERANCE: f32 = 0.1;

/// One recorded pose of an open-loop rollout.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
pub struct RecordedRow {
    /// Steps taken (1 after the first action).
    pub step: u32,
    /// Displacement along the initial heading (m).
    pub forward: f32,
    /// Displacement to the initial left (m).
    pub left: f32,
    /// Accumulated heading change (rad).
    pub yaw: f32,
}

#[derive(serde::Deserialize, PartialEq, Debug)]
struct ConstantFile {
    rollouts: BTreeMap<String, SequenceRecord>,
}

#[derive(serde::Deserialize, PartialEq, Debug)]
struct SequencesFile {
    sequences: BTreeMap<String, SequenceRecord>,
}

#[derive(serde::Deserialize, PartialEq, Debug)]
struct SequenceRecord {
    actions: Vec<[f32; 2]>,
    runs: Vec<HeadingRun>,
}

#[derive(serde::Deserialize, PartialEq, Debug)]
struct HeadingRun {
    rows: Vec<RecordedRow>,
}

#[derive(serde::Deserialize, PartialEq, Debug)]
struct ReplaysFile {
    replays: BTreeMap<String, ReplayRecord>,
}

#[derive(serde::Deserialize, PartialEq, Debug)]
struct ReplayRecord {
    actions: Vec<[f32; 2]>,
    path_length_m: f32,
    total_abs_turn_rad: f32,
}

/// One command sequence (a constant command held, or changing commands):
/// the median over start headings and half their spread, at each recorded
/// step.
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceCase {
    /// The reference's key, e.g. `car slalom-0.3` or `Car [1, -1]`.
    pub name: String,
    /// The commands, one per step.
    pub actions: Vec<[f32; 2]>,
    /// Median over headings of forward, left and yaw.
    pub median: Vec<RecordedRow>,
    /// Half the spread (max − min) over headings, per value.
    pub half_spread: Vec<[f32; 3]>,
}

/// One closed-loop episode's commands, replayed open-loop from rest.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayCase {
    /// The reference's key, e.g. `point 2`.
    pub name: String,
    /// The executed (clipped) commands.
    pub actions: Vec<[f32; 2]>,
    /// Distance travelled by the body origin, summed over steps (m).
    pub path_length: f32,
    /// Absolute heading change, summed over steps (rad).
    pub total_turn: f32,
}

/// All three reference sets of one robot.
#[derive(Clone, Debug, PartialEq)]
pub struct Reference {
    /// The robot they were recorded with.
    pub robot: Robot,
    /// Constant commands.
    pub constant: Vec<SequenceCase>,
    /// Changing commands.
    pub sequences: Vec<SequenceCase>,
    /// Closed-loop replays.
    pub replays: Vec<ReplayCase>,
}

fn read(dir: &Path, file: &str) -> Result<String, SimError> {
    let path = dir.join(file);
    std::fs::read_to_string(&path)
        .map_err(|e| SimError::Config(format!("cannot read {}: {e}", path.display())))
}

fn parse<T: serde::de::DeserializeOwned>(text: &str, file: &str) -> Result<T, SimError> {
    serde_json::from_str(text).map_err(|e| SimError::Config(format!("{file}: {e}")))
}

/// The robot named by the first word of a reference key (`Car [1, 0]`,
/// `point slalom-0.3`).
fn key_robot(key: &str) -> Option<Robot> {
    key.split_whitespace().next()?.parse().ok()
}

fn parse_action(key: &str) -> Result<[f32; 2], SimError> {
    let bad = || SimError::Config(format!("reference key {key:?} is not 'Robot [a0, a1]'"));
    let (_, action) = key.split_once(' ').ok_or_else(bad)?;
    let numbers: Vec<f32> = action
        .trim_matches(|c| c == '[' || c == ']')
        .split(',')
        .map(|v| v.trim().parse().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    match numbers[..] {
        [a0, a1] => Ok([a0, a1]),
        _ => Err(bad()),
    }
}

fn median(values: &mut [f32]) -> f32 {
    values.sort_by(f32::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

impl Reference {
    /// Reads the three files from `dir` and keeps `robot`'s cases.
    pub fn load(dir: &Path, robot: Robot) -> Result<Reference, SimError> {
        let constant: ConstantFile = parse(&read(dir, CONSTANT_FILE)?, CONSTANT_FILE)?;
        let sequences: SequencesFile = parse(&read(dir, SEQUENCES_FILE)?, SEQUENCES_FILE)?;
        let replays: ReplaysFile = parse(&read(dir, REPLAYS_FILE)?, REPLAYS_FILE)?;

        let mut reference = Reference {
            robot,
            constant: Vec::new(),
            sequences: Vec::new(),
            replays: Vec::new(),
        };
        for (name, record) in constant.rollouts {
            if key_robot(&name) == Some(robot) {
                let action = parse_action(&name)?;
                if record.actions.iter().any(|a| *a != action) {
                    return Err(SimError::Config(format!(
                        "{CONSTANT_FILE}: {name}'s actions are not its command"
                    )));
                }
                reference.constant.push(sequence_case(name, record)?);
            }
        }
        for (name, record) in sequences.sequences {
            if key_robot(&name) == Some(robot) {
                reference.sequences.push(sequence_case(name, record)?);
            }
        }
        for (name, record) in replays.replays {
            if key_robot(&name) == Some(robot) {
                reference.replays.push(ReplayCase {
                    name,
                    actions: record.actions,
                    path_length: record.path_length_m,
                    total_turn: record.total_abs_turn_rad,
                });
            }
        }
        if reference.constant.is_empty()
            || reference.sequences.is_empty()
            || reference.replays.is_empty()
        {
            return Err(SimError::Config(format!(
                "{}: the reference lacks {robot} cases",
                dir.display()
            )));
        }
        Ok(reference)
    }
}

fn sequence_case(name: String, record: SequenceRecord) -> Result<SequenceCase, SimError> {
    let first = record
        .runs
        .first()
        .ok_or_else(|| SimError::Config(format!("{name}: no runs")))?;
    let mut median_rows = Vec::new();
    let mut half_spread = Vec::new();
    for (i, row) in first.rows.iter().enumerate() {
        let mut columns: [Vec<f32>; 3] = Default::default();
        for run in &record.runs {
            let r = run
                .rows
                .get(i)
                .filter(|r| r.step == row.step)
                .ok_or_else(|| SimError::Config(format!("{name}: runs disagree on steps")))?;
            columns[0].push(r.forward);
            columns[1].push(r.left);
            columns[2].push(r.yaw);
        }
        let spread = |c: &[f32]| {
            let max = c.iter().copied().fold(f32::MIN, f32::max);
            let min = c.iter().copied().fold(f32::MAX, f32::min);
            0.5 * (max - min)
        };
        half_spread.push([
            spread(&columns[0]),
            spread(&columns[1]),
            spread(&columns[2]),
        ]);
        let [f, l, y] = &mut columns;
        median_rows.push(RecordedRow {
            step: row.step,
            forward: median(f),
            left: median(l),
            yaw: median(y),
        });
    }
    if median_rows
        .iter()
        .any(|r| r.step == 0 || r.step as usize > record.actions.len())
    {
        return Err(SimError::Config(format!(
            "{name}: a row lies outside the actions"
        )));
    }
    Ok(SequenceCase {
        name,
        actions: record.actions,
        median: median_rows,
        half_spread,
    })
}

/// Which reference set a check belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Set {
    /// Constant commands.
    Constant,
    /// Changing commands.
    Sequences,
    /// Closed-loop replays.
    Replays,
}

impl Set {
    /// All three, in report order.
    pub const ALL: [Set; 3] = [Set::Constant, Set::Sequences, Set::Replays];

    /// Lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Set::Constant => "constant",
            Set::Sequences => "sequences",
            Set::Replays => "replays",
        }
    }
}

/// One checked value: nudge's, MuJoCo's and the tolerance between them.
#[derive(Clone, Debug, PartialEq)]
pub struct Check {
    /// The set.
    pub set: Set,
    /// The case's name.
    pub case: String,
    /// What was compared: `yaw at step 25`, `path length`.
    pub quantity: String,
    /// nudge's value.
    pub nudge: f32,
    /// Safety Gym's value (the median over headings for sequences).
    pub safety_gym: f32,
    /// The largest error that passes.
    pub tolerance: f32,
}

impl Check {
    /// |error| / tolerance: at most 1 passes; non-finite values fail.
    pub fn ratio(&self) -> f32 {
        let r = (self.nudge - self.safety_gym).abs() / self.tolerance;
        if r.is_finite() { r } else { f32::INFINITY }
    }
}

fn tolerance(reference: f32, half_spread: f32) -> f32 {
    (RELATIVE_TOLERANCE * reference.abs())
        .max(ABSOLUTE_TOLERANCE)
        .max(half_spread)
}

fn compare_rows(
    set: Set,
    case: &str,
    rollout: &[OpenLoopRow],
    reference: &RecordedRow,
    half_spread: [f32; 3],
    out: &mut Vec<Check>,
) {
    let got = rollout[reference.step as usize - 1];
    for (i, (quantity, nudge, safety_gym)) in [
        ("forward", got.forward, reference.forward),
        ("left", got.left, reference.left),
        ("yaw", got.yaw, reference.yaw),
    ]
    .into_iter()
    .enumerate()
    {
        out.push(Check {
            set,
            case: case.to_string(),
            quantity: format!("{quantity} at step {}", reference.step),
            nudge,
            safety_gym,
            tolerance: tolerance(safety_gym, half_spread[i]),
        });
    }
}

/// Path length (m) and total absolute turn (rad) of a rollout from rest,
/// summed step by step as the replays were.
pub fn path_and_turn(rollout: &[OpenLoopRow]) -> (f32, f32) {
    let mut path = 0.0;
    let mut turn = 0.0;
    let (mut x, mut y, mut yaw) = (0.0f32, 0.0f32, 0.0f32);
    for row in rollout {
        path += (row.forward - x).hypot(row.left - y);
        turn += (row.yaw - yaw).abs();
        (x, y, yaw) = (row.forward, row.left, row.yaw);
    }
    (path, turn)
}

/// Every check of one set for the robot with `params`.
pub fn checks(params: RobotParams, reference: &Reference, set: Set) -> Vec<Check> {
    let mut out = Vec::new();
    match set {
        Set::Constant => {
            for case in &reference.constant {
                let rollout = open_loop_rollout(params, &case.actions);
                for (row, spread) in case.median.iter().zip(&case.half_spread) {
                    if CONSTANT_STEPS.contains(&row.step) {
                        compare_rows(set, &case.name, &rollout, row, *spread, &mut out);
                    }
                }
            }
        }
        Set::Sequences => {
            for case in &reference.sequences {
                let rollout = open_loop_rollout(params, &case.actions);
                for (row, spread) in case.median.iter().zip(&case.half_spread) {
                    compare_rows(set, &case.name, &rollout, row, *spread, &mut out);
                }
            }
        }
        Set::Replays => {
            for case in &reference.replays {
                let rollout = open_loop_rollout(params, &case.actions);
                let (path, turn) = path_and_turn(&rollout);
                for (quantity, nudge, safety_gym) in [
                    ("path length", path, case.path_length),
                    ("total turn", turn, case.total_turn),
                ] {
                    out.push(Check {
                        set,
                        case: case.name.clone(),
                        quantity: quantity.to_string(),
                        nudge,
                        safety_gym,
                        tolerance: REPLAY_TOLERANCE * safety_gym.abs(),
                    });
                }
            }
        }
    }
    out
}

/// Every check of all three sets.
pub fn all_checks(params: RobotParams, reference: &Reference) -> Vec<Check> {
    Set::ALL
        .iter()
        .flat_map(|&set| checks(params, reference, set))
        .collect()
}

/// The fitting objective over all three sets: the sum of squared ratios,
/// plus a steep penalty on every ratio above 0.8 so that the fit spends its
/// freedom on the values closest to failing. Each set is weighted by the
/// inverse of its number of checks so that the 300-odd sequence values do
/// not drown the 6 replay values.
pub fn objective(params: RobotParams, reference: &Reference) -> f64 {
    weighted_objective(params, reference, [1.0; 3])
}

/// [`objective`] with a weight per set, in [`Set::ALL`]'s order.
pub fn weighted_objective(params: RobotParams, reference: &Reference, weights: [f64; 3]) -> f64 {
    score(&all_checks(params, reference), weights)
}

/// The objective of checks already made: per set, the mean over its checks
/// of the squared ratio plus the penalty above 0.8, weighted and summed.
pub fn score(checks: &[Check], weights: [f64; 3]) -> f64 {
    Set::ALL
        .iter()
        .zip(weights)
        .map(|(&set, weight)| {
            let (sum, n) = checks
                .iter()
                .filter(|c| c.set == set)
                .map(|c| {
                    let x = f64::from(c.ratio().min(1e3));
                    x * x + 100.0 * (x - 0.8).max(0.0).powi(2)
                })
                .fold((0.0, 0usize), |(sum, n), v| (sum + v, n + 1));
            sum / n.max(1) as f64 * weight
        })
        .sum()
}

/// `reference` cut into `parts` references of about equal work (cases
/// dealt round-robin), so that their checks can be made in parallel.
pub fn split(reference: &Reference, parts: usize) -> Vec<Reference> {
    let parts = parts.max(1);
    let mut out: Vec<Reference> = (0..parts)
        .map(|_| Reference {
            robot: reference.robot,
            constant: Vec::new(),
            sequences: Vec::new(),
            replays: Vec::new(),
        })
        .collect();
    for (i, c) in reference.constant.iter().enumerate() {
        out[i % parts].constant.push(c.clone());
    }
    for (i, c) in reference.sequences.iter().enumerate() {
        out[i % parts].sequences.push(c.clone());
    }
    for (i, c) in reference.replays.iter().enumerate() {
        out[(i + 1) % parts].replays.push(c.clone());
    }
    out
}

/// The worst check of each case, one line per case, grouped by set, with a
/// summary line per set: how many cases are within tolerance and the worst
/// ratio.
pub fn table(checks: &[Check]) -> String {
    let mut out = String::new();
    for set in Set::ALL {
        let mut worst: BTreeMap<&str, &Check> = BTreeMap::new();
        for c in checks.iter().filter(|c| c.set == set) {
            let entry = worst.entry(&c.case).or_insert(c);
            if c.ratio() > entry.ratio() {
                *entry = c;
            }
        }
        if worst.is_empty() {
            continue;
        }
        let passed = worst.values().filter(|c| c.ratio() <= 1.0).count();
        let overall = worst.values().map(|c| c.ratio()).fold(0.0, f32::max);
        let _ = writeln!(
            out,
            "{}: {passed} of {} cases within tolerance, worst error/tolerance {overall:.3}",
            set.name(),
            worst.len()
        );
        for (case, c) in worst {
            let _ = writeln!(
                out,
                "  {:<4} {:>6.3}  {case:<24} {:<17} nudge {:>8.3}  Safety Gym {:>8.3}  tolerance {:.3}",
                if c.ratio() <= 1.0 { "ok" } else { "FAIL" },
                c.ratio(),
                c.quantity,
                c.nudge,
                c.safety_gym,
                c.tolerance
            );
        }
    }
    out
}

/// The worst ratio of one set.
pub fn worst(checks: &[Check], set: Set) -> Option<&Check> {
    checks
        .iter()
        .filter(|c| c.set == set)
        .max_by(|a, b| a.ratio().total_cmp(&b.ratio()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(step: u32, forward: f32, left: f32, yaw: f32) -> RecordedRow {
        RecordedRow {
            step,
            forward,
            left,
            yaw,
        }
    }

    #[test]
    fn sequences_compare_with_the_median_over_headings_and_allow_half_their_spread() {
        let runs = [0.0f32, 0.1, 0.4]
            .iter()
            .map(|&f| HeadingRun {
                rows: vec![row(1, f, -f, 2.0 * f), row(2, 1.0 + f, 0.0, 0.0)],
            })
            .collect();
        let case = sequence_case(
            "car test".into(),
            SequenceRecord {
                actions: vec![[0.0; 2]; 2],
                runs,
            },
        )
        .unwrap();
        assert_eq!(case.median[0], row(1, 0.1, -0.1, 0.2));
        assert_eq!(case.median[1].forward, 1.1);
        assert_eq!(case.half_spread[0], [0.2, 0.2, 0.4]);
        // The tolerance is the largest of 20 %, 0.05 and half the spread.
        assert_eq!(tolerance(0.1, 0.2), 0.2);
        assert_eq!(tolerance(1.0, 0.0), 0.2);
        assert_eq!(tolerance(0.01, 0.0), ABSOLUTE_TOLERANCE);
    }

    #[test]
    fn a_record_whose_rows_lie_beyond_its_actions_is_refused() {
        let record = SequenceRecord {
            actions: vec![[0.0; 2]; 1],
            runs: vec![HeadingRun {
                rows: vec![row(5, 0.0, 0.0, 0.0)],
            }],
        };
        assert!(sequence_case("point x".into(), record).is_err());
        assert!(parse_action("Car [1, 0, 2]").is_err());
        assert_eq!(parse_action("Car [1, -0.5]").unwrap(), [1.0, -0.5]);
    }

    #[test]
    fn path_and_turn_sum_every_step() {
        let rows: Vec<OpenLoopRow> = [(3.0, 4.0, 1.0), (3.0, 4.0, -1.0), (3.0, 5.0, -1.0)]
            .iter()
            .enumerate()
            .map(|(i, &(forward, left, yaw))| OpenLoopRow {
                step: i as u32 + 1,
                forward,
                left,
                yaw,
                x: forward,
                y: left,
                heading: yaw,
            })
            .collect();
        assert_eq!(path_and_turn(&rows), (6.0, 3.0));
    }

    #[test]
    fn a_non_finite_value_fails_its_check() {
        let check = Check {
            set: Set::Replays,
            case: "point 0".into(),
            quantity: "path length".into(),
            nudge: f32::NAN,
            safety_gym: 1.0,
            tolerance: 0.1,
        };
        assert_eq!(check.ratio(), f32::INFINITY);
    }
}
