//! A run's checkpoint store: which file is where ([`StoreLayout`]), and the
//! one record the learner appends per update ([`MetricsRow`]), written and
//! read here only.
//!
//! ```text
//! STORE/
//!   job.toml                     the job that trains here
//!   checkpoint.safetensors       the newest version (what --resume reads)
//!   checkpoints/v000100.safetensors   numbered snapshots
//!   metrics.jsonl                one MetricsRow per update
//!   actor_seeds.json             the seed index each actor id was given
//!   tensorboard/                 the metrics log as TensorBoard event files
//!   adversary/                   π_adv's own store in tandem defence jobs
//! ```

use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::CoreError;

mod lock;
pub mod tensorboard;

pub use lock::{ClaimCheck, LOCK_REFRESH, LOCK_STALE_AFTER, StoreLock, host_name};

/// The files of one run's store.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StoreLayout {
    root: PathBuf,
}

impl StoreLayout {
    /// The newest checkpoint's file name.
    pub const LATEST: &'static str = "checkpoint.safetensors";

    /// The store at `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        StoreLayout { root: root.into() }
    }

    /// The store's folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The newest version, with optimiser state: what `--resume` reads.
    pub fn latest(&self) -> PathBuf {
        self.root.join(Self::LATEST)
    }

    /// The folder of numbered snapshots.
    pub fn snapshots(&self) -> PathBuf {
        self.root.join("checkpoints")
    }

    /// The numbered snapshot of `version`.
    pub fn snapshot(&self, version: u64) -> PathBuf {
        self.snapshots().join(format!("v{version:06}.safetensors"))
    }

    /// `version`'s snapshot, or the newest checkpoint for version 0 (how
    /// the evaluator names a store's checkpoints).
    pub fn version(&self, version: u64) -> PathBuf {
        if version == 0 {
            self.latest()
        } else {
            self.snapshot(version)
        }
    }

    /// The metrics log.
    pub fn metrics(&self) -> PathBuf {
        self.root.join("metrics.jsonl")
    }

    /// The folder of TensorBoard event files (one per learner stint).
    pub fn tensorboard(&self) -> PathBuf {
        self.root.join("tensorboard")
    }

    /// The job file the learner wrote.
    pub fn job_file(&self) -> PathBuf {
        self.root.join("job.toml")
    }

    /// The seed indexes actor ids were given ([`ActorSeeds`]).
    pub fn actor_seeds(&self) -> PathBuf {
        self.root.join("actor_seeds.json")
    }

    /// The seed book of the store; none yet (a new store) is empty. A book
    /// that does not read is an error: handing its indexes out again would
    /// give two actors one seed.
    pub fn read_actor_seeds(&self) -> Result<ActorSeeds, CoreError> {
        let path = self.actor_seeds();
        match std::fs::read_to_string(&path) {
            Ok(text) => {
                let mut seeds: ActorSeeds =
                    serde_json::from_str(&text).map_err(|source| CoreError::Record {
                        context: path.display().to_string(),
                        source,
                    })?;
                // Never hand out an index the book lists.
                let listed = seeds.actors.values().max().map_or(0, |m| m + 1);
                seeds.next_seed_index = seeds.next_seed_index.max(listed);
                Ok(seeds)
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(ActorSeeds::default()),
            Err(e) => Err(crate::io(format!("cannot read {}", path.display()))(e).into()),
        }
    }

    /// Writes the seed book whole (a temporary file renamed over the old
    /// one, so a learner killed mid-write leaves the old book).
    pub fn write_actor_seeds(&self, seeds: &ActorSeeds) -> Result<(), CoreError> {
        let path = self.actor_seeds();
        let text = serde_json::to_string(seeds).map_err(|source| CoreError::Record {
            context: path.display().to_string(),
            source,
        })?;
        let temporary = self.root.join("actor_seeds.json.new");
        std::fs::write(&temporary, text)
            .and_then(|()| std::fs::rename(&temporary, &path))
            .map_err(crate::io(format!("writing {}", path.display())))?;
        Ok(())
    }

    /// π_adv's store inside a tandem defence job's store.
    pub fn adversary(&self) -> StoreLayout {
        StoreLayout::new(self.root.join("adversary"))
    }

    /// Appends one row to the metrics log.
    pub fn append_metrics(&self, row: &MetricsRow) -> Result<(), CoreError> {
        let path = self.metrics();
        let mut line = serde_json::to_string(row).map_err(|source| CoreError::Record {
            context: format!("update {}'s metrics", row.update),
            source,
        })?;
        line.push('\n');
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .and_then(|mut f| f.write_all(line.as_bytes()))
            .map_err(crate::io(format!("writing {}", path.display())))?;
        Ok(())
    }

    /// Every row of the metrics log, in order; a missing log is empty, and
    /// a torn last line (a learner killed mid-write) is skipped.
    pub fn read_metrics(&self) -> Result<Vec<MetricsRow>, CoreError> {
        let path = self.metrics();
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(crate::io(format!("cannot read {}", path.display()))(e).into()),
        };
        let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        let mut rows = Vec::with_capacity(lines.len());
        for (i, line) in lines.iter().enumerate() {
            match serde_json::from_str::<MetricsRow>(line) {
                Ok(row) => rows.push(row),
                Err(_) if i + 1 == lines.len() => {}
                Err(source) => {
                    return Err(CoreError::Record {
                        context: format!("{} line {}", path.display(), i + 1),
                        source,
                    });
                }
            }
        }
        Ok(rows)
    }
}

