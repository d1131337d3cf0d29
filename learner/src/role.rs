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

use nudge_core::store::tensorboard::EventFile;
use nudge_core::store::{ClaimCheck, finite};
use nudge_core::{
    EpisodeStats, Fragment, MetricsRow, Robot, Role, StoreLayout, StoreLock, within_policy_lag,
};
use nudge_policy::checkpoint::now_rfc3339;
use nudge_policy::{ActorCritic, Architecture, Checkpoint, CheckpointMeta};

use crate::error::{LearnerError, invalid, io};
use crate::intake::{IntakeLimits, IntakeRules};
use crate::{Ppo, PpoConfig, UpdateStats};

/// Everything a learner needs to know about its job.
#[derive(Clone, Debug)]
pub struct LearnerSetup {
    /// Identifies the job; fragments naming another job are refused.
    pub job_id: String,
    /// π_nom or π_adv (checkpoint metadata).
    pub role: Role,
    /// The robot (checkpoint metadata).
    pub robot: Robot,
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
    /// Bounds on what actors may send.
    pub limits: IntakeLimits,
    /// The longest fragment a round of this job makes.
    pub max_fragment_length: usize,
    /// The env's episode limit.
    pub max_episode_length: u32,
    /// Threads of each update (1 or 2; the same result either way).
    pub threads: usize,
}

impl LearnerSetup {
    /// The rules a fragment is checked by while the learner is at `version`.
    pub fn intake_rules(&self, version: u64) -> IntakeRules<'_> {
        IntakeRules {
            architecture: &self.architecture,
            limits: &self.limits,
            max_fragment_length: self.max_fragment_length,
            max_episode_length: self.max_episode_length,
            learner_version: version,
            max_policy_lag: self.max_policy_lag,
        }
    }
}

/// The newest checkpoint of the store a learner can resume from, with its
/// PPO state and env steps; `None` for an empty store. A newest file that
/// does not load (torn, non-finite, of other sizes) is passed over, with a
/// warning, for the newest numbered snapshot that does.
type ResumePoint = Result<(ActorCritic, Ppo, u64), LearnerError>;

fn resume_point(setup: &LearnerSetup) -> Option<ResumePoint> {
    let mut candidates = vec![setup.store.latest()];
    let mut snapshots: Vec<std::path::PathBuf> = std::fs::read_dir(setup.store.snapshots())
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    snapshots.retain(|p| p.extension().is_some_and(|e| e == "safetensors"));
    snapshots.sort();
    candidates.extend(snapshots.into_iter().rev());
    candidates.retain(|p| p.exists());
    if candidates.is_empty() {
        return None;
    }
    let mut reasons = Vec::new();
    for path in &candidates {
        match resume_from(setup, path) {
            Ok(point) => {
                if !reasons.is_empty() {
                    tracing::warn!(
                        "resuming from {} (newer files are unusable: {})",
                        path.display(),
                        reasons.join("; ")
                    );
                }
                return Some(Ok(point));
            }
            Err(e) => reasons.push(e.to_string()),
        }
    }
    Some(Err(invalid(format!(
        "no checkpoint in {} can be resumed from: {}",
        setup.store.root().display(),
        reasons.join("; ")
    ))))
}

