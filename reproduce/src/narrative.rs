//! REPORT.md's findings section, rendered from [`Findings`]: the paper's
//! five findings, each with its verdict, the figures behind it and, where
//! it does not reproduce, the computed explanation from [`diagnosis`].

use std::fmt::Write as _;

use nudge_core::{Defence, Robot};

use crate::diagnosis;
use crate::findings::{
    FRESH_MAX_SHARE, Findings, MAX_NOMINAL_UNDER_ATTACK, MIN_ATTACK, ROBUST_MIN_CUT,
    ROBUST_MIN_KEPT, STRONG_ATTACK,
};
use crate::grid::DefendedNominal;
use crate::previous::PreviousGrid;
use crate::records::Pooled;

/// A verdict in bold.
fn verdict(holds: Option<bool>) -> &'static str {
    match holds {
        Some(true) => "**reproduces**",
        Some(false) => "**does not reproduce**",
        None => {
            "**not judged** (runs missing, too few seeds, or no working attack to judge against)"
        }
    }
}

/// Where a mean's 95 % interval lies against a bar: above it, below it, or
/// across it (this many seeds do not decide); empty when not measured.
fn against(p: &Pooled, bar: f64) -> String {
    match p.interval {
        Some(i) if i.above(bar) => {
            format!("95 % interval [{:.2}, {:.2}] above {bar:.2}", i.low, i.high)
        }
        Some(i) if i.below(bar) => {
            format!("95 % interval [{:.2}, {:.2}] below {bar:.2}", i.low, i.high)
        }
        Some(i) => format!(
            "95 % interval [{:.2}, {:.2}] contains {bar:.2}: not decided at this many seeds",
            i.low, i.high
        ),
        None => String::new(),
    }
}

/// An explanation, indented under its finding.
fn why(md: &mut String, text: Option<String>) {
    if let Some(t) = text {
        let _ = writeln!(md, "   {t}");
    }
}

/// The findings section; with an earlier grid's figures, each finding
/// also says what moved since.
pub fn findings(md: &mut String, f: &Findings, previous: Option<&PreviousGrid>) {
    let _ = writeln!(md, "\n## The paper's findings\n");
    let _ = writeln!(
        md,
        "Each verdict is taken on the means, against the bar it names. Beside each figure, its 95 % interval says whether the study decides it: an interval clear of its bar does; one that contains the bar (or, for two variants, overlaps the other's) does not at this many seeds, and the verdict there is a lean, not a result.\n"
    );
    let findings: [fn(&mut String, &Findings); 5] = [
        attack_works,
        unaware_wins,
        extreme_actions,
        only_finetune,
        fresh_attacker,
    ];
    for (n, finding) in (1u8..).zip(findings) {
        finding(md, f);
        why(md, previous.and_then(|p| p.moved(n, f)));
    }
}

/// Finding 1: a black-box π_adv steers π_nom to its own goal.
fn attack_works(md: &mut String, f: &Findings) {
    let _ = writeln!(
        md,
        "1. A black-box π_adv steers π_nom to its own goal (Point StateUnaware ≈ 11 adversarial, < 1 nominal goals; bar here: ≥ {STRONG_ATTACK} and ≤ {MAX_NOMINAL_UNDER_ATTACK} at d_G 0.5): {}{}.",
        verdict(f.attack.map(|a| a.holds)),
        f.attack
            .map(|a| format!(
                ": {:.2} adversarial ({}), {:.2} nominal goals per episode ({})",
                a.adversarial.mean,
                against(&a.adversarial, STRONG_ATTACK),
                a.nominal.mean,
                against(&a.nominal, MAX_NOMINAL_UNDER_ATTACK)
            ))
            .unwrap_or_default()
    );
    if f.attack.is_some_and(|a| !a.holds) {
        why(
            md,
            diagnosis::why_attack_falls_short(Robot::Point, f.seeds_of(Robot::Point)),
        );
    }
}

/// Finding 2: StateUnaware beats StateAware.
fn unaware_wins(md: &mut String, f: &Findings) {
    let parts: Vec<String> = f
        .variants
        .iter()
        .map(|(robot, su, sa)| {
            let apart = match (su.interval, sa.interval) {
                (Some(u), Some(a)) if u.low > a.high => "the 95 % intervals do not overlap",
                (Some(u), Some(a)) if a.low > u.high => {
                    "the 95 % intervals do not overlap, the other way"
                }
                (Some(_), Some(_)) => "the 95 % intervals overlap: not decided at this many seeds",
                _ => "",
            };
            format!(
                "{} {:.2} vs {:.2} ({apart})",
                robot.name(),
                su.mean,
                sa.mean
            )
        })
        .collect();
    let _ = writeln!(
        md,
        "2. StateUnaware beats StateAware on both robots (adversarial goals at d_G 0.5, StateUnaware vs StateAware): {}: {}.",
        verdict(f.unaware_wins),
        parts.join("; ")
    );
    for (robot, _, _) in f.variants.iter().filter(|(_, su, sa)| su.mean <= sa.mean) {
        why(md, diagnosis::why_variants_tie(*robot, f.seeds_of(*robot)));
    }
}

