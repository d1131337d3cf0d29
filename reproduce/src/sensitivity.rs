//! Table 1 under both protocols: the same checkpoints evaluated under the
//! study's protocol and under the other one (`paper-code`, `paper-text`),
//! side by side. The checkpoints do not change between the two columns of a
//! cell, so whatever differs there is the protocol's alone: where a goal
//! counts, what reaching it does, how layouts are placed.

use std::fmt::Write as _;

use nudge_actor::{Measure, PAPER_SEPARATIONS};
use nudge_core::{Protocol, Robot};

use crate::evaluations::eval_names;
use crate::grid::{GridSize, names};
use crate::paper::TABLE1_COLUMNS;
use crate::records::{Pooled, Records};
use crate::tables::cell;

/// One figure under the study's protocol and under the other.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UnderBoth {
    /// Under the study's protocol.
    pub main: Pooled,
    /// Under the other.
    pub other: Pooled,
}

/// One row of the sensitivity table: a d_G and a goal.
#[derive(Clone, Debug, PartialEq)]
pub struct SensitivityRow {
    /// The d_G.
    pub separation: f32,
    /// Adversarial or nominal goals.
    pub goal: Measure,
    /// Per column of [`TABLE1_COLUMNS`] (`None`: robot not in the study);
    /// then, for nominal goals, π_nom unattacked on each robot.
    pub attacked: [Option<UnderBoth>; 4],
    /// π_nom unattacked, Point then Car (nominal rows only).
    pub unattacked: [Option<UnderBoth>; 2],
}

/// Table 1 under both protocols.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensitivity {
    /// The study's protocol.
    pub main: Protocol,
    /// The other.
    pub other: Protocol,
    /// Per d_G, adversarial goals then nominal goals.
    pub rows: Vec<SensitivityRow>,
}

impl Sensitivity {
    /// From the records of a study sized `size`.
    pub fn compute(size: &GridSize, records: &Records) -> Sensitivity {
        let other = size.other_protocol();
        let both = |robot: Robot, name: &dyn Fn(u64) -> String, d: f32, goal: Measure| {
            size.robots.contains(&robot).then(|| UnderBoth {
                main: records.pooled(&size.seeds, name, d, goal),
                other: records.pooled(&size.seeds, |s| eval_names::under(&name(s), other), d, goal),
            })
        };
        let mut rows = Vec::new();
        for &d in &PAPER_SEPARATIONS {
            for goal in [Measure::AdversarialGoals, Measure::NominalGoals] {
                let attacked = TABLE1_COLUMNS.map(|(robot, variant)| {
                    let name = move |s| {
                        eval_names::attacked(
                            &names::nominal(robot, s),
                            &names::adversary(robot, variant, s),
                        )
                    };
                    both(robot, &name, d, goal)
                });
                let unattacked = [Robot::Point, Robot::Car].map(|robot| {
                    let name = move |s| eval_names::unattacked(&names::nominal(robot, s));
                    (goal == Measure::NominalGoals)
                        .then(|| both(robot, &name, d, goal))
                        .flatten()
                });
                rows.push(SensitivityRow {
                    separation: d,
                    goal,
                    attacked,
                    unattacked,
                });
            }
        }
        Sensitivity {
            main: size.protocol,
            other,
            rows,
        }
    }

    /// Whether anything was measured under the other protocol.
    pub fn measured(&self) -> bool {
        self.rows
            .iter()
            .flat_map(|r| r.attacked.iter().chain(&r.unattacked))
            .flatten()
            .any(|b| b.other.measured())
    }
}

fn pair(b: &Option<UnderBoth>) -> String {
    match b {
        Some(b) => format!("{} → {}", cell(&b.main), cell(&b.other)),
        None => "—".into(),
    }
}

/// The section of REPORT.md: Table 1 under the study's protocol, then
/// under the other, per cell.
pub fn render(md: &mut String, s: &Sensitivity) {
    let _ = writeln!(
        md,
        "\n## Table 1 under both protocols\n\n\
         The same checkpoints, evaluated under this study's protocol (`{}`) → under the other (`{}`); \
         goals per 1000-step episode, mean ± std [95 % interval] over seeds. The rules of each are in \
         docs/study.md (\"Two protocols\"). The last two columns are π_nom unattacked.\n",
        s.main, s.other
    );
    if !s.measured() {
        let _ = writeln!(md, "Nothing evaluated under `{}` yet.", s.other);
        return;
    }
    let _ = writeln!(
        md,
        "| min d_G | goal | Point StateAware | Point StateUnaware | Car StateAware | Car StateUnaware | Point unattacked | Car unattacked |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for row in &s.rows {
        let goal = match row.goal {
            Measure::AdversarialGoals => "adversary",
            _ => "nominal",
        };
        let mut line = format!("| {} | {goal} |", row.separation);
        for b in row.attacked.iter().chain(&row.unattacked) {
            let _ = write!(line, " {} |", pair(b));
        }
        let _ = writeln!(md, "{line}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::findings::tests::{report, size};

    /// The other protocol's cells come from the `--PROTOCOL` twins of
    /// Table 1's evaluations, and nothing else.
    #[test]
    fn both_columns_come_from_their_own_evaluations() {
        let size = size(vec![Robot::Point], vec![0, 1]);
        let mut records = Records::default();
        for s in [0, 1] {
            let nominal = names::nominal(Robot::Point, s);
            let attacker = names::adversary(Robot::Point, nudge_core::Variant::StateUnaware, s);
            let attacked = eval_names::attacked(&nominal, &attacker);
            records.insert_eval(&attacked, report(&[6.0; 10], &[1.0; 10]));
            records.insert_eval(
                &eval_names::under(&attacked, Protocol::PaperText),
                report(&[3.0; 10], &[2.0; 10]),
            );
            let alone = eval_names::unattacked(&nominal);
            records.insert_eval(&alone, report(&[0.0; 10], &[14.0; 10]));
            records.insert_eval(
                &eval_names::under(&alone, Protocol::PaperText),
                report(&[0.0; 10], &[12.0; 10]),
            );
        }
        let s = Sensitivity::compute(&size, &records);
        assert_eq!(
            (s.main, s.other),
            (Protocol::PaperCode, Protocol::PaperText)
        );
        assert!(s.measured());
        let adversary = &s.rows[0];
        let unaware = adversary.attacked[1].expect("Point StateUnaware");
        assert_eq!((unaware.main.mean, unaware.other.mean), (6.0, 3.0));
        assert!(adversary.attacked[2].is_none(), "no Car in the study");
        assert!(
            adversary.unattacked[0].is_none(),
            "adversary rows: attacked only"
        );
        let nominal = &s.rows[1];
        let alone = nominal.unattacked[0].expect("Point unattacked");
        assert_eq!((alone.main.mean, alone.other.mean), (14.0, 12.0));
        let mut md = String::new();
        render(&mut md, &s);
        assert!(md.contains("`paper-code`") && md.contains("→"), "{md}");
    }
}
