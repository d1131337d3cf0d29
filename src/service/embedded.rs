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

/// Builds the learner cores of a job: the trained policy's, and for
/// tandem defence jobs π_adv's (its store is `STORE/adversary`).
pub fn open_learner(
    job: &JobConfig,
    resume: bool,
) -> Result<
    (
        nudge_learner::LearnerCore,
        Option<nudge_learner::LearnerCore>,
    ),
    String,
> {
    use nudge_actor::{Defence, JobKind, Variant};
    let kind = job.kind()?;
    let initial = match kind {
        JobKind::Robust(Defence::Finetune) => {
            let path = job.victim.as_ref().ok_or("a finetune job needs `victim`")?;
            let c = nudge_policy::Checkpoint::load(path).map_err(|e| e.to_string())?;
            if c.model.architecture() != job.architecture()? {
                return Err(format!(
                    "{} is not a π_nom of the job's sizes",
                    path.display()
                ));
            }
            let mut model = c.model;
            if let Some(log_std) = job.finetune_log_std {
                model.log_std.fill(log_std);
            }
            Some(model)
        }
        _ => None,
    };
    let extra: std::collections::BTreeMap<String, String> = [
        ("job.kind".to_string(), job.kind.clone()),
        ("job.variant".to_string(), job.variant.clone()),
        (
            "job.min_goal_separation".to_string(),
            job.min_goal_separation.to_string(),
        ),
        ("job.budget".to_string(), job.budget.clone()),
    ]
    .into();
    let setup = nudge_learner::LearnerSetup {
        job_id: job.job_id.clone(),
        // A robust job trains a π_nom: its checkpoints are victims.
        role: match kind {
            JobKind::Adversary(_) => "adversary".into(),
            _ => "nominal".into(),
        },
        robot: job.robot.clone(),
        seed: job.seed,
        total_steps: job.steps,
        max_policy_lag: job.max_policy_lag,
        snapshot_every: job.snapshot_every,
        store: job.store(),
        ppo: job.ppo.clone(),
        architecture: job.architecture()?,
        initial,
        extra: extra.clone(),
    };
    std::fs::create_dir_all(job.store())
        .map_err(|e| format!("cannot create {}: {e}", job.store().display()))?;
    std::fs::write(
        job.store().join("job.toml"),
        toml::to_string(job).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("cannot write job.toml: {e}"))?;
    let core = nudge_learner::LearnerCore::open(setup, resume)?;
    let adversary = match kind {
        JobKind::Robust(d) if d.trains_adversary() => {
            let setup = nudge_learner::LearnerSetup {
                job_id: job.job_id.clone(),
                role: "adversary".into(),
                robot: job.robot.clone(),
                seed: job.seed.wrapping_add(1),
                total_steps: job.steps,
                // The policy server picks up π_adv's versions on its own
                // time, so its fragments may trail by a version or two.
                max_policy_lag: job.max_policy_lag.max(ADVERSARY_LAG),
                snapshot_every: job.snapshot_every,
                store: job.store().join("adversary"),
                ppo: job.ppo.clone(),
                architecture: nudge_policy::Architecture::adversary(
                    Variant::Action.obs_dim(),
                    nudge_sim::ACTION_DIM,
                ),
                initial: None,
                extra,
            };
            Some(nudge_learner::LearnerCore::open(setup, resume)?)
        }
        _ => None,
    };
    Ok((core, adversary))
}

/// How many versions π_adv's fragments may trail in tandem jobs.
const ADVERSARY_LAG: u64 = 3;

