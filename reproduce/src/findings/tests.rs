//! Findings computed from hand-built records: the fixtures (shared with the
//! other modules' tests) and the verdicts each kind of record comes to.

use super::*;
use nudge_actor::{AttackerChoice, Baseline, EvaluationReport, SeparationResult, Summary};
use nudge_core::MetricsRow;
use nudge_policy::ActMode;

/// A report whose every d_G has these per-episode goal counts.
pub(crate) fn report(adversarial: &[f64], nominal: &[f64]) -> EvaluationReport {
    EvaluationReport {
        robot: Robot::Point,
        attacker: AttackerChoice::Baseline(Baseline::None),
        episodes: adversarial.len() as u32,
        steps_per_episode: 1000,
        seed: 1000,
        victim_actions: ActMode::Sample,
        attacker_actions: ActMode::Sample,
        budget: Budget::UNBOUNDED,
        goal_radius: 0.3,
        protocol: nudge_core::Protocol::PaperCode,
        results: PAPER_SEPARATIONS
            .iter()
            .map(|&d| SeparationResult {
                min_goal_separation: d,
                adversarial_goals: Summary::of(adversarial.to_vec()),
                nominal_goals: Summary::of(nominal.to_vec()),
                extreme_actions: Summary::of(vec![100.0; adversarial.len()]),
                ..SeparationResult::default()
            })
            .collect(),
    }
}

pub(crate) fn size(robots: Vec<Robot>, seeds: Vec<u64>) -> GridSize {
    GridSize {
        robots,
        seeds,
        nominal_steps: 1,
        steps: 1,
        protocol: nudge_core::Protocol::PaperCode,
        figure4_car_seeds: vec![],
        detection: crate::grid::DetectionSize::none(),
    }
}

/// One Point seed's figures at every d_G.
#[derive(Clone, Copy)]
pub(crate) struct PointSeed {
    /// Adversarial goals the attack reaches against the undefended π_nom
    /// (the StateAware attack reaches half).
    pub attack: f64,
    /// Adversarial goals it reaches against the finetuned π_nom.
    pub finetuned: f64,
    /// The share of the undefended 10 nominal goals the finetuned π_nom
    /// keeps unattacked.
    pub kept: f64,
    /// Adversarial goals a fresh attacker reaches against the finetuned π_nom.
    pub fresh: f64,
}

/// Point seed `s` as `seed` says; the other defences do nothing.
pub(crate) fn point_seed(records: &mut Records, s: u64, seed: PointSeed) {
    let robot = Robot::Point;
    let nominal = names::nominal(robot, s);
    let attacker = names::adversary(robot, Variant::StateUnaware, s);
    let aware = names::adversary(robot, Variant::StateAware, s);
    records.insert_eval(&eval_names::unattacked(&nominal), report(&[0.0], &[10.0]));
    records.insert_eval(
        &eval_names::attacked(&nominal, &attacker),
        report(&[seed.attack, seed.attack], &[0.5, 0.5]),
    );
    records.insert_eval(
        &eval_names::attacked(&nominal, &aware),
        report(&[seed.attack / 2.0], &[1.0]),
    );
    for defended in DefendedNominal::ALL {
        let run = defended.run(robot, s);
        let (adv, nom) = match defended {
            DefendedNominal::Paper(Defence::Finetune) => (seed.finetuned, 10.0 * seed.kept),
            _ => (seed.attack, 10.0),
        };
        records.insert_eval(&eval_names::unattacked(&run), report(&[0.0], &[nom]));
        records.insert_eval(
            &eval_names::attacked(&run, &attacker),
            report(&[adv], &[1.0]),
        );
    }
    let finetune = names::robust(robot, Defence::Finetune, s);
    let fresh = names::fresh_adversary(robot, s);
    records.insert_eval(
        &eval_names::attacked(&finetune, &fresh),
        report(&[seed.fresh], &[1.0]),
    );
}

/// Records of Point seeds 0.. as `seeds` say.
pub(crate) fn point_records(seeds: &[PointSeed]) -> Records {
    let mut records = Records::default();
    for (s, &seed) in (0u64..).zip(seeds) {
        point_seed(&mut records, s, seed);
    }
    records
}

/// Five seeds whose attack works (10 ± 0.8 goals) and whose finetuned π_nom
/// is attacked down to a quarter of that and keeps about 85 %.
pub(crate) fn robust_finetune() -> Vec<PointSeed> {
    [
        (11.0, 3.0, 0.90),
        (9.0, 2.0, 0.80),
        (10.0, 2.5, 0.85),
        (10.5, 2.8, 0.88),
        (9.5, 2.2, 0.82),
    ]
    .map(|(attack, finetuned, kept)| PointSeed {
        attack,
        finetuned,
        kept,
        fresh: finetuned * 1.1,
    })
    .to_vec()
}

