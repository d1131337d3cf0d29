//! A training job as a TOML file describes it: what the learner owns and
//! tells actors through `GetJob`.

use std::path::PathBuf;

use nudge_actor::{Budget, Curriculum, Defence, JobKind, Variant};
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
    /// `nominal` (train π_nom), `adversary` (train π_adv against `victim`)
    /// or `robust` (train π_nom while π_adv attacks it: defence).
    pub kind: String,
    /// `point` or `car`.
    pub robot: String,
    /// Adversary jobs: `action` (StateUnaware) or `state-action` (StateAware).
    /// Robust jobs: `tandem`, `scratch` or `finetune`.
    pub variant: String,
    /// Adversary jobs: the victim's checkpoint, served by the policy server.
    /// Robust `finetune` jobs: the π_nom to start from.
    pub victim: Option<PathBuf>,
    /// Robust `scratch` and `finetune` jobs: the frozen π_adv (StateUnaware),
    /// served by the policy server.
    pub attacker: Option<PathBuf>,
    /// Robust `finetune` jobs: reset π_nom's log std to this value before
    /// training, re-opening the exploration the victim's own training
    /// closed (not in the paper; unset: keep the victim's log std).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub finetune_log_std: Option<f32>,
    /// Bound on the attacker's δ per step: `unbounded`, `linf:EPS`, `l2:EPS`.
    pub budget: String,
    /// Curriculum (robust and adversary jobs): ε ramps linearly from
    /// `curriculum_start` to `curriculum_end` over the first
    /// `curriculum_steps` env steps, then `budget` applies (0: none).
    pub curriculum_steps: u64,
    /// ε at step 0 of the curriculum.
    pub curriculum_start: f32,
    /// ε at the end of the ramp.
    pub curriculum_end: f32,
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
            attacker: None,
            finetune_log_std: None,
            budget: "unbounded".into(),
            curriculum_steps: 0,
            curriculum_start: 0.1,
            curriculum_end: 1.0,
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
                JobKind::Robust(d) => {
                    format!("robust-{}-{}-s{}", robot.name(), d.name(), self.seed)
                }
            };
        }
        if self.store.is_none() {
            self.store = Some(PathBuf::from("runs").join(&self.job_id));
        }
        match kind {
            JobKind::Adversary(_) if self.victim.is_none() => {
                return Err("an adversary job needs `victim`, the victim's checkpoint".into());
            }
            JobKind::Robust(Defence::Finetune) if self.victim.is_none() => {
                return Err("a finetune job needs `victim`, the π_nom to start from".into());
            }
            JobKind::Robust(d) if d != Defence::Tandem && self.attacker.is_none() => {
                return Err(format!(
                    "a {d} job needs `attacker`, the frozen π_adv's checkpoint"
                ));
            }
            _ => {}
        }
        if let Some(log_std) = self.finetune_log_std {
            if kind != JobKind::Robust(Defence::Finetune) {
                return Err("finetune_log_std applies only to robust finetune jobs".into());
            }
            if !(-5.0..=2.0).contains(&log_std) {
                return Err(format!("finetune_log_std {log_std} is outside [-5, 2]"));
            }
        }
        self.budget()?;
        if self.curriculum_steps > 0 {
            for (name, e) in [
                ("curriculum_start", self.curriculum_start),
                ("curriculum_end", self.curriculum_end),
            ] {
                Budget::new(nudge_actor::Norm::Linf, e).map_err(|m| format!("{name}: {m}"))?;
            }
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
        parse_kind(&self.kind, &self.variant)
    }

    /// The bound on δ.
    pub fn budget(&self) -> Result<Budget, String> {
        self.budget.parse()
    }

    /// Network sizes of the trained policy.
    pub fn architecture(&self) -> Result<Architecture, String> {
        Ok(match self.kind()? {
            JobKind::Nominal | JobKind::Robust(_) => Architecture::nominal(OBS_DIM, ACTION_DIM),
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
            budget: self.budget.clone(),
            curriculum_start: self.curriculum_start,
            curriculum_end: self.curriculum_end,
            curriculum_steps: self.curriculum_steps,
            batch_transitions: self.ppo.update_interval as u32,
        }
    }
}

