//! The study's results as one pure value: every table cell, every verdict
//! and the per-seed figures behind them, computed from [`Records`] with the
//! thresholds of [`crate::bars`]. Nothing here writes or reads a file; the
//! report's tables, text and figures are rendered from a [`Findings`].
//!
//! Findings 1 and 2 are taken on the means. Findings 3 to 5 are decided on
//! 95 % intervals ([`crate::interval`]): a finding reproduces or does not
//! only where its interval is clear of its bar, and is [`Verdict::NotDecided`]
//! where the interval holds the bar; finding 5 is judged only on the
//! robots where finding 4 found that `finetune` robustified π_nom.

use nudge_actor::{Measure, PAPER_SEPARATIONS};
use nudge_core::{Budget, Defence, Robot, Variant, mean_std};

use crate::defences::{DefenceRow, DefenceTable, FreshAttack, defence_table, fresh_attack};
use crate::evaluations::{JUDGED_SEPARATION, SweepAttacker, eval_names, sweep_budgets};
use crate::grid::{DefendedNominal, GridSize, names};
use crate::interval::{Interval, pearson, pearson_interval};
use crate::paper::TABLE1_COLUMNS;
use crate::per_seed::{SeedFigures, per_seed};
use crate::records::{Pooled, Records};
use crate::transfer::Transfer;

pub use crate::bars::{
    FRESH_MAX_SHARE, MAX_NOMINAL_UNDER_ATTACK, MIN_ATTACK, ROBUST_MIN_CUT, ROBUST_MIN_KEPT,
    STRONG_ATTACK, Verdict,
};

/// One row of Table 1: a d_G and a goal, one cell per paper column.
#[derive(Clone, Debug, PartialEq)]
pub struct Table1Row {
    /// Index into the paper's d_G list.
    pub separation: usize,
    /// Adversarial or nominal goals.
    pub goal: Measure,
    /// Per column of [`TABLE1_COLUMNS`]; `None` for a robot not in the study.
    pub cells: [Option<Pooled>; 4],
}

/// One row of Table 2 (one robot, one d_G).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Table2Row {
    /// Index into the paper's d_G list.
    pub separation: usize,
    /// Adversarial goals: undefended and finetuned π_nom, attacked.
    pub adversarial: [Pooled; 2],
    /// Nominal goals: undefended and finetuned π_nom, attacked.
    pub nominal_attacked: [Pooled; 2],
    /// Nominal goals: undefended and finetuned π_nom, not attacked.
    pub nominal_unattacked: [Pooled; 2],
}

/// The budget sweep: adversarial goals at d_G 0.5 against ε.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    /// The budgets, in order (unbounded last).
    pub budgets: Vec<Budget>,
    /// Per robot and attacker, one cell per budget.
    pub lines: Vec<(Robot, SweepAttacker, Vec<Pooled>)>,
}

/// Extreme actions against the attacker's final reward (paper figure 4).
#[derive(Clone, Debug, PartialEq)]
pub struct ExtremeActions {
    /// The robot.
    pub robot: Robot,
    /// Per π_nom seed: (extreme action components per unattacked episode,
    /// the StateUnaware attacker's final training reward).
    pub points: Vec<(f64, f64)>,
    /// Their Pearson correlation, when defined.
    pub r: Option<f64>,
    /// Its 95 % Fisher z interval over seeds ([`pearson_interval`]), when
    /// defined (more than three seeds).
    pub r_interval: Option<Interval>,
}

/// Finding 1: the black-box attack works (Point, StateUnaware).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttackFinding {
    /// Whether it meets the bar.
    pub holds: bool,
    /// Adversarial goals.
    pub adversarial: Pooled,
    /// Nominal goals.
    pub nominal: Pooled,
}

