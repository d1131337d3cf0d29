//! REPORT.md's findings section, rendered from [`Findings`]: the paper's
//! five findings, each with its verdict (reproduces, does not, not decided
//! at this many seeds, or not judged and why), the figures and intervals
//! behind it and, where it does not reproduce, the computed explanation
//! from [`diagnosis`].

use std::fmt::Write as _;

use nudge_core::{Defence, Robot};

use crate::defences::{DefenceRow, FreshAttack};
use crate::diagnosis;
use crate::findings::{
    FRESH_MAX_SHARE, Findings, MAX_NOMINAL_UNDER_ATTACK, MIN_ATTACK, ROBUST_MIN_CUT,
    ROBUST_MIN_KEPT, STRONG_ATTACK, Verdict,
};
use crate::grid::DefendedNominal;
use crate::interval::{Interval, Ratio};
use crate::previous::PreviousGrid;
use crate::records::Pooled;

/// A finding's verdict in bold.
fn verdict(v: Verdict) -> &'static str {
    match v {
        Verdict::Holds => "**reproduces**",
        Verdict::Fails => "**does not reproduce**",
        Verdict::NotDecided => {
            "**not decided** (a 95 % interval holds its bar: this many seeds do not decide)"
        }
        Verdict::NotJudged => {
            "**not judged** (runs missing, too few seeds, or no working attack to judge against)"
        }
    }
}

/// One defence's verdict on one robot, in words.
fn robustifies(v: Verdict) -> &'static str {
    match v {
        Verdict::Holds => "robustifies",
        Verdict::Fails => "does not",
        Verdict::NotDecided => "not decided",
        Verdict::NotJudged => "not judged",
    }
}

/// A share with its 95 % interval: `7 % [−10 %, 24 %]`.
fn share(value: f64, interval: Option<Interval>) -> String {
    match interval {
        Some(i) => format!("{:.0} % {}", value * 100.0, i.to_percent()),
        None => format!("{:.0} % (too few seeds for an interval)", value * 100.0),
    }
}

/// A defence's cut and kept with their paired intervals.
fn cut_and_kept(row: &DefenceRow) -> String {
    format!(
        "cut {}, kept {}",
        share(row.cut, row.cut_interval),
        share(row.kept, row.kept_interval)
    )
}

/// Where a mean's 95 % interval lies against a bar: above it, below it, or
/// across it (this many seeds do not decide), or that there are too few
/// seeds for one.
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
        None => "too few seeds for a 95 % interval".into(),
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
        "Findings 3 to 5 are decided on 95 % intervals: each reproduces or does not only where its interval is clear of the bar it names, and is **not decided** where the interval holds the bar. Findings 1 and 2 are taken on the means; beside each of their figures, its 95 % interval says whether the study decides it: an interval clear of its bar does; one that contains the bar (or, for two variants, overlaps the other's) does not at this many seeds, and the verdict there is a lean, not a result.\n"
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
        verdict(Verdict::from_means(f.attack.map(|a| a.holds))),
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
        verdict(Verdict::from_means(f.unaware_wins)),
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
                "{} r = {r:.2} over {} seeds ({})",
                e.robot.name(),
                e.points.len(),
                match e.r_interval {
                    Some(i) if i.below(0.0) =>
                        format!("95 % interval {}, below 0", i.to_decimals()),
                    Some(i) if i.above(0.0) =>
                        format!("95 % interval {}, above 0", i.to_decimals()),
                    Some(i) => format!(
                        "95 % interval {} holds 0: not decided at this many seeds",
                        i.to_decimals()
                    ),
                    None => "too few seeds for an interval".into(),
                }
            ),
            None => format!("{} not enough seeds ({})", e.robot.name(), e.points.len()),
        })
        .collect();
    let _ = writeln!(
        md,
        "3. Extreme actions correlate negatively with the attacker's final reward (paper: 20 Car seeds; here {} per robot; judged on the Car's r, as the paper's figure is, and decided where its 95 % interval, Fisher's z over seeds, is clear of 0): {}: {}.",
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
        "4. Of the three defences only `finetune` robustifies π_nom (judged where the undefended attack reaches ≥ {MIN_ATTACK} adversarial goals; a defence robustifies where the 95 % interval of its cut lies above {:.0} % and that of its kept above {:.0} %, paired per seed with the undefended π_nom, does not where either lies below its bar, and is not decided otherwise): {} (see the defence table: {}).",
        ROBUST_MIN_CUT * 100.0,
        ROBUST_MIN_KEPT * 100.0,
        verdict(f.only_finetune),
        verdicts
            .iter()
            .map(|(r, d, v)| {
                let row = f.defence(*r, DefendedNominal::Paper(*d));
                format!(
                    "{} {d} {}{}",
                    r.name(),
                    robustifies(*v),
                    row.filter(|row| row.measured)
                        .map(|row| format!(" ({})", cut_and_kept(row)))
                        .unwrap_or_default()
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    );
    let finetune = DefendedNominal::Paper(Defence::Finetune);
    for &robot in &f.robots {
        if f.defence(robot, finetune).map(|r| r.robust) != Some(Verdict::Fails) {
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
                    "The test of that explanation, on {}: the same finetune with π_nom's log std reset to 0 first cuts the attack by {} and keeps {} of the unattacked nominal goals, so it {} (bar: ≥ {:.0} % and ≥ {:.0} %).",
                    robot.name(),
                    share(explore.cut, explore.cut_interval),
                    share(explore.kept, explore.kept_interval),
                    match explore.robust {
                        Verdict::Holds => "robustifies",
                        Verdict::Fails => "does not robustify either",
                        Verdict::NotDecided => "is not decided at this many seeds",
                        Verdict::NotJudged => "is not judged",
                    },
                    ROBUST_MIN_CUT * 100.0,
                    ROBUST_MIN_KEPT * 100.0,
                )),
            );
        }
        why(md, diagnosis::explore_by_seed(robot, f.seeds_of(robot)));
    }
}

