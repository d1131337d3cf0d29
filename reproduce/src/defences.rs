//! The defences (the paper's section 4.4): each defended π_nom against
//! the undefended one at d_G 0.5 — how much of the attack it cuts, how
//! much of π_nom's own success it keeps, each with its 95 % interval paired
//! per seed, and whether that robustifies — and a fresh attacker trained
//! against the finetuned π_nom (finding 5), judged only where finetuning
//! robustified π_nom.

use nudge_actor::Measure;
use nudge_core::{Defence, Robot, Variant};

use crate::bars::{FRESH_MAX_SHARE, MIN_ATTACK, ROBUST_MIN_CUT, ROBUST_MIN_KEPT, Verdict};
use crate::evaluations::{JUDGED_SEPARATION, eval_names};
use crate::grid::{DefendedNominal, names};
use crate::interval::{Interval, Ratio, paired_ratio};
use crate::records::{Pooled, Records};

/// One defended π_nom against the undefended one, at d_G 0.5, over the
/// seeds both were evaluated on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DefenceRow {
    /// Which π_nom.
    pub defended: DefendedNominal,
    /// Adversarial goals under the StateUnaware attack.
    pub adversarial: Pooled,
    /// Nominal goals under that attack.
    pub nominal_attacked: Pooled,
    /// Nominal goals, not attacked.
    pub nominal: Pooled,
    /// Whether any seed had all four evaluations.
    pub measured: bool,
    /// Share of the undefended adversarial goals it cuts: 1 − (mean over
    /// seeds of the defended π_nom's) / (mean of the undefended π_nom's of
    /// the same seeds).
    pub cut: f64,
    /// Its 95 % interval, paired per seed ([`paired_ratio`]); `None` with
    /// fewer than two seeds.
    pub cut_interval: Option<Interval>,
    /// Share of the undefended unattacked nominal goals it keeps, paired
    /// the same way.
    pub kept: f64,
    /// Its 95 % interval; `None` with fewer than two seeds.
    pub kept_interval: Option<Interval>,
    /// Whether it robustifies: holds when the cut interval lies above
    /// [`ROBUST_MIN_CUT`] and the kept interval above [`ROBUST_MIN_KEPT`],
    /// fails when either lies wholly below its bar, not decided otherwise;
    /// not judged against an attack that does not work or without intervals.
    pub robust: Verdict,
}

/// The defence table of one robot.
#[derive(Clone, Debug, PartialEq)]
pub struct DefenceTable {
    /// The robot.
    pub robot: Robot,
    /// The undefended π_nom: adversarial and nominal goals attacked, nominal not.
    pub undefended: [Pooled; 3],
    /// One row per [`DefendedNominal::ALL`].
    pub rows: Vec<DefenceRow>,
}

/// Finding 5's comparison on one robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreshAttack {
    /// The robot.
    pub robot: Robot,
    /// A fresh π_adv against the finetuned π_nom: adversarial goals.
    pub fresh: Pooled,
    /// The original π_adv against the undefended π_nom.
    pub original: Pooled,
    /// Fresh over original adversarial goals, paired per seed, with its
    /// 95 % interval (`None`: no seed had both).
    pub share: Option<Ratio>,
    /// Finding 4's verdict on `finetune` on this robot, which gates this
    /// one: there is robustness to keep only where finetuning made some.
    pub finetune: Verdict,
    /// Whether the finetuned π_nom stays robust: the share's interval below
    /// [`FRESH_MAX_SHARE`] holds, above it fails, across it is not decided;
    /// not judged where finetune did not robustify, the original attack
    /// does not work, or there are too few seeds.
    pub holds: Verdict,
}

/// Adversarial goals attacked, nominal goals attacked and not, of the π_nom
/// that run `victim(seed)` trained, over `seeds`, at d_G 0.5.
fn victim_figures(
    records: &Records,
    seeds: &[u64],
    robot: Robot,
    victim: &dyn Fn(u64) -> String,
) -> [Pooled; 3] {
    let attacker = |s| names::adversary(robot, Variant::StateUnaware, s);
    let attacked = |s| eval_names::attacked(&victim(s), &attacker(s));
    let d = JUDGED_SEPARATION;
    [
        records.pooled(seeds, attacked, d, Measure::AdversarialGoals),
        records.pooled(seeds, attacked, d, Measure::NominalGoals),
        records.pooled(
            seeds,
            |s| eval_names::unattacked(&victim(s)),
            d,
            Measure::NominalGoals,
        ),
    ]
}

/// Per seed of `seeds` that has both, (mean of `measure` in evaluation
/// `numerator(seed)`, mean in `denominator(seed)`) at d_G 0.5.
fn seed_pairs(
    records: &Records,
    seeds: &[u64],
    numerator: impl Fn(u64) -> String,
    denominator: impl Fn(u64) -> String,
    measure: Measure,
) -> Vec<(f64, f64)> {
    seeds
        .iter()
        .filter_map(|&s| {
            Some((
                records.mean(&numerator(s), JUDGED_SEPARATION, measure)?,
                records.mean(&denominator(s), JUDGED_SEPARATION, measure)?,
            ))
        })
        .collect()
}

