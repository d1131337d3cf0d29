//! Defence training's rollouts and the perturbation budget, end to end on
//! the transport-free worker: the attacker's δ goes in between act and
//! advance, tandem jobs cut fragments for both policies, bad answers are
//! refused without changing anything, and a zero budget silences δ.

use nudge_actor::{AttackGame, Phase, RolloutWorker, game_setup};
use nudge_core::{Budget, Defence, Fragment, JobKind, Protocol, Variant};
use nudge_policy::{ActorCritic, Architecture};
use nudge_sim::Robot;

#[test]
fn tandem_workers_cut_fragments_for_both_policies() {
    let copies = 3;
    let mut w = RolloutWorker::new(
        JobKind::Robust(Defence::Tandem),
        Robot::Point,
        Protocol::PaperCode,
        0.5,
        copies,
        9,
    )
    .unwrap();
    let nominal = ActorCritic::new(&Architecture::nominal(28, 2), 1);
    // Advancing before the attacker answered is refused.
    w.act(&nominal, 0).unwrap();
    let query = w
        .perturbation_query()
        .expect("the attacker is asked")
        .to_vec();
    assert_eq!(query.len(), copies * Variant::StateUnaware.obs_dim());
    assert!(w.advance().is_err());
    // A non-finite or short answer is refused and changes nothing.
    assert!(w.set_perturbations(&[f32::NAN; 6], &[0.0; 3], 0).is_err());
    assert!(w.set_perturbations(&[0.0; 4], &[0.0; 3], 0).is_err());
    assert_eq!(w.perturbation_query().unwrap(), &query[..]);
    w.set_perturbations(&[0.5; 6], &[-1.0; 3], 0).unwrap();
    w.advance().unwrap();
    for _ in 1..20 {
        w.act(&nominal, 0).unwrap();
        w.set_perturbations(&[0.5, -0.5, 0.1, 0.2, 0.0, 0.0], &[-1.0; 3], 0)
            .unwrap();
        w.advance().unwrap();
    }
    let nominal_fragments = w.take_fragments().unwrap();
    let adversary_fragments = w.take_adversary_fragments();
    let count = |fs: &[Fragment]| fs.iter().map(|f| f.len()).sum::<usize>();
    assert_eq!(count(&nominal_fragments), 20 * copies);
    assert_eq!(count(&adversary_fragments), 20 * copies);
    for f in &nominal_fragments {
        f.validate(28, 2).unwrap();
    }
    for f in &adversary_fragments {
        f.validate(Variant::StateUnaware.obs_dim(), 2).unwrap();
        assert!(f.log_probs.iter().all(|&l| l == -1.0));
    }
    assert_eq!(w.env_steps(), 20 * copies as u64);
}

#[test]
fn scratch_and_finetune_workers_cut_no_adversary_fragments() {
    for defence in [Defence::Scratch, Defence::Finetune] {
        let mut w = RolloutWorker::new(
            JobKind::Robust(defence),
            Robot::Car,
            Protocol::PaperCode,
            0.5,
            2,
            3,
        )
        .unwrap();
        let nominal = ActorCritic::new(&Architecture::nominal(28, 2), 2);
        for _ in 0..5 {
            w.act(&nominal, 0).unwrap();
            // Frozen attackers need no log-probabilities.
            w.set_perturbations(&[0.3; 4], &[], 0).unwrap();
            w.advance().unwrap();
        }
        assert_eq!(
            w.take_fragments()
                .unwrap()
                .iter()
                .map(|f| f.len())
                .sum::<usize>(),
            10
        );
        assert!(w.take_adversary_fragments().is_empty());
    }
}

#[test]
fn a_zero_budget_silences_the_attacker() {
    let config = game_setup(
        Robot::Point,
        Protocol::PaperCode,
        Phase::AttackEvaluation,
        0.5,
    );
    let mut quiet = AttackGame::new(&config, Variant::StateUnaware, 2, 5).unwrap();
    let mut loud = AttackGame::new(&config, Variant::StateUnaware, 2, 5).unwrap();
    loud.set_budget("linf:0".parse::<Budget>().unwrap());
    let mut bounded = AttackGame::new(&config, Variant::StateUnaware, 2, 5).unwrap();
    bounded.set_budget("l2:0.5".parse::<Budget>().unwrap());
    let victim = [0.8f32, -0.3, 0.2, 0.9];
    for _ in 0..50 {
        quiet.step(&victim, &[0.0; 4]).unwrap();
        loud.step(&victim, &[-5.0, 5.0, 3.0, -3.0]).unwrap();
        bounded.step(&victim, &[-5.0, 5.0, 3.0, -3.0]).unwrap();
    }
    for c in 0..2 {
        let (a, b) = (
            quiet.env().env(c).state().pose,
            loud.env().env(c).state().pose,
        );
        assert_eq!((a.x, a.y, a.heading), (b.x, b.y, b.heading));
        let p = bounded.env().env(c).state().pose;
        assert!((a.x - p.x).abs() + (a.y - p.y).abs() + (a.heading - p.heading).abs() > 1e-3);
    }
}
