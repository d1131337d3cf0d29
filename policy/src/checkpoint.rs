//! Checkpoint files: the one on-disk (and on-the-wire) format for trained
//! networks, in the [safetensors](https://huggingface.co/docs/safetensors)
//! layout.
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
//! `format` = `nudge-checkpoint`, `format_version`, `role`, `run_id`,
//! `version`, `env_steps`, `created_at` (RFC 3339, UTC), `robot`, `obs_dim`,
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

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::DMatrix;
use nudge_core::{Robot, Role};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};

use crate::actor_critic::ActorCritic;
use crate::mlp::{Linear, Mlp};
use crate::normalizer::ObsNormalizer;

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

/// Row-major `[rows, cols]` copy of a column-major matrix.
fn row_major(m: &DMatrix<f32>) -> Vec<f32> {
    m.transpose().as_slice().to_vec()
}

/// The column-major matrix of a row-major `[rows, cols]` buffer.
fn from_row_major(rows: usize, cols: usize, data: &[f32]) -> DMatrix<f32> {
    DMatrix::from_row_slice(rows, cols, data)
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn f64_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn widths(w: &[usize]) -> String {
    w.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// The current time as RFC 3339 UTC (seconds precision).
pub fn now_rfc3339() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0) as i64;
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
    /// Serialises to safetensors bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, CheckpointError> {
        let model = &self.model;
        let arch = model.architecture();
        let mut tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
        let push_mlp = |prefix: &str, net: &Mlp, tensors: &mut Vec<_>| {
            for (l, layer) in net.layers.iter().enumerate() {
                let (out, inp) = (layer.weight.nrows(), layer.weight.ncols());
                tensors.push((
                    format!("{prefix}.{l}.weight"),
                    Dtype::F32,
                    vec![out, inp],
                    f32_bytes(&row_major(&layer.weight)),
                ));
                tensors.push((
                    format!("{prefix}.{l}.bias"),
                    Dtype::F32,
                    vec![out],
                    f32_bytes(&layer.bias),
                ));
            }
        };
        push_mlp("policy", &model.policy, &mut tensors);
        tensors.push((
            "policy.log_std".into(),
            Dtype::F32,
            vec![model.log_std.len()],
            f32_bytes(&model.log_std),
        ));
        push_mlp("value", &model.value, &mut tensors);
        let n = &model.normalizer;
        tensors.push((
            "obs_norm.mean".into(),
            Dtype::F64,
            vec![n.dim()],
            f64_bytes(&n.mean),
        ));
        tensors.push((
            "obs_norm.var".into(),
            Dtype::F64,
            vec![n.dim()],
            f64_bytes(&n.var),
        ));
        tensors.push((
            "obs_norm.count".into(),
            Dtype::F64,
            vec![1],
            f64_bytes(&[n.count]),
        ));

        let mut meta: HashMap<String, String> = HashMap::new();
        meta.insert("format".into(), FORMAT.into());
        meta.insert("format_version".into(), FORMAT_VERSION.to_string());
        meta.insert("role".into(), self.meta.role.name().into());
        meta.insert("run_id".into(), self.meta.run_id.clone());
        meta.insert("version".into(), self.meta.version.to_string());
        meta.insert("env_steps".into(), self.meta.env_steps.to_string());
        meta.insert("created_at".into(), self.meta.created_at.clone());
        meta.insert(
            "robot".into(),
            self.meta.robot.map_or("", Robot::name).into(),
        );
        meta.insert("obs_dim".into(), arch.obs_dim.to_string());
        meta.insert("act_dim".into(), arch.act_dim.to_string());
        meta.insert("policy_hidden".into(), widths(&arch.policy_hidden));
        meta.insert("value_hidden".into(), widths(&arch.value_hidden));
        meta.insert("activation".into(), "tanh".into());
        meta.insert("obs_clip".into(), n.clip.to_string());
        meta.insert("obs_eps".into(), n.eps.to_string());
        for (k, v) in &self.meta.extra {
            meta.insert(format!("extra.{k}"), v.clone());
        }

        if let Some(opt) = &self.optimizer {
            meta.insert("optim_step".into(), opt.step.to_string());
            let names = model.param_names();
            let shapes = param_shapes(model);
            if opt.first_moment.len() != names.len() || opt.second_moment.len() != names.len() {
                return Err(err(
                    "<bytes>",
                    "optimizer state does not match the networks",
                ));
            }
            for (i, name) in names.iter().enumerate() {
                for (kind, moment) in [("m", &opt.first_moment[i]), ("v", &opt.second_moment[i])] {
                    let shape = shapes[i].clone();
                    let data = if shape.len() == 2 {
                        let m = DMatrix::from_column_slice(shape[0], shape[1], moment);
                        row_major(&m)
                    } else {
                        moment.clone()
                    };
                    tensors.push((
                        format!("optim.{kind}.{name}"),
                        Dtype::F32,
                        shape,
                        f32_bytes(&data),
                    ));
                }
            }
        }

        let views: Vec<(String, TensorView<'_>)> = tensors
            .iter()
            .map(|(name, dtype, shape, data)| {
                TensorView::new(*dtype, shape.clone(), data)
                    .map(|v| (name.clone(), v))
                    .map_err(|e| err("<bytes>", format!("tensor {name}: {e}")))
            })
            .collect::<Result<_, _>>()?;
        safetensors::serialize(views, Some(meta)).map_err(|e| err("<bytes>", e.to_string()))
    }

    /// Parses safetensors bytes; `source` names them in errors.
    pub fn from_bytes(bytes: &[u8], source: &str) -> Result<Self, CheckpointError> {
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| err(source, format!("not a readable safetensors file ({e})")))?;
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| err(source, format!("unreadable header ({e})")))?;
        let meta = header
            .metadata()
            .clone()
            .ok_or_else(|| err(source, "no metadata: not a nudge checkpoint"))?;
        let get = |key: &str| -> Result<&String, CheckpointError> {
            meta.get(key)
                .ok_or_else(|| err(source, format!("metadata key {key:?} is missing")))
        };
        if get("format")? != FORMAT {
            return Err(err(
                source,
                format!("format is {:?}, expected {FORMAT:?}", get("format")?),
            ));
        }
        let format_version: u32 = parse(source, "format_version", get("format_version")?)?;
        if format_version > FORMAT_VERSION {
            return Err(err(
                source,
                format!(
                    "format_version {format_version} is newer than this build reads ({FORMAT_VERSION})"
                ),
            ));
        }
        let obs_dim: usize = parse(source, "obs_dim", get("obs_dim")?)?;
        let act_dim: usize = parse(source, "act_dim", get("act_dim")?)?;
        let policy_hidden = parse_widths(source, "policy_hidden", get("policy_hidden")?)?;
        let value_hidden = parse_widths(source, "value_hidden", get("value_hidden")?)?;
        if obs_dim == 0 || act_dim == 0 || obs_dim > 1 << 16 || act_dim > 1 << 10 {
            return Err(err(
                source,
                format!("implausible sizes obs_dim {obs_dim}, act_dim {act_dim}"),
            ));
        }
        if get("activation")? != "tanh" {
            return Err(err(
                source,
                format!("activation {:?} is not supported", get("activation")?),
            ));
        }

        let tensors = TensorReader { st, source };
        let mut policy_sizes = vec![obs_dim];
        policy_sizes.extend(&policy_hidden);
        policy_sizes.push(act_dim);
        let mut value_sizes = vec![obs_dim];
        value_sizes.extend(&value_hidden);
        value_sizes.push(1);

        let policy = tensors.mlp("policy", &policy_sizes)?;
        let log_std = tensors.f32s("policy.log_std", &[act_dim])?;
        let value = tensors.mlp("value", &value_sizes)?;
        let mean = tensors.f64s("obs_norm.mean", &[obs_dim])?;
        let var = tensors.f64s("obs_norm.var", &[obs_dim])?;
        let count = tensors.f64s("obs_norm.count", &[1])?[0];
        if let Some(k) = var.iter().position(|v| *v < 0.0) {
            return Err(err(source, format!("obs_norm.var[{k}] is negative")));
        }
        let clip: f32 = parse(source, "obs_clip", get("obs_clip")?)?;
        let eps: f32 = parse(source, "obs_eps", get("obs_eps")?)?;
        let model = ActorCritic {
            policy,
            log_std,
            value,
            normalizer: ObsNormalizer {
                count,
                mean,
                var,
                clip,
                eps,
            },
        };

        let optimizer = match meta.get("optim_step") {
            None => None,
            Some(step) => Some(tensors.optimizer(parse(source, "optim_step", step)?, &model)?),
        };

        let extra = meta
            .iter()
            .filter_map(|(k, v)| k.strip_prefix("extra.").map(|k| (k.to_string(), v.clone())))
            .collect();
        Ok(Checkpoint {
            meta: CheckpointMeta {
                role: parse(source, "role", get("role")?)?,
                run_id: get("run_id")?.clone(),
                version: parse(source, "version", get("version")?)?,
                env_steps: parse(source, "env_steps", get("env_steps")?)?,
                created_at: get("created_at")?.clone(),
                robot: match get("robot")?.as_str() {
                    "" => None,
                    name => Some(parse(source, "robot", name)?),
                },
                extra,
            },
            model,
            optimizer,
        })
    }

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

