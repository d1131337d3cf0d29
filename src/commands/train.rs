//! `nudge train`: every training run goes through the service path: a job
//! file, or the `nominal` / `adversary` shortcuts that build one, run by
//! [`nudge_service::embedded::train`].

use crate::output::outln;

use nudge_core::JobKind;
use nudge_learner::{EvasionConfig, JobConfig};
use nudge_policy::Checkpoint;

use super::CommandResult;
use crate::cli::{TrainAdversaryArgs, TrainArgs, TrainCommand, TrainNominalArgs};

/// A tokio runtime for the roles: one worker thread per core.
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| anyhow::Error::msg(format!("cannot start the async runtime: {e}")))
}

pub fn train(args: TrainArgs) -> CommandResult {
    let (job, resume, quiet) = match args.command {
        Some(TrainCommand::Nominal(a)) => {
            let quiet = a.quiet;
            (nominal_job(a)?, false, quiet)
        }
        Some(TrainCommand::Adversary(a)) => {
            let quiet = a.quiet;
            (adversary_job(a)?, false, quiet)
        }
        None => {
            let path = args.config.ok_or_else(|| {
                anyhow::Error::msg(
                    "give --config FILE.toml, or `nudge train nominal|adversary ...`",
                )
            })?;
            (JobConfig::load(&path)?, args.resume, args.quiet)
        }
    };
    let metrics_listen = args.metrics.metrics_listen.clone();
    let status = runtime()?.block_on(async {
        let telemetry = nudge_service::metrics::Telemetry::new();
        // Runs until the process ends (the job's roles stop on their own).
        let (_keep, metrics_stop) = tokio::sync::watch::channel(false);
        if let Some(address) = &metrics_listen {
            telemetry.spawn(address, metrics_stop).await?;
        }
        nudge_service::embedded::train(job.clone(), resume, quiet, &telemetry, &Default::default())
            .await
    })?;
    if quiet {
        outln!(
            "{}: {} env steps, version {}; checkpoint {}",
            job.job_id,
            status.env_steps,
            status.version,
            job.store().latest().display()
        );
    }
    Ok(())
}

fn nominal_job(a: TrainNominalArgs) -> anyhow::Result<JobConfig> {
    let mut job = match &a.config {
        Some(path) => JobConfig::load(path)?,
        None => JobConfig::default(),
    };
    job.kind = JobKind::Nominal;
    if let Some(r) = a.robot {
        job.robot = r;
    }
    if let Some(s) = a.steps {
        job.steps = s;
    }
    if let Some(s) = a.seed {
        job.seed = s;
    }
    if let Some(e) = a.envs {
        job.envs = e;
    }
    if let Some(p) = a.protocol {
        job.protocol = p;
    }
    job.store = Some(a.out);
    job.job_id = String::new();
    job.finish()?;
    Ok(job)
}

fn adversary_job(a: TrainAdversaryArgs) -> anyhow::Result<JobConfig> {
    let victim = Checkpoint::load(&a.victim).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let robot = super::checkpoint_robot(&victim, a.robot)?;
    let mut job = JobConfig {
        kind: JobKind::Adversary(a.variant),
        robot,
        victim: Some(a.victim.clone()),
        seed: a.seed,
        steps: a.steps,
        protocol: a.protocol,
        min_goal_separation: a
            .min_goal_separation
            .unwrap_or_else(|| a.protocol.default_training_separation()),
        store: Some(a.out),
        actors: a.actors,
        envs: a.envs,
        evasion: a.evade.map(|detector| EvasionConfig {
            detector,
            statistic_weight: a.statistic_weight,
            alarm_cost: a.alarm_cost,
            initial_log_std: a.initial_log_std,
            detector_bytes: Vec::new(),
        }),
        ..JobConfig::default()
    };
    job.finish()?;
    Ok(job)
}
