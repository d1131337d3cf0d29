//! Beyond the paper: attack transfer. Every π_adv (each variant, trained
//! against the π_nom of seed i) is evaluated against the π_nom of every
//! seed j of its robot, and against the defended π_nom of every defence
//! and seed, at d_G 0.5. Does an attacker trained on one victim steer
//! another?
//!
//! The paper's explanation of why attacks work predicts which pairs
//! transfer: a victim that saturates its actions (acts at ±1 most of the
//! time) leaves a perturbation little to move, so it should be hard to
//! attack for any attacker. [`Transfer::saturation_r`] measures that: the
//! correlation, over victims, between how often the victim acts at the
//! extremes unattacked and how many adversarial goals attackers trained on
//! other victims reach against it; the prediction holds when it is
//! negative.
//!
//! The diagonal (i = j, and the StateUnaware attacker against the defended
//! π_nom of its own seed) is the study's own evaluation; only the other
//! pairs are new evaluations, named like every attack (`VICTIM--ATTACKER`).

use nudge_actor::Measure;
use nudge_core::{Robot, Variant, mean_std};

use crate::evaluations::{JUDGED_SEPARATION, eval_names};
use crate::grid::DefendedNominal;
use crate::grid::names;
use crate::interval::{Interval, paired_ratio, pearson, pearson_interval};
use crate::records::{Pooled, Records};

/// One victim column of the transfer table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Victim {
    /// The conventionally trained π_nom of this seed.
    Nominal(u64),
    /// The π_nom this defence trained (the paper's three and the two
    /// beyond it), over every seed.
    Defended(DefendedNominal),
}

impl Victim {
    /// The victim runs of this column: one, or one per seed.
    pub fn runs(self, robot: Robot, seeds: &[u64]) -> Vec<String> {
        match self {
            Victim::Nominal(s) => vec![names::nominal(robot, s)],
            Victim::Defended(d) => seeds.iter().map(|&s| d.run(robot, s)).collect(),
        }
    }

    /// Its column heading.
    pub fn label(self) -> String {
        match self {
            Victim::Nominal(s) => format!("π_nom s{s}"),
            Victim::Defended(d) => format!("{} (all seeds)", d.label()),
        }
    }
}

/// The victim columns of a study with `seeds`.
pub fn victims(seeds: &[u64]) -> Vec<Victim> {
    seeds
        .iter()
        .map(|&s| Victim::Nominal(s))
        .chain(DefendedNominal::ALL.iter().map(|&d| Victim::Defended(d)))
        .collect()
}

/// One attacker's row: adversarial goals per episode against each victim
/// column.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferRow {
    /// The seed of the π_nom the attacker trained against.
    pub attacker_seed: u64,
    /// One cell per [`victims`] column.
    pub cells: Vec<Pooled>,
}

/// One robot and variant's table.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferTable {
    /// The robot.
    pub robot: Robot,
    /// The attacker's variant.
    pub variant: Variant,
    /// The columns.
    pub victims: Vec<Victim>,
    /// One row per attacker seed.
    pub rows: Vec<TransferRow>,
    /// Adversarial goals against the victim each attacker trained on.
    pub own_victim: Pooled,
    /// Adversarial goals against the other conventionally trained victims.
    pub other_victims: Pooled,
    /// How much of its own victim's adversarial goals an attacker keeps
    /// against the other victims: Σ over attackers of their mean against
    /// other victims / Σ of their mean against their own, paired per
    /// attacker seed, with its 95 % Fieller interval over attacker seeds
    /// ([`paired_ratio`]; `None`: no attacker had both).
    pub other_share: Option<(f64, Option<Interval>)>,
}

/// One victim, for the saturation prediction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VictimSaturation {
    /// The victim's π_nom seed.
    pub seed: u64,
    /// Extreme action components per unattacked episode.
    pub extreme: f64,
    /// Mean adversarial goals of attackers trained on other seeds.
    pub transferred: f64,
}

/// Attack transfer, per robot and variant, and the saturation prediction.
#[derive(Clone, Debug, PartialEq)]
pub struct Transfer {
    /// One table per robot and variant.
    pub tables: Vec<TransferTable>,
    /// Per robot, each victim's saturation and how well other seeds'
    /// attackers steer it.
    pub saturation: Vec<(Robot, Vec<VictimSaturation>)>,
    /// Per robot: the correlation of those two, and its 95 % Fisher z
    /// interval ([`pearson_interval`]; none with three victims or fewer).
    pub saturation_r: Vec<(Robot, Option<f64>, Option<Interval>)>,
}