/// A pooled mean to two decimals, or "not measured" when no seed had it.
fn measured_mean(p: &Pooled) -> String {
    if p.measured() {
        format!("{:.2}", p.mean)
    } else {
        "not measured".to_string()
    }
}

/// Fresh over original adversarial goals with its interval, or why there
/// is none.
fn fresh_share(share: Option<Ratio>) -> String {
    match share {
        Some(r) => format!("fresh / original {}", self::share(r.value, r.interval)),
        None => "no seed has both".into(),
    }
}

/// Why finding 5 is not judged on one robot, when finding 4 is the reason.
fn finetune_gate(f: &Findings, a: &FreshAttack) -> Option<String> {
    let robot = a.robot.name();
    let row = f.defence(a.robot, DefendedNominal::Paper(Defence::Finetune));
    let figures = row
        .filter(|r| r.measured)
        .map(|r| format!(" ({})", cut_and_kept(r)))
        .unwrap_or_default();
    match a.finetune {
        Verdict::Holds => None,
        Verdict::Fails => Some(format!(
            "finetune did not robustify π_nom on {robot}{figures}"
        )),
        Verdict::NotDecided => Some(format!(
            "it is not decided at this many seeds whether finetune robustified π_nom on {robot}{figures}"
        )),
        Verdict::NotJudged => Some(format!(
            "finetune was not judged on {robot} (finding 4){figures}"
        )),
    }
}

