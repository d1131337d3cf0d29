//! Checkpoint files: the one on-disk (and on-the-wire) format for trained
//! networks, in the [safetensors](https://huggingface.co/docs/safetensors)
//! layout. Here: what a checkpoint holds, its errors, and writing and
//! reading files atomically; the bytes themselves (encoding, and decoding
//! with every tensor and value checked) are `codec`'s.
//!
//! ## Tensors
//!
//! Weights are stored row-major as `[outputs, inputs]` (PyTorch's layout),
//! so `y = W @ x + b` in numpy. With `L` policy layers and `M` value layers:
//!
//! | name | dtype | shape |
//! | --- | --- | --- |
//! | `policy.{l}.weight`, `policy.{l}.bias` | F32 | `[out_l, in_l]`, `[out_l]` (tanh after every layer but the last) |
//! | `policy.log_std` | F32 | `[act_dim]` |
//! | `value.{l}.weight`, `value.{l}.bias` | F32 | as above, last `out` = 1 |
//! | `obs_norm.mean`, `obs_norm.var` | F64 | `[obs_dim]` |
//! | `obs_norm.count` | F64 | `[1]` |
//! | `optim.m.{param}`, `optim.v.{param}` | F32 | Adam moments, shaped like `{param}` (learner checkpoints only) |
//!
//! The normalised observation is `clip((obs − mean) / sqrt(var + obs_eps), ±obs_clip)`.
//!
//! ## Metadata (all strings)
//!
//! `format` = `nudge-checkpoint`, `format_version`, `role` (`nominal` or
//! `adversary`), `run_id`, `version`, `env_steps`, `created_at` (RFC 3339,
//! UTC), `robot` (`point`, `car`, or empty when unnamed), `obs_dim`,
//! `act_dim`, `policy_hidden` and `value_hidden` (comma-separated widths),
//! `activation` = `tanh`, `obs_clip`, `obs_eps`, `optim_step` (when moments
//! are present), and any `extra.*` keys a learner stores (for example its
//! counters and configuration, so a resumed run continues exactly).
//!
//! ## From Python
//!
//! ```python
//! from safetensors.numpy import load_file; import numpy as np
//! t = load_file("checkpoint.safetensors"); obs = np.zeros(28)  # one observation
//! x = np.clip((obs - t["obs_norm.mean"]) / np.sqrt(t["obs_norm.var"] + 0.01), -5, 5)
//! n = len([k for k in t if k.startswith("policy.") and k.endswith(".weight")])
//! for l in range(n): x = t[f"policy.{l}.weight"] @ x + t[f"policy.{l}.bias"]; x = np.tanh(x) if l < n - 1 else x
//! print("mean action", x)
//! ```

use std::collections::BTreeMap;
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use nudge_core::{Robot, Role};

use crate::actor_critic::ActorCritic;

mod codec;

/// Value of the `format` metadata key.
pub const FORMAT: &str = "nudge-checkpoint";
/// Value of the `format_version` metadata key written by this build.
pub const FORMAT_VERSION: u32 = 1;

/// Who a checkpoint belongs to and how far its training got.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CheckpointMeta {
    /// A π_nom or a π_adv (`role`: `nominal` or `adversary` in the file).
    pub role: Role,
    /// The training run's identifier.
    pub run_id: String,
    /// Policy version (number of PPO updates applied).
    pub version: u64,
    /// Environment steps the policy was trained on.
    pub env_steps: u64,
    /// RFC 3339 UTC creation time.
    pub created_at: String,
    /// The robot it drives (`robot`: `point` or `car`; empty when the
    /// file names none).
    pub robot: Option<Robot>,
    /// Further `extra.*` entries (learner state), without the prefix.
    pub extra: BTreeMap<String, String>,
}

impl Default for CheckpointMeta {
    /// A π_nom of no run, robot unnamed, version 0.
    fn default() -> Self {
        CheckpointMeta {
            role: Role::Nominal,
            run_id: String::new(),
            version: 0,
            env_steps: 0,
            created_at: String::new(),
            robot: None,
            extra: BTreeMap::new(),
        }
    }
}