/// Shapes of the trainable tensors as stored (weights `[out, in]`).
fn param_shapes(model: &ActorCritic) -> Vec<Vec<usize>> {
    let mut shapes = Vec::new();
    for l in &model.policy.layers {
        shapes.push(vec![l.weight.nrows(), l.weight.ncols()]);
        shapes.push(vec![l.bias.len()]);
    }
    shapes.push(vec![model.log_std.len()]);
    for l in &model.value.layers {
        shapes.push(vec![l.weight.nrows(), l.weight.ncols()]);
        shapes.push(vec![l.bias.len()]);
    }
    shapes
}

fn parse<T: std::str::FromStr>(source: &str, key: &str, value: &str) -> Result<T, CheckpointError> {
    value
        .parse()
        .map_err(|_| err(source, format!("metadata {key} = {value:?} is not valid")))
}

fn parse_widths(source: &str, key: &str, value: &str) -> Result<Vec<usize>, CheckpointError> {
    if value.is_empty() {
        return Ok(Vec::new());
    }
    let widths: Vec<usize> = value
        .split(',')
        .map(|w| parse(source, key, w.trim()))
        .collect::<Result<_, _>>()?;
    if widths.iter().any(|&w| w == 0 || w > 1 << 14) || widths.len() > 16 {
        return Err(err(
            source,
            format!("metadata {key} = {value:?} is not a plausible architecture"),
        ));
    }
    Ok(widths)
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

/// Reads one checkpoint's tensors, each checked against the dtype and
/// shape its metadata implies and for finite values.
struct TensorReader<'a> {
    st: SafeTensors<'a>,
    source: &'a str,
}

