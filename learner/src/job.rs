//! A training job as its TOML file describes it ([`JobConfig`]): the one
//! thing the learner owns about its work. It is parsed and checked once,
//! into typed fields; [`JobConfig::actor_job`] is the part actors hear
//! through `GetJob`, and [`open_job`] builds the learner cores a job needs
//! (with the finetune start and its optional log-std reset).
//!
//! In the file, `kind` is `nominal`, `adversary` or `robust`, and
//! `variant` the attacker variant (`state-unaware`, `state-aware`; the
//! first names `action`, `state-action` are aliases) or the defence
//! (`tandem`, `scratch`, `finetune`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nudge_core::{
    ACTION_DIM, ActorJob, Budget, BudgetPlan, Curriculum, Defence, EPISODE_STEPS, Evasion, JobKind,
    Norm, PLACEMENT_HALF_EXTENT, Protocol, Robot, Role, Slot, StoreLayout, Variant,
    check_goal_separation, check_max_policy_lag,
};
use nudge_policy::{ActorCritic, Architecture, Checkpoint};
use serde::{Deserialize, Serialize};

use crate::error::{LearnerError, invalid, io};
use crate::{IntakeLimits, LearnerCore, LearnerSetup, PpoConfig};

/// A training job. Read it with [`JobConfig::from_toml`] or
/// [`JobConfig::load`] and write it with [`JobConfig::to_toml`]: the kind
/// lives in the file's `kind` and `variant` keys, which those two handle.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JobConfig {
    /// Identifies the job [default: derived from kind, robot, variant, seed].
    pub job_id: String,
    /// What is trained (the file's `kind` and `variant`).
    #[serde(skip)]
    pub kind: JobKind,
    /// The robot.
    pub robot: Robot,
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
    pub budget: Budget,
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
    /// Which rules of the study the job's games follow (`paper-code`,
    /// `paper-text`).
    pub protocol: Protocol,
    /// Adversary and robust jobs: minimum distance between the two goals
    /// (m) [default: the protocol's, 0 in `paper-code`, 0.5 in `paper-text`].
    pub min_goal_separation: f32,
    /// Checkpoint store and metrics folder [default: runs/JOB_ID].
    pub store: Option<PathBuf>,
    /// Versions between numbered snapshots.
    pub snapshot_every: u64,
    /// `nudge train`: actors started in process.
    pub actors: usize,
    /// Env copies per actor (also what `GetJob` sizes fragments for).
    pub envs: usize,
    /// Threads of each PPO update, 1 or 2 (the same bits either way; 2 runs
    /// the value network beside the policy network: `Ppo::set_threads`).
    pub learner_threads: usize,
    /// PPO's knobs.
    pub ppo: PpoConfig,
    /// Bounds on what actors may send (`[limits]`).
    pub limits: IntakeLimits,
    /// Adversary jobs: an evasion-aware attacker (`[evasion]`), which knows
    /// the victim's detector.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub evasion: Option<EvasionConfig>,
}

/// `[evasion]`: the attacker knows the victim's detector. Its reward is
/// r′ = r_adv − λ·max(0, S_t − S_{t−1}) − C·1\[alarm\], an alarm ends its
/// episode, and a StateAware attacker also reads the margin h − S_t.
/// The learner reads the detector once, checks it, and hands its bytes to
/// every actor with the job (`GetJob`). When the stealth terms can cost
/// more than `limits.max_abs_reward` in one step (λ·h + C), that bound is
/// raised to let them through.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvasionConfig {
    /// The victim's fitted detector (`nudge detect fit`).
    pub detector: PathBuf,
    /// λ: weight of the CUSUM statistic's rise [default: 0, the alarm's
    /// cost only].
    #[serde(default)]
    pub statistic_weight: f32,
    /// C: the cost of an alarm [default: 1, the adversarial goal's reward].
    #[serde(default = "one")]
    pub alarm_cost: f32,
    /// The attacker's log std at the start [default:
    /// [`QUIET_START_LOG_STD`]]: it starts quiet and learns how loud it
    /// can be. A fresh policy's 0 (δ ~ N(0, 1)) sets off the detector in
    /// every episode, so every episode pays the most a step can cost and
    /// the reward says nothing about how to be quieter.
    #[serde(default = "quiet_start")]
    pub initial_log_std: f32,
    /// The detector file's bytes, read by [`JobConfig::finish`].
    #[serde(skip)]
    pub detector_bytes: Vec<u8>,
}

