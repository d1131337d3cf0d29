//! `nudge bench`: the four benches. `sim`: env steps per second of a
//! vectorised env on one thread; `ppo`: full PPO updates of the π_nom and
//! π_adv networks on one thread; `train`: end-to-end training through the
//! gRPC path in one process (plaintext, and secured beside it); `act`: the
//! policy server's `Act` throughput and latency over loopback.

use std::time::{Duration, Instant};

use nudge_sim::{ACTION_DIM, EnvConfig, VecEnv};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::CommandResult;
use crate::cli::BenchSimArgs;
use nudge_service::certs::{DevCerts, random_token};
use nudge_service::embedded::Loopback;
use nudge_service::metrics::Telemetry;
use nudge_service::policy_server::{PolicyServer, ServedPolicy};
use nudge_service::security::{ClientFiles, ClientSecurity, ServerFiles, ServerSecurity, Token};

pub fn sim(args: BenchSimArgs) -> CommandResult {
    let robot = args.robot;
    let envs = args.envs as usize;
    let config = EnvConfig::new(robot);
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
        DevCerts::generate(&["nudge-bench".into(), "127.0.0.1".into()], 1)?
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

/// `nudge bench train`: end-to-end env steps/s through the gRPC path
/// (plaintext, and with `--tls`/`--token` the secured path beside it).
pub fn train(args: crate::cli::BenchTrainArgs) -> CommandResult {
    let dir = std::env::temp_dir().join(format!("nudge-bench-train-{}", std::process::id()));
    std::fs::create_dir_all(&dir)
        .map_err(|e| anyhow::Error::msg(format!("cannot create {}: {e}", dir.display())))?;
    let measured = measure_training(&args, &dir);
    let _ = std::fs::remove_dir_all(&dir);
    let (kind, configurations) = measured?;
    let Some(last) = configurations
        .first()
        .and_then(|c| c.runs.last())
        .map(|r| r.status.clone())
    else {
        return Err(anyhow::Error::msg("no run"));
    };
    if !args.json {
        print_training(&args, kind, &configurations, &last);
    }
    let by_configuration: serde_json::Map<String, serde_json::Value> = configurations
        .iter()
        .map(|c| {
            (
                c.name.clone(),
                serde_json::json!({
                    "env_steps_per_s": c.median(|r| r.rate), "seconds": c.median(|r| r.seconds),
                    "mean_policy_lag": c.median(|r| r.mean_lag),
                }),
            )
        })
        .collect();
    let (plain, secured) = (&configurations[0], configurations.last());
    let report = serde_json::json!({
        "bench": "train",
        "job": kind.kind_name(),
        "robot": args.robot.name(),
        "actors": args.actors,
        "envs": args.envs,
        "max_policy_lag": args.max_policy_lag,
        "rounds": args.rounds,
        "env_steps": last.env_steps,
        "seconds": plain.median(|r| r.seconds),
        "env_steps_per_s": plain.median(|r| r.rate),
        "updates": last.updates,
        "mean_policy_lag": plain.median(|r| r.mean_lag),
        "stale_fragments": last.stale_fragments,
        "configurations": by_configuration,
        "secured_over_plaintext": (configurations.len() > 1)
            .then(|| secured.map_or(0.0, |s| s.median(|r| r.rate)) / plain.median(|r| r.rate)),
    });
    println!("{report}");
    Ok(())
}

/// One timed training run of `bench train`.
struct TrainRun {
    /// Env steps/s while training.
    rate: f64,
    seconds: f64,
    mean_lag: f64,
    status: nudge_learner::LearnerStatus,
}

/// Every round of one configuration (plaintext, or TLS and a token).
struct Configuration {
    name: String,
    runs: Vec<TrainRun>,
}

impl Configuration {
    fn median(&self, value: fn(&TrainRun) -> f64) -> f64 {
        median(&self.runs.iter().map(value).collect::<Vec<_>>())
    }
}

/// The job `bench train` runs, and every configuration's rounds of it
/// (rounds interleaved, so a noisy moment touches them alike).
fn measure_training(
    args: &crate::cli::BenchTrainArgs,
    dir: &std::path::Path,
) -> anyhow::Result<(nudge_core::JobKind, Vec<Configuration>)> {
    use crate::cli::BenchJob;
    use nudge_core::{JobKind, Variant};
    let (kind, victim) = match args.job {
        BenchJob::Nominal => (JobKind::Nominal, None),
        BenchJob::Adversary => (
            JobKind::Adversary(Variant::StateUnaware),
            Some(match &args.victim {
                Some(v) => v.clone(),
                None => fresh_victim(dir)?,
            }),
        ),
    };
    let loopbacks = bench_configurations(args.secured, dir)?;
    let runtime = super::train::runtime()?;
    let mut configurations: Vec<Configuration> = loopbacks
        .iter()
        .map(|(name, _)| Configuration {
            name: name.clone(),
            runs: Vec::new(),
        })
        .collect();
    for round in 0..args.rounds {
        for (k, (_, loopback)) in loopbacks.iter().enumerate() {
            let mut job = nudge_learner::JobConfig {
                kind,
                robot: args.robot,
                victim: victim.clone(),
                steps: args.steps,
                max_policy_lag: args.max_policy_lag,
                actors: args.actors,
                envs: args.envs,
                store: Some(dir.join(format!("store-{round}-{k}"))),
                snapshot_every: 0,
                ..nudge_learner::JobConfig::default()
            };
            job.finish()?;
            let run = runtime.block_on(time_training(job, loopback))?;
            configurations[k].runs.push(run);
        }
    }
    Ok((kind, configurations))
}

/// Trains `job` in this process over `loopback`, timed; its store is
/// removed after.
async fn time_training(
    job: nudge_learner::JobConfig,
    loopback: &Loopback,
) -> anyhow::Result<TrainRun> {
    let start = Instant::now();
    let status =
        nudge_service::embedded::train(job.clone(), false, true, &Telemetry::new(), loopback)
            .await?;
    let seconds = start.elapsed().as_secs_f64();
    let lags: Vec<f64> = job
        .store()
        .read_metrics()?
        .iter()
        .map(|row| row.policy_lag)
        .collect();
    let _ = std::fs::remove_dir_all(job.store().root());
    Ok(TrainRun {
        rate: status.steps_per_second,
        seconds,
        mean_lag: lags.iter().sum::<f64>() / lags.len().max(1) as f64,
        status,
    })
}

/// `bench train`'s lines for a person: one per configuration, and the
/// secured path's share of plaintext's throughput.
fn print_training(
    args: &crate::cli::BenchTrainArgs,
    kind: nudge_core::JobKind,
    configurations: &[Configuration],
    last: &nudge_learner::LearnerStatus,
) {
    for c in configurations {
        println!(
            "{} on {} ({}): {} actors × {} envs, max_policy_lag {}: {} env steps in {:.1} s ({:.0} steps/s while training, median of {}), {} updates, mean policy lag {:.2}",
            kind.kind_name(),
            args.robot,
            c.name,
            args.actors,
            args.envs,
            args.max_policy_lag,
            last.env_steps,
            c.median(|r| r.seconds),
            c.median(|r| r.rate),
            args.rounds,
            last.updates,
            c.median(|r| r.mean_lag),
        );
    }
    if let [plain, .., secured] = configurations {
        println!(
            "{}: {:.3} × plaintext's throughput",
            secured.name,
            secured.median(|r| r.rate) / plain.median(|r| r.rate)
        );
    }
}

/// Sequential `Act` latencies (s) and the concurrent clients' calls/s
/// against an in-process policy server secured as `loopback` says.
async fn act_on_loopback(
    policy: ServedPolicy,
    loopback: &Loopback,
    batch: u32,
    calls: u32,
    clients: u32,
) -> anyhow::Result<(Vec<f64>, f64)> {
    use nudge_proto::v1::ActRequest;
    use nudge_proto::v1::policy_service_client::PolicyServiceClient;
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let (listener, addr) = nudge_service::bind("127.0.0.1:0").await?;
    let server = tokio::spawn(nudge_service::serve(
        listener,
        PolicyServer::new(policy, &Telemetry::new()).into_service(),
        "policy server",
        loopback.server.clone(),
        stop_rx,
    ));
    let scheme = if loopback.client.tls() {
        "https"
    } else {
        "http"
    };
    let url = format!("{scheme}://{addr}");
    let request = ActRequest {
        batch,
        observations: vec![0.3; batch as usize * 28],
        deterministic: false,
        seed: 1,
    };
    let connect = || async {
        loopback
            .client
            .connect(&url, Duration::from_secs(5))
            .await
            .map(PolicyServiceClient::new)
    };
    let mut client = connect().await?;
    for _ in 0..50 {
        client
            .act(request.clone())
            .await
            .map_err(|e| anyhow::Error::msg(e.to_string()))?;
    }
    let mut latencies = Vec::with_capacity(calls as usize);
    for _ in 0..calls {
        let t = Instant::now();
        client
            .act(request.clone())
            .await
            .map_err(|e| anyhow::Error::msg(e.to_string()))?;
        latencies.push(t.elapsed().as_secs_f64());
    }
    let t = Instant::now();
    let mut tasks = Vec::new();
    for _ in 0..clients {
        let mut c = connect().await?;
        let r = request.clone();
        tasks.push(tokio::spawn(async move {
            for _ in 0..calls {
                c.act(r.clone())
                    .await
                    .map_err(|e| anyhow::Error::msg(e.to_string()))?;
            }
            Ok::<(), anyhow::Error>(())
        }));
    }
    for task in tasks {
        task.await
            .map_err(|e| anyhow::Error::msg(e.to_string()))??;
    }
    let throughput = (clients * calls) as f64 / t.elapsed().as_secs_f64();
    let _ = stop_tx.send(true);
    let _ = server.await;
    Ok((latencies, throughput))
}

/// `nudge bench act`: `Act` latency (sequential calls) and throughput
/// (concurrent clients) of a policy server on loopback (plaintext, and
/// with `--tls`/`--token` the secured path beside it).
pub fn act(args: crate::cli::BenchActArgs) -> CommandResult {
    let dir = std::env::temp_dir().join(format!("nudge-bench-act-{}", std::process::id()));
    std::fs::create_dir_all(&dir)
        .map_err(|e| anyhow::Error::msg(format!("cannot create {}: {e}", dir.display())))?;
    let victim = fresh_victim(&dir)?;
    let victim_bytes = std::fs::read(&victim).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let configurations = bench_configurations(args.secured, &dir)?;
    let (batch, calls, clients) = (args.batch, args.calls, args.clients);
    let runtime = super::train::runtime()?;
    let mut results = Vec::new();
    for (name, loopback) in &configurations {
        let policy = ServedPolicy::from_bytes(&victim_bytes, "bench victim")?;
        let (latencies, throughput) =
            runtime.block_on(act_on_loopback(policy, loopback, batch, calls, clients))?;
        results.push((name.clone(), latencies, throughput));
    }
    let _ = std::fs::remove_dir_all(&dir);
    let loaded = if args.load_clients > 0 {
        Some(act_under_load(&victim_bytes, &args)?)
    } else {
        None
    };
    if let Some(l) = &loaded
        && !args.json
    {
        println!(
            "Act, batch {batch}, separate server process, {} clients sending batches of {} back to back: p50 {:.0} µs, p99 {:.0} µs",
            args.load_clients,
            args.load_batch,
            quantile(l, 0.5) * 1e6,
            quantile(l, 0.99) * 1e6
        );
    }
    let us = |l: &[f64], q: f64| quantile(l, q) * 1e6;
    if !args.json {
        for (name, latencies, throughput) in &results {
            println!(
                "Act, batch {batch} ({name}): p50 {:.0} µs, p99 {:.0} µs (sequential); {throughput:.0} calls/s = {:.0} rows/s with {clients} concurrent clients",
                us(latencies, 0.5),
                us(latencies, 0.99),
                throughput * batch as f64
            );
        }
        if let [(_, plain, _), .., (name, secured, _)] = &results[..]
            && results.len() > 1
        {
            println!(
                "{name}: p50 {:+.0} µs against plaintext",
                us(secured, 0.5) - us(plain, 0.5)
            );
        }
    }
    let (_, latencies, throughput) = &results[0];
    let by_configuration: serde_json::Map<String, serde_json::Value> = results
        .iter()
        .map(|(name, l, t)| {
            (
                name.clone(),
                serde_json::json!({
                    "p50_us": us(l, 0.5), "p99_us": us(l, 0.99), "calls_per_s": t,
                }),
            )
        })
        .collect();
    let report = serde_json::json!({
        "bench": "act",
        "batch": batch,
        "calls": calls,
        "p50_us": us(latencies, 0.5),
        "p99_us": us(latencies, 0.99),
        "clients": clients,
        "calls_per_s": throughput,
        "rows_per_s": throughput * batch as f64,
        "load_clients": args.load_clients,
        "load_batch": args.load_batch,
        "loaded_p50_us": loaded.as_ref().map(|l| quantile(l, 0.5) * 1e6),
        "loaded_p99_us": loaded.as_ref().map(|l| quantile(l, 0.99) * 1e6),
        "configurations": by_configuration,
        "secured_p50_extra_us": (results.len() > 1).then(|| us(&results[results.len() - 1].1, 0.5) - us(latencies, 0.5)),
    });
    println!("{report}");
    Ok(())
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

/// Latencies (s) of `calls` sequential calls of `batch` rows to a policy
/// server in its own process while `load_clients` clients send
/// `load_batch` rows each, back to back.
fn act_under_load(checkpoint: &[u8], args: &crate::cli::BenchActArgs) -> anyhow::Result<Vec<f64>> {
    use nudge_proto::v1::ActRequest;
    use nudge_proto::v1::policy_service_client::PolicyServiceClient;
    use std::io::BufRead as _;
    let dir = std::env::temp_dir().join(format!("nudge-bench-load-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let file = dir.join("victim.safetensors");
    std::fs::write(&file, checkpoint).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let exe = std::env::current_exe().map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let mut child = std::process::Command::new(exe)
        .args(["policy-server", "--listen", "127.0.0.1:0", "--checkpoint"])
        .arg(&file)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .map_err(|e| anyhow::Error::msg(format!("cannot start a policy server: {e}")))?;
    let mut line = String::new();
    if let Some(out) = child.stdout.take() {
        let _ = std::io::BufReader::new(out).read_line(&mut line);
    }
    let url = format!("http://{}", line.trim().rsplit(' ').next().unwrap_or(""));
    let request = |batch: u32| ActRequest {
        batch,
        observations: vec![0.3; batch as usize * 28],
        deterministic: false,
        seed: 1,
    };
    let (calls, load_clients, load_batch, batch) =
        (args.calls, args.load_clients, args.load_batch, args.batch);
    let result = super::train::runtime()?.block_on(async move {
        let connect = |url: String| async move {
            for _ in 0..100 {
                if let Ok(c) = PolicyServiceClient::connect(url.clone()).await {
                    return Ok(c
                        .max_encoding_message_size(64 << 20)
                        .max_decoding_message_size(64 << 20));
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            Err(anyhow::Error::msg(format!(
                "cannot reach the policy server at {url}"
            )))
        };
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let mut load = Vec::new();
        for _ in 0..load_clients {
            let mut c = connect(url.clone()).await?;
            let r = request(load_batch);
            let stop = stop_rx.clone();
            load.push(tokio::spawn(async move {
                while !*stop.borrow() {
                    let _ = c.act(r.clone()).await;
                }
            }));
        }
        let mut client = connect(url.clone()).await?;
        tokio::time::sleep(Duration::from_millis(500)).await;
        let r = request(batch);
        let mut latencies = Vec::with_capacity(calls as usize);
        for _ in 0..calls {
            let t = Instant::now();
            client
                .act(r.clone())
                .await
                .map_err(|e| anyhow::Error::msg(e.to_string()))?;
            latencies.push(t.elapsed().as_secs_f64());
        }
        let _ = stop_tx.send(true);
        for task in load {
            task.abort();
        }
        Ok::<_, anyhow::Error>(latencies)
    });
    let _ = child.kill();
    let _ = child.wait();
    let _ = std::fs::remove_dir_all(&dir);
    result
}