/// Which seed index each actor id was given, kept in the store so that a
/// restarted learner gives a returning id its index again and a new id one
/// never given before: actors that outlive a learner keep the seeds they
/// play with, and no two share one.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActorSeeds {
    /// The index the next new id gets (above every index ever given, also
    /// those of ids no longer listed).
    pub next_seed_index: u64,
    /// Ids and their indexes (at most [`ActorSeeds::MAX_IDS`]).
    pub actors: std::collections::BTreeMap<String, u64>,
}

impl ActorSeeds {
    /// Most ids the book lists: a client inventing ids grows it no
    /// further (new ids beyond it still get fresh indexes, unlisted).
    pub const MAX_IDS: usize = 4096;

    /// The index of `actor_id`, giving it the next one if it has none;
    /// `true` when the id was added to the list (and the book should be
    /// written). Past [`ActorSeeds::MAX_IDS`] a new id still gets a fresh
    /// index, in memory only: a client inventing ids costs no writes.
    pub fn index_of(&mut self, actor_id: &str) -> (u64, bool) {
        if let Some(&index) = self.actors.get(actor_id) {
            return (index, false);
        }
        let index = self.next_seed_index;
        self.next_seed_index += 1;
        if self.actors.len() >= Self::MAX_IDS {
            return (index, false);
        }
        self.actors.insert(actor_id.to_string(), index);
        (index, true)
    }
}

impl StoreLayout {
    /// The last complete row of the metrics log, read from its tail (cheap
    /// on a long log; for progress lines).
    pub fn last_metrics(&self) -> Option<MetricsRow> {
        use std::io::{Read as _, Seek as _, SeekFrom};
        let mut f = std::fs::File::open(self.metrics()).ok()?;
        let len = f.metadata().map(|m| m.len()).unwrap_or(0);
        f.seek(SeekFrom::Start(len.saturating_sub(4096))).ok()?;
        let mut tail = String::new();
        f.read_to_string(&mut tail).ok()?;
        tail.lines()
            .rev()
            .find_map(|l| serde_json::from_str::<MetricsRow>(l).ok())
    }
}