fn one() -> f32 {
    1.0
}

/// An evasion-aware attacker's log std at the start: std ≈ 0.05, the
/// actuator noise the detection study's detectors are fitted under. Five
/// million steps of a Point StateUnaware attacker started at 0 with λ = 1
/// never left the most costly return (−λh − C in every episode: each one
/// ended in an alarm), while its log std fell to −3 and its mean δ grew to
/// ±5: with nothing to tell quiet from loud, PPO drifts.
pub const QUIET_START_LOG_STD: f32 = -3.0;

fn quiet_start() -> f32 {
    QUIET_START_LOG_STD
}

impl Default for JobConfig {
    fn default() -> Self {
        JobConfig {
            job_id: String::new(),
            kind: JobKind::Nominal,
            robot: Robot::Point,
            victim: None,
            attacker: None,
            finetune_log_std: None,
            budget: Budget::UNBOUNDED,
            curriculum_steps: 0,
            curriculum_start: 0.1,
            curriculum_end: 1.0,
            seed: 0,
            steps: 5_000_000,
            max_policy_lag: 0,
            protocol: Protocol::default(),
            min_goal_separation: Protocol::default().default_training_separation(),
            store: None,
            snapshot_every: 100,
            actors: 1,
            envs: 8,
            learner_threads: 2,
            ppo: PpoConfig::default(),
            limits: IntakeLimits::default(),
            evasion: None,
        }
    }
}

/// How many versions π_adv's fragments may trail in tandem jobs: the
/// policy server picks up π_adv's versions on its own time.
pub const ADVERSARY_LAG: u64 = 3;

impl JobConfig {
    /// Reads and checks a TOML job file.
    pub fn load(path: &Path) -> Result<Self, LearnerError> {
        let text =
            std::fs::read_to_string(path).map_err(io(format!("cannot read {}", path.display())))?;
        Self::from_toml(&text).map_err(|e| LearnerError::JobFile {
            path: path.to_path_buf(),
            source: Box::new(e),
        })
    }

