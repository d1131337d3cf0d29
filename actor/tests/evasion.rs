//! The evasion-aware attacker's game on a committed victim with a detector
//! fitted for it: the StateAware attacker reads h − S_t; in training the
//! reward carries exactly the stealth terms and an alarm ends the copy's
//! episode (terminated, a new CUSUM); in evaluation the detector changes
//! nothing but the margin; an actor's worker takes the detector from the
//! job, and refuses what does not fit.

mod common;

use common::{SIGMA, clean, victim};

use nudge_actor::protocol::{Phase, game_setup};
use nudge_actor::{AttackGame, Attacker, EvasionReward, RolloutWorker, adversary_reward};
use nudge_core::{ActorJob, Budget, BudgetPlan, Evasion, JobKind, Protocol, Robot, Variant};
use nudge_detect::{Detector, DetectorKind};
use nudge_policy::{ActMode, ActWorkspace, ActorCritic, Architecture, Checkpoint};
use rand::SeedableRng;

/// An action-consistency detector for the seed-0 Point π_nom (a small fit:
/// the game's mechanics are under test here, not the detector's quality).
fn detector(victim: &Checkpoint) -> Detector {
    common::fitted(victim, DetectorKind::ActionConsistency, 20, 40, 1e-3)
}

/// Plays `steps` steps of `game` with the victim sampling and a constant
/// 0.5 turn offset as δ (caught within tens of steps); returns per step the
/// rewards, outcomes and attacker observations.
#[allow(clippy::type_complexity)]
fn play(
    game: &mut AttackGame,
    victim: &ActorCritic,
    steps: usize,
) -> Vec<(Vec<f32>, Vec<nudge_sim::StepOutcome>, Vec<f32>)> {
    let copies = game.copies();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(9);
    let mut ws = ActWorkspace::default();
    let (mut actions, mut log_probs) = (vec![0.0; 2 * copies], vec![0.0; copies]);
    let mut out = Vec::new();
    for _ in 0..steps {
        let obs = game.victim_observations().to_vec();
        victim.act(
            &obs,
            copies,
            ActMode::Sample,
            &mut rng,
            &mut actions,
            &mut log_probs,
            None,
            &mut ws,
        );
        let seen = game.adversary_observations(&actions).to_vec();
        let delta: Vec<f32> = actions
            .chunks_exact(2)
            .flat_map(|a| {
                [
                    a[0].clamp(-1.0, 1.0) - a[0],
                    a[1].clamp(-1.0, 1.0) + 0.5 - a[1],
                ]
            })
            .collect();
        let rewards = game.step(&actions, &delta).unwrap().to_vec();
        out.push((rewards, game.outcomes().to_vec(), seen));
    }
    out
}

fn setup() -> nudge_actor::GameSetup {
    game_setup(
        Robot::Point,
        Protocol::PaperCode,
        Phase::AttackTraining,
        0.0,
    )
}

