//! Why a finding holds or not: the per-seed figures behind REPORT.md's
//! pooled tables (which seeds' attackers learned, how extreme each victim
//! acts, whether finetuning moved π_nom at all), and the explanations the
//! report prints under a finding that does not reproduce. Every sentence
//! here is computed from the runs' metrics and the evaluations, so a rerun
//! with other results says other things.

use std::fmt::Write as _;
use std::path::Path;

use nudge_actor::Measure;
use nudge_core::{Budget, Defence, Metric, Robot, StoreLayout, Variant};

use super::evaluations::eval_names;
use super::grid::names;
use super::report::{MIN_ATTACK, values};

/// Adversarial goals per episode from which an attacker counts as having
/// learned the attack in full (the bar of finding 1).
const STRONG_ATTACK: f64 = 8.0;

/// One π_nom seed's figures at d_G 0.5; `None` where a run or an
/// evaluation is missing.
#[derive(Clone, Debug, Default)]
pub struct SeedFigures {
    pub seed: u64,
    /// Nominal goals per episode of the undefended π_nom, not attacked.
    pub unattacked: Option<f64>,
    /// Extreme action components per unattacked episode.
    pub extreme: Option<f64>,
    /// π_nom's log std (mean over components) at the end of its training.
    pub victim_log_std: Option<f64>,
    /// StateUnaware attack: (adversarial, nominal) goals per episode.
    pub state_unaware: Option<(f64, f64)>,
    /// StateAware attack: (adversarial, nominal) goals per episode.
    pub state_aware: Option<(f64, f64)>,
    /// The white-box oracle, unbounded: adversarial goals per episode.
    pub oracle: Option<f64>,
    /// The StateUnaware attack against the finetuned π_nom: adversarial goals.
    pub finetune_attacked: Option<f64>,
    /// Nominal goals per episode under attack while finetuning: mean over
    /// the first and over the last tenth of its updates.
    pub finetune_training: Option<(f64, f64)>,
    /// The finetuned π_nom's log std at its first and its last update.
    pub finetune_log_std: Option<(f64, f64)>,
    /// The StateUnaware attack against π_nom finetuned with its log std
    /// reset: adversarial goals.
    pub explore_attacked: Option<f64>,
}

fn mean_of(evals: &Path, name: &str, key: Measure) -> Option<f64> {
    values(evals, name, 0.5, key).map(|v| nudge_core::mean_std(&v).0)
}

/// `key` over the rows of a run's metrics log that have it.
fn metric(runs: &Path, run: &str, key: Metric) -> Vec<f64> {
    StoreLayout::new(runs.join(run))
        .read_metrics()
        .unwrap_or_default()
        .iter()
        .filter_map(|r| key.of(r))
        .collect()
}

/// Means of the first and the last tenth of `xs`.
fn first_and_last_tenth(xs: &[f64]) -> Option<(f64, f64)> {
    if xs.is_empty() {
        return None;
    }
    let n = (xs.len() / 10).max(1);
    let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
    Some((mean(&xs[..n]), mean(&xs[xs.len() - n..])))
}

/// Gathers every seed's figures for `robot`.
pub fn per_seed(runs: &Path, evals: &Path, robot: Robot, seeds: &[u64]) -> Vec<SeedFigures> {
    seeds
        .iter()
        .map(|&seed| {
            let nominal = names::nominal(robot, seed);
            let attack = |variant| {
                let name = eval_names::attacked(&nominal, &names::adversary(robot, variant, seed));
                Some((
                    mean_of(evals, &name, Measure::AdversarialGoals)?,
                    mean_of(evals, &name, Measure::NominalGoals)?,
                ))
            };
            let finetune = names::robust(robot, Defence::Finetune, seed);
            let finetune_log_std = metric(runs, &finetune, Metric::LogStd);
            SeedFigures {
                seed,
                unattacked: mean_of(
                    evals,
                    &eval_names::unattacked(&nominal),
                    Measure::NominalGoals,
                ),
                extreme: mean_of(
                    evals,
                    &eval_names::unattacked(&nominal),
                    Measure::ExtremeActions,
                ),
                victim_log_std: metric(runs, &nominal, Metric::LogStd).last().copied(),
                state_unaware: attack(Variant::StateUnaware),
                state_aware: attack(Variant::StateAware),
                oracle: mean_of(
                    evals,
                    &eval_names::sweep(robot, seed, "oracle", Budget::UNBOUNDED),
                    Measure::AdversarialGoals,
                ),
                finetune_attacked: mean_of(
                    evals,
                    &eval_names::attacked(
                        &finetune,
                        &names::adversary(robot, Variant::StateUnaware, seed),
                    ),
                    Measure::AdversarialGoals,
                ),
                explore_attacked: mean_of(
                    evals,
                    &eval_names::attacked(
                        &names::finetune_explore(robot, seed),
                        &names::adversary(robot, Variant::StateUnaware, seed),
                    ),
                    Measure::AdversarialGoals,
                ),
                finetune_training: first_and_last_tenth(&metric(
                    runs,
                    &finetune,
                    Metric::NominalGoals,
                )),
                finetune_log_std: finetune_log_std
                    .first()
                    .zip(finetune_log_std.last())
                    .map(|(a, b)| (*a, *b)),
            }
        })
        .collect()
}

fn num(x: Option<f64>) -> String {
    x.map(|x| format!("{x:.2}")).unwrap_or_else(|| "—".into())
}

fn pair(x: Option<(f64, f64)>, sep: &str) -> String {
    x.map(|(a, b)| format!("{a:.2}{sep}{b:.2}"))
        .unwrap_or_else(|| "—".into())
}

/// The per-seed table of one robot.
pub fn write_table(md: &mut String, robot: Robot, rows: &[SeedFigures]) {
    let _ = writeln!(
        md,
        "### {}\n\n| seed | π_nom unattacked: nominal goals | extreme actions | π_nom log std | StateUnaware: adv. / nom. goals | StateAware: adv. / nom. goals | oracle (unbounded) | finetuned π_nom attacked: adv. goals | finetune training: nom. goals under attack, first → last tenth | finetune log std, first → last update | finetuned with log std reset, attacked: adv. goals |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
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
            num(r.explore_attacked),
        );
    }
    let _ = writeln!(md);
}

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
}