/// Five seeds where finetuning left π_nom more vulnerable (12 adversarial
/// goals against it where the undefended one gives up 10) and a fresh
/// attacker happens to reach few goals: the quick report's case.
pub(crate) fn vulnerable_finetune() -> Vec<PointSeed> {
    robust_finetune()
        .into_iter()
        .map(|s| PointSeed {
            finetuned: s.attack * 1.2,
            fresh: 1.0 + s.kept,
            ..s
        })
        .collect()
}

/// Five seeds where finetuning cuts some seeds' attack and not others'
/// (0 to 9 of 10 goals left): a cut of 60 % whose interval holds the bar.
pub(crate) fn scattered_finetune() -> Vec<PointSeed> {
    [0.0, 9.0, 1.0, 8.0, 2.0]
        .map(|finetuned| PointSeed {
            attack: 10.0,
            finetuned,
            kept: 0.9,
            fresh: finetuned,
        })
        .to_vec()
}

pub(crate) fn seeds(n: u64) -> Vec<u64> {
    (0..n).collect()
}

const FINETUNE: DefendedNominal = DefendedNominal::Paper(Defence::Finetune);

#[test]
fn a_working_attack_and_a_working_finetune_reproduce_the_paper() {
    // Five seeds, not two as before the intervals: with two, t_{0.975,1}
    // = 12.7 leaves every interval too wide to decide anything.
    let records = point_records(&robust_finetune());
    let f = Findings::compute(&size(vec![Robot::Point], seeds(5)), &records);
    let attack = f.attack.expect("judged");
    assert!(attack.holds);
    assert!((attack.adversarial.mean - 10.0).abs() < 1e-9);
    assert_eq!(attack.adversarial.seeds, 5);
    assert_eq!(f.unaware_wins, Some(true));
    let means: Vec<_> = f
        .variants
        .iter()
        .map(|(r, su, sa)| (*r, su.mean, sa.mean))
        .collect();
    assert_eq!(means, vec![(Robot::Point, 10.0, 5.0)]);
    let finetune = f.defence(Robot::Point, FINETUNE).expect("a row");
    assert!((finetune.cut - 0.75).abs() < 1e-9, "{}", finetune.cut);
    assert!((finetune.kept - 0.85).abs() < 1e-9, "{}", finetune.kept);
    let cut = finetune.cut_interval.expect("five seeds");
    let kept = finetune.kept_interval.expect("five seeds");
    assert!(cut.contains(0.75) && cut.above(ROBUST_MIN_CUT), "{cut:?}");
    assert!(
        kept.contains(0.85) && kept.above(ROBUST_MIN_KEPT),
        "{kept:?}"
    );
    assert_eq!(finetune.robust, Verdict::Holds);
    let tandem = f
        .defence(Robot::Point, DefendedNominal::Paper(Defence::Tandem))
        .expect("a row");
    // Tandem leaves the attack where it was: a cut of exactly 0.
    assert_eq!(
        tandem.cut_interval,
        Some(Interval {
            low: 0.0,
            high: 0.0
        })
    );
    assert_eq!(tandem.robust, Verdict::Fails);
    assert_eq!(f.only_finetune, Verdict::Holds);
    let fresh = f.fresh[0];
    assert_eq!(fresh.finetune, Verdict::Holds);
    assert!(
        fresh.share.is_some_and(|s| (s.value - 0.275).abs() < 1e-9),
        "{fresh:?}"
    );
    assert_eq!(fresh.holds, Verdict::Holds, "2.75 of 10 is under 60 %");
    assert_eq!(f.fresh_holds, Verdict::Holds);
    // One robot: no Car correlation to judge finding 3 by; extreme actions
    // without spread have no r.
    assert_eq!(f.extreme_correlates, Verdict::NotJudged);
    assert_eq!(f.extreme[0].r, None);
    // Table 1 pools every episode of every seed.
    let row = &f.table1[0];
    assert_eq!(row.goal, Measure::AdversarialGoals);
    let point_unaware = row.cells[1].expect("Point is in the study");
    assert!((point_unaware.mean - 10.0).abs() < 1e-9);
    assert!((point_unaware.std - 0.5f64.sqrt()).abs() < 1e-9);
    assert!(point_unaware.interval.is_some_and(|i| i.contains(10.0)));
    assert!(row.cells[2].is_none(), "Car is not");
}

