//! `nudge bench train`: end-to-end training through the gRPC path in one
//! process, plaintext and (with `--tls`/`--token`) secured, rounds
//! interleaved; medians per configuration.

use crate::output::outln;

use std::time::Instant;

use nudge_service::embedded::Loopback;
use nudge_service::metrics::Telemetry;

use super::{bench_configurations, fresh_victim, median};
use crate::commands::CommandResult;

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
        "learner_threads": args.learner_threads,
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
    outln!("{report}");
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
    let runtime = crate::commands::train::runtime()?;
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
                learner_threads: args.learner_threads,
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
        outln!(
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
        outln!(
            "{}: {:.3} × plaintext's throughput",
            secured.name,
            secured.median(|r| r.rate) / plain.median(|r| r.rate)
        );
    }
}
