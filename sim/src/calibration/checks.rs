//! The checks of the calibration: each reference case replayed on
//! nudge's robot and compared with MuJoCo's recording, one [`Check`] per
//! compared value with its error against its tolerance; the objective the
//! fit minimises, and the table it prints.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::{
    ABSOLUTE_TOLERANCE, CONSTANT_STEPS, RELATIVE_TOLERANCE, REPLAY_TOLERANCE, RecordedRow,
    Reference,
};
use crate::open_loop::{OpenLoopRow, open_loop_rollout};
use crate::robot::RobotParams;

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

pub(super) fn tolerance(reference: f32, half_spread: f32) -> f32 {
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
                for (quantity, nudge, safety_gym, half_spread) in [
                    ("path length", path, case.path_length, case.half_spread[0]),
                    ("total turn", turn, case.total_turn, case.half_spread[1]),
                ] {
                    out.push(Check {
                        set,
                        case: case.name.clone(),
                        quantity: quantity.to_string(),
                        nudge,
                        safety_gym,
                        tolerance: (REPLAY_TOLERANCE * safety_gym.abs()).max(half_spread),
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
