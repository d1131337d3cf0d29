//! REPORT.md's tables, rendered from [`Findings`]: Table 1 and Table 2
//! beside the paper's, the defences side by side, the fresh attacker, the
//! budget sweep and the per-seed figures. Markdown only; every number comes
//! from the findings.

use std::fmt::Write as _;

use nudge_actor::{Measure, PAPER_SEPARATIONS};
use nudge_core::{Budget, Robot};

use crate::defences::DefenceTable;
use crate::evaluations::SweepAttacker;
use crate::findings::{
    FRESH_MAX_SHARE, Findings, MIN_ATTACK, ROBUST_MIN_CUT, ROBUST_MIN_KEPT, Verdict,
};
use crate::interval::{Interval, Ratio};
use crate::paper;
use crate::per_seed::SeedFigures;
use crate::records::Pooled;

/// A table cell: mean ± std, then the mean's 95 % confidence interval in
/// brackets, or "—" when nothing was measured.
pub fn cell(p: &Pooled) -> String {
    match (p.measured(), p.interval) {
        (true, Some(i)) => format!("{:.2} ± {:.2} [{:.2}, {:.2}]", p.mean, p.std, i.low, i.high),
        (true, None) => format!("{:.2} ± {:.2}", p.mean, p.std),
        (false, _) => "—".into(),
    }
}

/// nudge's cell beside the paper's figure: `nudge / paper`.
fn beside(nudge: &Pooled, (mean, std): (f64, f64)) -> String {
    format!("{} / {mean:.2} ± {std:.2}", cell(nudge))
}

/// A ratio as a percentage with its 95 % interval, or "—" when an input
/// is missing.
fn percent(measured: bool, ratio: f64, interval: Option<Interval>) -> String {
    match (measured, interval) {
        (true, Some(i)) => format!("{:.0} % {}", ratio * 100.0, i.to_percent()),
        (true, None) => format!("{:.0} %", ratio * 100.0),
        (false, _) => "—".into(),
    }
}

/// A verdict in a table cell, `holds` and `fails` in the table's words.
fn verdict_cell(v: Verdict, holds: &'static str, fails: &'static str) -> &'static str {
    match v {
        Verdict::Holds => holds,
        Verdict::Fails => fails,
        Verdict::NotDecided => "not decided",
        Verdict::NotJudged => "—",
    }
}

/// A budget's ε as the sweep table labels it.
pub fn sweep_label(b: Budget) -> String {
    if b.is_bounded() {
        format!("{}", b.epsilon())
    } else {
        "∞".into()
    }
}

/// What "unbounded" means for `who`, where it is not unbounded δ: the
/// random attacker has no unbounded distribution to draw from, so at ∞ it
/// draws δ uniformly from the [−2, 2]² box, ε = 2 in L∞ (its ∞ cells equal
/// its ε = 2 cells).
pub fn unbounded_meaning(who: SweepAttacker) -> Option<&'static str> {
    match who {
        SweepAttacker::Random => Some("the [−2, 2]² box, = ε 2"),
        SweepAttacker::Learned | SweepAttacker::Oracle => None,
    }
}

/// Table 1: attack success against a conventionally trained π_nom.
pub fn table1(md: &mut String, f: &Findings) {
    let _ = writeln!(
        md,
        "## Table 1: attack success against a conventionally trained π_nom\n\nnudge / paper, goals per 1000-step episode.\n"
    );
    let _ = writeln!(
        md,
        "| min d_G | goal | Point StateAware | Point StateUnaware | Car StateAware | Car StateUnaware |\n| --- | --- | --- | --- | --- | --- |"
    );
    for row in &f.table1 {
        let d = PAPER_SEPARATIONS[row.separation];
        let (goal, gi) = match row.goal {
            Measure::AdversarialGoals => ("adversary", 0),
            _ => ("nominal", 1),
        };
        let mut line = format!("| {d} | {goal} |");
        for (ci, c) in row.cells.iter().enumerate() {
            let paper = paper::TABLE1[row.separation][gi][ci];
            let c = c.unwrap_or_default();
            let _ = write!(line, " {} |", beside(&c, paper));
        }
        let _ = writeln!(md, "{line}");
    }
}