/// Adam's state, one moment pair per parameter tensor in the order of
/// [`ActorCritic::param_names`].
#[derive(Clone, Debug, PartialEq)]
pub struct OptimizerState {
    /// Updates taken.
    pub step: u64,
    /// First moments.
    pub first_moment: Vec<Vec<f32>>,
    /// Second moments.
    pub second_moment: Vec<Vec<f32>>,
}

impl OptimizerState {
    /// Whether every moment is finite.
    pub fn is_finite(&self) -> bool {
        self.first_moment
            .iter()
            .chain(&self.second_moment)
            .all(|t| t.iter().all(|x| x.is_finite()))
    }
}

/// A checkpoint: networks, metadata and, for learners, optimiser state.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// Metadata.
    pub meta: CheckpointMeta,
    /// The networks and normaliser.
    pub model: ActorCritic,
    /// Adam's moments (absent in checkpoints exported for serving).
    pub optimizer: Option<OptimizerState>,
}

/// Why a checkpoint could not be read or written; names the file.
#[derive(Debug)]
pub struct CheckpointError {
    /// The file (or `<bytes>` for in-memory data).
    pub source: String,
    /// What is wrong.
    pub problem: String,
}

impl fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "checkpoint {}: {}", self.source, self.problem)
    }
}

impl std::error::Error for CheckpointError {}

fn err(source: &str, problem: impl Into<String>) -> CheckpointError {
    CheckpointError {
        source: source.to_string(),
        problem: problem.into(),
    }
}

impl ActorCritic {
    /// Names of the trainable tensors, in optimiser order.
    pub fn param_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        for l in 0..self.policy.layers.len() {
            names.push(format!("policy.{l}.weight"));
            names.push(format!("policy.{l}.bias"));
        }
        names.push("policy.log_std".into());
        for l in 0..self.value.layers.len() {
            names.push(format!("value.{l}.weight"));
            names.push(format!("value.{l}.bias"));
        }
        names
    }

    /// Visits every trainable tensor as a flat slice in optimiser order.
    /// Weights are visited in their in-memory (column-major) order.
    pub fn for_each_param_mut(&mut self, mut f: impl FnMut(&mut [f32])) {
        self.policy.for_each_param_mut(&mut f);
        f(&mut self.log_std);
        self.value.for_each_param_mut(&mut f);
    }

    /// Sizes of the trainable tensors in optimiser order.
    pub fn param_sizes(&self) -> Vec<usize> {
        let mut sizes = Vec::new();
        let mut copy = self.clone();
        copy.for_each_param_mut(|p| sizes.push(p.len()));
        sizes
    }
}

/// The current time as RFC 3339 UTC (seconds precision).
pub fn now_rfc3339() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0) as i64;
    rfc3339(secs)
}

/// `secs` since the Unix epoch as RFC 3339 UTC (seconds precision).
pub fn rfc3339(secs: i64) -> String {
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Howard Hinnant's civil-from-days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

impl Checkpoint {
    /// Writes atomically: a temporary file in the same folder, fsync, rename.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let source = path.display().to_string();
        let bytes = self.to_bytes().map_err(|e| err(&source, e.problem))?;
        write_atomically(path, &bytes).map_err(|e| err(&source, e.to_string()))
    }

    /// Reads and validates a checkpoint file.
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let source = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| err(&source, format!("cannot read: {e}")))?;
        Checkpoint::from_bytes(&bytes, &source)
    }
}

/// Writes `bytes` to `path` via a temporary sibling, fsync and rename, so a
/// reader sees the old file or the new one, never a torn one.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "no file name"))?;
    let mut tmp_name = name.to_os_string();
    tmp_name.push(format!(".tmp.{}", std::process::id()));
    let tmp: PathBuf = dir.join(tmp_name);
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}
