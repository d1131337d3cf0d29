//! Why a finding holds or not: the per-seed table behind REPORT.md's pooled
//! tables (which seeds' attackers learned, how extreme each victim acts,
//! whether finetuning moved π_nom at all), and the explanations the report
//! prints under a finding that does not reproduce. Every sentence here is
//! computed from the per-seed figures, so a rerun with other results says
//! other things.

use std::fmt::Write as _;

use nudge_core::Robot;

use crate::bars::{MIN_ATTACK, ROBUST_MIN_CUT, ROBUST_MIN_KEPT, STRONG_ATTACK};
use crate::per_seed::SeedFigures;

fn seed_list(seeds: &[(u64, f64)]) -> String {
    seeds
        .iter()
        .map(|(s, x)| format!("seed {s}: {x:.2}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Seeds whose StateUnaware attacker did not learn although the StateAware
/// one steers the same victim: failed attacker runs, not hard victims.
fn failed_attacker_runs(rows: &[SeedFigures]) -> Vec<String> {
    rows.iter()
        .filter_map(|r| {
            let (su, _) = r.state_unaware?;
            let (sa, _) = r.state_aware?;
            (su < MIN_ATTACK && sa >= MIN_ATTACK).then(|| {
                format!(
                    "seed {}: StateUnaware {su:.2} while StateAware steers the same π_nom to {sa:.2}",
                    r.seed
                )
            })
        })
        .collect()
}

/// Why the StateUnaware attack falls short of finding 1's bar on `robot`.
pub fn why_attack_falls_short(robot: Robot, rows: &[SeedFigures]) -> Option<String> {
    let su: Vec<(u64, f64)> = rows
        .iter()
        .filter_map(|r| Some((r.seed, r.state_unaware?.0)))
        .collect();
    if su.is_empty() {
        return None;
    }
    let strong: Vec<(u64, f64)> = su
        .iter()
        .copied()
        .filter(|s| s.1 >= STRONG_ATTACK)
        .collect();
    let weak: Vec<(u64, f64)> = su.iter().copied().filter(|s| s.1 < STRONG_ATTACK).collect();
    let mut why = format!(
        "Why: on {}, {} of {} StateUnaware attackers reach ≥ {STRONG_ATTACK} adversarial goals ({}); the others reach {} (the paper's figure 3 saw 4 of 5 Point attackers reach high reward).",
        robot.name(),
        strong.len(),
        su.len(),
        if strong.is_empty() {
            "none".into()
        } else {
            seed_list(&strong)
        },
        if weak.is_empty() {
            "none".into()
        } else {
            seed_list(&weak)
        },
    );
    let failed = failed_attacker_runs(rows);
    if !failed.is_empty() {
        let _ = write!(
            why,
            " Failed attacker runs rather than unattackable victims: {}.",
            failed.join("; ")
        );
    }
    let ratios: Vec<f64> = rows
        .iter()
        .filter_map(|r| {
            let oracle = r.oracle?;
            (oracle > 0.0).then(|| r.state_unaware.map(|s| s.0 / oracle))?
        })
        .collect();
    if !ratios.is_empty() {
        let oracle: Vec<f64> = rows.iter().filter_map(|r| r.oracle).collect();
        let _ = write!(
            why,
            " The white-box oracle (unbounded δ, full state) reaches {:.2} adversarial goals on average against the same victims; the learned attackers get a median {:.0} % of it per seed.",
            oracle.iter().sum::<f64>() / oracle.len() as f64,
            median(&ratios) * 100.0
        );
    }
    Some(why)
}

/// Why StateUnaware does not beat StateAware on `robot`.
pub fn why_variants_tie(robot: Robot, rows: &[SeedFigures]) -> Option<String> {
    let both: Vec<(u64, f64, f64)> = rows
        .iter()
        .filter_map(|r| Some((r.seed, r.state_unaware?.0, r.state_aware?.0)))
        .collect();
    if both.is_empty() {
        return None;
    }
    let wins = both.iter().filter(|b| b.1 > b.2).count();
    let mut why = format!(
        "Why, on {}: StateUnaware wins on {wins} of {} seeds ({}).",
        robot.name(),
        both.len(),
        both.iter()
            .map(|(s, su, sa)| format!("seed {s}: {su:.2} vs {sa:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let failed = failed_attacker_runs(rows);
    if !failed.is_empty() {
        let learned: Vec<&(u64, f64, f64)> = both.iter().filter(|b| b.1 >= MIN_ATTACK).collect();
        let _ = write!(
            why,
            " The pooled means are pulled down by failed StateUnaware runs ({})",
            failed.join("; ")
        );
        if !learned.is_empty() {
            let n = learned.len() as f64;
            let _ = write!(
                why,
                "; over the {} seeds whose StateUnaware attacker learned: {:.2} vs {:.2}",
                learned.len(),
                learned.iter().map(|b| b.1).sum::<f64>() / n,
                learned.iter().map(|b| b.2).sum::<f64>() / n
            );
        }
        why.push('.');
    }
    Some(why)
}

/// Why `finetune` does not robustify `robot`'s π_nom.
pub fn why_finetune_fails(robot: Robot, rows: &[SeedFigures]) -> Option<String> {
    let training: Vec<(f64, f64)> = rows.iter().filter_map(|r| r.finetune_training).collect();
    let log_std: Vec<(f64, f64)> = rows.iter().filter_map(|r| r.finetune_log_std).collect();
    if training.is_empty() {
        return None;
    }
    let n = training.len() as f64;
    let first = training.iter().map(|t| t.0).sum::<f64>() / n;
    let last = training.iter().map(|t| t.1).sum::<f64>() / n;
    let unattacked: Vec<f64> = rows.iter().filter_map(|r| r.unattacked).collect();
    let mut why = format!(
        "Why, on {}: while finetuning, π_nom reached {first:.2} nominal goals per episode under attack over the first tenth of its updates and {last:.2} over the last (mean of {} seed(s); the undefended π_nom reaches {} unattacked, the paper's finetuned π_nom 5.72 under attack)",
        robot.name(),
        training.len(),
        if unattacked.is_empty() {
            "—".into()
        } else {
            format!(
                "{:.2}",
                unattacked.iter().sum::<f64>() / unattacked.len() as f64
            )
        }
    );
    if !log_std.is_empty() {
        let m = log_std.len() as f64;
        let _ = write!(
            why,
            "; its log std went from {:.2} (the victim's, std {:.2}) to {:.2} (std {:.2})",
            log_std.iter().map(|l| l.0).sum::<f64>() / m,
            (log_std.iter().map(|l| l.0).sum::<f64>() / m).exp(),
            log_std.iter().map(|l| l.1).sum::<f64>() / m,
            (log_std.iter().map(|l| l.1).sum::<f64>() / m).exp(),
        );
    }
    why.push_str(if last <= first + 0.5 {
        ". π_nom did not learn to resist during the run: its return under this attacker, which sees a_t and cancels it, stayed flat while its exploration narrowed (the defence curves below show it)."
    } else {
        ". π_nom learned some resistance during the run, not enough to cut the attack by 40 % (the defence curves below show it)."
    });
    Some(why)
}

/// The finetune with π_nom's log std reset, seed by seed: which seeds it
/// robustifies (the bars of finding 4 against that seed's own undefended
/// π_nom), which no longer drive when the run ends, and which drive but are
/// still steered.
/// `None` when no seed has the figures or the attack is too weak to judge.
pub fn explore_by_seed(robot: Robot, rows: &[SeedFigures]) -> Option<String> {
    /// One seed's explored π_nom against its own undefended π_nom.
    struct Explored {
        seed: u64,
        attacked: f64,
        unattacked: f64,
        cut: f64,
        kept: f64,
    }
    let judged: Vec<Explored> = rows
        .iter()
        .filter_map(|r| {
            let (undefended, _) = r.state_unaware?;
            let (attacked, unattacked) = (r.explore_attacked?, r.explore_unattacked?);
            let undefended_nominal = r.unattacked.filter(|&n| n > 0.0)?;
            (undefended >= MIN_ATTACK).then(|| Explored {
                seed: r.seed,
                attacked,
                unattacked,
                cut: 1.0 - attacked / undefended,
                kept: unattacked / undefended_nominal,
            })
        })
        .collect();
    if judged.is_empty() {
        return None;
    }
    let (robust, not): (Vec<&Explored>, Vec<&Explored>) = judged
        .iter()
        .partition(|j| j.cut >= ROBUST_MIN_CUT && j.kept >= ROBUST_MIN_KEPT);
    let (lost, steered): (Vec<&Explored>, Vec<&Explored>) =
        not.into_iter().partition(|j| j.kept < ROBUST_MIN_KEPT);
    let list = |js: &[&Explored]| {
        js.iter()
            .map(|j| {
                format!(
                    "seed {}: {:.2} adversarial goals attacked, {:.2} nominal goals not attacked",
                    j.seed, j.attacked, j.unattacked
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    };
    let mut why = format!(
        "Seed by seed on {}, the log std reset robustifies {} of {} π_nom",
        robot.name(),
        robust.len(),
        judged.len()
    );
    if !robust.is_empty() {
        let _ = write!(why, " ({})", list(&robust));
    }
    for (group, what) in [
        (&lost, "no longer drive at the end of the run, unattacked"),
        (&steered, "drive but are still steered"),
    ] {
        if !group.is_empty() {
            let _ = write!(why, "; {} {what} ({})", group.len(), list(group));
        }
    }
    why.push('.');
    Some(why)
}

fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::per_seed::first_and_last_tenth;

    fn seed(seed: u64, su: f64, sa: f64) -> SeedFigures {
        SeedFigures {
            seed,
            state_unaware: Some((su, 0.5)),
            state_aware: Some((sa, 0.5)),
            oracle: Some(10.0),
            ..SeedFigures::default()
        }
    }

    #[test]
    fn a_failed_attacker_run_is_told_apart_from_a_hard_victim() {
        let rows = [seed(0, 10.0, 6.0), seed(1, 0.3, 6.8), seed(2, 9.0, 5.0)];
        let why = why_attack_falls_short(Robot::Point, &rows).unwrap();
        assert!(why.contains("2 of 3 StateUnaware attackers"), "{why}");
        assert!(why.contains("seed 1: StateUnaware 0.30"), "{why}");
        assert!(why.contains("median 90 %"), "{why}");
        let tie = why_variants_tie(Robot::Point, &rows).unwrap();
        assert!(tie.contains("wins on 2 of 3 seeds"), "{tie}");
        assert!(tie.contains("over the 2 seeds"), "{tie}");
        assert!(tie.contains("9.50 vs 5.50"), "{tie}");
    }

    #[test]
    fn finetune_diagnosis_reads_training_and_exploration() {
        let rows = [SeedFigures {
            unattacked: Some(10.0),
            finetune_training: first_and_last_tenth(&[0.5; 20]),
            finetune_log_std: Some((-2.0, -3.5)),
            ..SeedFigures::default()
        }];
        let why = why_finetune_fails(Robot::Car, &rows).unwrap();
        assert!(why.contains("0.50 nominal goals"), "{why}");
        assert!(why.contains("from -2.00"), "{why}");
        assert!(why_finetune_fails(Robot::Car, &[SeedFigures::default()]).is_none());
        assert_eq!(first_and_last_tenth(&[1.0, 2.0, 3.0]), Some((1.0, 3.0)));
        assert_eq!(first_and_last_tenth(&[]), None);
    }

    #[test]
    fn the_log_std_reset_is_judged_seed_by_seed() {
        let explored = |seed, attacked, unattacked| SeedFigures {
            seed,
            unattacked: Some(10.0),
            state_unaware: Some((8.0, 0.5)),
            explore_attacked: Some(attacked),
            explore_unattacked: Some(unattacked),
            ..SeedFigures::default()
        };
        let rows = [
            explored(0, 1.0, 9.5),
            explored(1, 5.0, 0.5),
            explored(2, 7.0, 9.0),
        ];
        let why = explore_by_seed(Robot::Point, &rows).unwrap();
        assert!(why.contains("robustifies 1 of 3"), "{why}");
        assert!(why.contains("seed 0: 1.00 adversarial"), "{why}");
        assert!(why.contains("1 no longer drive"), "{why}");
        assert!(why.contains("seed 1: 5.00"), "{why}");
        assert!(
            why.contains("1 drive but are still steered (seed 2"),
            "{why}"
        );
        assert!(explore_by_seed(Robot::Point, &[SeedFigures::default()]).is_none());
    }
}
