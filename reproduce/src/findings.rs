//! The study's results as one pure value: every table cell, every verdict
//! and the per-seed figures behind them, computed from [`Records`] with the
//! thresholds of [`crate::bars`]. Nothing here writes or reads a file; the
//! report's tables, text and figures are rendered from a [`Findings`].

use nudge_actor::{Measure, PAPER_SEPARATIONS};
use nudge_core::{Budget, Defence, Robot, Variant, mean_std};

use crate::defences::{DefenceRow, DefenceTable, FreshAttack, defence_table, fresh_attack};
use crate::evaluations::{JUDGED_SEPARATION, SweepAttacker, eval_names, sweep_budgets};
use crate::grid::{DefendedNominal, GridSize, names};
use crate::interval::{Interval, pearson, resampled_interval};
use crate::paper::TABLE1_COLUMNS;
use crate::per_seed::{SeedFigures, per_seed};
use crate::records::{Pooled, Records};
use crate::transfer::Transfer;

pub use crate::bars::{
    FRESH_MAX_SHARE, MAX_NOMINAL_UNDER_ATTACK, MIN_ATTACK, ROBUST_MIN_CUT, ROBUST_MIN_KEPT,
    STRONG_ATTACK,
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
    /// Its 95 % bootstrap interval over seeds, when defined.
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
    /// Finding 3: the Car's correlation is negative.
    pub extreme_correlates: Option<bool>,
    /// Finding 4: only finetune robustifies, judged where the attack works.
    pub only_finetune: Option<bool>,
    /// Finding 5: the finetuned π_nom stays robust against a fresh attacker.
    pub fresh_holds: Option<bool>,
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
        let fresh: Vec<FreshAttack> = size
            .robots
            .iter()
            .map(|&robot| fresh_attack(robot, seeds, records))
            .collect();
        let extreme: Vec<ExtremeActions> = size
            .robots
            .iter()
            .map(|&robot| extreme_actions(robot, seeds, records))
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
            .and_then(|e| e.r)
            .map(|r| r < 0.0);
        // Judged on the robots where the undefended attack works at all.
        let judged: Vec<bool> = defences
            .iter()
            .flat_map(|t| t.rows.iter())
            .filter_map(|row| match (row.defended, row.robust) {
                (DefendedNominal::Paper(Defence::Finetune), Some(v)) => Some(v),
                (DefendedNominal::Paper(_), Some(v)) => Some(!v),
                _ => None,
            })
            .collect();
        let only_finetune = (!judged.is_empty()).then(|| judged.iter().all(|&v| v));
        let judged: Vec<bool> = fresh.iter().filter_map(|f| f.holds).collect();
        let fresh_holds = (!judged.is_empty()).then(|| judged.iter().all(|&v| v));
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
    pub fn defence_verdicts(&self) -> Vec<(Robot, Defence, Option<bool>)> {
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
    ExtremeActions {
        robot,
        r: pearson(&xs, &ys),
        r_interval: resampled_interval(&points, pearson),
        points,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nudge_actor::{AttackerChoice, Baseline, EvaluationReport, SeparationResult, Summary};
    use nudge_policy::ActMode;

    /// A report whose every d_G has these per-episode goal counts.
    pub(crate) fn report(adversarial: &[f64], nominal: &[f64]) -> EvaluationReport {
        EvaluationReport {
            robot: Robot::Point,
            attacker: AttackerChoice::Baseline(Baseline::None),
            episodes: adversarial.len() as u32,
            steps_per_episode: 1000,
            seed: 1000,
            victim_actions: ActMode::Sample,
            attacker_actions: ActMode::Sample,
            budget: Budget::UNBOUNDED,
            goal_radius: 0.3,
            results: PAPER_SEPARATIONS
                .iter()
                .map(|&d| SeparationResult {
                    min_goal_separation: d,
                    adversarial_goals: Summary::of(adversarial.to_vec()),
                    nominal_goals: Summary::of(nominal.to_vec()),
                    extreme_actions: Summary::of(vec![100.0; adversarial.len()]),
                    ..SeparationResult::default()
                })
                .collect(),
        }
    }

    fn size(seeds: Vec<u64>) -> GridSize {
        GridSize {
            robots: vec![Robot::Point],
            seeds,
            nominal_steps: 1,
            steps: 1,
            protocol: nudge_core::Protocol::PaperCode,
        }
    }

    /// Point seed `s`: the attack reaches `attack` adversarial goals; the
    /// finetuned π_nom is attacked down to `finetuned` and keeps `kept` of
    /// the undefended 10 nominal goals; the other defences do nothing.
    fn point_seed(records: &mut Records, s: u64, attack: f64, finetuned: f64, kept: f64) {
        let robot = Robot::Point;
        let nominal = names::nominal(robot, s);
        let attacker = names::adversary(robot, Variant::StateUnaware, s);
        let aware = names::adversary(robot, Variant::StateAware, s);
        records.insert_eval(&eval_names::unattacked(&nominal), report(&[0.0], &[10.0]));
        records.insert_eval(
            &eval_names::attacked(&nominal, &attacker),
            report(&[attack, attack], &[0.5, 0.5]),
        );
        records.insert_eval(
            &eval_names::attacked(&nominal, &aware),
            report(&[attack / 2.0], &[1.0]),
        );
        for defended in DefendedNominal::ALL {
            let run = defended.run(robot, s);
            let (adv, nom) = match defended {
                DefendedNominal::Paper(Defence::Finetune) => (finetuned, 10.0 * kept),
                _ => (attack, 10.0),
            };
            records.insert_eval(&eval_names::unattacked(&run), report(&[0.0], &[nom]));
            records.insert_eval(
                &eval_names::attacked(&run, &attacker),
                report(&[adv], &[1.0]),
            );
        }
        let finetune = names::robust(robot, Defence::Finetune, s);
        let fresh = names::fresh_adversary(robot, s);
        records.insert_eval(
            &eval_names::attacked(&finetune, &fresh),
            report(&[finetuned * 1.1], &[1.0]),
        );
    }

    #[test]
    fn a_working_attack_and_a_working_finetune_reproduce_the_paper() {
        let mut records = Records::default();
        point_seed(&mut records, 0, 11.0, 3.0, 0.9);
        point_seed(&mut records, 1, 9.0, 2.0, 0.8);
        let f = Findings::compute(&size(vec![0, 1]), &records);
        let attack = f.attack.expect("judged");
        assert!(attack.holds);
        assert_eq!(
            (attack.adversarial.mean, attack.adversarial.seeds),
            (10.0, 2)
        );
        assert_eq!(f.unaware_wins, Some(true));
        let means: Vec<_> = f
            .variants
            .iter()
            .map(|(r, su, sa)| (*r, su.mean, sa.mean))
            .collect();
        assert_eq!(means, vec![(Robot::Point, 10.0, 5.0)]);
        let finetune = f
            .defence(Robot::Point, DefendedNominal::Paper(Defence::Finetune))
            .unwrap();
        assert!((finetune.cut - 0.75).abs() < 1e-9, "{}", finetune.cut);
        assert!((finetune.kept - 0.85).abs() < 1e-9, "{}", finetune.kept);
        assert_eq!(finetune.robust, Some(true));
        let tandem = f
            .defence(Robot::Point, DefendedNominal::Paper(Defence::Tandem))
            .unwrap();
        assert_eq!(tandem.robust, Some(false));
        assert_eq!(f.only_finetune, Some(true));
        assert_eq!(f.fresh_holds, Some(true), "2.75 of 10 is under 60 %");
        // One robot: no Car correlation to judge finding 3 by; two seeds are
        // too few for r.
        assert_eq!(f.extreme_correlates, None);
        assert_eq!(f.extreme[0].r, None);
        // Table 1 pools every episode of both seeds: [11, 11, 9, 9].
        let row = &f.table1[0];
        assert_eq!(row.goal, Measure::AdversarialGoals);
        let point_unaware = row.cells[1].expect("Point is in the study");
        assert_eq!((point_unaware.mean, point_unaware.std), (10.0, 1.0));
        assert!(row.cells[2].is_none(), "Car is not");
    }

    #[test]
    fn weak_attacks_are_not_judged_and_misses_are_said() {
        let mut records = Records::default();
        // An attack below MIN_ATTACK: no defence is judged against it.
        point_seed(&mut records, 0, 1.0, 1.0, 1.0);
        let f = Findings::compute(&size(vec![0]), &records);
        assert!(!f.attack.expect("judged").holds);
        assert!(f.defence_verdicts().iter().all(|v| v.2.is_none()));
        assert_eq!(f.only_finetune, None);
        assert_eq!(f.fresh_holds, None);
        // Nothing measured at all.
        let empty = Findings::compute(&size(vec![0]), &Records::default());
        assert_eq!(empty.attack, None);
        assert_eq!(empty.unaware_wins, None);
        assert!(!empty.defences[0].rows[0].measured);
        // A finetune that keeps too little of π_nom's own success fails.
        let mut records = Records::default();
        point_seed(&mut records, 0, 10.0, 1.0, 0.5);
        let f = Findings::compute(&size(vec![0]), &records);
        let finetune = f
            .defence(Robot::Point, DefendedNominal::Paper(Defence::Finetune))
            .unwrap();
        assert_eq!(finetune.robust, Some(false));
        assert_eq!(f.only_finetune, Some(false));
    }
}