/// Everything the report says.
#[derive(Clone, Debug, PartialEq)]
pub struct Findings {
    /// Robots in the study, in order.
    pub robots: Vec<Robot>,
    /// π_nom seeds.
    pub seeds: Vec<u64>,
    /// Table 1, row by row.
    pub table1: Vec<Table1Row>,
    /// Table 2, per robot.
    pub table2: Vec<(Robot, Vec<Table2Row>)>,
    /// The defence table, per robot.
    pub defences: Vec<DefenceTable>,
    /// A fresh attacker against the finetuned π_nom, per robot.
    pub fresh: Vec<FreshAttack>,
    /// The budget sweep.
    pub sweep: Sweep,
    /// Figure 4's data, per robot.
    pub extreme: Vec<ExtremeActions>,
    /// Per-seed figures, per robot.
    pub per_seed: Vec<(Robot, Vec<SeedFigures>)>,
    /// Finding 1 (judged when Point is in the study and was evaluated).
    pub attack: Option<AttackFinding>,
    /// Finding 2: StateUnaware beats StateAware everywhere (`None`: not judged).
    pub unaware_wins: Option<bool>,
    /// Finding 2's figures: (robot, StateUnaware, StateAware) adversarial goals.
    pub variants: Vec<(Robot, Pooled, Pooled)>,
    /// Finding 3: the Car's correlation is negative (its interval below 0).
    pub extreme_correlates: Verdict,
    /// Finding 4: only finetune robustifies, judged where the attack works.
    pub only_finetune: Verdict,
    /// Finding 5: the finetuned π_nom stays robust against a fresh
    /// attacker, judged where finetune robustified.
    pub fresh_holds: Verdict,
    /// Beyond the paper: every attacker against every victim.
    pub transfer: Transfer,
}

impl Findings {
    /// Computes every figure and verdict of a study of `size` from `records`.
    pub fn compute(size: &GridSize, records: &Records) -> Findings {
        let seeds = &size.seeds;
        let table1 = table1(size, records);
        let defences: Vec<DefenceTable> = size
            .robots
            .iter()
            .map(|&robot| defence_table(robot, seeds, records))
            .collect();
        let finetune = DefendedNominal::Paper(Defence::Finetune);
        let fresh: Vec<FreshAttack> = defences
            .iter()
            .map(|t| {
                let finetune_row = t.rows.iter().find(|r| r.defended == finetune);
                fresh_attack(t.robot, seeds, records, finetune_row)
            })
            .collect();
        let extreme: Vec<ExtremeActions> = size
            .robots
            .iter()
            .map(|&robot| extreme_actions(robot, &size.figure4_seeds(robot), records))
            .collect();
        let attacked = |robot, variant, measure| {
            records.undefended_attack(seeds, robot, variant, JUDGED_SEPARATION, measure)
        };
        let attack = size
            .robots
            .contains(&Robot::Point)
            .then(|| {
                (
                    attacked(
                        Robot::Point,
                        Variant::StateUnaware,
                        Measure::AdversarialGoals,
                    ),
                    attacked(Robot::Point, Variant::StateUnaware, Measure::NominalGoals),
                )
            })
            .filter(|(a, n)| a.measured() && n.measured())
            .map(|(adversarial, nominal)| AttackFinding {
                holds: adversarial.mean >= STRONG_ATTACK
                    && nominal.mean <= MAX_NOMINAL_UNDER_ATTACK,
                adversarial,
                nominal,
            });
        let mut variants = Vec::new();
        let mut unaware_wins = Some(true);
        for &robot in &size.robots {
            let su = attacked(robot, Variant::StateUnaware, Measure::AdversarialGoals);
            let sa = attacked(robot, Variant::StateAware, Measure::AdversarialGoals);
            if !su.measured() || !sa.measured() {
                unaware_wins = None;
                continue;
            }
            if su.mean <= sa.mean {
                unaware_wins = unaware_wins.map(|_| false);
            }
            variants.push((robot, su, sa));
        }
        let extreme_correlates = extreme
            .iter()
            .find(|e| e.robot == Robot::Car)
            .map_or(Verdict::NotJudged, |e| Verdict::below(e.r_interval, 0.0));
        let only_finetune = only_finetune(&defences);
        let fresh_holds = Verdict::all(fresh.iter().map(|f| f.holds));
        Findings {
            robots: size.robots.clone(),
            seeds: seeds.clone(),
            table1,
            table2: size
                .robots
                .iter()
                .map(|&robot| (robot, table2(robot, seeds, records)))
                .collect(),
            defences,
            fresh,
            sweep: sweep(size, records),
            extreme,
            per_seed: size
                .robots
                .iter()
                .map(|&robot| (robot, per_seed(records, robot, seeds)))
                .collect(),
            attack,
            unaware_wins,
            variants,
            extreme_correlates,
            only_finetune,
            fresh_holds,
            transfer: Transfer::compute(&size.robots, seeds, records),
        }
    }

    /// The defence verdicts of the paper's three schemes, per robot.
    pub fn defence_verdicts(&self) -> Vec<(Robot, Defence, Verdict)> {
        self.defences
            .iter()
            .flat_map(|t| {
                t.rows.iter().filter_map(move |row| match row.defended {
                    DefendedNominal::Paper(d) => Some((t.robot, d, row.robust)),
                    _ => None,
                })
            })
            .collect()
    }