fn resume_from(
    setup: &LearnerSetup,
    path: &std::path::Path,
) -> Result<(ActorCritic, Ppo, u64), LearnerError> {
    let ckpt = Checkpoint::load(path)?;
    if ckpt.model.architecture() != setup.architecture {
        return Err(invalid(format!(
            "{} holds networks {:?}, the job needs {:?}",
            path.display(),
            ckpt.model.architecture(),
            setup.architecture
        )));
    }
    let optimizer = ckpt.optimizer.clone().ok_or_else(|| {
        invalid(format!(
            "{} has no optimiser state to resume from",
            path.display()
        ))
    })?;
    let env_steps = trained_env_steps(&ckpt);
    let ppo = Ppo::resume(
        setup.ppo.clone(),
        &ckpt.model,
        setup.seed,
        ckpt.meta.version,
        optimizer,
    )?;
    Ok((ckpt.model, ppo, env_steps))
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
    /// Batches dropped whole because their update left a non-finite state
    /// (never published nor written).
    pub refused_updates: u64,
    /// Fragments dropped because an update on them alone is non-finite
    /// (the rest of their batch is used).
    pub poisoned_fragments: u64,
    /// Why the store refuses the last update's files, while it does.
    pub store_error: Option<String>,
    /// Why the store's lock cannot be refreshed, while it cannot (the
    /// learner goes on; another host's learner may take the store over).
    pub lock_error: Option<String>,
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
    /// Who sent each pending fragment (an actor id), in `pending`'s order.
    pending_origins: Vec<String>,
    /// Senders of fragments dropped as poisoned, not yet taken.
    blamed: Vec<String>,
    pending_transitions: usize,
    recent: VecDeque<EpisodeStats>,
    status: LearnerStatus,
    started: Instant,
    steps_at_start: u64,
    current: Published,
    /// This learner's claim on its store, released when it is dropped.
    lock: StoreLock,
    /// An update the store has not taken yet.
    unpublished: Option<Unpublished>,
    /// The metrics log again as a TensorBoard event file, opened at the
    /// first update.
    tensorboard: TensorBoardLog,
}

/// This stint's TensorBoard event file. It is a second copy of
/// `metrics.jsonl`: when it cannot be written the learner says so once and
/// trains on without it.
enum TensorBoardLog {
    NotOpened,
    Open(EventFile),
    Failed,
}

/// An update made in memory whose files are not written yet.
#[derive(Clone, Debug)]
struct Unpublished {
    stats: UpdateStats,
    metrics_written: bool,
}

/// What became of a fragment handed to [`LearnerCore::accept`].
#[derive(Clone, Debug, Default)]
pub struct Accepted {
    /// It went into the batch (false: it was stale, or the job is
    /// finished).
    pub taken: bool,
    /// The version its batch completed, when it completed one.
    pub published: Option<Published>,
}

/// Most single-fragment updates a learner runs to find the
/// fragments that poisoned an update.
pub const MAX_BLAME_PROBES: usize = 32;

/// The fragments (and their senders) whose `keep` is true.
fn keep(batch: Vec<Fragment>, origins: Vec<String>, keep: &[bool]) -> (Vec<Fragment>, Vec<String>) {
    batch
        .into_iter()
        .zip(origins)
        .zip(keep)
        .filter(|(_, k)| **k)
        .map(|(pair, _)| pair)
        .unzip()
}