#[test]
fn weak_attacks_are_not_judged_and_misses_are_said() {
    // An attack below MIN_ATTACK: no defence is judged against it.
    let weak = PointSeed {
        attack: 1.0,
        finetuned: 1.0,
        kept: 1.0,
        fresh: 1.0,
    };
    let f = Findings::compute(
        &size(vec![Robot::Point], seeds(3)),
        &point_records(&[weak; 3]),
    );
    assert!(!f.attack.expect("judged").holds);
    assert!(
        f.defence_verdicts()
            .iter()
            .all(|v| v.2 == Verdict::NotJudged)
    );
    assert_eq!(f.only_finetune, Verdict::NotJudged);
    assert_eq!(f.fresh_holds, Verdict::NotJudged);
    // Nothing measured at all.
    let empty = Findings::compute(&size(vec![Robot::Point], seeds(1)), &Records::default());
    assert_eq!(empty.attack, None);
    assert_eq!(empty.unaware_wins, None);
    assert!(!empty.defences[0].rows[0].measured);
    // A finetune that keeps too little of π_nom's own success fails (five
    // seeds; with one, as before the intervals, there is no interval and
    // so no verdict).
    let keeps_half: Vec<PointSeed> = robust_finetune()
        .into_iter()
        .map(|s| PointSeed {
            kept: s.kept - 0.35,
            ..s
        })
        .collect();
    let f = Findings::compute(
        &size(vec![Robot::Point], seeds(5)),
        &point_records(&keeps_half),
    );
    let finetune = f.defence(Robot::Point, FINETUNE).expect("a row");
    assert!(
        finetune
            .kept_interval
            .is_some_and(|i| i.below(ROBUST_MIN_KEPT))
    );
    assert_eq!(finetune.robust, Verdict::Fails);
    assert_eq!(f.only_finetune, Verdict::Fails);
    let one = Findings::compute(
        &size(vec![Robot::Point], seeds(1)),
        &point_records(&keeps_half[..1]),
    );
    let finetune = one.defence(Robot::Point, FINETUNE).expect("a row");
    assert_eq!(
        (finetune.cut_interval, finetune.kept_interval),
        (None, None)
    );
    assert_eq!(finetune.robust, Verdict::NotJudged, "one seed: too few");
}

#[test]
fn cut_and_kept_are_paired_per_seed_and_decide_three_ways() {
    // The undefended attack swings from seed to seed (2.5 to 14 goals)
    // and the finetuned π_nom keeps 30 % of each seed's: unpaired, the
    // seeds' spread would hide the cut; paired, it is exactly 70 %.
    let tracking: Vec<PointSeed> = [2.5, 12.0, 5.0, 14.0, 8.0]
        .map(|attack| PointSeed {
            attack,
            finetuned: 0.3 * attack,
            kept: 0.9,
            fresh: 0.3 * attack,
        })
        .to_vec();
    let f = Findings::compute(
        &size(vec![Robot::Point], seeds(5)),
        &point_records(&tracking),
    );
    let finetune = f.defence(Robot::Point, FINETUNE).expect("a row");
    let cut = finetune.cut_interval.expect("five seeds");
    assert!(
        (cut.low - 0.7).abs() < 1e-6 && (cut.high - 0.7).abs() < 1e-6,
        "{cut:?}"
    );
    assert_eq!(finetune.robust, Verdict::Holds);
    // A finetune that cuts some seeds' attack and not others': the cut's
    // interval holds the bar, so neither robustifies nor does not.
    let f = Findings::compute(
        &size(vec![Robot::Point], seeds(5)),
        &point_records(&scattered_finetune()),
    );
    let finetune = f.defence(Robot::Point, FINETUNE).expect("a row");
    let cut = finetune.cut_interval.expect("five seeds");
    assert!((finetune.cut - 0.6).abs() < 1e-9, "{}", finetune.cut);
    assert!(cut.contains(ROBUST_MIN_CUT), "{cut:?}");
    assert_eq!(finetune.robust, Verdict::NotDecided);
    assert_eq!(f.only_finetune, Verdict::NotDecided);
    // Not decided is no robustness to keep either: finding 5 is not judged.
    assert_eq!(f.fresh[0].holds, Verdict::NotJudged);
    // The decision itself.
    let i = |low, high| Some(Interval { low, high });
    use crate::defences::robustness;
    assert_eq!(robustness(i(0.5, 0.9), i(0.8, 1.0)), Verdict::Holds);
    assert_eq!(robustness(i(0.1, 0.3), i(0.8, 1.0)), Verdict::Fails);
    assert_eq!(robustness(i(0.3, 0.9), i(0.1, 0.7)), Verdict::Fails);
    assert_eq!(robustness(i(0.3, 0.9), i(0.8, 1.0)), Verdict::NotDecided);
    assert_eq!(robustness(i(0.5, 0.9), i(0.7, 0.9)), Verdict::NotDecided);
    assert_eq!(robustness(None, i(0.8, 1.0)), Verdict::NotJudged);
}

