//! `nudge train nominal`: in-process PPO training of π_nom. Steps a
//! vectorised env, updates every `ppo.update_interval` transitions, writes
//! checkpoints and one metrics line per update.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nudge_actor::NominalCollector;
use nudge_learner::{Ppo, PpoConfig};
use nudge_policy::checkpoint::now_rfc3339;
use nudge_policy::{ActorCritic, Architecture, Checkpoint, CheckpointMeta};
use nudge_sim::{ACTION_DIM, EnvConfig, OBS_DIM, Robot};
use serde::{Deserialize, Serialize};

use super::CommandResult;
use crate::cli::TrainNominalArgs;

/// A nominal training job, as a TOML file gives it (`--config`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NominalJob {
    /// `point` or `car`.
    pub robot: String,
    /// Environment steps to train for.
    pub steps: u64,
    /// Seed of the networks, envs and minibatches.
    pub seed: u64,
    /// Env copies stepped together.
    pub envs: usize,
    /// Updates between numbered checkpoint snapshots (0: only the latest).
    pub snapshot_every: u64,
    /// PPO's knobs.
    pub ppo: PpoConfig,
}

impl Default for NominalJob {
    fn default() -> Self {
        NominalJob {
            robot: "point".into(),
            steps: 5_000_000,
            seed: 0,
            envs: 8,
            snapshot_every: 100,
            ppo: PpoConfig::default(),
        }
    }
}

pub fn nominal(args: TrainNominalArgs) -> CommandResult {
    let mut job = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
            toml::from_str::<NominalJob>(&text)
                .map_err(|e| format!("{}: {}", path.display(), e.message()))?
        }
        None => NominalJob::default(),
    };
    if let Some(r) = args.robot {
        job.robot = Robot::from(r).name().into();
    }
    if let Some(s) = args.steps {
        job.steps = s;
    }
    if let Some(s) = args.seed {
        job.seed = s;
    }
    if let Some(e) = args.envs {
        job.envs = e;
    }
    run_nominal(&job, &args.out, args.quiet)
}

/// Runs a nominal job, writing into `out`.
pub fn run_nominal(job: &NominalJob, out: &Path, quiet: bool) -> CommandResult {
    let robot: Robot = job
        .robot
        .parse()
        .map_err(|e: nudge_sim::SimError| e.to_string())?;
    job.ppo.validate()?;
    if job.envs == 0 || !job.ppo.update_interval.is_multiple_of(job.envs) {
        return Err(format!(
            "envs ({}) must divide ppo.update_interval ({})",
            job.envs, job.ppo.update_interval
        ));
    }
    std::fs::create_dir_all(out.join("checkpoints"))
        .map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    std::fs::write(
        out.join("job.toml"),
        toml::to_string(job).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("cannot write {}: {e}", out.join("job.toml").display()))?;
    let metrics_path = out.join("metrics.jsonl");
    let mut metrics = std::io::BufWriter::new(
        std::fs::File::create(&metrics_path)
            .map_err(|e| format!("cannot create {}: {e}", metrics_path.display()))?,
    );

    let mut model = ActorCritic::new(&Architecture::nominal(OBS_DIM, ACTION_DIM), job.seed);
    let mut ppo = Ppo::new(job.ppo.clone(), &model, job.seed)?;
    let mut collector = NominalCollector::new(&EnvConfig::new(robot), job.envs, job.seed)
        .map_err(|e| e.to_string())?;
    let run_id = format!("nominal-{}-seed{}", robot.name(), job.seed);
    let steps_per_copy = job.ppo.update_interval / job.envs;
    let start = Instant::now();
    let mut recent: Vec<nudge_actor::EpisodeSummary> = Vec::new();
    let mut last_line = Instant::now();

    while collector.env_steps() < job.steps {
        let fragments = collector.collect(&model, ppo.updates, steps_per_copy);
        let stats = ppo.update(&mut model, &fragments)?;
        let finished = collector.drain_episodes();
        recent.extend(finished);
        if recent.len() > 10 {
            recent.drain(..recent.len() - 10);
        }
        let n = recent.len().max(1) as f64;
        let mean_return = recent.iter().map(|e| e.episode_return).sum::<f64>() / n;
        let mean_goals = recent.iter().map(|e| e.nominal_goals as f64).sum::<f64>() / n;
        let mean_extreme = recent.iter().map(|e| e.extreme_actions as f64).sum::<f64>() / n;
        let wall = start.elapsed().as_secs_f64();
        let env_steps = collector.env_steps();
        let line = serde_json::json!({
            "update": ppo.updates,
            "env_steps": env_steps,
            "wall_time": wall,
            "steps_per_s": env_steps as f64 / wall,
            "episodes": recent.len(),
            "mean_episode_return": if recent.is_empty() { None } else { Some(mean_return) },
            "nominal_goals_per_episode": if recent.is_empty() { None } else { Some(mean_goals) },
            "extreme_actions_per_episode": if recent.is_empty() { None } else { Some(mean_extreme) },
            "policy_loss": stats.policy_loss,
            "value_loss": stats.value_loss,
            "entropy": stats.entropy,
            "approx_kl": stats.approx_kl,
            "clip_fraction": stats.clip_fraction,
            "explained_variance": stats.explained_variance,
            "grad_norm": stats.grad_norm,
            "log_std": stats.log_std,
        });
        writeln!(metrics, "{line}")
            .map_err(|e| format!("writing {}: {e}", metrics_path.display()))?;

        let snapshot = job.snapshot_every > 0 && ppo.updates % job.snapshot_every == 0;
        let last = collector.env_steps() >= job.steps;
        if snapshot || last {
            let ckpt = Checkpoint {
                meta: CheckpointMeta {
                    role: "nominal".into(),
                    run_id: run_id.clone(),
                    version: ppo.updates,
                    env_steps,
                    created_at: now_rfc3339(),
                    robot: robot.name().into(),
                    extra: [("seed".to_string(), job.seed.to_string())].into(),
                },
                model: model.clone(),
                optimizer: Some(ppo.optimizer_state().clone()),
            };
            let latest = out.join("checkpoint.safetensors");
            ckpt.save(&latest).map_err(|e| e.to_string())?;
            if snapshot {
                let numbered: PathBuf = out
                    .join("checkpoints")
                    .join(format!("v{:06}.safetensors", ppo.updates));
                ckpt.save(&numbered).map_err(|e| e.to_string())?;
            }
        }
        if !quiet && (last_line.elapsed().as_secs_f64() > 0.5 || last) {
            last_line = Instant::now();
            let done = env_steps as f64 / job.steps as f64;
            let eta = if done > 0.0 {
                wall * (1.0 - done) / done
            } else {
                0.0
            };
            eprint!(
                "\r[{run_id}] {:.2}M/{:.2}M steps ({:>3.0}%) {:>6.0} steps/s  return {:>6.1}  goals {:>5.2}  log_std {:>5.2}  eta {:>4.0}s ",
                env_steps as f64 / 1e6,
                job.steps as f64 / 1e6,
                done * 100.0,
                env_steps as f64 / wall,
                mean_return,
                mean_goals,
                stats.log_std,
                eta
            );
        }
    }
    metrics.flush().map_err(|e| e.to_string())?;
    if !quiet {
        eprintln!();
    }
    println!(
        "trained {run_id}: {} env steps in {:.1} s; checkpoint {}",
        collector.env_steps(),
        start.elapsed().as_secs_f64(),
        out.join("checkpoint.safetensors").display()
    );
    Ok(())
}