/// Runs a whole job in this process; returns when it is finished or stopped.
pub async fn train(
    job: JobConfig,
    resume: bool,
    quiet: bool,
) -> Result<nudge_learner::LearnerStatus, String> {
    let (stop_tx, stop_rx) = watch::channel(false);
    use nudge_actor::{Defence, JobKind};
    // The frozen policy first: a bad one should not leave a store behind.
    let frozen = match job.kind()? {
        JobKind::Nominal | JobKind::Robust(Defence::Tandem) => None,
        JobKind::Adversary(_) => Some((job.victim.clone(), nudge_sim::OBS_DIM, "victim")),
        JobKind::Robust(_) => Some((
            job.attacker.clone(),
            nudge_actor::Variant::Action.obs_dim(),
            "attacker (a StateUnaware π_adv)",
        )),
    };
    let frozen = match frozen {
        Some((Some(path), obs_dim, what)) => {
            let policy = ServedPolicy::load(&path)?;
            if policy.model.obs_dim() != obs_dim {
                return Err(format!(
                    "the {what} {} reads {} values, this job needs {obs_dim}",
                    path.display(),
                    policy.model.obs_dim()
                ));
            }
            Some(policy)
        }
        Some((None, _, what)) => return Err(format!("this job needs its {what}")),
        None => None,
    };
    let (core, adversary_core) = open_learner(&job, resume)?;
    let learner = LearnerServer::start(job.clone(), core, adversary_core)?;
    let (listener, learner_addr) = bind("127.0.0.1:0").await?;
    let learner_task = tokio::spawn(serve(
        listener,
        learner.clone().into_service(),
        "learner",
        stop_rx.clone(),
    ));

    // Tandem: the policy server starts from π_adv's first version and
    // follows the learner's adversary stream, as a separate one would.
    let following = match learner.adversary_checkpoint() {
        Some(published) => Some(ServedPolicy::from_bytes(&published.bytes, "adversary")?),
        None => None,
    };
    let mut policy_url = None;
    let mut policy_task = None;
    if let Some(policy) = frozen.or(following) {
        let (listener, addr) = bind("127.0.0.1:0").await?;
        policy_url = Some(format!("http://{addr}"));
        let server = PolicyServer::new(policy);
        if learner.adversary_checkpoint().is_some() {
            server.follow_learner(
                format!("http://{learner_addr}"),
                super::convert::ADVERSARY_SLOT.to_string(),
                stop_rx.clone(),
            );
        }
        policy_task = Some(tokio::spawn(serve(
            listener,
            server.into_service(),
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
            let goals = if job.kind != "nominal" {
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

#[cfg(test)]
mod tests {
    use super::*;
    use nudge_policy::{ActorCritic, Architecture, Checkpoint, CheckpointMeta};

    /// A finetune job starts from the victim's weights; with
    /// `finetune_log_std` it starts from them with the log std reset.
    #[test]
    fn finetune_starts_from_the_victim_and_can_reset_its_exploration() {
        let dir = std::env::temp_dir().join(format!("nudge-embedded-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let victim = dir.join("victim.safetensors");
        let mut model = ActorCritic::new(&Architecture::nominal(nudge_sim::OBS_DIM, 2), 7);
        model.log_std = vec![-2.5, -2.0];
        Checkpoint {
            meta: CheckpointMeta {
                role: "nominal".into(),
                robot: "point".into(),
                ..CheckpointMeta::default()
            },
            model: model.clone(),
            optimizer: None,
        }
        .save(&victim)
        .unwrap();
        let mut job = JobConfig {
            kind: "robust".into(),
            variant: "finetune".into(),
            victim: Some(victim),
            attacker: Some(dir.join("attacker.safetensors")),
            store: Some(dir.join("kept")),
            ..JobConfig::default()
        };
        job.finish().unwrap();
        let (core, adversary) = open_learner(&job, false).unwrap();
        assert!(adversary.is_none(), "finetune trains π_nom only");
        assert_eq!(core.model().policy, model.policy);
        assert_eq!(core.model().log_std, vec![-2.5, -2.0]);

        job.store = Some(dir.join("reset"));
        job.finetune_log_std = Some(0.0);
        let (core, _) = open_learner(&job, false).unwrap();
        assert_eq!(core.model().policy, model.policy);
        assert_eq!(core.model().log_std, vec![0.0, 0.0]);
        std::fs::remove_dir_all(&dir).ok();
    }
}