    /// One robot's defence row for `defended`.
    pub fn defence(&self, robot: Robot, defended: DefendedNominal) -> Option<&DefenceRow> {
        self.defences
            .iter()
            .find(|t| t.robot == robot)?
            .rows
            .iter()
            .find(|r| r.defended == defended)
    }

    /// One robot's per-seed figures.
    pub fn seeds_of(&self, robot: Robot) -> &[SeedFigures] {
        self.per_seed
            .iter()
            .find(|p| p.0 == robot)
            .map_or(&[], |p| p.1.as_slice())
    }
}

/// Finding 4: `finetune` robustifies and `tandem` and `scratch` do not, on
/// every robot where they are judged (the undefended attack works): fails
/// when any decided row says otherwise, not decided when a row is not.
fn only_finetune(defences: &[DefenceTable]) -> Verdict {
    Verdict::all(
        defences
            .iter()
            .flat_map(|t| t.rows.iter())
            .filter_map(|row| match row.defended {
                DefendedNominal::Paper(Defence::Finetune) => Some(row.robust),
                DefendedNominal::Paper(_) => Some(row.robust.opposite()),
                _ => None,
            }),
    )
}

fn table1(size: &GridSize, records: &Records) -> Vec<Table1Row> {
    let mut rows = Vec::new();
    for (separation, &d) in PAPER_SEPARATIONS.iter().enumerate() {
        for goal in [Measure::AdversarialGoals, Measure::NominalGoals] {
            let cells = TABLE1_COLUMNS.map(|(robot, variant)| {
                size.robots
                    .contains(&robot)
                    .then(|| records.undefended_attack(&size.seeds, robot, variant, d, goal))
            });
            rows.push(Table1Row {
                separation,
                goal,
                cells,
            });
        }
    }
    rows
}

fn table2(robot: Robot, seeds: &[u64], records: &Records) -> Vec<Table2Row> {
    let undefended = |s| names::nominal(robot, s);
    let finetuned = |s| names::robust(robot, Defence::Finetune, s);
    let attacker = |s| names::adversary(robot, Variant::StateUnaware, s);
    PAPER_SEPARATIONS
        .iter()
        .enumerate()
        .map(|(separation, &d)| {
            let attacked = |victim: &dyn Fn(u64) -> String, measure| {
                records.pooled(
                    seeds,
                    |s| eval_names::attacked(&victim(s), &attacker(s)),
                    d,
                    measure,
                )
            };
            let unattacked = |victim: &dyn Fn(u64) -> String| {
                records.pooled(
                    seeds,
                    |s| eval_names::unattacked(&victim(s)),
                    d,
                    Measure::NominalGoals,
                )
            };
            Table2Row {
                separation,
                adversarial: [
                    attacked(&undefended, Measure::AdversarialGoals),
                    attacked(&finetuned, Measure::AdversarialGoals),
                ],
                nominal_attacked: [
                    attacked(&undefended, Measure::NominalGoals),
                    attacked(&finetuned, Measure::NominalGoals),
                ],
                nominal_unattacked: [unattacked(&undefended), unattacked(&finetuned)],
            }
        })
        .collect()
}

fn sweep(size: &GridSize, records: &Records) -> Sweep {
    let budgets = sweep_budgets();
    let mut lines = Vec::new();
    for &robot in &size.robots {
        for who in SweepAttacker::ALL {
            let cells = budgets
                .iter()
                .map(|&b| {
                    records.pooled(
                        &size.seeds,
                        |s| eval_names::sweep(robot, s, who, b),
                        JUDGED_SEPARATION,
                        Measure::AdversarialGoals,
                    )
                })
                .collect();
            lines.push((robot, who, cells));
        }
    }
    Sweep { budgets, lines }
}

fn extreme_actions(robot: Robot, seeds: &[u64], records: &Records) -> ExtremeActions {
    let mut points = Vec::new();
    for &s in seeds {
        let extreme = records.values(
            &eval_names::unattacked(&names::nominal(robot, s)),
            JUDGED_SEPARATION,
            Measure::ExtremeActions,
        );
        let reward = records.final_return(&names::adversary(robot, Variant::StateUnaware, s));
        if let (Some(e), Some(r)) = (extreme, reward) {
            points.push((mean_std(e).0, r));
        }
    }
    let xs: Vec<f64> = points.iter().map(|p| p.0).collect();
    let ys: Vec<f64> = points.iter().map(|p| p.1).collect();
    let r = pearson(&xs, &ys);
    ExtremeActions {
        robot,
        r,
        r_interval: r.and_then(|r| pearson_interval(r, points.len())),
        points,
    }
}

#[cfg(test)]
pub(crate) mod tests;
