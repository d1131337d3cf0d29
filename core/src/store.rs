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
//!   adversary/                   π_adv's own store in tandem defence jobs
//! ```

use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::CoreError;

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

    /// The job file the learner wrote.
    pub fn job_file(&self) -> PathBuf {
        self.root.join("job.toml")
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
            .map_err(CoreError::io(format!("writing {}", path.display())))
    }

    /// Every row of the metrics log, in order; a missing log is empty, and
    /// a torn last line (a learner killed mid-write) is skipped.
    pub fn read_metrics(&self) -> Result<Vec<MetricsRow>, CoreError> {
        let path = self.metrics();
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(CoreError::io(format!("cannot read {}", path.display()))(e)),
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

/// An exclusive claim on a store, held by one learner: the file
/// `STORE/lock` names its owner's pid, host and a random nonce, and the
/// owner refreshes it ([`StoreLock::refresh`]) every [`LOCK_REFRESH`].
/// Dropping the claim removes the file. A claim is stale, and taken over,
/// when its owner is gone: on this host, no such process, or this very pid
/// in an earlier life (a container restarted: its learner is PID 1 again);
/// on another host (a container recreated, a store on a shared disk), not
/// refreshed for [`LOCK_STALE_AFTER`] — a learner finding such a claim
/// fresh waits for it to go stale. A live claim on this host is refused
/// at once.
#[derive(Debug)]
pub struct StoreLock {
    path: PathBuf,
    owner: String,
}

/// How often a learner refreshes its claim.
pub const LOCK_REFRESH: std::time::Duration = std::time::Duration::from_secs(10);
/// A claim from another host not refreshed for this long is stale.
pub const LOCK_STALE_AFTER: std::time::Duration = std::time::Duration::from_secs(30);

/// The lock files this process holds (so a second claim by the same
/// process is refused, while a claim under this pid that it does not hold
/// is an earlier life's).
static HELD: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn held() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    HELD.lock().unwrap_or_else(|e| e.into_inner())
}

/// A value telling this process's claims from an earlier life's under the
/// same pid and host.
fn nonce() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let on_stack = 0u8;
    format!(
        "{:x}",
        t ^ (&on_stack as *const u8 as usize as u128).rotate_left(64)
    )
}

/// What a lock file says, and how old it is.
struct Claim {
    pid: Option<u32>,
    host: String,
    age: std::time::Duration,
}

impl Claim {
    fn read(path: &Path) -> Claim {
        let held = std::fs::read_to_string(path).unwrap_or_default();
        let mut words = held.split_whitespace();
        let pid = words.next().and_then(|p| p.parse::<u32>().ok());
        let host = words.next().unwrap_or("").to_string();
        let age = std::fs::metadata(path)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .unwrap_or_default();
        Claim { pid, host, age }
    }
}

/// This machine's name (as the lock file records it, and actors name
/// themselves by default).
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "localhost".into())
}

/// Whether process `pid` of this host may still run (unknown: assume so).
fn alive(pid: u32) -> bool {
    let proc = Path::new("/proc");
    !proc.is_dir() || proc.join(pid.to_string()).exists()
}

impl StoreLayout {
    /// The lock file.
    pub fn lock_file(&self) -> PathBuf {
        self.root.join("lock")
    }

    /// Claims the store for this process, or says who holds it. A fresh
    /// claim from another host is waited for (at most [`LOCK_STALE_AFTER`]
    /// and a refresh) and taken over if it goes stale.
    pub fn lock(&self) -> Result<StoreLock, CoreError> {
        self.lock_waiting(LOCK_STALE_AFTER + LOCK_REFRESH)
    }