/// One update of a training run, as `metrics.jsonl` holds it. Values that
/// were not finite (or not measured yet, such as returns before the first
/// episode ends) are `null` in the file and `None` here.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MetricsRow {
    /// Updates so far (the new version).
    pub update: u64,
    /// Environment steps used by updates so far.
    pub env_steps: u64,
    /// Seconds since this stint of the learner started.
    pub wall_time: f64,
    /// Environment steps per second in this stint.
    pub steps_per_s: f64,
    /// Mean policy lag of the batch, weighted by transitions.
    pub policy_lag: f64,
    /// Episodes the recent means are over.
    pub episodes: u64,
    /// Mean return of recent episodes.
    pub mean_episode_return: Option<f64>,
    /// Mean nominal goals of recent episodes.
    pub nominal_goals_per_episode: Option<f64>,
    /// Mean adversarial goals of recent episodes.
    pub adversarial_goals_per_episode: Option<f64>,
    /// PPO's clipped surrogate loss.
    pub policy_loss: Option<f64>,
    /// The value function's loss.
    pub value_loss: Option<f64>,
    /// The policy's entropy.
    pub entropy: Option<f64>,
    /// Approximate KL between the old and new policy.
    pub approx_kl: Option<f64>,
    /// Share of samples whose ratio was clipped.
    pub clip_fraction: Option<f64>,
    /// Explained variance of the value function.
    pub explained_variance: Option<f64>,
    /// Gradient norm before clipping.
    pub grad_norm: Option<f64>,
    /// Mean log std of the policy.
    pub log_std: Option<f64>,
    /// Fragments dropped so far for being older than `max_policy_lag` allows.
    #[serde(default)]
    pub stale_fragments: u64,
    /// Batches dropped so far because the update left a non-finite state.
    #[serde(default)]
    pub refused_updates: u64,
}

impl MetricsRow {
    /// Every column that holds a number, by its name in `metrics.jsonl`
    /// (the TensorBoard scalars of the row; columns not measured yet are
    /// left out).
    pub fn scalars(&self) -> Vec<(String, f64)> {
        let Ok(serde_json::Value::Object(columns)) = serde_json::to_value(self) else {
            return Vec::new();
        };
        columns
            .into_iter()
            .filter_map(|(name, value)| value.as_f64().map(|v| (name, v)))
            .collect()
    }
}

/// A column of the metrics log that charts and reports read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// Mean return of recent episodes.
    EpisodeReturn,
    /// Mean nominal goals of recent episodes.
    NominalGoals,
    /// Mean adversarial goals of recent episodes.
    AdversarialGoals,
    /// Mean policy lag of the batch.
    PolicyLag,
    /// PPO's clipped surrogate loss.
    PolicyLoss,
    /// The value loss.
    ValueLoss,
    /// Approximate KL.
    ApproxKl,
    /// Clip fraction.
    ClipFraction,
    /// Mean log std.
    LogStd,
    /// Explained variance.
    ExplainedVariance,
}

impl Metric {
    /// Every column `nudge plot` draws, in its order.
    pub const PLOTTED: [Metric; 10] = [
        Metric::EpisodeReturn,
        Metric::NominalGoals,
        Metric::AdversarialGoals,
        Metric::PolicyLag,
        Metric::PolicyLoss,
        Metric::ValueLoss,
        Metric::ApproxKl,
        Metric::ClipFraction,
        Metric::LogStd,
        Metric::ExplainedVariance,
    ];

    /// A chart title.
    pub fn title(self) -> &'static str {
        match self {
            Metric::EpisodeReturn => "mean episode return (recent episodes)",
            Metric::NominalGoals => "nominal goals per episode",
            Metric::AdversarialGoals => "adversarial goals per episode (attack jobs)",
            Metric::PolicyLag => "policy lag (versions)",
            Metric::PolicyLoss => "policy loss (clipped surrogate)",
            Metric::ValueLoss => "value loss",
            Metric::ApproxKl => "approx KL",
            Metric::ClipFraction => "clip fraction",
            Metric::LogStd => "mean log std",
            Metric::ExplainedVariance => "explained variance",
        }
    }

    /// The value in `row`, if it has one.
    pub fn of(self, row: &MetricsRow) -> Option<f64> {
        match self {
            Metric::EpisodeReturn => row.mean_episode_return,
            Metric::NominalGoals => row.nominal_goals_per_episode,
            Metric::AdversarialGoals => row.adversarial_goals_per_episode,
            Metric::PolicyLag => Some(row.policy_lag),
            Metric::PolicyLoss => row.policy_loss,
            Metric::ValueLoss => row.value_loss,
            Metric::ApproxKl => row.approx_kl,
            Metric::ClipFraction => row.clip_fraction,
            Metric::LogStd => row.log_std,
            Metric::ExplainedVariance => row.explained_variance,
        }
    }

    /// `(env steps, value)` for every row that has a value.
    pub fn curve(self, rows: &[MetricsRow]) -> Vec<(f64, f64)> {
        rows.iter()
            .filter_map(|r| Some((r.env_steps as f64, self.of(r)?)))
            .collect()
    }
}