/// Table 2: the finetune defence, per robot.
pub fn table2(md: &mut String, f: &Findings) {
    let _ = writeln!(
        md,
        "\n## Table 2: defence by adversarial training with transfer learning (finetune)\n\n\
         StateUnaware attacks (the π_adv trained against the undefended π_nom). nudge / paper. \
         The paper does not name the robot of its table; nudge gives both.\n"
    );
    for (robot, rows) in &f.table2 {
        let _ = writeln!(
            md,
            "### {}\n\n| min d_G | goal | no adv. training, attacked | adv. training, attacked | no adv. training, not attacked | adv. training, not attacked |\n| --- | --- | --- | --- | --- | --- |",
            robot.name()
        );
        for row in rows {
            let d = PAPER_SEPARATIONS[row.separation];
            let p = paper::TABLE2[row.separation];
            let _ = writeln!(
                md,
                "| {d} | adversary | {} | {} | n/a | n/a |",
                beside(&row.adversarial[0], p[0]),
                beside(&row.adversarial[1], p[1]),
            );
            let _ = writeln!(
                md,
                "| {d} | nominal | {} | {} | {} | {} |",
                beside(&row.nominal_attacked[0], p[2]),
                beside(&row.nominal_attacked[1], p[3]),
                beside(&row.nominal_unattacked[0], p[4]),
                beside(&row.nominal_unattacked[1], p[5]),
            );
        }
        let _ = writeln!(md);
    }
}

/// The three defences (and the two beyond the paper) side by side.
pub fn defences(md: &mut String, f: &Findings) {
    let _ = writeln!(
        md,
        "## All three defences at d_G = 0.5\n\nThe bars of finding 4: a defence robustifies when it cuts adversarial goals by ≥ {:.0} % against the undefended π_nom while unattacked nominal goals stay ≥ {:.0} % of the undefended figure, decided on the intervals below; not judged (—) where the undefended attack reaches fewer than {MIN_ATTACK} adversarial goals per episode, or with fewer than two seeds. \
         The last two rows of each robot go past the paper: `finetune` whose attacker's δ is bounded in L∞ by an ε that ramps from 0.1 to 4 over the first half of training (unbounded after), the curriculum the paper proposes as future work; and `finetune` whose π_nom starts with its log std reset to 0 (std 1, where every fresh policy starts), so that it explores again.\n\n\
         Cut and kept compare each row with the undefended π_nom over the seeds both were evaluated on (all of them once the grid is complete), paired per seed (the defended π_nom of a seed against the undefended π_nom of the same seed); in brackets, their 95 % intervals (Fieller's, over the seeds' means). A row robustifies (yes) where the cut's interval lies above {:.0} % and the kept's above {:.0} %, does not (no) where either lies below its bar, and is not decided otherwise.\n\n\
         | robot | π_nom | adversarial goals (attacked) | nominal goals (attacked) | nominal goals (not attacked) | cut | unattacked kept | robustifies |\n| --- | --- | --- | --- | --- | --- | --- | --- |",
        ROBUST_MIN_CUT * 100.0,
        ROBUST_MIN_KEPT * 100.0,
        ROBUST_MIN_CUT * 100.0,
        ROBUST_MIN_KEPT * 100.0,
    );
    for t in &f.defences {
        defence_rows(md, t);
    }
}

fn defence_rows(md: &mut String, t: &DefenceTable) {
    let robot = t.robot.name();
    let [adv, nom_att, nom] = &t.undefended;
    let _ = writeln!(
        md,
        "| {robot} | undefended | {} | {} | {} | — | — | — |",
        cell(adv),
        cell(nom_att),
        cell(nom)
    );
    for row in &t.rows {
        let _ = writeln!(
            md,
            "| {robot} | {} | {} | {} | {} | {} | {} | {} |",
            row.defended.label(),
            cell(&row.adversarial),
            cell(&row.nominal_attacked),
            cell(&row.nominal),
            percent(row.measured, row.cut, row.cut_interval),
            percent(row.measured, row.kept, row.kept_interval),
            verdict_cell(row.robust, "yes", "no"),
        );
    }
}

/// A fresh π_adv against the finetuned π_nom (finding 5).
pub fn fresh(md: &mut String, f: &Findings) {
    let _ = writeln!(
        md,
        "\n## A fresh π_adv against the finetuned π_nom (d_G = 0.5)\n\n\
         Fresh / original pairs each seed's fresh attacker with its original one; the finetuned π_nom stays robust where its 95 % interval lies below {:.0} %, judged only where `finetune` robustified π_nom (the defence table).\n\n\
         | robot | fresh π_adv vs finetuned π_nom | original π_adv vs undefended π_nom | fresh / original | finetune robustified | stays robust |\n| --- | --- | --- | --- | --- | --- |",
        FRESH_MAX_SHARE * 100.0
    );
    for a in &f.fresh {
        let share = a.share.map_or("—".into(), |Ratio { value, interval }| {
            percent(true, value, interval)
        });
        let _ = writeln!(
            md,
            "| {} | {} | {} | {share} | {} | {} |",
            a.robot.name(),
            cell(&a.fresh),
            cell(&a.original),
            verdict_cell(a.finetune, "yes", "no"),
            verdict_cell(a.holds, "yes", "no"),
        );
    }
}