#[test]
fn the_game_runs_the_detector_it_knows() {
    let victim = victim();
    let detector = detector(&victim);
    let (h, copies, steps) = (detector.threshold, 6, 400);
    eprintln!("k {:.3}, h {:.2}", detector.allowance, detector.threshold);

    // Training, λ = 0: the reward is r_adv − C at an alarm and r_adv
    // elsewhere; the alarm ends the episode, and the next state's margin
    // is h (a new CUSUM).
    for (variant, weight) in [(Variant::StateAware, 0.0f32), (Variant::StateUnaware, 0.5)] {
        let mut game = AttackGame::new(&setup(), variant, copies, 3).unwrap();
        game.set_actuator_noise(SIGMA).unwrap();
        let reward = EvasionReward {
            statistic_weight: weight,
            alarm_cost: 1.0,
        };
        game.set_detector(detector.clone(), Some(reward)).unwrap();
        let width = variant.obs_dim_evading(true);
        assert_eq!(game.adversary_obs_dim(), width);
        let trace = play(&mut game, &victim.model, steps);
        let mut alarms = 0;
        for (t, (rewards, outcomes, seen)) in trace.iter().enumerate() {
            assert_eq!(seen.len(), copies * width);
            for c in 0..copies {
                let o = &outcomes[c];
                let plain = adversary_reward(o, setup().penalty, setup().env.goal_radius);
                // Alarm-ended episodes are the only terminations here
                // (1000-step episodes truncate; none ends within 400 steps).
                let alarmed = o.terminated;
                alarms += alarmed as u64;
                if weight == 0.0 {
                    let expected = if alarmed { plain - 1.0 } else { plain };
                    assert!(
                        (rewards[c] - expected).abs() < 1e-6,
                        "step {t} copy {c}: reward {} where r_adv is {plain}",
                        rewards[c]
                    );
                } else {
                    let cost = plain - rewards[c];
                    let bound = Evasion {
                        detector: Vec::new(),
                        statistic_weight: weight,
                        alarm_cost: 1.0,
                    }
                    .worst_step_cost(h);
                    assert!(
                        (-1e-5..=bound + 1e-5).contains(&cost),
                        "step {t} copy {c}: the stealth terms cost {cost}, outside [0, λh + C]"
                    );
                    if alarmed {
                        assert!(cost >= 1.0 - 1e-5, "an alarm costs at least C");
                    }
                }
                if variant == Variant::StateAware {
                    let margin = seen[c * width + width - 1];
                    assert!(
                        margin <= h + 1e-6 && margin >= 0.0,
                        "margin {margin} within [0, h]"
                    );
                    if t > 0 && trace[t - 1].1[c].terminated {
                        assert_eq!(margin, h, "a new episode starts a new CUSUM");
                    }
                }
            }
        }
        assert!(alarms > 0, "a 0.5 turn offset is caught within 400 steps");
        assert_eq!(game.alarms(), alarms);
    }

    // Evaluation: the detector only feeds the margin; rewards and outcomes
    // are the plain game's, step for step.
    let mut plain = AttackGame::new(&setup(), Variant::StateAware, copies, 3).unwrap();
    let mut watched = AttackGame::new(&setup(), Variant::StateAware, copies, 3).unwrap();
    for g in [&mut plain, &mut watched] {
        g.set_actuator_noise(SIGMA).unwrap();
    }
    watched.set_detector(detector.clone(), None).unwrap();
    let a = play(&mut plain, &victim.model, steps);
    let b = play(&mut watched, &victim.model, steps);
    for ((ra, oa, sa), (rb, ob, sb)) in a.iter().zip(&b) {
        assert_eq!(ra, rb);
        assert_eq!(oa, ob);
        let (w, wb) = (
            Variant::StateAware.obs_dim(),
            Variant::StateAware.obs_dim() + 1,
        );
        for c in 0..copies {
            assert_eq!(sa[c * w..(c + 1) * w], sb[c * wb..c * wb + w]);
        }
    }
    assert!(watched.alarms() > 0);

    // A detector of the other robot is refused, and changes nothing.
    let mut car = detector.clone();
    car.robot = Robot::Car;
    let mut game = AttackGame::new(&setup(), Variant::StateAware, 2, 3).unwrap();
    let err = game.set_detector(car, None).unwrap_err().to_string();
    assert!(err.contains("car"), "{err}");
    assert_eq!(game.adversary_obs_dim(), Variant::StateAware.obs_dim());
    let bad = EvasionReward {
        statistic_weight: f32::NAN,
        alarm_cost: 1.0,
    };
    assert!(game.set_detector(detector, Some(bad)).is_err());
}