/// `Some(v)` for a finite value, `None` otherwise (how the log spells "no value").
pub fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_seed_book_gives_each_id_one_index_and_never_one_twice() {
        let mut seeds = ActorSeeds::default();
        assert_eq!(seeds.index_of("a"), (0, true));
        assert_eq!(seeds.index_of("b"), (1, true));
        assert_eq!(seeds.index_of("a"), (0, false));
        for i in 2..ActorSeeds::MAX_IDS {
            seeds.index_of(&format!("id{i}"));
        }
        // Past the list's bound: a fresh index, nothing to write.
        let (index, listed) = seeds.index_of("one-too-many");
        assert_eq!((index, listed), (ActorSeeds::MAX_IDS as u64, false));
        assert_eq!(seeds.actors.len(), ActorSeeds::MAX_IDS);
        assert_eq!(seeds.index_of("another").0, index + 1);

        let root = std::env::temp_dir().join(format!("nudge-seed-book-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let store = StoreLayout::new(&root);
        assert_eq!(store.read_actor_seeds().unwrap(), ActorSeeds::default());
        // A book whose counter lags its list never hands a listed index out.
        std::fs::write(
            store.actor_seeds(),
            r#"{"next_seed_index":0,"actors":{"a":5}}"#,
        )
        .unwrap();
        let mut read = store.read_actor_seeds().unwrap();
        assert_eq!(read.index_of("b").0, 6);
        store.write_actor_seeds(&read).unwrap();
        assert_eq!(store.read_actor_seeds().unwrap(), read);
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn layout_names_every_file() {
        let s = StoreLayout::new("runs/x");
        assert_eq!(s.latest(), Path::new("runs/x/checkpoint.safetensors"));
        assert_eq!(
            s.snapshot(123),
            Path::new("runs/x/checkpoints/v000123.safetensors")
        );
        assert_eq!(s.version(0), s.latest());
        assert_eq!(
            s.adversary().metrics(),
            Path::new("runs/x/adversary/metrics.jsonl")
        );
    }

    #[test]
    fn metrics_round_trip_and_read_older_logs() {
        let dir = std::env::temp_dir().join(format!("nudge-core-metrics-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let store = StoreLayout::new(&dir);
        assert!(store.read_metrics().unwrap().is_empty());
        let row = MetricsRow {
            update: 1,
            env_steps: 2048,
            mean_episode_return: finite(f64::NAN),
            log_std: Some(-0.5),
            ..MetricsRow::default()
        };
        store.append_metrics(&row).unwrap();
        // A line as the first learners wrote it, and a torn last line.
        let old = r#"{"update":2,"env_steps":4096,"wall_time":1.250,"steps_per_s":3276.8,"policy_lag":0.000,"episodes":0,"mean_episode_return":null,"nominal_goals_per_episode":null,"adversarial_goals_per_episode":null,"policy_loss":0.1,"value_loss":2,"entropy":2.8,"approx_kl":0.001,"clip_fraction":0,"explained_variance":null,"grad_norm":0.5,"log_std":0}"#;
        let mut text = std::fs::read_to_string(store.metrics()).unwrap();
        text.push_str(old);
        text.push_str("\n{\"update\":3,\"env_st");
        std::fs::write(store.metrics(), text).unwrap();
        let rows = store.read_metrics().unwrap();
        assert_eq!(
            store.last_metrics().map(|r| r.update),
            Some(2),
            "the torn line is skipped"
        );
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0], row);
        assert_eq!(rows[1].env_steps, 4096);
        assert_eq!(rows[1].explained_variance, None);
        assert_eq!(rows[1].value_loss, Some(2.0));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