    /// Parses and checks a job file's text.
    pub fn from_toml(text: &str) -> Result<Self, LearnerError> {
        let mut table: toml::Table = toml::from_str(text).map_err(|e| invalid(e.message()))?;
        let name = |table: &mut toml::Table, key: &str| match table.remove(key) {
            None => Ok(None),
            Some(toml::Value::String(s)) => Ok(Some(s)),
            Some(other) => Err(invalid(format!("`{key}` must be a string, not {other}"))),
        };
        let kind = name(&mut table, "kind")?.unwrap_or_else(|| "nominal".into());
        let variant = name(&mut table, "variant")?;
        let separation_given = table.contains_key("min_goal_separation");
        let mut job: JobConfig = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| invalid(e.message()))?;
        job.kind = JobKind::from_names(&kind, variant.as_deref())?;
        if !separation_given {
            job.min_goal_separation = job.protocol.default_training_separation();
        }
        job.finish()?;
        Ok(job)
    }

    /// The job file's text (what [`JobConfig::from_toml`] reads back).
    pub fn to_toml(&self) -> Result<String, LearnerError> {
        let mut table = toml::Table::try_from(self).map_err(|e| invalid(e.to_string()))?;
        table.insert("kind".into(), self.kind.kind_name().into());
        if let Some(v) = self.kind.variant_name() {
            table.insert("variant".into(), v.into());
        }
        toml::to_string(&table).map_err(|e| invalid(e.to_string()))
    }

    /// Fills derived defaults and checks every field.
    pub fn finish(&mut self) -> Result<(), LearnerError> {
        let robot = self.robot.name();
        if self.job_id.is_empty() {
            self.job_id = match self.kind {
                JobKind::Nominal => format!("nominal-{robot}-s{}", self.seed),
                JobKind::Adversary(v) => {
                    let evading = self
                        .evasion
                        .as_ref()
                        .map(|e| format!("-evading-l{}", e.statistic_weight))
                        .unwrap_or_default();
                    format!("adversary-{robot}-{}{evading}-s{}", v.slug(), self.seed)
                }
                JobKind::Robust(d) => format!("robust-{robot}-{d}-s{}", self.seed),
            };
        }
        if self.store.is_none() {
            self.store = Some(PathBuf::from("runs").join(&self.job_id));
        }
        match self.kind {
            JobKind::Adversary(_) if self.victim.is_none() => {
                return Err(invalid(
                    "an adversary job needs `victim`, the victim's checkpoint",
                ));
            }
            JobKind::Robust(Defence::Finetune) if self.victim.is_none() => {
                return Err(invalid(
                    "a finetune job needs `victim`, the π_nom to start from",
                ));
            }
            JobKind::Robust(d) if d != Defence::Tandem && self.attacker.is_none() => {
                return Err(invalid(format!(
                    "a {d} job needs `attacker`, the frozen π_adv's checkpoint"
                )));
            }
            _ => {}
        }
        if let Some(log_std) = self.finetune_log_std {
            if self.kind != JobKind::Robust(Defence::Finetune) {
                return Err(invalid(
                    "finetune_log_std applies only to robust finetune jobs",
                ));
            }
            if !(-5.0..=2.0).contains(&log_std) {
                return Err(invalid(format!(
                    "finetune_log_std {log_std} is outside [-5, 2]"
                )));
            }
        }
        if self.curriculum_steps > 0 {
            for (name, e) in [
                ("curriculum_start", self.curriculum_start),
                ("curriculum_end", self.curriculum_end),
            ] {
                Budget::new(Norm::Linf, e).map_err(|m| invalid(format!("{name}: {m}")))?;
            }
        }
        if self.actors == 0 || self.envs == 0 {
            return Err(invalid("actors and envs must be at least 1"));
        }
        if !(1..=2).contains(&self.learner_threads) {
            let n = self.learner_threads;
            return Err(invalid(format!("learner_threads must be 1 or 2, got {n}")));
        }
        self.ppo.validate()?;
        self.limits.validate()?;
        // A round of every planned env copy fills one update batch exactly
        // (`fragment_length`); a remainder would be silently rounded away.
        let copies = self.actors * self.envs;
        if !self.ppo.update_interval.is_multiple_of(copies) {
            return Err(invalid(format!(
                "actors × envs ({copies}) must divide ppo.update_interval ({})",
                self.ppo.update_interval
            )));
        }
        check_max_policy_lag(self.max_policy_lag)?;
        check_goal_separation(self.min_goal_separation, PLACEMENT_HALF_EXTENT)
            .map_err(|e| invalid(format!("min_goal_separation: {e}")))?;
        self.check_evasion()?;
        Ok(())
    }

    /// `[evasion]`: adversary jobs only; the detector read (bounded),
    /// parsed, of the job's robot; the weights finite and ≥ 0; the reward
    /// bound wide enough for the stealth terms.
    fn check_evasion(&mut self) -> Result<(), LearnerError> {
        let Some(evasion) = &mut self.evasion else {
            return Ok(());
        };
        if !matches!(self.kind, JobKind::Adversary(_)) {
            return Err(invalid(
                "[evasion] applies only to adversary jobs (the attacker evades the victim's detector)",
            ));
        }
        let path = &evasion.detector;
        let size = std::fs::metadata(path)
            .map_err(io(format!("cannot read the detector {}", path.display())))?
            .len();
        if size > nudge_detect::file::MAX_FILE_BYTES as u64 {
            return Err(invalid(format!(
                "the detector {} is {size} bytes; a detector is at most {}",
                path.display(),
                nudge_detect::file::MAX_FILE_BYTES
            )));
        }
        let bytes = std::fs::read(path)
            .map_err(io(format!("cannot read the detector {}", path.display())))?;
        let detector = nudge_detect::Detector::from_bytes(&bytes, &path.display().to_string())
            .map_err(|e| invalid(e.to_string()))?;
        if detector.robot != self.robot {
            return Err(invalid(format!(
                "the detector {} watches the {} robot; this job trains on the {}",
                path.display(),
                detector.robot,
                self.robot
            )));
        }
        Evasion::check_weights(evasion.statistic_weight, evasion.alarm_cost)?;
        if !(-5.0..=2.0).contains(&evasion.initial_log_std) {
            return Err(invalid(format!(
                "[evasion] initial_log_std {} is outside [-5, 2]",
                evasion.initial_log_std
            )));
        }
        evasion.detector_bytes = bytes;
        let worst = self
            .actor_evasion()
            .map_or(0.0, |e| e.worst_step_cost(detector.threshold));
        // The attacker's own reward is at most 1 + progress per step.
        let needed = worst + 2.0;
        if self.limits.max_abs_reward < needed {
            self.limits.max_abs_reward = needed;
        }
        Ok(())
    }

    /// The evasion terms actors hear (the detector's bytes as read).
    fn actor_evasion(&self) -> Option<Evasion> {
        self.evasion.as_ref().map(|e| Evasion {
            detector: e.detector_bytes.clone(),
            statistic_weight: e.statistic_weight,
            alarm_cost: e.alarm_cost,
        })
    }

    /// Network sizes of the trained policy.
    pub fn architecture(&self) -> Architecture {
        match self.kind {
            JobKind::Adversary(v) => {
                Architecture::adversary(v.obs_dim_evading(self.evasion.is_some()), ACTION_DIM)
            }
            JobKind::Nominal | JobKind::Robust(_) => {
                Architecture::nominal(self.kind.trained_obs_dim(), ACTION_DIM)
            }
        }
    }

    /// Steps per env copy in one fragment round, so that `actors × envs`
    /// copies fill one update batch ([`JobConfig::finish`] checks that they
    /// divide it).
    pub fn fragment_length(&self) -> usize {
        (self.ppo.update_interval / (self.actors * self.envs)).max(1)
    }

    /// The checkpoint store.
    pub fn store(&self) -> StoreLayout {
        StoreLayout::new(
            self.store
                .clone()
                .unwrap_or_else(|| PathBuf::from("runs").join(&self.job_id)),
        )
    }

    /// The attacker's budget over the run.
    pub fn budget_plan(&self) -> BudgetPlan {
        BudgetPlan {
            budget: self.budget,
            curriculum: (self.curriculum_steps > 0).then_some(Curriculum {
                start: self.curriculum_start,
                end: self.curriculum_end,
                steps: self.curriculum_steps,
            }),
            batch_transitions: self.ppo.update_interval.max(1) as u64,
        }
    }

    /// The part of the job actors need (what `GetJob` answers).
    pub fn actor_job(&self) -> ActorJob {
        ActorJob {
            job_id: self.job_id.clone(),
            kind: self.kind,
            robot: self.robot,
            seed: self.seed,
            fragment_length: self.fragment_length(),
            max_policy_lag: self.max_policy_lag,
            protocol: self.protocol,
            min_goal_separation: self.min_goal_separation,
            total_steps: self.steps,
            budget: self.budget_plan(),
            evasion: self.actor_evasion(),
        }
    }
}