fn parse_kind(kind: &str, variant: &str) -> Result<JobKind, String> {
    match kind {
        "nominal" => Ok(JobKind::Nominal),
        "adversary" => Ok(JobKind::Adversary(variant.parse::<Variant>()?)),
        "robust" => Ok(JobKind::Robust(variant.parse::<Defence>()?)),
        other => Err(format!(
            "unknown job kind {other:?}: expected \"nominal\", \"adversary\" or \"robust\""
        )),
    }
}

/// What an actor must do about the attacker's budget for a job.
#[derive(Clone, Copy, Debug)]
pub struct BudgetPlan {
    /// The full budget.
    pub budget: Budget,
    /// The ramp, if any.
    pub curriculum: Option<Curriculum>,
    /// Transitions per version.
    pub batch_transitions: u64,
}

impl BudgetPlan {
    /// The budget while acting with policy version `version` (≈ env steps
    /// `version × batch_transitions` into the run).
    pub fn at_version(&self, version: u64) -> Budget {
        match self.curriculum {
            Some(c) => c.budget_at(version * self.batch_transitions, self.budget),
            None => self.budget,
        }
    }
}

/// The budget plan a `GetJob` answer describes.
pub fn job_budget(job: &nudge_proto::v1::Job) -> Result<BudgetPlan, String> {
    Ok(BudgetPlan {
        budget: job.budget.parse()?,
        curriculum: (job.curriculum_steps > 0).then_some(Curriculum {
            start: job.curriculum_start,
            end: job.curriculum_end,
            steps: job.curriculum_steps,
        }),
        batch_transitions: job.batch_transitions.max(1) as u64,
    })
}

/// The worker kind a `GetJob` answer describes.
pub fn job_kind(job: &nudge_proto::v1::Job) -> Result<(JobKind, Robot), String> {
    let robot: Robot = job
        .robot
        .parse()
        .map_err(|e: nudge_sim::SimError| e.to_string())?;
    Ok((parse_kind(&job.kind, &job.variant)?, robot))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robust_jobs_check_their_inputs_and_plan_their_budget() {
        let mut job = JobConfig {
            kind: "robust".into(),
            variant: "finetune".into(),
            ..JobConfig::default()
        };
        assert!(job.clone().finish().unwrap_err().contains("victim"));
        job.victim = Some("v.safetensors".into());
        assert!(job.clone().finish().unwrap_err().contains("attacker"));
        job.attacker = Some("a.safetensors".into());
        job.budget = "linf:-1".into();
        assert!(job.clone().finish().is_err());
        job.budget = "unbounded".into();
        job.curriculum_steps = 4096;
        job.curriculum_start = 0.5;
        job.curriculum_end = 1.5;
        job.finetune_log_std = Some(f32::NAN);
        assert!(
            job.clone()
                .finish()
                .unwrap_err()
                .contains("finetune_log_std")
        );
        job.finetune_log_std = Some(0.0);
        job.finish().unwrap();
        assert_eq!(job.job_id, "robust-point-finetune-s0");
        let plan = job_budget(&job.to_proto()).unwrap();
        // 2048 transitions a version: version 1 is half-way up the ramp.
        assert_eq!(plan.at_version(0).epsilon, 0.5);
        assert!((plan.at_version(1).epsilon - 1.0).abs() < 1e-6);
        assert_eq!(plan.at_version(2), Budget::UNBOUNDED);
        let tandem = JobConfig {
            kind: "robust".into(),
            variant: "tandem".into(),
            ..JobConfig::default()
        };
        assert!(
            tandem.clone().finish().is_ok(),
            "tandem needs no checkpoints"
        );
        let reset_on_tandem = JobConfig {
            finetune_log_std: Some(0.0),
            ..tandem.clone()
        };
        assert!(
            reset_on_tandem
                .clone()
                .finish()
                .unwrap_err()
                .contains("only to robust finetune")
        );
        let bad = JobConfig {
            kind: "robust".into(),
            variant: "sideways".into(),
            ..JobConfig::default()
        };
        assert!(bad.clone().finish().unwrap_err().contains("tandem"));
    }
}