    /// [`StoreLayout::lock`], waiting at most `patience` for a fresh claim
    /// from another host to go stale.
    pub fn lock_waiting(&self, patience: std::time::Duration) -> Result<StoreLock, CoreError> {
        use std::io::Write as _;
        std::fs::create_dir_all(&self.root).map_err(CoreError::io(format!(
            "cannot create {}",
            self.root.display()
        )))?;
        let path = self.lock_file();
        let canonical = self.root.canonicalize().unwrap_or(self.root.clone());
        if held().contains(&canonical) {
            return Err(CoreError::Locked(format!(
                "the store {} is in use by the learner with pid {} on host {} (this process)",
                self.root.display(),
                std::process::id(),
                host_name()
            )));
        }
        let owner = format!("{} {} {}", std::process::id(), host_name(), nonce());
        let deadline = std::time::Instant::now() + patience;
        let mut said_waiting = false;
        let mut takeovers = 0;
        loop {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(format!("{owner}\n").as_bytes())
                        .and_then(|_| f.sync_all())
                        .map_err(CoreError::io(format!("cannot write {}", path.display())))?;
                    held().push(canonical);
                    return Ok(StoreLock { path, owner });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let claim = Claim::read(&path);
                    let here = claim.host == host_name();
                    let stale = match claim.pid {
                        // Torn or empty: a learner died while writing it.
                        None => true,
                        // An earlier life of this pid (not held by us: checked above).
                        Some(pid) if here && pid == std::process::id() => true,
                        Some(pid) if here => !alive(pid),
                        Some(_) => claim.age >= LOCK_STALE_AFTER,
                    };
                    if !stale {
                        let refused = format!(
                            "the store {} is in use by the learner with pid {} on host {} (its lock is {}, refreshed {:.0} s ago; remove it only if that learner is gone)",
                            self.root.display(),
                            claim.pid.map_or("?".to_string(), |p| p.to_string()),
                            claim.host,
                            path.display(),
                            claim.age.as_secs_f64()
                        );
                        if here || std::time::Instant::now() >= deadline {
                            return Err(CoreError::Locked(refused));
                        }
                        if !said_waiting {
                            eprintln!(
                                "{refused}: waiting up to {:?} for it to go stale",
                                LOCK_STALE_AFTER
                            );
                            said_waiting = true;
                        }
                        std::thread::sleep(std::time::Duration::from_secs(1));
                        continue;
                    }
                    takeovers += 1;
                    if takeovers > 3 {
                        return Err(CoreError::Locked(format!(
                            "cannot claim {}: another learner keeps taking it",
                            path.display()
                        )));
                    }
                    std::fs::remove_file(&path).map_err(CoreError::io(format!(
                        "cannot take over {}",
                        path.display()
                    )))?;
                }
                Err(e) => {
                    return Err(CoreError::io(format!("cannot create {}", path.display()))(
                        e,
                    ));
                }
            }
        }
    }
}

impl StoreLock {
    /// Marks the claim as alive (its file's modification time), if it is
    /// still ours; false when another learner has taken the store over.
    pub fn refresh(&self) -> bool {
        let ours = std::fs::read_to_string(&self.path)
            .map(|held| held.trim() == self.owner)
            .unwrap_or(false);
        ours && std::fs::OpenOptions::new()
            .write(true)
            .open(&self.path)
            .and_then(|f| f.set_modified(std::time::SystemTime::now()))
            .is_ok()
    }
}

impl Drop for StoreLock {
    fn drop(&mut self) {
        // Only our own claim: a learner that took over a stale one owns it now.
        let ours = std::fs::read_to_string(&self.path)
            .map(|held| held.trim() == self.owner)
            .unwrap_or(false);
        if ours {
            let _ = std::fs::remove_file(&self.path);
        }
        let root = self
            .path
            .parent()
            .map(|p| p.canonicalize().unwrap_or(p.to_path_buf()));
        held().retain(|p| Some(p) != root.as_ref());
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
    fn one_learner_holds_a_store_and_a_dead_ones_claim_is_taken_over() {
        let dir = std::env::temp_dir().join(format!("nudge-core-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let store = StoreLayout::new(&dir);
        let held = store.lock().unwrap();
        let refused = store.lock().unwrap_err().to_string();
        assert!(
            refused.contains("in use by the learner with pid"),
            "{refused}"
        );
        drop(held);
        assert!(!store.lock_file().exists(), "released on drop");
        // A claim by a process of this host that no longer runs.
        std::fs::write(
            store.lock_file(),
            format!("{} {}\n", u32::MAX - 1, host_name()),
        )
        .unwrap();
        let taken = store.lock().unwrap();
        drop(taken);
        // This pid on this host, not held by this process: an earlier life
        // (a restarted container's learner is PID 1 again).
        std::fs::write(
            store.lock_file(),
            format!("{} {} earlier-life\n", std::process::id(), host_name()),
        )
        .unwrap();
        let taken = store.lock().unwrap();
        // Held by this process: a second claim is refused.
        assert!(
            store
                .lock()
                .unwrap_err()
                .to_string()
                .contains("this process")
        );
        assert!(taken.refresh());
        drop(taken);
        // A fresh claim from another host is not taken (here without
        // waiting); one not refreshed for LOCK_STALE_AFTER is.
        std::fs::write(store.lock_file(), "1 some-other-host x\n").unwrap();
        let refused = store
            .lock_waiting(std::time::Duration::ZERO)
            .unwrap_err()
            .to_string();
        assert!(refused.contains("some-other-host"), "{refused}");
        let old = std::time::SystemTime::now() - LOCK_STALE_AFTER * 2;
        std::fs::OpenOptions::new()
            .write(true)
            .open(store.lock_file())
            .unwrap()
            .set_modified(old)
            .unwrap();
        let taken = store.lock_waiting(std::time::Duration::ZERO).unwrap();
        // Taken over from under it: a refresh says so.
        std::fs::write(store.lock_file(), "1 some-other-host y\n").unwrap();
        assert!(!taken.refresh());
        std::fs::remove_dir_all(&dir).unwrap();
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