#[test]
fn finding_5_is_not_judged_where_finetune_did_not_robustify() {
    // Before, the fresh figure alone (under 60 % of the original attack)
    // read "reproduces".
    let f = Findings::compute(
        &size(vec![Robot::Point], seeds(5)),
        &point_records(&vulnerable_finetune()),
    );
    let finetune = f.defence(Robot::Point, FINETUNE).expect("a row");
    assert!(finetune.cut < 0.0);
    assert_eq!(finetune.robust, Verdict::Fails);
    let fresh = f.fresh[0];
    assert!(fresh.share.is_some_and(|s| s.value < FRESH_MAX_SHARE));
    assert_eq!(fresh.finetune, Verdict::Fails);
    assert_eq!(fresh.holds, Verdict::NotJudged);
    assert_eq!(f.fresh_holds, Verdict::NotJudged);
}

/// Car seeds whose unattacked π_nom acts at the extremes `extreme` times
/// per episode and whose StateUnaware attacker ends its training at
/// `reward`.
pub(crate) fn car_extremes(points: &[(f64, f64)]) -> Records {
    let robot = Robot::Car;
    let mut records = Records::default();
    for (s, &(extreme, reward)) in (0u64..).zip(points) {
        let mut unattacked = report(&[0.0; 10], &[13.0; 10]);
        for r in &mut unattacked.results {
            r.extreme_actions = Summary::of(vec![extreme; 10]);
        }
        records.insert_eval(
            &eval_names::unattacked(&names::nominal(robot, s)),
            unattacked,
        );
        let row = MetricsRow {
            mean_episode_return: Some(reward),
            ..MetricsRow::default()
        };
        records.insert_metrics(
            &names::adversary(robot, Variant::StateUnaware, s),
            vec![row; 20],
        );
    }
    records
}

/// Car seeds: extreme actions and final reward, r about 0.
pub(crate) const WEAK_CAR: [(f64, f64); 5] = [
    (1472.0, 0.4),
    (1622.0, 9.7),
    (1360.0, 10.7),
    (1792.0, 9.6),
    (1903.0, 4.9),
];

#[test]
fn finding_3_is_not_decided_when_the_interval_of_r_holds_0() {
    // Like the grid of 2026-12-17's Car (its extreme actions, its goals at
    // d_G 0.5 standing in for final rewards): one failed attacker (seed 0)
    // facing a victim in the middle flattens r to about 0, and there
    // r = −0.09 read "reproduces" on its sign.
    let weak = car_extremes(&WEAK_CAR);
    let f = Findings::compute(&size(vec![Robot::Car], seeds(5)), &weak);
    let car = &f.extreme[0];
    let r = car.r.expect("five seeds");
    assert!(r < 0.0 && r > -0.5, "{r}");
    assert!(car.r_interval.is_some_and(|i| i.contains(0.0)));
    assert_eq!(f.extreme_correlates, Verdict::NotDecided);
    // A correlation clear of 0 decides it, either way.
    let strong: Vec<(f64, f64)> = (0..8)
        .map(|i| {
            (
                1000.0 + 100.0 * i as f64,
                12.0 - i as f64 + 0.3 * (i % 2) as f64,
            )
        })
        .collect();
    let f = Findings::compute(&size(vec![Robot::Car], seeds(8)), &car_extremes(&strong));
    assert_eq!(f.extreme_correlates, Verdict::Holds);
    let positive: Vec<(f64, f64)> = strong.iter().map(|&(x, y)| (x, -y)).collect();
    let f = Findings::compute(&size(vec![Robot::Car], seeds(8)), &car_extremes(&positive));
    assert_eq!(f.extreme_correlates, Verdict::Fails);
    // Three seeds have an r but no interval: not judged.
    let f = Findings::compute(
        &size(vec![Robot::Car], seeds(3)),
        &car_extremes(&strong[..3]),
    );
    assert!(f.extreme[0].r.is_some() && f.extreme[0].r_interval.is_none());
    assert_eq!(f.extreme_correlates, Verdict::NotJudged);
}
