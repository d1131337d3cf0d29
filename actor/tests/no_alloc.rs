//! The attack game runs the victim's detector per step without allocating:
//! after warm-up, a training game that knows a detector (CUSUMs, margins,
//! stealth terms) makes exactly the heap allocations of the same game
//! without one. The detector's threshold is set out of reach, so that no
//! alarm ends an episode and both games play the same steps (the physics'
//! own allocations, which depend on contacts, are then the same too).
//! Counted with a wrapping global allocator; this file holds one test so no
//! other test allocates meanwhile.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use nudge_actor::protocol::{Phase, game_setup};
use nudge_actor::{AttackGame, EvasionReward};
use nudge_core::{Protocol, Robot, Variant};
use nudge_detect::Detector;
use nudge_detect::file::ScoreModel;
use nudge_detect::{ResidualModel, Transitions};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const COPIES: usize = 8;

/// An action-consistency detector fitted on synthetic transitions (its
/// scores are real; only its threshold is out of reach).
fn detector() -> Detector {
    let mut transitions = Transitions::default();
    let mut x = 0.1f32;
    for t in 0..400 {
        x = (x * 3.7 + 0.13).fract();
        let before: Vec<f32> = (0..nudge_sim::SENSOR_DIM)
            .map(|i| ((t * 7 + i) as f32 * 0.37 + x).sin())
            .collect();
        let action = [x * 2.0 - 1.0, (x * 5.0).fract() * 2.0 - 1.0];
        let after: Vec<f32> = before
            .iter()
            .enumerate()
            .map(|(i, b)| b + 0.1 * action[i % 2] + 0.01 * ((t + i) as f32).cos())
            .collect();
        transitions.push(&before, action, &after);
    }
    Detector {
        model: ScoreModel::ActionConsistency(ResidualModel::fit(&transitions, 1e-3).unwrap()),
        allowance: 1.0,
        threshold: 1e30,
        target_rate: 1e-4,
        robot: Robot::Point,
        actuator_noise: 0.05,
        fit_steps: 400,
        victim: "synthetic".into(),
    }
}

/// Allocations over `steps` steps of `game` after `warm_up`, the victim
/// commanding a slow circle and δ a constant push.
fn allocations(game: &mut AttackGame, warm_up: usize, steps: usize) -> usize {
    let victim: Vec<f32> = (0..COPIES).flat_map(|_| [0.6, 0.3]).collect();
    let delta: Vec<f32> = (0..COPIES).flat_map(|_| [0.2, -0.4]).collect();
    let step = |game: &mut AttackGame| {
        game.adversary_observations(&victim);
        game.step(&victim, &delta).unwrap();
    };
    for _ in 0..warm_up {
        step(game);
    }
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..steps {
        step(game);
    }
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

#[test]
fn the_detector_adds_no_allocation_to_a_step() {
    let setup = game_setup(
        Robot::Point,
        Protocol::PaperCode,
        Phase::AttackTraining,
        0.0,
    );
    for variant in [Variant::StateAware, Variant::StateUnaware] {
        let mut plain = AttackGame::new(&setup, variant, COPIES, 5).unwrap();
        let mut watched = AttackGame::new(&setup, variant, COPIES, 5).unwrap();
        for game in [&mut plain, &mut watched] {
            game.set_actuator_noise(0.05).unwrap();
        }
        let reward = EvasionReward {
            statistic_weight: 1.0,
            alarm_cost: 1.0,
        };
        watched.set_detector(detector(), Some(reward)).unwrap();
        // 2000 steps: every copy's first 1000-step episode ends and a new
        // one starts, so resets are inside the count too.
        let plain_count = allocations(&mut plain, 1500, 2000);
        let watched_count = allocations(&mut watched, 1500, 2000);
        eprintln!(
            "{variant:?}: {plain_count} allocations plain, {watched_count} with the detector"
        );
        assert_eq!(
            watched.alarms(),
            0,
            "no alarm: both games play the same steps"
        );
        assert_eq!(
            watched_count, plain_count,
            "the detector allocates in the step"
        );
    }
}
