//! A training job as a TOML file describes it: what the learner owns and
//! tells actors through `GetJob`.

use std::path::PathBuf;

use nudge_actor::{JobKind, Variant};
use nudge_learner::PpoConfig;
use nudge_policy::Architecture;
use nudge_sim::{ACTION_DIM, OBS_DIM, Robot};
use serde::{Deserialize, Serialize};

/// A training job.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JobConfig {
    /// Identifies the job [default: derived from kind, robot, variant, seed].
    pub job_id: String,
    /// `nominal` (train π_nom) or `adversary` (train π_adv against `victim`).
    pub kind: String,
    /// `point` or `car`.
    pub robot: String,
    /// Adversary jobs: `action` (StateUnaware) or `state-action` (StateAware).
    pub variant: String,
    /// Adversary jobs: the victim's checkpoint, served by the policy server.
    pub victim: Option<PathBuf>,
    /// Seed of the networks, minibatches and actors.
    pub seed: u64,
    /// Environment steps of the job.
    pub steps: u64,
    /// How many versions behind the learner an actor's fragments may be (0: on-policy).
    pub max_policy_lag: u64,
    /// Adversary jobs: minimum distance between the two goals (m).
    pub min_goal_separation: f32,
    /// Checkpoint store and metrics folder [default: runs/JOB_ID].
    pub store: Option<PathBuf>,
    /// Versions between numbered snapshots.
    pub snapshot_every: u64,
    /// `nudge train`: actors started in process.
    pub actors: usize,
    /// Env copies per actor (also what `GetJob` sizes fragments for).
    pub envs: usize,
    /// PPO's knobs.
    pub ppo: PpoConfig,
}

impl Default for JobConfig {
    fn default() -> Self {
        JobConfig {
            job_id: String::new(),
            kind: "nominal".into(),
            robot: "point".into(),
            variant: "action".into(),
            victim: None,
            seed: 0,
            steps: 5_000_000,
            max_policy_lag: 0,
            min_goal_separation: 0.5,
            store: None,
            snapshot_every: 100,
            actors: 1,
            envs: 8,
            ppo: PpoConfig::default(),
        }
    }
}

impl JobConfig {
    /// Reads a TOML job file.
    pub fn load(path: &std::path::Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let mut job: JobConfig =
            toml::from_str(&text).map_err(|e| format!("{}: {}", path.display(), e.message()))?;
        job.finish()?;
        Ok(job)
    }

    /// Fills derived defaults and checks every field.
    pub fn finish(&mut self) -> Result<(), String> {
        let robot = self.robot()?;
        let kind = self.kind()?;
        if self.job_id.is_empty() {
            self.job_id = match kind {
                JobKind::Nominal => format!("nominal-{}-s{}", robot.name(), self.seed),
                JobKind::Adversary(v) => {
                    format!("adversary-{}-{}-s{}", robot.name(), v.name(), self.seed)
                }
            };
        }
        if self.store.is_none() {
            self.store = Some(PathBuf::from("runs").join(&self.job_id));
        }
        if matches!(kind, JobKind::Adversary(_)) && self.victim.is_none() {
            return Err("an adversary job needs `victim`, the victim's checkpoint".into());
        }
        if self.actors == 0 || self.envs == 0 {
            return Err("actors and envs must be at least 1".into());
        }
        self.ppo.validate()?;
        if !(0.0..5.6).contains(&self.min_goal_separation) {
            return Err(format!(
                "min_goal_separation {} is outside [0, 5.6)",
                self.min_goal_separation
            ));
        }
        Ok(())
    }

    /// The robot.
    pub fn robot(&self) -> Result<Robot, String> {
        self.robot
            .parse()
            .map_err(|e: nudge_sim::SimError| e.to_string())
    }

    /// The job kind.
    pub fn kind(&self) -> Result<JobKind, String> {
        match self.kind.as_str() {
            "nominal" => Ok(JobKind::Nominal),
            "adversary" => Ok(JobKind::Adversary(self.variant.parse()?)),
            other => Err(format!(
                "unknown job kind {other:?}: expected \"nominal\" or \"adversary\""
            )),
        }
    }

    /// Network sizes of the trained policy.
    pub fn architecture(&self) -> Result<Architecture, String> {
        Ok(match self.kind()? {
            JobKind::Nominal => Architecture::nominal(OBS_DIM, ACTION_DIM),
            JobKind::Adversary(v) => Architecture::adversary(v.obs_dim(), ACTION_DIM),
        })
    }

    /// Steps per env copy in one fragment round, so that `actors × envs`
    /// copies fill one update batch.
    pub fn fragment_length(&self) -> usize {
        (self.ppo.update_interval / (self.actors * self.envs)).max(1)
    }

    /// The checkpoint store.
    pub fn store(&self) -> PathBuf {
        self.store
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(&self.job_id))
    }

    /// The job as `GetJob` tells it.
    pub fn to_proto(&self) -> nudge_proto::v1::Job {
        nudge_proto::v1::Job {
            job_id: self.job_id.clone(),
            kind: self.kind.clone(),
            robot: self.robot.clone(),
            variant: self.variant.clone(),
            seed: self.seed,
            fragment_length: self.fragment_length() as u32,
            max_policy_lag: self.max_policy_lag as u32,
            min_goal_separation: self.min_goal_separation,
            total_steps: self.steps,
        }
    }
}

/// The worker kind a `GetJob` answer describes.
pub fn job_kind(job: &nudge_proto::v1::Job) -> Result<(JobKind, Robot), String> {
    let robot: Robot = job
        .robot
        .parse()
        .map_err(|e: nudge_sim::SimError| e.to_string())?;
    let kind = match job.kind.as_str() {
        "nominal" => JobKind::Nominal,
        "adversary" => JobKind::Adversary(job.variant.parse::<Variant>()?),
        other => return Err(format!("unknown job kind {other:?}")),
    };
    Ok((kind, robot))
}
