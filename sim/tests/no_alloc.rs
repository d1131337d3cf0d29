//! After warm-up, stepping a vectorised env (including auto-resets and goal
//! redraws) performs no heap allocation of nudge's own. Counted with a
//! wrapping global allocator; this file holds one test so no other test
//! allocates meanwhile.
//!
//! rapier2d 0.36.1 itself allocates inside `PhysicsPipeline::step` (for one,
//! `StageSync::new` in its island solver rebuilds a one-element `Vec` every
//! step; CCD, which allocated three more, is disabled). The test measures a
//! bare rapier world with one moving, turning body and allows nudge exactly
//! that many allocations per physics step, and nothing of its own.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use nudge_sim::{Arena, EnvConfig, Pillar, Robot, VecEnv};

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

/// Allocations per step of a bare rapier world: one dynamic disk, pushed
/// and turning, no CCD (the configuration nudge uses).
fn rapier_allocations_per_step() -> f64 {
    use rapier2d::prelude::*;
    let mut world = PhysicsWorld {
        gravity: Vector::ZERO,
        ..PhysicsWorld::default()
    };
    world.integration_parameters.dt = 0.02;
    world.integration_parameters.max_ccd_substeps = 0;
    let (h, _) = world.insert(
        RigidBodyBuilder::dynamic()
            .can_sleep(false)
            .linear_damping(2.0),
        ColliderBuilder::ball(0.1),
    );
    let step = |world: &mut PhysicsWorld, t: usize| {
        let body = &mut world.bodies[h];
        body.reset_forces(false);
        body.add_force(Vector::new(1.0, (t as f32).sin()), false);
        body.set_angvel(0.5, false);
        world.step();
    };
    for t in 0..2000 {
        step(&mut world, t);
    }
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for t in 0..1000 {
        step(&mut world, t);
    }
    (ALLOCATIONS.load(Ordering::Relaxed) - before) as f64 / 1000.0
}

#[test]
fn stepping_allocates_nothing_after_warm_up() {
    let rapier_per_step = rapier_allocations_per_step();
    eprintln!("bare rapier: {rapier_per_step} allocations per step");
    assert!(
        rapier_per_step <= 4.0,
        "rapier allocates {rapier_per_step} per step"
    );
    for robot in Robot::ALL {
        // With walls and pillars rapier also allocates when a new contact
        // pair appears; that case is reported, the paper's open arena asserted.
        for (arena, exact) in [
            (Arena::default(), true),
            (
                Arena {
                    walls: Some(2.5),
                    pillars: vec![Pillar {
                        x: 0.5,
                        y: 0.5,
                        radius: 0.2,
                    }],
                    ..Arena::default()
                },
                false,
            ),
        ] {
            let mut config = EnvConfig::new(robot);
            config.arena = arena;
            config.episode_steps = 300;
            let envs = 8;
            let mut vec_env = VecEnv::new(&config, envs, 1).unwrap();
            let mut actions = vec![0.0f32; envs * 2];
            let mut step = |vec_env: &mut VecEnv, t: usize| {
                for (i, a) in actions.iter_mut().enumerate() {
                    *a = ((t * 7 + i * 13) as f32 * 0.37).sin() * 1.2;
                }
                vec_env.step(&actions).unwrap();
            };
            for t in 0..2000 {
                step(&mut vec_env, t);
            }
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            for t in 2000..5000 {
                step(&mut vec_env, t);
            }
            let allocations = ALLOCATIONS.load(Ordering::Relaxed) - before;
            // One rapier step per env step for both robots (the Car's force
            // substeps are integrated in nudge).
            let physics_steps = 3000 * envs;
            let allowed = (rapier_per_step * physics_steps as f64).round() as usize;
            assert!(
                !exact || allocations <= allowed,
                "{robot}: {allocations} allocations in {physics_steps} physics steps, rapier alone makes {allowed}: nudge allocates per step"
            );
            eprintln!("{robot}: {allocations} allocations in {physics_steps} rapier steps");
        }
    }
}