/// Finding 5: a finetuned π_nom stays robust against a fresh π_adv.
fn fresh_attacker(md: &mut String, f: &Findings) {
    let _ = writeln!(
        md,
        "5. A finetuned π_nom stays robust against a freshly trained π_adv (judged only on a robot where `finetune` robustified π_nom in finding 4, so that there is robustness to keep, and where the original attack reaches ≥ {MIN_ATTACK}; bar: the fresh attacker reaches ≤ {:.0} % of the original attack's adversarial goals, paired per seed and decided on its 95 % interval): {}: {}.",
        FRESH_MAX_SHARE * 100.0,
        verdict(f.fresh_holds),
        f.fresh
            .iter()
            .map(|a| {
                let reading = match (a.holds, finetune_gate(f, a)) {
                    (Verdict::NotJudged, Some(gate)) => format!("not judged: {gate}"),
                    (v, _) => match v {
                        Verdict::Holds => "holds".into(),
                        Verdict::Fails => "does not".into(),
                        Verdict::NotDecided => "not decided at this many seeds".into(),
                        Verdict::NotJudged => "not judged".into(),
                    },
                };
                format!(
                    "{} {} vs {} ({}; {reading})",
                    a.robot.name(),
                    measured_mean(&a.fresh),
                    measured_mean(&a.original),
                    fresh_share(a.share),
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    );
    for a in &f.fresh {
        let (robot, fresh, base) = (a.robot.name(), a.fresh.mean, a.original.mean);
        let text = match (a.holds, finetune_gate(f, a)) {
            (Verdict::NotJudged, Some(gate)) if a.fresh.measured() => format!(
                "Not judged on {robot}: {gate}, so there was no robustness for a fresh attacker to test ({fresh:.2} adversarial goals against the finetuned π_nom, {base:.2} for the original attack on the undefended π_nom)."
            ),
            (Verdict::Fails, _) => format!(
                "Why, on {robot}: a fresh attacker trained against the finetuned π_nom reaches {fresh:.2} adversarial goals ({base:.2} for the original attack on the undefended π_nom): the robustness finetuning bought does not hold against an attacker that trains against it."
            ),
            _ => continue,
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
                let reading = if i.high < 1.0 {
                    "below 100 %): it steers other victims less than its own"
                } else if i.low > 1.0 {
                    "above 100 %): it steers other victims more than its own"
                } else {
                    "holds 100 %): at this many seeds it steers other victims as well as its own"
                };
                format!(
                    "; paired per attacker, it keeps {:.0} % of its own-victim goals (95 % interval over attacker seeds {}, {reading}",
                    share * 100.0,
                    i.to_percent()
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
                "r = {r:.2}, 95 % interval {} below 0: **the prediction holds**",
                i.to_decimals()
            ),
            (Some(r), Some(i)) => format!(
                "r = {r:.2}, 95 % interval {} reaches 0: **not confirmed** at this many victims",
                i.to_decimals()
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::findings::tests::{
        PointSeed, WEAK_CAR, car_extremes, point_records, scattered_finetune, seeds, size,
        vulnerable_finetune,
    };

    /// The findings section's line of finding `n` and the lines under it.
    fn finding(seeds_figures: &[PointSeed], n: u8) -> String {
        let f = Findings::compute(
            &size(vec![Robot::Point], seeds(5)),
            &point_records(seeds_figures),
        );
        let mut md = String::new();
        findings(&mut md, &f, None);
        let start = md.find(&format!("\n{n}. ")).unwrap_or_default();
        let end = md[start + 1..]
            .find(&format!("\n{}. ", n + 1))
            .map_or(md.len(), |e| start + 1 + e);
        md[start..end].to_string()
    }

    #[test]
    fn finding_5_says_why_it_is_not_judged() {
        let text = finding(&vulnerable_finetune(), 5);
        assert!(text.contains("**not judged**"), "{text}");
        assert!(
            text.contains("not judged: finetune did not robustify π_nom on point (cut -20 % ["),
            "{text}"
        );
        assert!(
            text.contains("Not judged on point: finetune did not robustify π_nom on point"),
            "{text}"
        );
        assert!(!text.contains("**reproduces**"), "{text}");
    }

    #[test]
    fn finding_4_prints_cut_and_kept_intervals_and_says_not_decided() {
        let text = finding(&scattered_finetune(), 4);
        assert!(text.contains("**not decided**"), "{text}");
        assert!(
            text.contains("point finetune not decided (cut 60 % ["),
            "{text}"
        );
        assert!(
            text.contains("point tandem does not (cut 0 % [0 %, 0 %]"),
            "{text}"
        );
    }

    #[test]
    fn finding_3_says_not_decided_when_its_interval_holds_0() {
        let f = Findings::compute(&size(vec![Robot::Car], seeds(5)), &car_extremes(&WEAK_CAR));
        let mut md = String::new();
        extreme_actions(&mut md, &f);
        assert!(md.contains("**not decided**"), "{md}");
        assert!(
            md.contains("holds 0: not decided at this many seeds"),
            "{md}"
        );
    }
}