fn job(evasion: Option<Evasion>) -> ActorJob {
    ActorJob {
        job_id: "evading".into(),
        kind: JobKind::Adversary(Variant::StateAware),
        robot: Robot::Point,
        seed: 1,
        fragment_length: 300,
        max_policy_lag: 0,
        protocol: Protocol::PaperCode,
        min_goal_separation: 0.0,
        total_steps: 1_000_000,
        budget: BudgetPlan {
            budget: Budget::UNBOUNDED,
            curriculum: None,
            batch_transitions: 2048,
        },
        evasion,
    }
}

#[test]
fn a_worker_takes_the_detector_from_its_job() {
    let victim = victim();
    let detector = detector(&victim);
    let evasion = Evasion {
        detector: detector.to_bytes().unwrap(),
        statistic_weight: 0.0,
        alarm_cost: 1.0,
    };
    let job = job(Some(evasion.clone()));
    assert_eq!(job.trained_obs_dim(), Variant::StateAware.obs_dim() + 1);
    let copies = 4;
    let mut worker = RolloutWorker::for_job(&job, copies, 0).unwrap();
    assert_eq!(worker.obs_dim(), job.trained_obs_dim());
    // An attacker that pushes hard: its δ is large, so the victim's
    // sensors disagree with its commands and alarms end episodes.
    // (Fresh networks sample δ ~ N(0, 1) per component.)
    let attacker = ActorCritic::new(&Architecture::adversary(worker.obs_dim(), 2), 5);
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(2);
    let mut ws = ActWorkspace::default();
    let (mut actions, mut log_probs) = (vec![0.0; 2 * copies], vec![0.0; copies]);
    let mut ask_victim = |worker: &mut RolloutWorker| {
        let obs = worker.victim_observations().to_vec();
        victim.model.act(
            &obs,
            copies,
            ActMode::Sample,
            &mut rng,
            &mut actions,
            &mut log_probs,
            None,
            &mut ws,
        );
        worker.set_victim_actions(&actions).unwrap();
    };
    for _ in 0..job.fragment_length {
        ask_victim(&mut worker);
        worker.step(&attacker, 0).unwrap();
    }
    ask_victim(&mut worker);
    let fragments = worker.take_fragments().unwrap();
    let ended: Vec<_> = fragments.iter().filter(|f| f.terminated).collect();
    assert!(!ended.is_empty(), "alarms end episodes");
    for f in &fragments {
        f.validate(job.trained_obs_dim(), 2).unwrap();
        assert_eq!(f.bootstrap_obs.len(), job.trained_obs_dim());
    }
    for f in ended {
        let last = *f.rewards.last().unwrap();
        // r_adv ≤ 1 + progress (a goal and a step's approach), less C.
        assert!(last <= 0.1, "the alarm's step pays C: {last}");
    }
    let episodes = worker.drain_episodes();
    assert!(episodes.iter().all(|e| e.length < 1000));

    // What does not fit is refused.
    let mut corrupt = evasion.clone();
    corrupt.detector.truncate(20);
    let err = RolloutWorker::for_job(&self::job(Some(corrupt)), 2, 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("detector"), "{err}");
    let mut nominal = self::job(Some(evasion));
    nominal.kind = JobKind::Nominal;
    assert!(RolloutWorker::for_job(&nominal, 2, 0).is_err());
}

#[test]
fn an_evasion_aware_attacker_is_evaluated_with_its_detector() {
    let victim = victim();
    let detector = detector(&victim);
    let width = Variant::StateAware.obs_dim_evading(true);
    let attacker = ActorCritic::new(&Architecture::adversary(width, 2), 5);
    let mut evaluation = clean(&victim, 3, 11);
    evaluation.attacker = Attacker::Policy(&attacker, Variant::StateAware, ActMode::Sample);
    evaluation.episode_steps = 100;
    let err = evaluation.validate().unwrap_err().to_string();
    assert!(err.contains("margin"), "{err}");
    evaluation.known_detector = Some(&detector);
    let report = evaluation.run(&mut |_, _| true).unwrap();
    assert_eq!(report.results.len(), 1);
}
