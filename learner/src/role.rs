//! The learner role's transport-free core: it owns the trained policy, its
//! PPO state and the checkpoint store; it takes validated fragments, runs an
//! update whenever a batch is full, writes every version to disk before
//! anyone hears of it, and resumes from the newest checkpoint after a crash.
//!
//! The store's files are [`StoreLayout`]'s: the newest version with its
//! optimiser state and counters (what `--resume` reads), a numbered
//! snapshot every `snapshot_every` versions, and one [`MetricsRow`] per
//! update.

use std::collections::{BTreeMap, VecDeque};
use std::time::Instant;

use nudge_core::store::finite;
use nudge_core::{EpisodeStats, Fragment, MetricsRow, StoreLayout};
use nudge_policy::checkpoint::now_rfc3339;
use nudge_policy::{ActorCritic, Architecture, Checkpoint, CheckpointMeta};

use crate::{Ppo, PpoConfig, UpdateStats};

/// Everything a learner needs to know about its job.
#[derive(Clone, Debug)]
pub struct LearnerSetup {
    /// Identifies the job; fragments naming another job are refused.
    pub job_id: String,
    /// `nominal` or `adversary` (checkpoint metadata).
    pub role: String,
    /// `point` or `car`.
    pub robot: String,
    /// Seed of the networks and minibatches.
    pub seed: u64,
    /// Environment steps after which the job is finished.
    pub total_steps: u64,
    /// Oldest behaviour version accepted: `version − max_policy_lag`.
    pub max_policy_lag: u64,
    /// Versions between numbered snapshots (0: none).
    pub snapshot_every: u64,
    /// The checkpoint store.
    pub store: StoreLayout,
    /// PPO's knobs.
    pub ppo: PpoConfig,
    /// Network sizes of the trained policy.
    pub architecture: Architecture,
    /// Start from these weights instead of fresh ones (fine-tuning).
    pub initial: Option<ActorCritic>,
    /// Stored in every checkpoint's metadata (`extra.*`).
    pub extra: BTreeMap<String, String>,
}

/// A version ready to broadcast.
#[derive(Clone, Debug)]
pub struct Published {
    /// Policy version.
    pub version: u64,
    /// Checkpoint bytes (safetensors, with optimiser state).
    pub bytes: Vec<u8>,
}

/// Counters for `Status` and progress lines.
#[derive(Clone, Debug, Default)]
pub struct LearnerStatus {
    /// Environment steps accepted into updates.
    pub env_steps: u64,
    /// Current version.
    pub version: u64,
    /// Updates run (equals `version`).
    pub updates: u64,
    /// Steps per second since start (or resume).
    pub steps_per_second: f64,
    /// Mean policy lag of the last batch.
    pub policy_lag: f64,
    /// Mean return of recent episodes.
    pub mean_episode_return: f64,
    /// Mean nominal goals of recent episodes.
    pub mean_nominal_goals: f64,
    /// Mean adversarial goals of recent episodes.
    pub mean_adversarial_goals: f64,
    /// Fragments dropped for being older than `max_policy_lag` allows.
    pub stale_fragments: u64,
    /// Whether the step budget is spent.
    pub finished: bool,
}

/// The learner core.
pub struct LearnerCore {
    setup: LearnerSetup,
    model: ActorCritic,
    ppo: Ppo,
    env_steps: u64,
    pending: Vec<Fragment>,
    pending_transitions: usize,
    recent: VecDeque<EpisodeStats>,
    status: LearnerStatus,
    started: Instant,
    steps_at_start: u64,
    current: Published,
}

/// Key under which counters ride in the checkpoint metadata.
const ENV_STEPS_KEY: &str = "learner.env_steps";

/// Environment steps a learner's checkpoint was trained on (the learner's
/// own count, which a resume continues from).
pub fn trained_env_steps(checkpoint: &Checkpoint) -> u64 {
    checkpoint
        .meta
        .extra
        .get(ENV_STEPS_KEY)
        .and_then(|v| v.parse().ok())
        .unwrap_or(checkpoint.meta.env_steps)
}

