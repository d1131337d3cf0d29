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

/// `nudge bench ppo`: full PPO updates (2048 samples, 10 epochs, minibatch
/// 1024) of the π_nom and π_adv network pairs on one thread.
pub fn ppo(args: crate::cli::BenchPpoArgs) -> CommandResult {
    use nudge_learner::{Fragment, Ppo, PpoConfig};
    use nudge_policy::{ActorCritic, Architecture};

    let config = PpoConfig::default();
    // π_adv in the state-action variant reads [a_t, s_t, lidar]: 2 + 28 + 16.
    let pairs = [
        ("nominal", Architecture::nominal(28, 2)),
        ("adversary", Architecture::adversary(2 + 28 + 16, 2)),
    ];
    let mut results = serde_json::Map::new();
    for (name, arch) in pairs {
        let mut model = ActorCritic::new(&arch, 0);
        let mut ppo = Ppo::new(config.clone(), &model, 0)?;
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        // Eight fragments of 256 transitions, as eight env copies give.
        let fragments: Vec<Fragment> = (0..8)
            .map(|_| {
                let len = config.update_interval / 8;
                Fragment {
                    obs: (0..len * arch.obs_dim)
                        .map(|_| rng.random_range(-1.0..1.0))
                        .collect(),
                    actions: (0..len * 2).map(|_| rng.random_range(-1.5..1.5)).collect(),
                    log_probs: (0..len).map(|_| rng.random_range(-3.0..-1.0)).collect(),
                    rewards: (0..len).map(|_| rng.random_range(-0.05..0.05)).collect(),
                    terminated: false,
                    truncated: false,
                    bootstrap_obs: (0..arch.obs_dim)
                        .map(|_| rng.random_range(-1.0..1.0))
                        .collect(),
                    behaviour_version: 0,
                }
            })
            .collect();
        ppo.update(&mut model, &fragments)?; // warm-up: sizes the buffers
        let mut times = Vec::new();
        for _ in 0..args.repeats {
            let t = Instant::now();
            ppo.update(&mut model, &fragments)?;
            times.push(t.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        let samples_per_s = config.update_interval as f64 / median;
        if !args.json {
            println!(
                "{name}: policy {:?}, value {:?}: one update ({} samples × {} epochs, minibatch {}) in {:.1} ms (median of {}): {samples_per_s:.0} samples/s",
                arch.policy_hidden,
                arch.value_hidden,
                config.update_interval,
                config.epochs,
                config.minibatch_size,
                median * 1e3,
                args.repeats
            );
        }
        results.insert(
            name.to_string(),
            serde_json::json!({
                "obs_dim": arch.obs_dim,
                "policy_hidden": arch.policy_hidden,
                "value_hidden": arch.value_hidden,
                "seconds_per_update": median,
                "samples_per_s": samples_per_s,
            }),
        );
    }
    let report = serde_json::json!({
        "bench": "ppo",
        "samples": config.update_interval,
        "epochs": config.epochs,
        "minibatch": config.minibatch_size,
        "threads": 1,
        "nominal": results["nominal"],
        "adversary": results["adversary"],
    });
    println!("{report}");
    Ok(())
}
