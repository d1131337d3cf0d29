//! How far nudge's robots are from Safety Gym's: the three reference sets
//! recorded in MuJoCo, the rollouts that replay them here, and one error per
//! checked value measured against that value's tolerance.
//!
//! | set | what MuJoCo recorded | checked | tolerance |
//! | --- | --- | --- | --- |
//! | constant | one command held for 300 steps, from 8 start headings | forward, left, yaw against the median over headings at steps 10, 50, 100, 300 | max(20 % of the median, 0.05, half the spread over headings) |
//! | sequences | 18 changing command sequences per robot, from 8 start headings | forward, left, yaw against the median over headings at every recorded step | max(20 % of the median, 0.05, half the spread over headings) |
//! | replays | 1000 steps a π_nom drove the MuJoCo robot | path length and total absolute turn | 10 %; for the recorded shapes' replays, which hold 9 start headings, max(10 % of the median, half the spread over headings) |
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
//! most 1; the calibration tool (`examples/calibrate/`) fits the robots'
//! constants by minimising [`objective`] over all three sets and prints
//! [`table`].

use std::collections::BTreeMap;
use std::path::Path;

use crate::SimError;
use crate::robot::Robot;

mod checks;

pub use checks::{
    Check, Set, all_checks, checks, objective, path_and_turn, score, split, table,
    weighted_objective, worst,
};

/// File names of the three sets, in the reference folder.
pub const CONSTANT_FILE: &str = "safety_gym_constant_headings.json";
/// Safety Gym's own constant-command recording, from one start heading: the
/// reference [`CONSTANT_FILE`]'s first heading is checked against.
pub const SINGLE_HEADING_FILE: &str = "safety_gym_open_loop.json";
/// See [`CONSTANT_FILE`].
pub const SEQUENCES_FILE: &str = "safety_gym_sequences.json";
/// See [`CONSTANT_FILE`].
pub const REPLAYS_FILE: &str = "safety_gym_replays.json";
/// Command shapes the calibration was not fitted to, recorded in MuJoCo
/// (`docs/studies/car-dynamics/`: holds, pulses, ramps, per-step Gaussian
/// commands, flips, sines and interior commands from 8 start headings, and
/// 20 closed-loop traces' actions replayed): the held-out part of that
/// study's split, read by [`Reference::load_shapes`]. One file per robot:
/// `mujoco_car_shapes.json`, `mujoco_point_shapes.json`.
pub fn shapes_file(robot: Robot) -> String {
    format!("mujoco_{robot}_shapes.json")
}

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
struct ShapesFile {
    sequences: BTreeMap<String, SequenceRecord>,
    replays: BTreeMap<String, ReplayRecord>,
}

#[derive(serde::Deserialize, PartialEq, Debug)]
struct ReplayRecord {
    actions: Vec<[f32; 2]>,
    path_length_m: f32,
    total_abs_turn_rad: f32,
    /// The same actions from other start headings (the recorded shapes'
    /// replays; Safety Gym's shared replays have one heading only).
    #[serde(default)]
    other_headings: Vec<ReplayTotals>,
}

#[derive(serde::Deserialize, PartialEq, Debug)]
struct ReplayTotals {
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
    /// Distance travelled by the body origin, summed over steps (m): the
    /// median over the recorded start headings.
    pub path_length: f32,
    /// Absolute heading change, summed over steps (rad): the median over
    /// the recorded start headings.
    pub total_turn: f32,
    /// Half the spread of (path length, total turn) over the recorded
    /// start headings; 0 when only one was recorded. MuJoCo's own runs of
    /// the same actions from other headings differ by up to 2.3 times the
    /// relative tolerance in total turn (the Car's contacts), so the
    /// tolerance is at least this, as the sequences' is.
    pub half_spread: [f32; 2],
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
    /// Adds the sequences and replays of this reference's robot (keys
    /// start with its name) from a file's records.
    fn add_cases(
        &mut self,
        sequences: BTreeMap<String, SequenceRecord>,
        replays: BTreeMap<String, ReplayRecord>,
    ) -> Result<(), SimError> {
        for (key, record) in sequences {
            if key_robot(&key) == Some(self.robot) {
                self.sequences.push(sequence_case(key, record)?);
            }
        }
        for (key, record) in replays {
            if key_robot(&key) == Some(self.robot) {
                self.replays.push(replay_case(key, record));
            }
        }
        Ok(())
    }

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
        reference.add_cases(sequences.sequences, replays.replays)?;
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