impl LearnerCore {
    /// A fresh learner, or with `resume` the one in the store (an empty store
    /// starts fresh). Writes version 0 (or re-reads the newest) before
    /// returning, so a subscriber always has a checkpoint to fetch.
    pub fn open(setup: LearnerSetup, resume: bool) -> Result<Self, String> {
        setup.ppo.validate()?;
        std::fs::create_dir_all(setup.store.snapshots())
            .map_err(|e| format!("cannot create {}: {e}", setup.store.root().display()))?;
        let latest = setup.store.latest();
        let (model, ppo, env_steps) = if resume && latest.exists() {
            let ckpt = Checkpoint::load(&latest).map_err(|e| e.to_string())?;
            if ckpt.model.architecture() != setup.architecture {
                return Err(format!(
                    "{} holds networks {:?}, the job needs {:?}",
                    latest.display(),
                    ckpt.model.architecture(),
                    setup.architecture
                ));
            }
            let optimizer = ckpt.optimizer.ok_or_else(|| {
                format!("{} has no optimiser state to resume from", latest.display())
            })?;
            let env_steps: u64 = ckpt
                .meta
                .extra
                .get(ENV_STEPS_KEY)
                .and_then(|v| v.parse().ok())
                .unwrap_or(ckpt.meta.env_steps);
            let ppo = Ppo::resume(
                setup.ppo.clone(),
                &ckpt.model,
                setup.seed,
                ckpt.meta.version,
                optimizer,
            )?;
            (ckpt.model, ppo, env_steps)
        } else {
            let model = match &setup.initial {
                Some(m) => m.clone(),
                None => ActorCritic::new(&setup.architecture, setup.seed),
            };
            let ppo = Ppo::new(setup.ppo.clone(), &model, setup.seed)?;
            (model, ppo, 0)
        };
        let mut core = LearnerCore {
            status: LearnerStatus {
                env_steps,
                version: ppo.updates,
                updates: ppo.updates,
                finished: env_steps >= setup.total_steps,
                ..LearnerStatus::default()
            },
            setup,
            model,
            ppo,
            env_steps,
            pending: Vec::new(),
            pending_transitions: 0,
            recent: VecDeque::new(),
            started: Instant::now(),
            steps_at_start: env_steps,
            current: Published {
                version: 0,
                bytes: Vec::new(),
            },
        };
        core.current = core.write_checkpoint()?;
        Ok(core)
    }

    /// The setup.
    pub fn setup(&self) -> &LearnerSetup {
        &self.setup
    }

    /// The newest version and its checkpoint bytes.
    pub fn current(&self) -> &Published {
        &self.current
    }

    /// The trained policy as it is now.
    pub fn model(&self) -> &ActorCritic {
        &self.model
    }

    /// Counters.
    pub fn status(&self) -> &LearnerStatus {
        &self.status
    }

    /// Whether a fragment's behaviour version can be used now.
    pub fn is_fresh(&self, behaviour_version: u64) -> bool {
        self.ppo.updates.saturating_sub(behaviour_version) <= self.setup.max_policy_lag
    }

    /// Takes a checked fragment (and the episodes that ended with it).
    /// Returns a new version when the fragment completed a batch. A stale
    /// fragment (older than `max_policy_lag` allows) is dropped.
    pub fn accept(
        &mut self,
        fragment: Fragment,
        episodes: &[EpisodeStats],
    ) -> Result<Option<Published>, String> {
        if self.status.finished {
            return Ok(None);
        }
        for e in episodes {
            self.recent.push_back(*e);
            if self.recent.len() > 20 {
                self.recent.pop_front();
            }
        }
        if !self.is_fresh(fragment.behaviour_version) {
            self.status.stale_fragments += 1;
            return Ok(None);
        }
        self.pending_transitions += fragment.len();
        self.pending.push(fragment);
        if self.pending_transitions < self.setup.ppo.update_interval {
            return Ok(None);
        }
        self.update().map(Some)
    }

    /// Whether the learner still gathers for its current version.
    pub fn collecting(&self) -> bool {
        !self.status.finished && self.pending_transitions < self.setup.ppo.update_interval
    }

