//! `nudge train`: every training run goes through the service path: a job
//! file, or the `nominal` / `adversary` shortcuts that build one, run by
//! [`crate::service::embedded::train`].

use nudge_policy::Checkpoint;
use nudge_sim::Robot;

use super::CommandResult;
use crate::cli::{TrainAdversaryArgs, TrainArgs, TrainCommand, TrainNominalArgs, VariantArg};
use crate::service::job::JobConfig;

/// A tokio runtime for the roles: two worker threads (this machine's cores).
pub fn runtime() -> Result<tokio::runtime::Runtime, String> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the async runtime: {e}"))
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
            let path = args
                .config
                .ok_or("give --config FILE.toml, or `nudge train nominal|adversary ...`")?;
            (JobConfig::load(&path)?, args.resume, args.quiet)
        }
    };
    let status =
        runtime()?.block_on(crate::service::embedded::train(job.clone(), resume, quiet))?;
    if quiet {
        println!(
            "{}: {} env steps, version {}; checkpoint {}",
            job.job_id,
            status.env_steps,
            status.version,
            job.store().join("checkpoint.safetensors").display()
        );
    }
    Ok(())
}

fn nominal_job(a: TrainNominalArgs) -> Result<JobConfig, String> {
    let mut job = match &a.config {
        Some(path) => JobConfig::load(path)?,
        None => JobConfig::default(),
    };
    job.kind = "nominal".into();
    if let Some(r) = a.robot {
        job.robot = Robot::from(r).name().into();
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
    job.store = Some(a.out);
    job.job_id = String::new();
    job.finish()?;
    if !job
        .ppo
        .update_interval
        .is_multiple_of(job.actors * job.envs)
    {
        return Err(format!(
            "actors × envs ({}) must divide ppo.update_interval ({})",
            job.actors * job.envs,
            job.ppo.update_interval
        ));
    }
    Ok(job)
}

fn adversary_job(a: TrainAdversaryArgs) -> Result<JobConfig, String> {
    let victim = Checkpoint::load(&a.victim).map_err(|e| e.to_string())?;
    let robot = super::checkpoint_robot(&victim, a.robot)?;
    let mut job = JobConfig {
        kind: "adversary".into(),
        robot: robot.name().into(),
        variant: match a.variant {
            VariantArg::Action => "action".into(),
            VariantArg::StateAction => "state-action".into(),
        },
        victim: Some(a.victim.clone()),
        seed: a.seed,
        steps: a.steps,
        min_goal_separation: a.min_goal_separation,
        store: Some(a.out),
        actors: a.actors,
        envs: a.envs,
        ..JobConfig::default()
    };
    job.finish()?;
    Ok(job)
}