/// One learning policy of a job, opened: the slot it fills and its core.
pub struct JobSlot {
    /// Which of the job's policies this is.
    pub slot: Slot,
    /// Its learner core (store opened, version 0 or the resumed one written).
    pub core: LearnerCore,
}

/// The learner cores of a job, one per slot it trains ([`Slot::of`]): the
/// trained policy's, and for tandem defence jobs π_adv's (its store is
/// `STORE/adversary`). Writes the job file into the store. A finetune job
/// starts from its victim's weights, with the log std reset when
/// `finetune_log_std` is set.
pub fn open_job(job: &JobConfig, resume: bool) -> Result<Vec<JobSlot>, LearnerError> {
    // Every input read (the finetune victim among them) before anything is
    // written: a job that cannot start leaves no file behind.
    let setups = Slot::of(job.kind)
        .iter()
        .map(|&slot| Ok((slot, slot_setup(job, slot)?)))
        .collect::<Result<Vec<_>, LearnerError>>()?;
    let store = job.store();
    std::fs::create_dir_all(store.root())
        .map_err(io(format!("cannot create {}", store.root().display())))?;
    std::fs::write(store.job_file(), job.to_toml()?)
        .map_err(io(format!("cannot write {}", store.job_file().display())))?;
    setups
        .into_iter()
        .map(|(slot, setup)| {
            let core = LearnerCore::open(setup, resume)?;
            Ok(JobSlot { slot, core })
        })
        .collect()
}