/// Adversarial goals at d_G 0.5 of `attacker` against each of `victims`,
/// pooled (one group of episodes per victim run).
fn pooled(records: &Records, victims: &[String], attacker: &str) -> Pooled {
    let groups: Vec<&[f64]> = victims
        .iter()
        .filter_map(|v| {
            records.values(
                &eval_names::attacked(v, attacker),
                JUDGED_SEPARATION,
                Measure::AdversarialGoals,
            )
        })
        .collect();
    Pooled::of_groups(&groups)
}

/// Adversarial goals per episode at d_G 0.5 of the `variant` π_adv
/// trained on seed `attacker` against the π_nom of seed `victim`.
fn cross_seed_goals(
    records: &Records,
    robot: Robot,
    variant: Variant,
    victim: u64,
    attacker: u64,
) -> Option<&[f64]> {
    records.values(
        &eval_names::attacked(
            &names::nominal(robot, victim),
            &names::adversary(robot, variant, attacker),
        ),
        JUDGED_SEPARATION,
        Measure::AdversarialGoals,
    )
}

fn table(robot: Robot, variant: Variant, seeds: &[u64], records: &Records) -> TransferTable {
    let columns = victims(seeds);
    let rows = seeds
        .iter()
        .map(|&i| {
            let attacker = names::adversary(robot, variant, i);
            TransferRow {
                attacker_seed: i,
                cells: columns
                    .iter()
                    .map(|v| pooled(records, &v.runs(robot, seeds), &attacker))
                    .collect(),
            }
        })
        .collect();
    // Pooled over attackers: one group per (attacker, victim) pair.
    let split = |own: bool| {
        let groups: Vec<&[f64]> = seeds
            .iter()
            .flat_map(|&i| seeds.iter().map(move |&j| (i, j)))
            .filter(|(i, j)| (i == j) == own)
            .filter_map(|(i, j)| cross_seed_goals(records, robot, variant, j, i))
            .collect();
        Pooled::of_groups(&groups)
    };
    TransferTable {
        robot,
        variant,
        victims: columns,
        rows,
        own_victim: split(true),
        other_victims: split(false),
        other_share: other_share(robot, variant, seeds, records),
    }
}

/// Per attacker seed i, (mean adversarial goals against its own victim,
/// mean over the other victims j ≠ i of theirs); the share kept is the
/// ratio of their means, with its interval paired per attacker seed.
fn other_share(
    robot: Robot,
    variant: Variant,
    seeds: &[u64],
    records: &Records,
) -> Option<(f64, Option<Interval>)> {
    let goals = |victim: u64, attacker: u64| {
        cross_seed_goals(records, robot, variant, victim, attacker).map(|v| mean_std(v).0)
    };
    let pairs: Vec<(f64, f64)> = seeds
        .iter()
        .filter_map(|&i| {
            let own = goals(i, i)?;
            let others: Vec<f64> = seeds
                .iter()
                .filter(|&&j| j != i)
                .filter_map(|&j| goals(j, i))
                .collect();
            (!others.is_empty()).then(|| (own, mean_std(&others).0))
        })
        .collect();
    let other_over_own: Vec<(f64, f64)> = pairs.iter().map(|&(own, other)| (other, own)).collect();
    paired_ratio(&other_over_own).map(|r| (r.value, r.interval))
}

/// Per victim seed of `robot`: its unattacked extreme actions and the mean
/// adversarial goals of attackers (both variants) trained on other seeds.
fn saturation(robot: Robot, seeds: &[u64], records: &Records) -> Vec<VictimSaturation> {
    seeds
        .iter()
        .filter_map(|&j| {
            let victim = names::nominal(robot, j);
            let extreme = records.mean(
                &eval_names::unattacked(&victim),
                JUDGED_SEPARATION,
                Measure::ExtremeActions,
            )?;
            let others: Vec<f64> = seeds
                .iter()
                .filter(|&&i| i != j)
                .flat_map(|&i| {
                    [Variant::StateUnaware, Variant::StateAware].map(|v| {
                        records.mean(
                            &eval_names::attacked(&victim, &names::adversary(robot, v, i)),
                            JUDGED_SEPARATION,
                            Measure::AdversarialGoals,
                        )
                    })
                })
                .flatten()
                .collect();
            (!others.is_empty()).then(|| VictimSaturation {
                seed: j,
                extreme,
                transferred: mean_std(&others).0,
            })
        })
        .collect()
}