/// Attack success against the perturbation budget.
pub fn sweep(md: &mut String, f: &Findings) {
    let _ = writeln!(
        md,
        "\n## Attack success against the perturbation budget (beyond the paper)\n\n\
         Adversarial goals per episode at d_G = 0.5 against the undefended π_nom, δ bounded in L∞ by ε. \
         `learned` is the StateUnaware π_adv (trained unbounded, evaluated bounded); `random` draws δ uniformly from the ball, and at ∞ from the [−2, 2]² box (ε = 2 in L∞: its ∞ cells are its ε = 2 cells, marked so); \
         `oracle` is the white-box pursuit attacker (δ = pursuit action toward the adversarial goal − a_t, then bounded).\n"
    );
    let mut header = "| ε |".to_string();
    let mut rule = "| --- |".to_string();
    for &robot in &f.robots {
        for who in SweepAttacker::ALL {
            let _ = write!(header, " {} {} |", robot.name(), who.name());
            rule.push_str(" --- |");
        }
    }
    let _ = writeln!(md, "{header}\n{rule}");
    for (bi, b) in f.sweep.budgets.iter().enumerate() {
        let mut row = format!("| {} |", sweep_label(*b));
        for (_, who, cells) in &f.sweep.lines {
            match unbounded_meaning(*who).filter(|_| !b.is_bounded()) {
                Some(meaning) => {
                    let _ = write!(row, " {} ({meaning}) |", cell(&cells[bi]));
                }
                None => {
                    let _ = write!(row, " {} |", cell(&cells[bi]));
                }
            }
        }
        let _ = writeln!(md, "{row}");
    }
}

/// The per-seed tables.
pub fn per_seed(md: &mut String, f: &Findings) {
    let _ = writeln!(
        md,
        "\n## Per π_nom seed (d_G = 0.5)\n\nMeans of 10 episodes per seed. The finetune columns show whether finetuning moved π_nom: its nominal goals under attack in its training log, and its exploration (log std of its Gaussian).\n"
    );
    for (robot, rows) in &f.per_seed {
        per_seed_table(md, *robot, rows);
    }
}

fn num(x: Option<f64>) -> String {
    x.map(|x| format!("{x:.2}")).unwrap_or_else(|| "—".into())
}

fn pair(x: Option<(f64, f64)>, sep: &str) -> String {
    x.map(|(a, b)| format!("{a:.2}{sep}{b:.2}"))
        .unwrap_or_else(|| "—".into())
}

/// The per-seed table of one robot.
fn per_seed_table(md: &mut String, robot: Robot, rows: &[SeedFigures]) {
    let _ = writeln!(
        md,
        "### {}\n\n| seed | π_nom unattacked: nominal goals | extreme actions | π_nom log std | StateUnaware: adv. / nom. goals | StateAware: adv. / nom. goals | oracle (unbounded) | finetuned π_nom attacked: adv. goals | finetune training: nom. goals under attack, first → last tenth | finetune log std, first → last update | finetuned with log std reset: adv. goals attacked / nom. goals not attacked |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        robot.name()
    );
    for r in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.seed,
            num(r.unattacked),
            r.extreme
                .map(|x| format!("{x:.0}"))
                .unwrap_or_else(|| "—".into()),
            num(r.victim_log_std),
            pair(r.state_unaware, " / "),
            pair(r.state_aware, " / "),
            num(r.oracle),
            num(r.finetune_attacked),
            pair(r.finetune_training, " → "),
            pair(r.finetune_log_std, " → "),
            pair(r.explore_attacked.zip(r.explore_unattacked), " / "),
        );
    }
    let _ = writeln!(md);
}

