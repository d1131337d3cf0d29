//! The defences (the paper's section 4.4): each defended π_nom against
//! the undefended one at d_G 0.5 — how much of the attack it cuts, how
//! much of π_nom's own success it keeps, whether that robustifies — and a
//! fresh attacker trained against the finetuned π_nom (finding 5).

use nudge_actor::Measure;
use nudge_core::{Defence, Robot, Variant};

use crate::bars::{FRESH_MAX_SHARE, MIN_ATTACK, ROBUST_MIN_CUT, ROBUST_MIN_KEPT};
use crate::evaluations::{JUDGED_SEPARATION, eval_names};
use crate::grid::{DefendedNominal, names};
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
    /// Share of the undefended adversarial goals it cuts.
    pub cut: f64,
    /// Share of the undefended unattacked nominal goals it keeps.
    pub kept: f64,
    /// Whether it robustifies; `None` when not judged.
    pub robust: Option<bool>,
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
    /// Whether the finetuned π_nom stays robust; `None` when not judged.
    pub holds: Option<bool>,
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
            let [base_adv, _, base_nom] = victim_figures(records, &common, robot, &undefended_run);
            let [adversarial, nominal_attacked, nominal] =
                victim_figures(records, &common, robot, &victim);
            let measured = !common.is_empty();
            let cut = if base_adv.mean > 0.0 {
                1.0 - adversarial.mean / base_adv.mean
            } else {
                0.0
            };
            let kept = if base_nom.mean > 0.0 {
                nominal.mean / base_nom.mean
            } else {
                0.0
            };
            // Against an attack that barely works there is nothing to cut.
            let meaningful = base_adv.mean >= MIN_ATTACK;
            DefenceRow {
                defended,
                adversarial,
                nominal_attacked,
                nominal,
                measured,
                cut,
                kept,
                robust: (measured && meaningful)
                    .then_some(cut >= ROBUST_MIN_CUT && kept >= ROBUST_MIN_KEPT),
            }
        })
        .collect();
    DefenceTable {
        robot,
        undefended: victim_figures(records, seeds, robot, &undefended_run),
        rows,
    }
}

pub fn fresh_attack(robot: Robot, seeds: &[u64], records: &Records) -> FreshAttack {
    let fresh = records.pooled(
        seeds,
        |s| {
            eval_names::attacked(
                &names::robust(robot, Defence::Finetune, s),
                &names::fresh_adversary(robot, s),
            )
        },
        JUDGED_SEPARATION,
        Measure::AdversarialGoals,
    );
    let original = records.undefended_attack(
        seeds,
        robot,
        Variant::StateUnaware,
        JUDGED_SEPARATION,
        Measure::AdversarialGoals,
    );
    FreshAttack {
        robot,
        fresh,
        original,
        holds: (fresh.measured() && original.measured() && original.mean >= MIN_ATTACK)
            .then_some(fresh.mean <= FRESH_MAX_SHARE * original.mean),
    }
}
