//! The checkpoint file's bytes: a [`Checkpoint`] to safetensors and back,
//! every tensor checked against the dtype and shape its metadata implies,
//! and every metadata value parsed and bounded, so that a corrupt or
//! hostile file is refused with the reason and never half read.

use std::collections::HashMap;

use nalgebra::DMatrix;
use nudge_core::Robot;
use safetensors::{Dtype, SafeTensors, tensor::TensorView};

use super::{
    Checkpoint, CheckpointError, CheckpointMeta, FORMAT, FORMAT_VERSION, OptimizerState, err,
};
use crate::actor_critic::ActorCritic;
use crate::mlp::{Linear, Mlp};
use crate::normalizer::ObsNormalizer;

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
