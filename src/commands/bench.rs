//! `nudge bench`: the four benches. `sim`: env steps per second of a
//! vectorised env on one thread; `ppo`: full PPO updates of the π_nom and
//! π_adv networks on one thread or two; `train`: end-to-end training through the
//! gRPC path in one process (plaintext, and secured beside it); `act`: the
//! policy server's `Act` throughput and latency over loopback.

use crate::output::outln;

use std::time::Instant;

use nudge_sim::{ACTION_DIM, EnvConfig, VecEnv};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::CommandResult;

mod act;
mod train;

use crate::cli::BenchSimArgs;
pub use act::act;
use nudge_service::certs::{DevCerts, random_token};
use nudge_service::embedded::Loopback;
use nudge_service::security::{ClientFiles, ClientSecurity, ServerFiles, ServerSecurity, Token};
pub use train::train;

pub fn sim(args: BenchSimArgs) -> CommandResult {
    let robot = args.robot;
    let envs = args.envs as usize;
    let config = EnvConfig {
        sensors: args.sensors.into(),
        ..EnvConfig::new(robot)
    };
    let mut vec_env =
        VecEnv::new(&config, envs, args.seed).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let mut rng = Pcg64Mcg::seed_from_u64(args.seed ^ 0xA5A5);
    let mut actions = vec![0.0f32; envs * ACTION_DIM];
    let mut checksum = 0.0f64;

    let start = Instant::now();
    for _ in 0..args.steps {
        for a in actions.iter_mut() {
            *a = rng.random_range(-1.0..1.0);
        }
        vec_env
            .step(&actions)
            .map_err(|e| anyhow::Error::msg(e.to_string()))?;
        // Read the results so the work cannot be optimised away.
        checksum += vec_env.outcomes()[0].reward as f64;
    }
    let seconds = start.elapsed().as_secs_f64();
    let total = args.steps as u64 * envs as u64;
    let steps_per_s = total as f64 / seconds;
    if !args.json {
        outln!(
            "{robot}: {total} env steps ({envs} copies × {} steps) in {seconds:.3} s: {steps_per_s:.0} env steps/s on one thread",
            args.steps
        );
    }
    let report = serde_json::json!({
        "bench": "sim",
        "robot": robot.name(),
        "envs": envs,
        "sensors": format!("{:?}", args.sensors).to_lowercase(),
        "steps": total,
        "steps_per_env": args.steps,
        "seconds": seconds,
        "steps_per_s": steps_per_s,
        "us_per_step": seconds * 1e6 / total as f64,
        "checksum": checksum,
    });
    outln!("{report}");
    Ok(())
}

/// `nudge bench ppo`: full PPO updates (2048 samples, 10 epochs, minibatch
/// 1024) of the π_nom and π_adv network pairs, on one thread or two.
pub fn ppo(args: crate::cli::BenchPpoArgs) -> CommandResult {
    use nudge_core::Fragment;
    use nudge_learner::{Ppo, PpoConfig};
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
        ppo.set_threads(args.threads)?;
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
            outln!(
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
        "threads": args.threads,
        "nominal": results["nominal"],
        "adversary": results["adversary"],
    });
    outln!("{report}");
    Ok(())
}

/// A fresh π_nom checkpoint in `dir` (a victim for speed measurements).
fn fresh_victim(dir: &std::path::Path) -> anyhow::Result<std::path::PathBuf> {
    use nudge_policy::{ActorCritic, Architecture, Checkpoint, CheckpointMeta};
    let path = dir.join("victim.safetensors");
    Checkpoint {
        meta: CheckpointMeta {
            role: nudge_core::Role::Nominal,
            robot: Some(nudge_core::Robot::Point),
            ..CheckpointMeta::default()
        },
        model: ActorCritic::new(&Architecture::nominal(28, 2), 0),
        optimizer: None,
    }
    .save(&path)
    .map_err(|e| anyhow::Error::msg(e.to_string()))?;
    Ok(path)
}

/// Loopback security for a bench: plaintext, and, when asked, TLS with
/// fresh development certificates (written under `dir`) and/or a random
/// token: `(name, server side, client side)` for each configuration.
fn bench_configurations(
    secured: crate::cli::BenchSecurityArgs,
    dir: &std::path::Path,
) -> anyhow::Result<Vec<(String, Loopback)>> {
    let mut configurations = vec![("plaintext".to_string(), Loopback::default())];
    if !secured.tls && !secured.token {
        return Ok(configurations);
    }
    let (mut server, mut client) = (ServerSecurity::open(), ClientSecurity::open());
    let mut name = Vec::new();
    if secured.tls {
        let certs_dir = dir.join("certs");
        DevCerts::generate(&["nudge-bench".into(), "127.0.0.1".into()], &[], 1)?
            .write(&certs_dir, true)?;
        server = ServerSecurity::from_files(&ServerFiles {
            tls_cert: Some(certs_dir.join("nudge-bench.pem")),
            tls_key: Some(certs_dir.join("nudge-bench.key")),
            ..ServerFiles::default()
        })?;
        client = ClientSecurity::from_files(&ClientFiles {
            tls_ca: Some(certs_dir.join("ca.pem")),
            ..ClientFiles::default()
        })?;
        name.push("tls");
    }
    if secured.token {
        let token = Token::new(&random_token()?)?;
        server = server.with_token(token.clone());
        client = client.with_token(token);
        name.push("token");
    }
    configurations.push((name.join("+"), Loopback { server, client }));
    Ok(configurations)
}

/// The median of `values`.
fn median(values: &[f64]) -> f64 {
    quantile(values, 0.5)
}

/// The `q` quantile of `values` (nearest rank).
fn quantile(values: &[f64], q: f64) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted
        .get(((sorted.len().max(1) as f64 - 1.0) * q).round() as usize)
        .copied()
        .unwrap_or(f64::NAN)
}
