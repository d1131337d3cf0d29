//! `nudge train --config FILE`: the learner, the policy server (when the
//! job has a victim) and K actors in one process, talking gRPC over
//! loopback: the same code as the separate services. Ctrl-C stops
//! everything; the store then holds the newest version for `--resume`.

use std::time::{Duration, Instant};

use tokio::sync::watch;

use super::actor::{ActorOptions, run_actor};
use super::job::JobConfig;
use super::learner::LearnerServer;
use super::policy_server::{PolicyServer, ServedPolicy};
use super::{bind, serve};

/// Builds the learner core of a job.
pub fn open_learner(job: &JobConfig, resume: bool) -> Result<nudge_learner::LearnerCore, String> {
    let setup = nudge_learner::LearnerSetup {
        job_id: job.job_id.clone(),
        role: job.kind.clone(),
        robot: job.robot.clone(),
        seed: job.seed,
        total_steps: job.steps,
        max_policy_lag: job.max_policy_lag,
        snapshot_every: job.snapshot_every,
        store: job.store(),
        ppo: job.ppo.clone(),
        architecture: job.architecture()?,
        initial: None,
        extra: [
            ("job.kind".to_string(), job.kind.clone()),
            ("job.variant".to_string(), job.variant.clone()),
            (
                "job.min_goal_separation".to_string(),
                job.min_goal_separation.to_string(),
            ),
        ]
        .into(),
    };
    std::fs::create_dir_all(job.store())
        .map_err(|e| format!("cannot create {}: {e}", job.store().display()))?;
    std::fs::write(
        job.store().join("job.toml"),
        toml::to_string(job).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("cannot write job.toml: {e}"))?;
    nudge_learner::LearnerCore::open(setup, resume)
}

/// Runs a whole job in this process; returns when it is finished or stopped.
pub async fn train(
    job: JobConfig,
    resume: bool,
    quiet: bool,
) -> Result<nudge_learner::LearnerStatus, String> {
    let (stop_tx, stop_rx) = watch::channel(false);
    // The victim first: a bad one should not leave a store behind.
    let victim = match &job.victim {
        Some(path) => {
            let policy = ServedPolicy::load(path)?;
            if policy.model.obs_dim() != nudge_sim::OBS_DIM {
                return Err(format!(
                    "the victim {} does not read the goal task's observations",
                    path.display()
                ));
            }
            Some(policy)
        }
        None => None,
    };
    let core = open_learner(&job, resume)?;
    let learner = LearnerServer::start(job.clone(), core)?;
    let (listener, learner_addr) = bind("127.0.0.1:0").await?;
    let learner_task = tokio::spawn(serve(
        listener,
        learner.clone().into_service(),
        "learner",
        stop_rx.clone(),
    ));

    let mut policy_url = None;
    let mut policy_task = None;
    if let Some(policy) = victim {
        let (listener, addr) = bind("127.0.0.1:0").await?;
        policy_url = Some(format!("http://{addr}"));
        policy_task = Some(tokio::spawn(serve(
            listener,
            PolicyServer::new(policy).into_service(),
            "policy server",
            stop_rx.clone(),
        )));
    }

    let mut actors = Vec::new();
    for k in 0..job.actors {
        let options = ActorOptions {
            learner: format!("http://{learner_addr}"),
            policy_server: policy_url.clone(),
            envs: job.envs,
            seed: k as u64,
            actor_id: format!("embedded-{k}"),
        };
        actors.push(tokio::spawn(run_actor(options, stop_rx.clone())));
    }

    let start = Instant::now();
    let interrupted = loop {
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(500)) => {}
            _ = tokio::signal::ctrl_c() => break true,
        }
        let s = learner.status();
        if !quiet {
            let done = s.env_steps as f64 / job.steps as f64;
            let goals = if job.kind == "adversary" {
                format!(
                    "goals adv {:>5.2} nom {:>5.2}",
                    s.mean_adversarial_goals, s.mean_nominal_goals
                )
            } else {
                format!("goals {:>5.2}", s.mean_nominal_goals)
            };
            eprint!(
                "\r[{}] {:.2}M/{:.2}M steps ({:>3.0}%) {:>6.0} steps/s  v{}  lag {:.2}  return {:>7.2}  {goals} ",
                job.job_id,
                s.env_steps as f64 / 1e6,
                job.steps as f64 / 1e6,
                done * 100.0,
                s.steps_per_second,
                s.version,
                s.policy_lag,
                s.mean_episode_return,
            );
        }
        if s.finished || actors.iter().all(|a| a.is_finished()) {
            break false;
        }
    };
    let _ = stop_tx.send(true);
    for a in actors {
        match tokio::time::timeout(Duration::from_secs(5), a).await {
            Ok(Ok(Err(e))) if !interrupted => return Err(format!("actor failed: {e}")),
            _ => {}
        }
    }
    let _ = tokio::time::timeout(Duration::from_secs(5), learner_task).await;
    if let Some(t) = policy_task {
        let _ = tokio::time::timeout(Duration::from_secs(5), t).await;
    }
    let s = learner.status();
    if !quiet {
        eprintln!();
        println!(
            "{} {}: {} env steps, version {}, {:.1} s; checkpoint {}",
            job.job_id,
            if interrupted { "stopped" } else { "finished" },
            s.env_steps,
            s.version,
            start.elapsed().as_secs_f64(),
            job.store().join("checkpoint.safetensors").display()
        );
    }
    Ok(s)
}