impl TensorReader<'_> {
    fn raw(&self, name: &str, dtype: Dtype, shape: &[usize]) -> Result<&[u8], CheckpointError> {
        let source = self.source;
        let t = self
            .st
            .tensor(name)
            .map_err(|_| err(source, format!("tensor {name} is missing")))?;
        if t.dtype() != dtype {
            return Err(err(
                source,
                format!("tensor {name} is {:?}, expected {dtype:?}", t.dtype()),
            ));
        }
        if t.shape() != shape {
            return Err(err(
                source,
                format!(
                    "tensor {name} has shape {:?}, the metadata implies {shape:?}",
                    t.shape()
                ),
            ));
        }
        Ok(t.data())
    }

    fn finite<T: Copy + Into<f64>>(
        &self,
        name: &str,
        values: Vec<T>,
    ) -> Result<Vec<T>, CheckpointError> {
        match values.iter().position(|&x| !x.into().is_finite()) {
            Some(i) => Err(err(
                self.source,
                format!("tensor {name} holds a non-finite value at index {i}"),
            )),
            None => Ok(values),
        }
    }

    fn f32s(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, CheckpointError> {
        let raw = self.raw(name, Dtype::F32, shape)?;
        let values = raw
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        self.finite(name, values)
    }

    fn f64s(&self, name: &str, shape: &[usize]) -> Result<Vec<f64>, CheckpointError> {
        let raw = self.raw(name, Dtype::F64, shape)?;
        let values = raw
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect();
        self.finite(name, values)
    }

    /// An MLP of layer widths `sizes` under `prefix.L.weight` / `.bias`.
    fn mlp(&self, prefix: &str, sizes: &[usize]) -> Result<Mlp, CheckpointError> {
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(l, w)| {
                let (inp, out) = (w[0], w[1]);
                let weight = self.f32s(&format!("{prefix}.{l}.weight"), &[out, inp])?;
                let bias = self.f32s(&format!("{prefix}.{l}.bias"), &[out])?;
                Ok(Linear {
                    weight: from_row_major(out, inp, &weight),
                    bias,
                })
            })
            .collect::<Result<Vec<_>, CheckpointError>>()?;
        Ok(Mlp { layers })
    }

    /// Adam's moments for every parameter of `model`, at `step`.
    fn optimizer(&self, step: u64, model: &ActorCritic) -> Result<OptimizerState, CheckpointError> {
        let shapes = param_shapes(model);
        let mut first_moment = Vec::new();
        let mut second_moment = Vec::new();
        for (name, shape) in model.param_names().iter().zip(&shapes) {
            for (kind, out) in [("m", &mut first_moment), ("v", &mut second_moment)] {
                let data = self.f32s(&format!("optim.{kind}.{name}"), shape)?;
                let data = if shape.len() == 2 {
                    from_row_major(shape[0], shape[1], &data)
                        .as_slice()
                        .to_vec()
                } else {
                    data
                };
                out.push(data);
            }
        }
        Ok(OptimizerState {
            step,
            first_moment,
            second_moment,
        })
    }
}