    /// Reads [`shapes_file`] of `robot` from `dir` as a reference of
    /// changing-command sequences and replays (no constant commands); the
    /// file must hold both.
    pub fn load_shapes(dir: &Path, robot: Robot) -> Result<Reference, SimError> {
        let file = shapes_file(robot);
        let reference = Self::load_shapes_file(&dir.join(&file), robot)?;
        if reference.sequences.is_empty() || reference.replays.is_empty() {
            return Err(SimError::Config(format!(
                "{file}: no {robot} sequences or no replays"
            )));
        }
        Ok(reference)
    }

    /// Reads a file in [`shapes_file`]'s format (`export_reference.py`
    /// writes it: held-out shapes for the tests, or the fitted part for a
    /// calibration fit) as `robot`'s sequences and replays.
    pub fn load_shapes_file(path: &Path, robot: Robot) -> Result<Reference, SimError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| SimError::Config(format!("cannot read {name}: {e}")))?;
        let shapes: ShapesFile = parse(&text, &name)?;
        let mut reference = Reference {
            robot,
            constant: Vec::new(),
            sequences: Vec::new(),
            replays: Vec::new(),
        };
        reference.add_cases(shapes.sequences, shapes.replays)?;
        if reference.sequences.is_empty() && reference.replays.is_empty() {
            return Err(SimError::Config(format!("{name}: no {robot} cases")));
        }
        Ok(reference)
    }
}

fn replay_case(name: String, record: ReplayRecord) -> ReplayCase {
    let mut paths = vec![record.path_length_m];
    let mut turns = vec![record.total_abs_turn_rad];
    for other in &record.other_headings {
        paths.push(other.path_length_m);
        turns.push(other.total_abs_turn_rad);
    }
    let (path_length, path_spread) = median_and_half_spread(&mut paths);
    let (total_turn, turn_spread) = median_and_half_spread(&mut turns);
    ReplayCase {
        name,
        actions: record.actions,
        path_length,
        total_turn,
        half_spread: [path_spread, turn_spread],
    }
}

/// The median of `values` (the mean of the middle two when even) and half
/// their range.
fn median_and_half_spread(values: &mut [f32]) -> (f32, f32) {
    values.sort_by(f32::total_cmp);
    let n = values.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    let median = if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    };
    (median, 0.5 * (values[n - 1] - values[0]))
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

#[cfg(test)]
mod tests {
    use super::checks::tolerance;
    use super::*;
    use crate::open_loop::OpenLoopRow;

    fn row(step: u32, forward: f32, left: f32, yaw: f32) -> RecordedRow {
        RecordedRow {
            step,
            forward,
            left,
            yaw,
        }
    }

    #[test]
    fn replays_compare_with_the_median_over_headings_and_allow_half_their_spread() {
        let totals = |path_length_m, total_abs_turn_rad| ReplayTotals {
            path_length_m,
            total_abs_turn_rad,
        };
        // Own heading 10 m / 10 rad; two others: the median is the middle
        // value, half the range the spread.
        let case = replay_case(
            "car test".into(),
            ReplayRecord {
                actions: vec![[0.0; 2]; 3],
                path_length_m: 10.0,
                total_abs_turn_rad: 10.0,
                other_headings: vec![totals(9.0, 13.0), totals(12.0, 6.0)],
            },
        );
        assert_eq!((case.path_length, case.total_turn), (10.0, 10.0));
        assert_eq!(case.half_spread, [1.5, 3.5]);
        let reference = Reference {
            robot: Robot::Car,
            constant: Vec::new(),
            sequences: Vec::new(),
            replays: vec![case],
        };
        let params = crate::RobotParams::calibrated(Robot::Car);
        let replay_checks = checks(params, &reference, Set::Replays);
        // At rest the rollout travels 0: the tolerance is the spread where
        // it is wider than 10 % of the median, else the 10 %.
        assert_eq!(replay_checks.len(), 2);
        assert_eq!(replay_checks[0].tolerance, 1.5);
        assert_eq!(replay_checks[1].tolerance, 3.5);
        // One heading only (Safety Gym's shared replays): 10 % of it.
        let single = replay_case(
            "car single".into(),
            ReplayRecord {
                actions: vec![[0.0; 2]; 3],
                path_length_m: 10.0,
                total_abs_turn_rad: 20.0,
                other_headings: Vec::new(),
            },
        );
        assert_eq!(single.half_spread, [0.0, 0.0]);
        let reference = Reference {
            replays: vec![single],
            ..reference
        };
        let replay_checks = checks(params, &reference, Set::Replays);
        assert_eq!(replay_checks[0].tolerance, REPLAY_TOLERANCE * 10.0);
        assert_eq!(replay_checks[1].tolerance, REPLAY_TOLERANCE * 20.0);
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
