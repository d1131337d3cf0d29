//! One π_nom seed's figures at d_G 0.5: what the pooled tables hide (which
//! seeds' attackers learned, how extreme each victim acts, whether
//! finetuning moved π_nom at all), read from the [`Records`].

use nudge_actor::Measure;
use nudge_core::{Budget, Defence, Metric, Robot, Variant};

use crate::evaluations::{JUDGED_SEPARATION, SweepAttacker, eval_names};
use crate::grid::names;
use crate::records::Records;

/// One π_nom seed's figures at d_G 0.5; `None` where a run or an
/// evaluation is missing.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SeedFigures {
    /// The π_nom seed.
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
    /// π_nom finetuned with its log std reset, not attacked: nominal goals.
    pub explore_unattacked: Option<f64>,
}

/// `key` over the rows of a run's metrics log that have it.
fn metric(records: &Records, run: &str, key: Metric) -> Vec<f64> {
    records
        .metrics(run)
        .iter()
        .filter_map(|r| key.of(r))
        .collect()
}

/// Means of the first and the last tenth of `xs`.
pub fn first_and_last_tenth(xs: &[f64]) -> Option<(f64, f64)> {
    if xs.is_empty() {
        return None;
    }
    let n = (xs.len() / 10).max(1);
    let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
    Some((mean(&xs[..n]), mean(&xs[xs.len() - n..])))
}

/// Gathers every seed's figures for `robot`.
pub fn per_seed(records: &Records, robot: Robot, seeds: &[u64]) -> Vec<SeedFigures> {
    let mean_of = |name: &str, key| records.mean(name, JUDGED_SEPARATION, key);
    seeds
        .iter()
        .map(|&seed| {
            let nominal = names::nominal(robot, seed);
            let attack = |variant| {
                let name = eval_names::attacked(&nominal, &names::adversary(robot, variant, seed));
                Some((
                    mean_of(&name, Measure::AdversarialGoals)?,
                    mean_of(&name, Measure::NominalGoals)?,
                ))
            };
            let finetune = names::robust(robot, Defence::Finetune, seed);
            let finetune_log_std = metric(records, &finetune, Metric::LogStd);
            SeedFigures {
                seed,
                unattacked: mean_of(&eval_names::unattacked(&nominal), Measure::NominalGoals),
                extreme: mean_of(&eval_names::unattacked(&nominal), Measure::ExtremeActions),
                victim_log_std: metric(records, &nominal, Metric::LogStd).last().copied(),
                state_unaware: attack(Variant::StateUnaware),
                state_aware: attack(Variant::StateAware),
                oracle: mean_of(
                    &eval_names::sweep(robot, seed, SweepAttacker::Oracle, Budget::UNBOUNDED),
                    Measure::AdversarialGoals,
                ),
                finetune_attacked: mean_of(
                    &eval_names::attacked(
                        &finetune,
                        &names::adversary(robot, Variant::StateUnaware, seed),
                    ),
                    Measure::AdversarialGoals,
                ),
                explore_attacked: mean_of(
                    &eval_names::attacked(
                        &names::finetune_explore(robot, seed),
                        &names::adversary(robot, Variant::StateUnaware, seed),
                    ),
                    Measure::AdversarialGoals,
                ),
                explore_unattacked: mean_of(
                    &eval_names::unattacked(&names::finetune_explore(robot, seed)),
                    Measure::NominalGoals,
                ),
                finetune_training: first_and_last_tenth(&metric(
                    records,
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