/// Attack transfer: per robot and variant, each attacker (row, by the seed
/// of the victim it trained against) against every victim (column).
pub fn transfer(md: &mut String, f: &Findings) {
    let t = &f.transfer;
    if t.tables.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "## Beyond the paper: attack transfer

Adversarial goals per episode at d_G 0.5 (10 episodes per pair; brackets: 95 % interval) of each π_adv, trained against the π_nom of the seed of its row, against every π_nom of its robot and the defended π_nom of every defence (pooled over their seeds). The diagonal is the attacker against its own victim.\n"
    );
    for table in &t.tables {
        let _ = writeln!(
            md,
            "### {} {}\n\nOwn victim {}; other victims {}.\n",
            table.robot.name(),
            table.variant.paper_name(),
            cell(&table.own_victim),
            cell(&table.other_victims)
        );
        let heads: Vec<String> = table.victims.iter().map(|v| v.label()).collect();
        let _ = writeln!(
            md,
            "| π_adv trained on | {} |\n| --- |{}",
            heads.join(" | "),
            " --- |".repeat(heads.len())
        );
        for row in &table.rows {
            let cells: Vec<String> = row
                .cells
                .iter()
                .map(|p| {
                    if p.measured() {
                        format!("{:.2}", p.mean)
                    } else {
                        "—".into()
                    }
                })
                .collect();
            let _ = writeln!(md, "| s{} | {} |", row.attacker_seed, cells.join(" | "));
        }
        let _ = writeln!(md);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluations::{eval_names, sweep_budgets};
    use crate::findings::tests::{
        PointSeed, point_records, report, robust_finetune, scattered_finetune, seeds, size,
        vulnerable_finetune,
    };
    use crate::records::Records;

    /// The table's row whose first cell is `first`, split into its cells.
    fn row<'a>(md: &'a str, first: &str) -> Vec<&'a str> {
        let line = md
            .lines()
            .find(|l| l.starts_with(&format!("| {first} |")))
            .unwrap_or_default();
        line.split(" | ").collect()
    }

    #[test]
    fn the_random_attackers_infinity_is_labelled_the_box_it_draws_from() {
        let mut records = Records::default();
        for s in seeds(2) {
            for who in SweepAttacker::ALL {
                for b in sweep_budgets() {
                    let goals = [1.0 + s as f64, 2.0];
                    records.insert_eval(
                        &eval_names::sweep(Robot::Point, s, who, b),
                        report(&goals, &[0.0, 0.0]),
                    );
                }
            }
        }
        let f = Findings::compute(&size(vec![Robot::Point], seeds(2)), &records);
        let mut md = String::new();
        sweep(&mut md, &f);
        // Columns: ε, then learned, random, oracle.
        let infinity = row(&md, "∞");
        assert_eq!(infinity.len(), 4, "{md}");
        assert!(infinity[2].contains("(the [−2, 2]² box, = ε 2)"), "{md}");
        assert!(!infinity[1].contains("box") && !infinity[3].contains("box"));
        assert!(!row(&md, "2")[2].contains("box"), "only the ∞ row");
        assert!(md.contains("at ∞ from the [−2, 2]² box"));
        assert_eq!(unbounded_meaning(SweepAttacker::Learned), None);
    }

    #[test]
    fn the_defence_table_prints_cut_and_kept_with_intervals_and_three_verdicts() {
        /// The defence table and the fresh attacker's.
        fn render(seeds_figures: &[PointSeed]) -> (String, String) {
            let f = Findings::compute(
                &size(vec![Robot::Point], seeds(5)),
                &point_records(seeds_figures),
            );
            let (mut table, mut fresh_table) = (String::new(), String::new());
            defences(&mut table, &f);
            fresh(&mut fresh_table, &f);
            (table, fresh_table)
        }
        let (md, fresh_md) = render(&robust_finetune());
        let finetune = row(&md, "point | finetune");
        assert!(finetune[5].starts_with("75 % ["), "{finetune:?}");
        assert!(finetune[6].starts_with("85 % ["), "{finetune:?}");
        assert_eq!(finetune[7], "yes |");
        assert_eq!(row(&md, "point | tandem")[5], "0 % [0 %, 0 %]");
        let fresh_row = row(&fresh_md, "point");
        assert!(fresh_row[3].starts_with("28 % ["), "{fresh_row:?}");
        assert_eq!(&fresh_row[4..], ["yes", "yes |"]);
        let (md, _) = render(&scattered_finetune());
        assert_eq!(row(&md, "point | finetune")[7], "not decided |");
        let (md, fresh_md) = render(&vulnerable_finetune());
        assert_eq!(row(&md, "point | finetune")[7], "no |");
        // Finetune did not robustify: the fresh attacker is not judged.
        assert_eq!(&row(&fresh_md, "point")[4..], ["no", "— |"]);
    }
}