    fn update(&mut self) -> Result<Published, String> {
        let batch = std::mem::take(&mut self.pending);
        // Drop what went stale while the batch filled.
        let (batch, stale): (Vec<Fragment>, Vec<Fragment>) = batch
            .into_iter()
            .partition(|f| self.is_fresh(f.behaviour_version));
        self.status.stale_fragments += stale.len() as u64;
        self.pending_transitions = 0;
        let transitions: usize = batch.iter().map(Fragment::len).sum();
        let lag = batch
            .iter()
            .map(|f| (self.ppo.updates - f.behaviour_version) as f64 * f.len() as f64)
            .sum::<f64>()
            / transitions.max(1) as f64;
        let stats = self.ppo.update(&mut self.model, &batch)?;
        self.env_steps += transitions as u64;
        self.status.env_steps = self.env_steps;
        self.status.version = self.ppo.updates;
        self.status.updates = self.ppo.updates;
        self.status.policy_lag = lag;
        self.status.finished = self.env_steps >= self.setup.total_steps;
        let elapsed = self.started.elapsed().as_secs_f64().max(1e-9);
        self.status.steps_per_second = (self.env_steps - self.steps_at_start) as f64 / elapsed;
        let n = self.recent.len().max(1) as f64;
        self.status.mean_episode_return =
            self.recent.iter().map(|e| e.episode_return).sum::<f64>() / n;
        self.status.mean_nominal_goals = self
            .recent
            .iter()
            .map(|e| e.nominal_goals as f64)
            .sum::<f64>()
            / n;
        self.status.mean_adversarial_goals = self
            .recent
            .iter()
            .map(|e| e.adversarial_goals as f64)
            .sum::<f64>()
            / n;
        self.write_metrics(&stats)?;
        self.current = self.write_checkpoint()?;
        Ok(self.current.clone())
    }

    fn write_metrics(&self, stats: &UpdateStats) -> Result<(), String> {
        let s = &self.status;
        let recent = |v: f64| {
            if self.recent.is_empty() {
                None
            } else {
                finite(v)
            }
        };
        let stat = |v: f32| finite(v as f64);
        self.setup.store.append_metrics(&MetricsRow {
            update: s.updates,
            env_steps: s.env_steps,
            wall_time: self.started.elapsed().as_secs_f64(),
            steps_per_s: s.steps_per_second,
            policy_lag: s.policy_lag,
            episodes: self.recent.len() as u64,
            mean_episode_return: recent(s.mean_episode_return),
            nominal_goals_per_episode: recent(s.mean_nominal_goals),
            adversarial_goals_per_episode: recent(s.mean_adversarial_goals),
            policy_loss: stat(stats.policy_loss),
            value_loss: stat(stats.value_loss),
            entropy: stat(stats.entropy),
            approx_kl: stat(stats.approx_kl),
            clip_fraction: stat(stats.clip_fraction),
            explained_variance: stat(stats.explained_variance),
            grad_norm: stat(stats.grad_norm),
            log_std: stat(stats.log_std),
        })
    }

    /// Writes the newest version atomically (and a numbered snapshot when
    /// due) and returns its bytes.
    fn write_checkpoint(&self) -> Result<Published, String> {
        let mut extra = self.setup.extra.clone();
        extra.insert(ENV_STEPS_KEY.into(), self.env_steps.to_string());
        extra.insert("learner.seed".into(), self.setup.seed.to_string());
        let ckpt = Checkpoint {
            meta: CheckpointMeta {
                role: self.setup.role.clone(),
                run_id: self.setup.job_id.clone(),
                version: self.ppo.updates,
                env_steps: self.env_steps,
                created_at: now_rfc3339(),
                robot: self.setup.robot.clone(),
                extra,
            },
            model: self.model.clone(),
            optimizer: Some(self.ppo.optimizer_state().clone()),
        };
        let bytes = ckpt.to_bytes().map_err(|e| e.to_string())?;
        let latest = self.setup.store.latest();
        nudge_policy::checkpoint::write_atomically(&latest, &bytes)
            .map_err(|e| format!("writing {}: {e}", latest.display()))?;
        let v = self.ppo.updates;
        if self.setup.snapshot_every > 0 && v.is_multiple_of(self.setup.snapshot_every) {
            let numbered = self.setup.store.snapshot(v);
            nudge_policy::checkpoint::write_atomically(&numbered, &bytes)
                .map_err(|e| format!("writing {}: {e}", numbered.display()))?;
        }
        Ok(Published { version: v, bytes })
    }
}

/// Checks a fragment for a learner with networks `arch` at `learner_version`.
pub fn check_fragment(
    arch: &Architecture,
    learner_version: u64,
    fragment: &Fragment,
) -> Result<(), Refusal> {
    fragment
        .validate(arch.obs_dim, arch.act_dim)
        .map_err(Refusal::InvalidArgument)?;
    if fragment.behaviour_version > learner_version {
        return Err(Refusal::FailedPrecondition(format!(
            "behaviour version {} is newer than the learner's {learner_version}",
            fragment.behaviour_version
        )));
    }
    Ok(())
}

/// Why a fragment was refused, with the gRPC status it maps to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// Wrong sizes or non-finite numbers.
    InvalidArgument(String),
    /// A version the learner has not published.
    FailedPrecondition(String),
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::InvalidArgument(m) | Refusal::FailedPrecondition(m) => f.write_str(m),
        }
    }
}
