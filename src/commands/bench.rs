//! `nudge bench sim`: env steps per second of a vectorised env on one thread.

use std::time::Instant;

use nudge_sim::{ACTION_DIM, EnvConfig, Robot, VecEnv};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::CommandResult;
use crate::cli::BenchSimArgs;

pub fn sim(args: BenchSimArgs) -> CommandResult {
    let robot = Robot::from(args.robot);
    let envs = args.envs as usize;
    let config = EnvConfig::new(robot);
    let mut vec_env = VecEnv::new(&config, envs, args.seed).map_err(|e| e.to_string())?;
    let mut rng = Pcg64Mcg::seed_from_u64(args.seed ^ 0xA5A5);
    let mut actions = vec![0.0f32; envs * ACTION_DIM];
    let mut checksum = 0.0f64;

    let start = Instant::now();
    for _ in 0..args.steps {
        for a in actions.iter_mut() {
            *a = rng.random_range(-1.0..1.0);
        }
        vec_env.step(&actions).map_err(|e| e.to_string())?;
        // Read the results so the work cannot be optimised away.
        checksum += vec_env.outcomes()[0].reward as f64;
    }
    let seconds = start.elapsed().as_secs_f64();
    let total = args.steps as u64 * envs as u64;
    let steps_per_s = total as f64 / seconds;
    if !args.json {
        println!(
            "{robot}: {total} env steps ({envs} copies × {} steps) in {seconds:.3} s: {steps_per_s:.0} env steps/s on one thread",
            args.steps
        );
    }
    let report = serde_json::json!({
        "bench": "sim",
        "robot": robot.name(),
        "envs": envs,
        "steps": total,
        "steps_per_env": args.steps,
        "seconds": seconds,
        "steps_per_s": steps_per_s,
        "us_per_step": seconds * 1e6 / total as f64,
        "checksum": checksum,
    });
    println!("{report}");
    Ok(())
}