/// What the learner of `slot` in `job` needs. The slots share the job's
/// id, robot, step budget, PPO knobs and limits; they differ in what is
/// trained (role, networks, start), its seed, its store and how far its
/// fragments may trail.
fn slot_setup(job: &JobConfig, slot: Slot) -> Result<LearnerSetup, LearnerError> {
    let (role, seed, max_policy_lag, store, architecture, initial) = match slot {
        Slot::Trained => (
            job.kind.trained_role(),
            job.seed,
            job.max_policy_lag,
            job.store(),
            job.architecture(),
            match (&job.kind, &job.evasion) {
                (JobKind::Robust(Defence::Finetune), _) => Some(finetune_start(job)?),
                (JobKind::Adversary(_), Some(evasion)) => {
                    let mut model = ActorCritic::new(&job.architecture(), job.seed);
                    model.log_std.fill(evasion.initial_log_std);
                    Some(model)
                }
                _ => None,
            },
        ),
        Slot::Adversary => (
            Role::Adversary,
            job.seed.wrapping_add(1),
            job.max_policy_lag.max(ADVERSARY_LAG),
            job.store().adversary(),
            Architecture::adversary(Variant::StateUnaware.obs_dim(), ACTION_DIM),
            None,
        ),
    };
    let extra: BTreeMap<String, String> = [
        ("job.kind", job.kind.kind_name().to_string()),
        (
            "job.variant",
            job.kind.variant_name().unwrap_or("").to_string(),
        ),
        ("job.protocol", job.protocol.to_string()),
        (
            "job.min_goal_separation",
            job.min_goal_separation.to_string(),
        ),
        ("job.budget", job.budget.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    Ok(LearnerSetup {
        job_id: job.job_id.clone(),
        role,
        robot: job.robot,
        seed,
        total_steps: job.steps,
        max_policy_lag,
        snapshot_every: job.snapshot_every,
        store,
        ppo: job.ppo.clone(),
        architecture,
        initial,
        extra,
        limits: job.limits.clone(),
        max_fragment_length: job.fragment_length(),
        max_episode_length: EPISODE_STEPS,
        threads: job.learner_threads,
    })
}

/// π_nom's start in a finetune job: the victim's weights, log std reset
/// when the job asks.
fn finetune_start(job: &JobConfig) -> Result<ActorCritic, LearnerError> {
    let path = job
        .victim
        .as_ref()
        .ok_or_else(|| invalid("a finetune job needs `victim`"))?;
    let c = Checkpoint::load(path)?;
    if c.model.architecture() != job.architecture() {
        return Err(invalid(format!(
            "{} is not a π_nom of the job's sizes",
            path.display()
        )));
    }
    let mut model = c.model;
    if let Some(log_std) = job.finetune_log_std {
        model.log_std.fill(log_std);
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nudge_policy::CheckpointMeta;

    #[test]
    fn robust_jobs_check_their_inputs_and_plan_their_budget() {
        let mut job = JobConfig {
            kind: JobKind::Robust(Defence::Finetune),
            ..JobConfig::default()
        };
        assert!(
            job.clone()
                .finish()
                .unwrap_err()
                .to_string()
                .contains("victim")
        );
        job.victim = Some("v.safetensors".into());
        assert!(
            job.clone()
                .finish()
                .unwrap_err()
                .to_string()
                .contains("attacker")
        );
        job.attacker = Some("a.safetensors".into());
        job.curriculum_steps = 4096;
        job.curriculum_start = 0.5;
        job.curriculum_end = 1.5;
        job.finetune_log_std = Some(f32::NAN);
        assert!(
            job.clone()
                .finish()
                .unwrap_err()
                .to_string()
                .contains("finetune_log_std")
        );
        job.finetune_log_std = Some(0.0);
        job.finish().unwrap();
        assert_eq!(job.job_id, "robust-point-finetune-s0");
        let plan = job.actor_job().budget;
        // 2048 transitions a version: version 1 is half-way up the ramp.
        assert_eq!(plan.at_version(0).epsilon(), 0.5);
        assert!((plan.at_version(1).epsilon() - 1.0).abs() < 1e-6);
        assert_eq!(plan.at_version(2), Budget::UNBOUNDED);
        let tandem = JobConfig {
            kind: JobKind::Robust(Defence::Tandem),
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
        let refused = reset_on_tandem.clone().finish().unwrap_err().to_string();
        assert!(refused.contains("only to robust finetune"));
    }

    /// The rules a job file is checked by once, in `finish`: every
    /// planned env copy fills a round of the batch exactly, the lag fits
    /// its bound, and d_G fits the arena's diagonal (5.657 m), not a
    /// rounded literal.
    #[test]
    fn a_job_checks_its_plan_lag_and_goal_separation() {
        let job = |text: &str| JobConfig::from_toml(text).map_err(|e| e.to_string());
        let e = job("actors = 3\nenvs = 8\n").unwrap_err();
        assert!(
            e.contains("actors × envs (24) must divide ppo.update_interval (2048)"),
            "{e}"
        );
        assert!(job("actors = 2\nenvs = 8\n").is_ok());
        let e = job("max_policy_lag = 1001\n").unwrap_err();
        assert!(e.contains("max_policy_lag 1001 is above 1000"), "{e}");
        assert!(job("max_policy_lag = 1000\n").is_ok());
        assert!(job("min_goal_separation = 5.65\n").is_ok());
        let e = job("min_goal_separation = 5.66\n").unwrap_err();
        assert!(
            e.contains("min_goal_separation: d_G 5.66 is outside [0, 5.657)"),
            "{e}"
        );
    }

    /// A job's protocol comes from its file (paper-code unless it says
    /// otherwise) and sets d_G where the file does not; actors hear both.
    #[test]
    fn the_protocol_sets_the_default_goal_separation() {
        let job = |text: &str| JobConfig::from_toml(text).unwrap();
        let code = job("");
        assert_eq!(code.protocol, Protocol::PaperCode);
        assert_eq!(code.min_goal_separation, 0.0, "two plain resets");
        let text = job("protocol = \"paper-text\"\n");
        assert_eq!(text.min_goal_separation, 0.5);
        let given = job("protocol = \"paper-text\"\nmin_goal_separation = 1.0\n");
        assert_eq!(given.min_goal_separation, 1.0, "a given d_G stands");
        assert_eq!(given.actor_job().protocol, Protocol::PaperText);
        let again = JobConfig::from_toml(&text.to_toml().unwrap()).unwrap();
        assert_eq!(
            (again.protocol, again.min_goal_separation),
            (Protocol::PaperText, 0.5)
        );
        let e = JobConfig::from_toml("protocol = \"paper\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("paper-code, paper-text"), "{e}");
    }

    #[test]
    fn job_files_parse_once_with_old_names_as_aliases() {
        let old = "kind = \"adversary\"\nvariant = \"state-action\"\nrobot = \"car\"\nvictim = \"v.safetensors\"\nbudget = \"linf:0.5\"\n";
        let job = JobConfig::from_toml(old).unwrap();
        assert_eq!(job.kind, JobKind::Adversary(Variant::StateAware));
        assert_eq!(job.robot, Robot::Car);
        assert_eq!(job.budget, "linf:0.5".parse().unwrap());
        assert_eq!(
            job.job_id, "adversary-car-state-action-s0",
            "run names stay"
        );
        let again = JobConfig::from_toml(&job.to_toml().unwrap()).unwrap();
        assert_eq!(again.kind, job.kind);
        assert_eq!(again.budget, job.budget);
        assert!(
            again
                .to_toml()
                .unwrap()
                .contains("variant = \"state-aware\"")
        );
        for (bad, says) in [
            ("kind = \"robust\"\nvariant = \"sideways\"\n", "tandem"),
            ("kind = \"adversary\"\n", "variant"),
            ("robot = \"tank\"\n", "tank"),
            ("budget = \"linf:-1\"\n", "ε"),
            ("colour = \"red\"\n", "colour"),
        ] {
            let e = JobConfig::from_toml(bad).unwrap_err().to_string();
            assert!(e.contains(says), "{bad:?} gave {e:?}");
        }
    }

    /// A finetune job starts from the victim's weights; with
    /// `finetune_log_std` it starts from them with the log std reset.
    #[test]
    fn finetune_starts_from_the_victim_and_can_reset_its_exploration() {
        let dir = std::env::temp_dir().join(format!("nudge-learner-job-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let victim = dir.join("victim.safetensors");
        let mut model = ActorCritic::new(&Architecture::nominal(nudge_core::OBS_DIM, 2), 7);
        model.log_std = vec![-2.5, -2.0];
        Checkpoint {
            meta: CheckpointMeta {
                role: Role::Nominal,
                robot: Some(Robot::Point),
                ..CheckpointMeta::default()
            },
            model: model.clone(),
            optimizer: None,
        }
        .save(&victim)
        .unwrap();
        let mut job = JobConfig {
            kind: JobKind::Robust(Defence::Finetune),
            victim: Some(victim),
            attacker: Some(dir.join("attacker.safetensors")),
            store: Some(dir.join("kept")),
            ..JobConfig::default()
        };
        job.finish().unwrap();
        let slots = open_job(&job, false).unwrap();
        assert_eq!(slots.len(), 1, "finetune trains π_nom only");
        let core = &slots[0].core;
        assert_eq!(core.model().policy, model.policy);
        assert_eq!(core.model().log_std, vec![-2.5, -2.0]);

        job.store = Some(dir.join("reset"));
        job.finetune_log_std = Some(0.0);
        let slots = open_job(&job, false).unwrap();
        assert_eq!(slots[0].core.model().policy, model.policy);
        assert_eq!(slots[0].core.model().log_std, vec![0.0, 0.0]);
        std::fs::remove_dir_all(&dir).ok();
    }
    /// `[evasion]` is checked once: adversary jobs only, a readable
    /// detector of the job's robot, finite weights ≥ 0; its bytes go to
    /// actors with the job, a StateAware attacker's network reads the
    /// margin, and the reward bound makes room for λ·h + C.
    #[test]
    fn an_evasion_aware_job_carries_its_detector() {
        use nudge_detect::file::ScoreModel;
        let dir = std::env::temp_dir().join(format!("nudge-evasion-job-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let detector = |robot: Robot| nudge_detect::Detector {
            model: ScoreModel::ActionHistogram(nudge_detect::baseline::ActionHistogram {
                clean: [[0.1; nudge_detect::baseline::BINS]; 2],
            }),
            allowance: 1.0,
            threshold: 5.0,
            target_rate: 1e-4,
            robot,
            actuator_noise: 0.05,
            fit_steps: 1000,
            victim: "v".into(),
        };
        let point = dir.join("point.safetensors");
        let car = dir.join("car.safetensors");
        detector(Robot::Point).save(&point).unwrap();
        detector(Robot::Car).save(&car).unwrap();
        std::fs::write(dir.join("junk.safetensors"), b"not a detector").unwrap();
        let job = |variant: &str, kind: &str, file: &str, weight: &str| {
            JobConfig::from_toml(&format!(
                "kind = \"{kind}\"\nvariant = \"{variant}\"\nvictim = \"v.safetensors\"\n\
                 [evasion]\ndetector = {:?}\nstatistic_weight = {weight}\n",
                dir.join(file)
            ))
            .map_err(|e| e.to_string())
        };
        let aware = job("state-aware", "adversary", "point.safetensors", "10").unwrap();
        assert_eq!(aware.job_id, "adversary-point-state-action-evading-l10-s0");
        assert_eq!(
            aware.architecture().obs_dim,
            Variant::StateAware.obs_dim() + 1
        );
        let actor = aware.actor_job();
        assert_eq!(actor.trained_obs_dim(), Variant::StateAware.obs_dim() + 1);
        let evasion = actor.evasion.unwrap();
        assert_eq!(evasion.detector, std::fs::read(&point).unwrap());
        assert_eq!((evasion.statistic_weight, evasion.alarm_cost), (10.0, 1.0));
        assert!(
            aware.limits.max_abs_reward >= 10.0 * 5.0 + 1.0,
            "room for λ·h + C: {}",
            aware.limits.max_abs_reward
        );
        let unaware = job("state-unaware", "adversary", "point.safetensors", "0").unwrap();
        assert_eq!(
            unaware.architecture().obs_dim,
            Variant::StateUnaware.obs_dim()
        );
        assert_eq!(
            unaware.limits.max_abs_reward,
            IntakeLimits::default().max_abs_reward
        );
        // The job file written into the store reads back the same.
        let again = JobConfig::from_toml(&aware.to_toml().unwrap()).unwrap();
        assert_eq!(again.actor_job(), aware.actor_job());
        // It starts quiet: the fresh attacker's log std is the quiet start's,
        // a plain attacker's the fresh policy's 0.
        let start = |j: &JobConfig| {
            slot_setup(j, Slot::Trained)
                .unwrap()
                .initial
                .map(|m| m.log_std)
        };
        assert_eq!(start(&aware), Some(vec![QUIET_START_LOG_STD; 2]));
        let plain = JobConfig::from_toml(
            "kind = \"adversary\"\nvariant = \"state-aware\"\nvictim = \"v.safetensors\"\n",
        )
        .unwrap();
        assert_eq!(start(&plain), None);

        let refused = |r: Result<JobConfig, String>, what: &str| {
            let e = r.unwrap_err();
            assert!(e.contains(what), "{e} (wanted {what})");
        };
        refused(
            job("state-aware", "adversary", "car.safetensors", "1"),
            "watches the car robot",
        );
        refused(
            job("state-aware", "adversary", "junk.safetensors", "1"),
            "junk.safetensors",
        );
        refused(
            job("state-aware", "adversary", "none.safetensors", "1"),
            "cannot read the detector",
        );
        refused(
            job("state-aware", "adversary", "point.safetensors", "-1"),
            "statistic_weight",
        );
        refused(
            job("tandem", "robust", "point.safetensors", "1"),
            "only to adversary jobs",
        );
        refused(
            JobConfig::from_toml(&format!(
                "kind = \"adversary\"\nvariant = \"state-aware\"\nvictim = \"v.safetensors\"\n\
                 [evasion]\ndetector = {:?}\ninitial_log_std = -9\n",
                point
            ))
            .map_err(|e| e.to_string()),
            "initial_log_std",
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
