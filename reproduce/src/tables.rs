//! REPORT.md's tables, rendered from [`Findings`]: Table 1 and Table 2
//! beside the paper's, the defences side by side, the fresh attacker, the
//! budget sweep and the per-seed figures. Markdown only; every number comes
//! from the findings.

use std::fmt::Write as _;

use nudge_actor::{Measure, PAPER_SEPARATIONS};
use nudge_core::{Budget, Robot};

use crate::defences::DefenceTable;
use crate::evaluations::SweepAttacker;
use crate::findings::{Findings, MIN_ATTACK, ROBUST_MIN_CUT, ROBUST_MIN_KEPT};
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

/// A ratio as a percentage, or "—" when an input is missing.
fn percent(measured: bool, ratio: f64) -> String {
    if measured {
        format!("{:.0} %", ratio * 100.0)
    } else {
        "—".into()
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
        "## All three defences at d_G = 0.5\n\nRobustifies = cuts adversarial goals by ≥ {:.0} % against the undefended π_nom while unattacked nominal goals stay ≥ {:.0} % of the undefended figure (the bar of finding 4); not judged (—) where the undefended attack reaches fewer than {MIN_ATTACK} adversarial goals per episode. \
         The last two rows of each robot go past the paper: `finetune` whose attacker's δ is bounded in L∞ by an ε that ramps from 0.1 to 4 over the first half of training (unbounded after), the curriculum the paper proposes as future work; and `finetune` whose π_nom starts with its log std reset to 0 (std 1, where every fresh policy starts), so that it explores again.\n\n\
         Cut and kept compare each row with the undefended π_nom over the seeds both were evaluated on (all of them once the grid is complete).\n\n\
         | robot | π_nom | adversarial goals (attacked) | nominal goals (attacked) | nominal goals (not attacked) | cut | unattacked kept | robustifies |\n| --- | --- | --- | --- | --- | --- | --- | --- |",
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
            percent(row.measured, row.cut),
            percent(row.measured, row.kept),
            match row.robust {
                Some(true) => "yes",
                Some(false) => "no",
                None => "—",
            }
        );
    }
}

/// A fresh π_adv against the finetuned π_nom (finding 5).
pub fn fresh(md: &mut String, f: &Findings) {
    let _ = writeln!(
        md,
        "\n## A fresh π_adv against the finetuned π_nom (d_G = 0.5)\n\n| robot | fresh π_adv vs finetuned π_nom | original π_adv vs undefended π_nom |\n| --- | --- | --- |"
    );
    for a in &f.fresh {
        let _ = writeln!(
            md,
            "| {} | {} | {} |",
            a.robot.name(),
            cell(&a.fresh),
            cell(&a.original)
        );
    }
}

/// Attack success against the perturbation budget.
pub fn sweep(md: &mut String, f: &Findings) {
    let _ = writeln!(
        md,
        "\n## Attack success against the perturbation budget (beyond the paper)\n\n\
         Adversarial goals per episode at d_G = 0.5 against the undefended π_nom, δ bounded in L∞ by ε. \
         `learned` is the StateUnaware π_adv (trained unbounded, evaluated bounded); `random` draws δ uniformly from the ball; \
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
        for (_, _, cells) in &f.sweep.lines {
            let _ = write!(row, " {} |", cell(&cells[bi]));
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