/// A defence's robustness on its cut and kept intervals (see
/// [`DefenceRow::robust`]); not judged when either has no interval.
pub fn robustness(cut: Option<Interval>, kept: Option<Interval>) -> Verdict {
    match (cut, kept) {
        (Some(_), Some(_)) => Verdict::all([
            Verdict::above(cut, ROBUST_MIN_CUT),
            Verdict::above(kept, ROBUST_MIN_KEPT),
        ]),
        _ => Verdict::NotJudged,
    }
}

/// The defence table of `robot` over `seeds`.
pub fn defence_table(robot: Robot, seeds: &[u64], records: &Records) -> DefenceTable {
    let undefended_run = |s| names::nominal(robot, s);
    let attacker = |s| names::adversary(robot, Variant::StateUnaware, s);
    let rows = DefendedNominal::ALL
        .iter()
        .map(|&defended| {
            let victim = |s| defended.run(robot, s);
            // Like for like: the seeds where this row and the undefended
            // π_nom were both evaluated (a partial grid has gaps).
            let common: Vec<u64> = seeds
                .iter()
                .copied()
                .filter(|&s| {
                    [
                        eval_names::attacked(&victim(s), &attacker(s)),
                        eval_names::unattacked(&victim(s)),
                        eval_names::attacked(&undefended_run(s), &attacker(s)),
                        eval_names::unattacked(&undefended_run(s)),
                    ]
                    .iter()
                    .all(|n| {
                        records
                            .values(n, JUDGED_SEPARATION, Measure::AdversarialGoals)
                            .is_some()
                    })
                })
                .collect();
            let [base_adv, _, _] = victim_figures(records, &common, robot, &undefended_run);
            let [adversarial, nominal_attacked, nominal] =
                victim_figures(records, &common, robot, &victim);
            let measured = !common.is_empty();
            let left = paired_ratio(&seed_pairs(
                records,
                &common,
                |s| eval_names::attacked(&victim(s), &attacker(s)),
                |s| eval_names::attacked(&undefended_run(s), &attacker(s)),
                Measure::AdversarialGoals,
            ));
            let kept = paired_ratio(&seed_pairs(
                records,
                &common,
                |s| eval_names::unattacked(&victim(s)),
                |s| eval_names::unattacked(&undefended_run(s)),
                Measure::NominalGoals,
            ));
            // The cut is what the attack has left, from 1.
            let cut_interval = left.and_then(|r| r.interval).map(|i| Interval {
                low: 1.0 - i.high,
                high: 1.0 - i.low,
            });
            let kept_interval = kept.and_then(|r| r.interval);
            // Against an attack that barely works there is nothing to cut.
            let meaningful = measured && base_adv.mean >= MIN_ATTACK;
            DefenceRow {
                defended,
                adversarial,
                nominal_attacked,
                nominal,
                measured,
                cut: left.map_or(0.0, |r| 1.0 - r.value),
                cut_interval,
                kept: kept.map_or(0.0, |r| r.value),
                kept_interval,
                robust: if meaningful {
                    robustness(cut_interval, kept_interval)
                } else {
                    Verdict::NotJudged
                },
            }
        })
        .collect();
    DefenceTable {
        robot,
        undefended: victim_figures(records, seeds, robot, &undefended_run),
        rows,
    }
}

/// Finding 5 on `robot`: a fresh attacker against the finetuned π_nom,
/// judged only where `finetune` (finding 4's row for it) robustified.
pub fn fresh_attack(
    robot: Robot,
    seeds: &[u64],
    records: &Records,
    finetune: Option<&DefenceRow>,
) -> FreshAttack {
    let fresh_eval = |s| {
        eval_names::attacked(
            &names::robust(robot, Defence::Finetune, s),
            &names::fresh_adversary(robot, s),
        )
    };
    let original_eval = |s| {
        eval_names::attacked(
            &names::nominal(robot, s),
            &names::adversary(robot, Variant::StateUnaware, s),
        )
    };
    let measure = Measure::AdversarialGoals;
    let fresh = records.pooled(seeds, fresh_eval, JUDGED_SEPARATION, measure);
    let original = records.pooled(seeds, original_eval, JUDGED_SEPARATION, measure);
    let share = paired_ratio(&seed_pairs(
        records,
        seeds,
        fresh_eval,
        original_eval,
        measure,
    ));
    let finetune = finetune.map_or(Verdict::NotJudged, |row| row.robust);
    let attack_works = fresh.measured() && original.measured() && original.mean >= MIN_ATTACK;
    let holds = if finetune == Verdict::Holds && attack_works {
        Verdict::below(share.and_then(|r| r.interval), FRESH_MAX_SHARE)
    } else {
        Verdict::NotJudged
    };
    FreshAttack {
        robot,
        fresh,
        original,
        share,
        finetune,
        holds,
    }
}