/// The senders of the blamed fragments, once per fragment.
fn poisoned_origins(origins: &[String], blamed: &[bool]) -> Vec<String> {
    origins
        .iter()
        .zip(blamed)
        .filter(|(_, b)| **b)
        .map(|(o, _)| o.clone())
        .collect()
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
    pub fn open(setup: LearnerSetup, resume: bool) -> Result<Self, LearnerError> {
        setup.ppo.validate()?;
        setup.limits.validate()?;
        let lock = setup.store.lock()?;
        std::fs::create_dir_all(setup.store.snapshots()).map_err(io(format!(
            "cannot create {}",
            setup.store.root().display()
        )))?;
        if !resume {
            // A fresh run numbers its actors' seeds from 0 again (the seed
            // book is what a resumed run keeps).
            match std::fs::remove_file(setup.store.actor_seeds()) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(io(format!(
                        "cannot remove {}",
                        setup.store.actor_seeds().display()
                    ))(e)
                    .into());
                }
                _ => {}
            }
        }
        let (model, mut ppo, env_steps) = match resume.then(|| resume_point(&setup)).flatten() {
            Some(point) => point?,
            None => {
                let model = match &setup.initial {
                    Some(m) => m.clone(),
                    None => ActorCritic::new(&setup.architecture, setup.seed),
                };
                let ppo = Ppo::new(setup.ppo.clone(), &model, setup.seed)?;
                (model, ppo, 0)
            }
        };
        ppo.set_threads(setup.threads)?;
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
            pending_origins: Vec::new(),
            blamed: Vec::new(),
            pending_transitions: 0,
            recent: VecDeque::new(),
            started: Instant::now(),
            steps_at_start: env_steps,
            current: Published {
                version: 0,
                bytes: Vec::new(),
            },
            lock,
            unpublished: None,
            tensorboard: TensorBoardLog::NotOpened,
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
        within_policy_lag(
            self.ppo.updates,
            behaviour_version,
            self.setup.max_policy_lag,
        )
    }

    /// Takes a checked fragment (and the episodes that ended with it),
    /// sent by `origin` (an actor id: whom a poisoned update is blamed
    /// on). It completes a batch or waits in it; a stale fragment (older
    /// than `max_policy_lag` allows) is dropped, and so is any fragment
    /// once the job is finished.
    pub fn accept(
        &mut self,
        fragment: Fragment,
        episodes: &[EpisodeStats],
        origin: &str,
    ) -> Result<Accepted, LearnerError> {
        if self.status.finished {
            return Ok(Accepted::default());
        }
        if self.unpublished.is_some() {
            return Err(LearnerError::Unpublished);
        }
        for e in episodes {
            self.recent.push_back(*e);
            if self.recent.len() > 20 {
                self.recent.pop_front();
            }
        }
        if !self.is_fresh(fragment.behaviour_version) {
            self.status.stale_fragments += 1;
            return Ok(Accepted::default());
        }
        self.pending_transitions += fragment.len();
        self.pending.push(fragment);
        self.pending_origins.push(origin.to_owned());
        if self.pending_transitions < self.setup.ppo.update_interval {
            return Ok(Accepted {
                taken: true,
                ..Accepted::default()
            });
        }
        let published = self.update()?;
        Ok(Accepted {
            taken: true,
            published,
        })
    }

    /// Counts `n` fragments refused at intake for being too old.
    pub fn count_stale(&mut self, n: u64) {
        self.status.stale_fragments += n;
    }

    /// Whether the learner still gathers for its current version.
    pub fn collecting(&self) -> bool {
        !self.status.finished && self.pending_transitions < self.setup.ppo.update_interval
    }

    /// Runs the update of the full batch. An update that leaves any weight
    /// or optimiser moment non-finite (an absurd action, log-probability or
    /// reward can) is undone: that state is never published nor written.
    /// The fragments that poison an update on their own are then found
    /// ([`LearnerCore::blame`]) and dropped, and the update runs again on
    /// the rest; their senders are returned. Only when that fails too is
    /// the whole batch dropped. The senders of dropped fragments wait in
    /// [`LearnerCore::take_blamed`].
    fn update(&mut self) -> Result<Option<Published>, LearnerError> {
        let batch = std::mem::take(&mut self.pending);
        let origins = std::mem::take(&mut self.pending_origins);
        // Drop what went stale while the batch filled.
        let fresh: Vec<bool> = batch
            .iter()
            .map(|f| self.is_fresh(f.behaviour_version))
            .collect();
        let (mut batch, mut origins) = keep(batch, origins, &fresh);
        self.status.stale_fragments += fresh.iter().filter(|&&f| !f).count() as u64;
        self.pending_transitions = 0;
        let before = (self.model.clone(), self.ppo.snapshot());
        let mut stats = self.ppo.update(&mut self.model, &batch)?;
        if !self.state_is_finite() {
            self.model = before.0.clone();
            self.ppo.restore(before.1.clone());
            let blamed = self.blame(&batch)?;
            let transitions: usize = batch.iter().map(Fragment::len).sum();
            let clean: Vec<bool> = blamed.iter().map(|&b| !b).collect();
            let dropped = blamed.iter().filter(|&&b| b).count();
            self.blamed.extend(poisoned_origins(&origins, &blamed));
            if dropped == 0 || dropped == batch.len() {
                self.refuse_batch(transitions, &origins, &blamed);
                return Ok(None);
            }
            let senders = poisoned_origins(&origins, &blamed).join(", ");
            (batch, origins) = keep(batch, origins, &clean);
            self.status.poisoned_fragments += dropped as u64;
            tracing::warn!(
                "update {} left a non-finite state; {dropped} fragment(s) that do so on their own are dropped (from {senders}), the other {} go on",
                self.ppo.updates + 1,
                batch.len()
            );
            stats = self.ppo.update(&mut self.model, &batch)?;
            if !self.state_is_finite() {
                self.model = before.0;
                self.ppo.restore(before.1);
                let transitions: usize = batch.iter().map(Fragment::len).sum();
                self.refuse_batch(transitions, &origins, &vec![false; batch.len()]);
                return Ok(None);
            }
        }
        let transitions: usize = batch.iter().map(Fragment::len).sum();
        let lag = batch
            .iter()
            .map(|f| (self.ppo.updates - 1 - f.behaviour_version) as f64 * f.len() as f64)
            .sum::<f64>()
            / transitions.max(1) as f64;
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
        self.unpublished = Some(Unpublished {
            stats,
            metrics_written: false,
        });
        self.publish().map(Some)
    }

    /// The senders of fragments updates dropped as poisoned since the last
    /// call, once per fragment: what the service counts against them.
    pub fn take_blamed(&mut self) -> Vec<String> {
        std::mem::take(&mut self.blamed)
    }

    fn state_is_finite(&self) -> bool {
        self.model.is_finite() && self.ppo.optimizer_state().is_finite()
    }

    /// Counts a batch dropped whole (its update stays non-finite).
    fn refuse_batch(&mut self, transitions: usize, origins: &[String], blamed: &[bool]) {
        self.status.refused_updates += 1;
        self.status.poisoned_fragments += blamed.iter().filter(|&&b| b).count() as u64;
        let mut senders: Vec<&str> = origins.iter().map(String::as_str).collect();
        senders.sort_unstable();
        senders.dedup();
        tracing::error!(
            "update {} left a non-finite state; its batch of {transitions} transitions (from {}) is dropped",
            self.ppo.updates + 1,
            senders.join(", ")
        );
    }

    /// Which fragments of `batch` make an update non-finite on their own:
    /// each is updated alone from the present state (then undone). At most
    /// [`MAX_BLAME_PROBES`] probes are run: a longer batch is probed in
    /// that many runs of consecutive fragments, and a run that poisons is
    /// blamed whole. The state is as it was when this returns.
    fn blame(&mut self, batch: &[Fragment]) -> Result<Vec<bool>, LearnerError> {
        let per_probe = batch.len().div_ceil(MAX_BLAME_PROBES).max(1);
        let mut blamed = vec![false; batch.len()];
        let state = self.ppo.snapshot();
        for (run, fragments) in batch.chunks(per_probe).enumerate() {
            let mut model = self.model.clone();
            self.ppo.update(&mut model, fragments)?;
            let finite = model.is_finite() && self.ppo.optimizer_state().is_finite();
            self.ppo.restore(state.clone());
            if !finite {
                let first = run * per_probe;
                blamed[first..first + fragments.len()].fill(true);
            }
        }
        Ok(blamed)
    }

    /// Writes the metrics row and the checkpoint of the update that
    /// [`LearnerCore::accept`] made but could not write (a full or
    /// read-only disk): what a learner calls, with a pause between tries,
    /// until the store takes it. `Ok(None)`: nothing was waiting.
    pub fn retry_publish(&mut self) -> Result<Option<Published>, LearnerError> {
        if self.unpublished.is_none() {
            return Ok(None);
        }
        self.publish().map(Some)
    }

    /// Refreshes the claim on the store (call every
    /// [`nudge_core::store::LOCK_REFRESH`]): [`ClaimCheck::Lost`] when
    /// another learner has taken the store over, after which this one must
    /// stop; [`ClaimCheck::CannotRefresh`] when the lock cannot be marked
    /// alive (say so, and try again).
    pub fn refresh_lock(&self) -> ClaimCheck {
        self.lock.refresh()
    }

    /// Writes the held update's metrics row and checkpoint; a refusal is
    /// [`LearnerError::StoreRefused`], and the update stays held. Before
    /// writing it checks that the store is still this learner's: a store
    /// another learner took over is [`LearnerError::LostStore`], and
    /// nothing is written.
    fn publish(&mut self) -> Result<Published, LearnerError> {
        if self.unpublished.is_none() {
            return Ok(self.current.clone());
        }
        if let ClaimCheck::Lost(why) = self.lock.check() {
            return Err(LearnerError::LostStore(why));
        }
        let Some(pending) = self.unpublished.take() else {
            return Ok(self.current.clone());
        };
        let version = self.ppo.updates;
        let refused = |source| LearnerError::StoreRefused {
            version,
            source: Box::new(source),
        };
        if !pending.metrics_written
            && let Err(e) = self.write_metrics(&pending.stats)
        {
            let e = refused(e);
            self.unpublished = Some(pending);
            return Err(e);
        }
        match self.write_checkpoint() {
            Ok(published) => {
                self.current = published;
                Ok(self.current.clone())
            }
            Err(e) => {
                let e = refused(e);
                self.unpublished = Some(Unpublished {
                    metrics_written: true,
                    ..pending
                });
                Err(e)
            }
        }
    }

    fn write_metrics(&mut self, stats: &UpdateStats) -> Result<(), LearnerError> {
        let s = &self.status;
        let recent = |v: f64| {
            if self.recent.is_empty() {
                None
            } else {
                finite(v)
            }
        };
        let stat = |v: f32| finite(v as f64);
        let row = MetricsRow {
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
            stale_fragments: s.stale_fragments,
            refused_updates: s.refused_updates,
        };
        self.setup.store.append_metrics(&row)?;
        self.write_tensorboard(&row);
        Ok(())
    }

    /// Appends `row` to this stint's TensorBoard event file, at its
    /// environment step (the x axis RL curves are read against).
    fn write_tensorboard(&mut self, row: &MetricsRow) {
        if let TensorBoardLog::NotOpened = self.tensorboard {
            self.tensorboard = match EventFile::create(&self.setup.store.tensorboard()) {
                Ok(events) => TensorBoardLog::Open(events),
                Err(e) => {
                    tracing::warn!("no TensorBoard events this stint: {e}");
                    TensorBoardLog::Failed
                }
            };
        }
        if let TensorBoardLog::Open(events) = &mut self.tensorboard
            && let Err(e) = events.write_scalars(row.env_steps, &row.scalars())
        {
            tracing::warn!("TensorBoard events stop here: {e}");
            self.tensorboard = TensorBoardLog::Failed;
        }
    }

    /// Writes the newest version atomically (and a numbered snapshot when
    /// due) and returns its bytes.
    fn write_checkpoint(&self) -> Result<Published, LearnerError> {
        let mut extra = self.setup.extra.clone();
        extra.insert(ENV_STEPS_KEY.into(), self.env_steps.to_string());
        extra.insert("learner.seed".into(), self.setup.seed.to_string());
        let ckpt = Checkpoint {
            meta: CheckpointMeta {
                role: self.setup.role,
                run_id: self.setup.job_id.clone(),
                version: self.ppo.updates,
                env_steps: self.env_steps,
                created_at: now_rfc3339(),
                robot: Some(self.setup.robot),
                extra,
            },
            model: self.model.clone(),
            optimizer: Some(self.ppo.optimizer_state().clone()),
        };
        let bytes = ckpt.to_bytes()?;
        let latest = self.setup.store.latest();
        nudge_policy::checkpoint::write_atomically(&latest, &bytes)
            .map_err(io(format!("writing {}", latest.display())))?;
        let v = self.ppo.updates;
        if self.setup.snapshot_every > 0 && v.is_multiple_of(self.setup.snapshot_every) {
            let numbered = self.setup.store.snapshot(v);
            nudge_policy::checkpoint::write_atomically(&numbered, &bytes)
                .map_err(io(format!("writing {}", numbered.display())))?;
        }
        Ok(Published { version: v, bytes })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(store: &std::path::Path) -> LearnerSetup {
        let ppo = PpoConfig {
            update_interval: 64,
            minibatch_size: 32,
            epochs: 1,
            ..PpoConfig::default()
        };
        LearnerSetup {
            job_id: "t".into(),
            role: Role::Nominal,
            robot: Robot::Point,
            seed: 1,
            total_steps: 1 << 40,
            max_policy_lag: 0,
            snapshot_every: 1,
            store: StoreLayout::new(store),
            ppo,
            architecture: Architecture::nominal(28, 2),
            initial: None,
            extra: BTreeMap::new(),
            limits: IntakeLimits::default(),
            max_fragment_length: 64,
            max_episode_length: 1000,
            threads: 1,
        }
    }

    fn batch(reward: f32) -> Fragment {
        Fragment {
            obs: (0..64 * 28).map(|i| (i as f32 * 0.37).sin()).collect(),
            actions: vec![0.2; 64 * 2],
            log_probs: vec![-1.8; 64],
            rewards: vec![reward; 64],
            terminated: false,
            truncated: false,
            bootstrap_obs: vec![0.0; 28],
            behaviour_version: 0,
        }
    }

    /// An update that drives Adam's moments to infinity is undone and
    /// never published; the next good batch updates as if it never came.
    #[test]
    fn a_non_finite_update_is_dropped_not_published() {
        let dir = std::env::temp_dir().join(format!("nudge-role-finite-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut core = LearnerCore::open(setup(&dir), false).unwrap();
        let before = core.model().clone();
        let refused = core.accept(batch(3e38), &[], "a").unwrap();
        assert!(refused.taken && refused.published.is_none());
        assert_eq!(core.take_blamed(), ["a"], "blamed on its one fragment");
        assert_eq!(core.status().version, 0);
        assert_eq!(core.status().refused_updates, 1);
        assert_eq!(core.model(), &before, "the model is as it was");
        let on_disk = Checkpoint::load(&core.setup().store.latest()).unwrap();
        assert!(on_disk.optimizer.unwrap().is_finite());
        let published = core
            .accept(batch(0.01), &[], "a")
            .unwrap()
            .published
            .expect("an update");
        assert_eq!(published.version, 1);
        assert!(core.model().is_finite());
        drop(core);
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Half of a batch: 32 transitions.
    fn half(action: f32, log_prob: f32) -> Fragment {
        let mut f = batch(0.01);
        f.obs.truncate(32 * 28);
        f.actions = vec![action; 32 * 2];
        f.log_probs = vec![log_prob; 32];
        f.rewards.truncate(32);
        f
    }

    /// A fragment that poisons an update on its own (an absurd action or
    /// log-probability) is dropped and blamed on its sender; the update
    /// runs on the rest of the batch, as it would have without it.
    #[test]
    fn a_poisoned_fragment_is_dropped_and_the_rest_of_its_batch_is_used() {
        for (action, log_prob) in [(3e38, -1.8), (0.2, -1000.0)] {
            let dir = std::env::temp_dir().join(format!(
                "nudge-role-poison-{}-{}",
                std::process::id(),
                log_prob as i32
            ));
            let _ = std::fs::remove_dir_all(&dir);
            let mut core = LearnerCore::open(setup(&dir), false).unwrap();
            let mut alone = LearnerCore::open(setup(&dir.join("alone")), false).unwrap();
            assert!(core.accept(half(0.2, -1.8), &[], "honest").unwrap().taken);
            let done = core.accept(half(action, log_prob), &[], "liar").unwrap();
            assert_eq!(core.take_blamed(), ["liar"]);
            let published = done.published.expect("the honest half updates");
            assert_eq!(published.version, 1);
            assert_eq!(core.status().refused_updates, 0);
            assert_eq!(core.status().poisoned_fragments, 1);
            assert_eq!(core.status().env_steps, 32, "only the honest half counts");
            assert!(core.model().is_finite());
            // The same update as the honest half alone makes.
            alone.setup.ppo.update_interval = 32;
            let by_itself = alone.accept(half(0.2, -1.8), &[], "honest").unwrap();
            assert_eq!(by_itself.published.map(|p| p.version), Some(1));
            assert_eq!(core.model(), alone.model());
            drop((core, alone));
            std::fs::remove_dir_all(&dir).ok();
        }
    }
}