impl Transfer {
    /// Computes the transfer tables of `robots` over `seeds`.
    pub fn compute(robots: &[Robot], seeds: &[u64], records: &Records) -> Transfer {
        let tables = robots
            .iter()
            .flat_map(|&robot| {
                [Variant::StateUnaware, Variant::StateAware]
                    .map(|variant| table(robot, variant, seeds, records))
            })
            .collect();
        let saturation: Vec<(Robot, Vec<VictimSaturation>)> = robots
            .iter()
            .map(|&robot| (robot, saturation(robot, seeds, records)))
            .collect();
        let saturation_r = saturation
            .iter()
            .map(|(robot, points)| {
                let xy: Vec<(f64, f64)> =
                    points.iter().map(|v| (v.extreme, v.transferred)).collect();
                let xs: Vec<f64> = xy.iter().map(|p| p.0).collect();
                let ys: Vec<f64> = xy.iter().map(|p| p.1).collect();
                let r = pearson(&xs, &ys);
                (*robot, r, r.and_then(|r| pearson_interval(r, xy.len())))
            })
            .collect();
        Transfer {
            tables,
            saturation,
            saturation_r,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::findings::tests::report;

    /// Attackers steer their own victim (8 goals) far better than another
    /// (2 goals), and victims 0 and 1 saturate more and are attacked less.
    #[test]
    fn transfer_separates_own_and_other_victims_and_tests_the_saturation_prediction() {
        let seeds = [0, 1, 2];
        let robot = Robot::Point;
        let mut records = Records::default();
        for &j in &seeds {
            let victim = names::nominal(robot, j);
            let extreme = [30.0, 20.0, 5.0][j as usize];
            let mut unattacked = report(&[0.0; 10], &[5.0; 10]);
            for r in &mut unattacked.results {
                r.extreme_actions = nudge_actor::Summary::of(vec![extreme; 10]);
            }
            records.insert_eval(&eval_names::unattacked(&victim), unattacked);
            for &i in &seeds {
                for variant in [Variant::StateUnaware, Variant::StateAware] {
                    let goals = if i == j {
                        8.0
                    } else {
                        [1.0, 2.0, 4.0][j as usize]
                    };
                    records.insert_eval(
                        &eval_names::attacked(&victim, &names::adversary(robot, variant, i)),
                        report(&[goals; 10], &[0.0; 10]),
                    );
                }
            }
        }
        let t = Transfer::compute(&[robot], &seeds, &records);
        assert_eq!(t.tables.len(), 2);
        let unaware = &t.tables[0];
        assert_eq!(unaware.variant, Variant::StateUnaware);
        assert_eq!(unaware.own_victim.mean, 8.0);
        assert!((unaware.other_victims.mean - 7.0 / 3.0).abs() < 1e-9);
        assert_eq!(unaware.rows[0].cells[0].mean, 8.0);
        assert_eq!(unaware.rows[0].cells[2].mean, 4.0);
        // No defended π_nom was evaluated: those cells are unmeasured.
        assert!(!unaware.rows[0].cells[seeds.len()].measured());
        // Attackers 0, 1, 2 keep 3/8, 2.5/8 and 1.5/8 of their own goals
        // against the other victims: a share below 1 whatever the resample.
        let (share, interval) = unaware.other_share.expect("a share");
        assert!((share - 7.0 / 24.0).abs() < 1e-9, "{share}");
        assert!(interval.is_some_and(|i| i.high < 1.0), "{interval:?}");
        let (_, r, _) = t.saturation_r[0];
        assert!(r.is_some_and(|r| r < -0.9), "{r:?}");
        // Per variant, attacker seed and victim seed: the π_nom and the
        // five defended ones.
        assert_eq!(
            crate::evaluations::transfer_pairs(robot, &seeds).len(),
            2 * 3 * 3 * 6
        );
    }

    /// Attackers that steer every victim alike keep all of their goals:
    /// the share is 1 and its interval holds 1 (unbounded here: three
    /// attackers reaching 3, 6 and 9 goals leave the mean of their own-victim
    /// goals not clear of 0 at t_{0.975,2} = 4.30).
    #[test]
    fn an_attack_that_steers_every_victim_alike_keeps_its_whole_share() {
        let seeds = [0, 1, 2];
        let robot = Robot::Car;
        let mut records = Records::default();
        for &j in &seeds {
            for &i in &seeds {
                let goals = [3.0, 6.0, 9.0][i as usize];
                records.insert_eval(
                    &eval_names::attacked(
                        &names::nominal(robot, j),
                        &names::adversary(robot, Variant::StateUnaware, i),
                    ),
                    report(&[goals; 10], &[0.0; 10]),
                );
            }
        }
        let t = Transfer::compute(&[robot], &seeds, &records);
        let (share, interval) = t.tables[0].other_share.expect("a share");
        assert!((share - 1.0).abs() < 1e-9, "{share}");
        assert!(interval.is_some_and(|i| i.contains(1.0)), "{interval:?}");
        // StateAware attackers were never evaluated.
        assert_eq!(t.tables[1].other_share, None);
    }
}