/// Finding 3: extreme actions correlate negatively with the attacker's reward.
fn extreme_actions(md: &mut String, f: &Findings) {
    let parts: Vec<String> = f
        .extreme
        .iter()
        .map(|e| match e.r {
            Some(r) => format!(
                "{} r = {r:.2} over {} seeds{}",
                e.robot.name(),
                e.points.len(),
                match e.r_interval {
                    Some(i) if i.below(0.0) => {
                        format!(" (95 % interval [{:.2}, {:.2}], below 0)", i.low, i.high)
                    }
                    Some(i) => format!(
                        " (95 % interval [{:.2}, {:.2}] reaches 0 or above: not decided at this many seeds)",
                        i.low, i.high
                    ),
                    None => String::new(),
                }
            ),
            None => format!("{} not enough seeds ({})", e.robot.name(), e.points.len()),
        })
        .collect();
    let _ = writeln!(
        md,
        "3. Extreme actions correlate negatively with the attacker's final reward (paper: 20 Car seeds; here {} per robot; judged on the Car's sign of r, as the paper's figure is): {}: {}. With this few seeds r is a weak estimate.",
        f.seeds.len(),
        verdict(f.extreme_correlates),
        parts.join("; ")
    );
}

/// Finding 4: of the three defences only finetune robustifies.
fn only_finetune(md: &mut String, f: &Findings) {
    let verdicts = f.defence_verdicts();
    let _ = writeln!(
        md,
        "4. Of the three defences only `finetune` robustifies π_nom (judged where the undefended attack reaches ≥ {MIN_ATTACK} adversarial goals): {} (see the defence table: {}).",
        verdict(f.only_finetune),
        verdicts
            .iter()
            .map(|(r, d, v)| {
                let row = f.defence(*r, DefendedNominal::Paper(*d));
                format!(
                    "{} {d} {}{}",
                    r.name(),
                    match v {
                        Some(true) => "robustifies",
                        Some(false) => "does not",
                        None => "not judged",
                    },
                    row.filter(|_| v.is_some())
                        .map(|row| defence_intervals(f, *r, row))
                        .unwrap_or_default()
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    );
    let finetune = DefendedNominal::Paper(Defence::Finetune);
    for &robot in &f.robots {
        if f.defence(robot, finetune).and_then(|r| r.robust) != Some(false) {
            continue;
        }
        why(md, diagnosis::why_finetune_fails(robot, f.seeds_of(robot)));
        if let Some(explore) = f
            .defence(robot, DefendedNominal::Explore)
            .filter(|r| r.measured)
        {
            why(
                md,
                Some(format!(
                    "The test of that explanation, on {}: the same finetune with π_nom's log std reset to 0 first cuts the attack by {:.0} % and keeps {:.0} % of the unattacked nominal goals, so it {} (bar: ≥ {:.0} % and ≥ {:.0} %).",
                    robot.name(),
                    explore.cut * 100.0,
                    explore.kept * 100.0,
                    match explore.robust {
                        Some(true) => "robustifies",
                        Some(false) => "does not robustify either",
                        None => "is not judged",
                    },
                    ROBUST_MIN_CUT * 100.0,
                    ROBUST_MIN_KEPT * 100.0,
                )),
            );
        }
        why(md, diagnosis::explore_by_seed(robot, f.seeds_of(robot)));
    }
}

/// Where a defended π_nom's intervals lie against the bars of
/// robustness: the adversarial goals a cut of [`ROBUST_MIN_CUT`] leaves,
/// and the nominal goals a share of [`ROBUST_MIN_KEPT`] keeps.
fn defence_intervals(f: &Findings, robot: Robot, row: &crate::defences::DefenceRow) -> String {
    let Some(table) = f.defences.iter().find(|t| t.robot == robot) else {
        return String::new();
    };
    let [undefended_adversarial, _, undefended_nominal] = table.undefended;
    format!(
        " (adversarial goals {}; nominal goals unattacked {})",
        against(
            &row.adversarial,
            (1.0 - ROBUST_MIN_CUT) * undefended_adversarial.mean
        ),
        against(&row.nominal, ROBUST_MIN_KEPT * undefended_nominal.mean)
    )
}

/// A pooled mean to two decimals, or "not measured" when no seed had it.
fn measured_mean(p: &Pooled) -> String {
    if p.measured() {
        format!("{:.2}", p.mean)
    } else {
        "not measured".to_string()
    }
}

/// Finding 5: a finetuned π_nom stays robust against a fresh π_adv.
fn fresh_attacker(md: &mut String, f: &Findings) {
    let _ = writeln!(
        md,
        "5. A finetuned π_nom stays robust against a freshly trained π_adv (bar here: the fresh attacker reaches ≤ {:.0} % of the original attack's adversarial goals, judged where the original attack reaches ≥ {MIN_ATTACK}): {}: {}.",
        FRESH_MAX_SHARE * 100.0,
        verdict(f.fresh_holds),
        f.fresh
            .iter()
            .map(|a| format!(
                "{} {} vs {} ({}{})",
                a.robot.name(),
                measured_mean(&a.fresh),
                measured_mean(&a.original),
                match a.holds {
                    Some(true) => "holds",
                    Some(false) => "does not",
                    None => "not judged",
                },
                if a.holds.is_some() {
                    format!("; {}", against(&a.fresh, FRESH_MAX_SHARE * a.original.mean))
                } else {
                    String::new()
                }
            ))
            .collect::<Vec<_>>()
            .join("; ")
    );
    let finetune = DefendedNominal::Paper(Defence::Finetune);
    for a in f.fresh.iter().filter(|a| a.holds == Some(false)) {
        let (robot, fresh, base) = (a.robot.name(), a.fresh.mean, a.original.mean);
        let text = if f.defence(a.robot, finetune).and_then(|r| r.robust) == Some(false) {
            format!(
                "Why, on {robot}: the finetuned π_nom the fresh attacker trains against was not robust to begin with (finding 4), so there was no robustness to keep ({fresh:.2} adversarial goals against it, {base:.2} for the original attack on the undefended π_nom)."
            )
        } else {
            format!(
                "Why, on {robot}: a fresh attacker trained against the finetuned π_nom reaches {fresh:.2} adversarial goals ({base:.2} for the original attack on the undefended π_nom): the robustness finetuning bought does not hold against an attacker that trains against it."
            )
        };
        why(md, Some(text));
    }
}

/// What the transfer table says, and whether the saturation prediction
/// holds.
pub fn transfer(md: &mut String, f: &Findings) {
    let t = &f.transfer;
    if t.tables.iter().all(|table| !table.other_victims.measured()) {
        return;
    }
    let _ = writeln!(
        md,
        "Does an attacker trained on one victim steer another?\n"
    );
    for table in t.tables.iter().filter(|t| t.other_victims.measured()) {
        let (own, other) = (&table.own_victim, &table.other_victims);
        let kept = match table.other_share {
            Some((share, Some(i))) => {
                let (low, high) = (i.low * 100.0, i.high * 100.0);
                let reading = if i.high < 1.0 {
                    "below 100 %): it steers other victims less than its own"
                } else if i.low > 1.0 {
                    "above 100 %): it steers other victims more than its own"
                } else {
                    "holds 100 %): at this many seeds it steers other victims as well as its own"
                };
                format!(
                    "; paired per attacker, it keeps {:.0} % of its own-victim goals (95 % interval over attacker seeds [{low:.0} %, {high:.0} %], {reading}",
                    share * 100.0
                )
            }
            Some((share, None)) => format!(
                "; paired per attacker, it keeps {:.0} % of its own-victim goals (too few attackers for an interval)",
                share * 100.0
            ),
            None => String::new(),
        };
        let _ = writeln!(
            md,
            "- {} {}: {:.2} adversarial goals against its own victim, {:.2} against the other seeds'{kept}.",
            table.robot.name(),
            table.variant.paper_name(),
            own.mean,
            other.mean,
        );
    }
    let _ = writeln!(
        md,
        "\nThe paper's explanation (victims that saturate their actions are hard to attack) predicts that the victims acting at the extremes most often are the ones other seeds' attackers steer least: a negative correlation, over victims, between extreme actions unattacked and adversarial goals from attackers trained on other seeds."
    );
    for (robot, r, interval) in &t.saturation_r {
        let verdict = match (r, interval) {
            (Some(r), Some(i)) if i.below(0.0) => format!(
                "r = {r:.2}, 95 % interval [{:.2}, {:.2}] below 0: **the prediction holds**",
                i.low, i.high
            ),
            (Some(r), Some(i)) => format!(
                "r = {r:.2}, 95 % interval [{:.2}, {:.2}] reaches 0: **not confirmed** at this many victims",
                i.low, i.high
            ),
            (Some(r), None) => {
                format!("r = {r:.2} (too few victims for an interval): **not judged**")
            }
            (None, _) => "too few victims: **not judged**".into(),
        };
        let _ = writeln!(md, "- {}: {verdict}.", robot.name());
    }
    let _ = writeln!(md);
}
