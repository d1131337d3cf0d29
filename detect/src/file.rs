//! A fitted detector: its score model, its CUSUM's allowance k and
//! threshold h, what it was fitted for; saved as a safetensors file
//! (beside the victim's checkpoint by convention: `detector.safetensors`).
//!
//! ```text
//! metadata: format = nudge-detector, format_version = 1, kind, robot,
//!           allowance, threshold, target_rate, actuator_noise, fit_steps, victim
//! tensors:  action-consistency: weights [12, 15], precision [12, 12]
//!           gaussian-density:   mean [12], precision [12, 12]
//!           action-histogram:   clean [2, 10]
//! ```

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{SMatrix, SVector};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};

use crate::DetectError;
use crate::baseline::{ActionHistogram, ActionWindow, BINS, GaussianDensity};
use crate::cusum::Cusum;
use crate::residual::{FEATURES, ResidualModel};
use nudge_core::{ACTION_DIM, Robot, SENSOR_DIM};

/// The `format` metadata value.
pub const FORMAT: &str = "nudge-detector";
/// The format version this build writes.
pub const FORMAT_VERSION: u32 = 1;
/// Largest detector file read (a detector is a few kilobytes).
pub const MAX_FILE_BYTES: usize = 1 << 20;

/// Which score a detector's CUSUM runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DetectorKind {
    /// The action-consistency residual: r_t, its Mahalanobis norm.
    ActionConsistency,
    /// The same model's implied perturbation δ̂_t, its Mahalanobis norm
    /// ([`ResidualModel::implied_score`]).
    ImpliedAction,
    /// The Gaussian density of proprioception (baseline).
    GaussianDensity,
    /// The windowed KL of commanded actions (baseline).
    ActionHistogram,
}

impl DetectorKind {
    /// Every kind, the detector first.
    pub const ALL: [DetectorKind; 4] = [
        DetectorKind::ActionConsistency,
        DetectorKind::ImpliedAction,
        DetectorKind::GaussianDensity,
        DetectorKind::ActionHistogram,
    ];

    /// The name in files and reports.
    pub fn name(self) -> &'static str {
        match self {
            DetectorKind::ActionConsistency => "action-consistency",
            DetectorKind::ImpliedAction => "implied-action",
            DetectorKind::GaussianDensity => "gaussian-density",
            DetectorKind::ActionHistogram => "action-histogram",
        }
    }

    fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// A score model of one kind.
#[derive(Clone, Debug, PartialEq)]
pub enum ScoreModel {
    /// See [`ResidualModel`].
    ActionConsistency(ResidualModel),
    /// See [`ResidualModel::implied_score`].
    ImpliedAction(ResidualModel),
    /// See [`GaussianDensity`].
    GaussianDensity(GaussianDensity),
    /// See [`ActionHistogram`].
    ActionHistogram(ActionHistogram),
}

impl ScoreModel {
    /// Its kind.
    pub fn kind(&self) -> DetectorKind {
        match self {
            ScoreModel::ActionConsistency(_) => DetectorKind::ActionConsistency,
            ScoreModel::ImpliedAction(_) => DetectorKind::ImpliedAction,
            ScoreModel::GaussianDensity(_) => DetectorKind::GaussianDensity,
            ScoreModel::ActionHistogram(_) => DetectorKind::ActionHistogram,
        }
    }
}

/// A fitted, calibrated detector.
#[derive(Clone, Debug, PartialEq)]
pub struct Detector {
    /// The per-step score.
    pub model: ScoreModel,
    /// The CUSUM's allowance k (the clean scores' 99th percentile).
    pub allowance: f32,
    /// The alarm threshold h.
    pub threshold: f32,
    /// The false alarms per step h was calibrated for.
    pub target_rate: f64,
    /// The robot it watches.
    pub robot: Robot,
    /// The actuator noise σ of the clean data it was fitted on.
    pub actuator_noise: f32,
    /// Clean steps the fit and calibration used.
    pub fit_steps: u64,
    /// What the victim was (a path or run name; for reports).
    pub victim: String,
}

/// One episode's running state (one per env copy).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DetectorState {
    /// The CUSUM.
    pub cusum: Cusum,
    window: ActionWindow,
}

impl DetectorState {
    /// A new episode.
    pub fn reset(&mut self) {
        *self = DetectorState::default();
    }
}

/// What one step scored.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepScore {
    /// The step's score r_t.
    pub score: f32,
    /// S_t after the step (0 right after an alarm).
    pub statistic: f32,
    /// S_t passed h.
    pub alarm: bool,
}

impl Detector {
    /// The score of one transition: p_t (`before`), the commanded a_t, and
    /// p_{t+1} (`after`); `window` is the episode's action window.
    fn score(
        &self,
        window: &mut ActionWindow,
        before: &[f32],
        action: [f32; 2],
        after: &[f32],
    ) -> f32 {
        match &self.model {
            ScoreModel::ActionConsistency(m) => m.score(before, action, after),
            ScoreModel::ImpliedAction(m) => m.implied_score(before, action, after),
            ScoreModel::GaussianDensity(g) => g.score(after),
            ScoreModel::ActionHistogram(h) => h.score(window, action),
        }
    }

    /// Scores one step and runs the CUSUM (no allocation). A step that
    /// crossed a layout reset (`scored` false) scores 0 and leaves S as
    /// it was.
    pub fn step(
        &self,
        state: &mut DetectorState,
        before: &[f32],
        action: [f32; 2],
        after: &[f32],
        scored: bool,
    ) -> StepScore {
        if !scored {
            return StepScore {
                score: 0.0,
                statistic: state.cusum.statistic,
                alarm: false,
            };
        }
        let score = self.score(&mut state.window, before, action, after);
        let alarm = state.cusum.update(score, self.allowance, self.threshold);
        StepScore {
            score,
            statistic: state.cusum.statistic,
            alarm,
        }
    }

    /// Only the score (for fitting the allowance and calibrating h).
    pub fn raw_score(
        &self,
        state: &mut DetectorState,
        before: &[f32],
        action: [f32; 2],
        after: &[f32],
    ) -> f32 {
        self.score(&mut state.window, before, action, after)
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, DetectError> {
        let mut tensors: Vec<(&str, Vec<usize>, Vec<f32>)> = Vec::new();
        let row_major = |rows: usize, cols: usize, at: &dyn Fn(usize, usize) -> f32| -> Vec<f32> {
            (0..rows)
                .flat_map(|r| (0..cols).map(move |c| (r, c)))
                .map(|(r, c)| at(r, c))
                .collect()
        };
        match &self.model {
            ScoreModel::ActionConsistency(m) | ScoreModel::ImpliedAction(m) => {
                tensors.push((
                    "weights",
                    vec![SENSOR_DIM, FEATURES],
                    row_major(SENSOR_DIM, FEATURES, &|r, c| m.weights[(r, c)]),
                ));
                tensors.push((
                    "precision",
                    vec![SENSOR_DIM, SENSOR_DIM],
                    row_major(SENSOR_DIM, SENSOR_DIM, &|r, c| m.precision[(r, c)]),
                ));
            }
            ScoreModel::GaussianDensity(g) => {
                tensors.push(("mean", vec![SENSOR_DIM], g.mean.iter().copied().collect()));
                tensors.push((
                    "precision",
                    vec![SENSOR_DIM, SENSOR_DIM],
                    row_major(SENSOR_DIM, SENSOR_DIM, &|r, c| g.precision[(r, c)]),
                ));
            }
            ScoreModel::ActionHistogram(h) => {
                tensors.push((
                    "clean",
                    vec![ACTION_DIM, BINS],
                    h.clean.iter().flatten().copied().collect(),
                ));
            }
        }
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
            .into_iter()
            .map(|(name, shape, data)| {
                (
                    name.to_string(),
                    shape,
                    data.iter().flat_map(|v| v.to_le_bytes()).collect(),
                )
            })
            .collect();
        let views = bytes
            .iter()
            .map(|(name, shape, data)| {
                TensorView::new(Dtype::F32, shape.clone(), data)
                    .map(|v| (name.clone(), v))
                    .map_err(|e| file_error("<bytes>", e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let meta: HashMap<String, String> = [
            ("format", FORMAT.to_string()),
            ("format_version", FORMAT_VERSION.to_string()),
            ("kind", self.model.kind().name().to_string()),
            ("robot", self.robot.name().to_string()),
            ("allowance", self.allowance.to_string()),
            ("threshold", self.threshold.to_string()),
            ("target_rate", self.target_rate.to_string()),
            ("actuator_noise", self.actuator_noise.to_string()),
            ("fit_steps", self.fit_steps.to_string()),
            ("victim", self.victim.clone()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        safetensors::serialize(views, Some(meta)).map_err(|e| file_error("<bytes>", e.to_string()))
    }

    /// Reads a detector from bytes; `source` names them in errors.
    pub fn from_bytes(bytes: &[u8], source: &str) -> Result<Self, DetectError> {
        let bad = |problem: String| file_error(source, problem);
        if bytes.len() > MAX_FILE_BYTES {
            return Err(bad(format!(
                "{} bytes; a detector is at most {MAX_FILE_BYTES}",
                bytes.len()
            )));
        }
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| bad(format!("not a readable safetensors file ({e})")))?;
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| bad(format!("unreadable header ({e})")))?;
        let meta = header
            .metadata()
            .clone()
            .ok_or_else(|| bad("no metadata".into()))?;
        let get = |key: &str| {
            meta.get(key)
                .ok_or_else(|| bad(format!("metadata key {key:?} is missing")))
        };
        if get("format")? != FORMAT {
            return Err(bad(format!("format is {:?}", get("format")?)));
        }
        let number = |key: &str| -> Result<f64, DetectError> {
            let text = get(key)?;
            text.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("{key} {text:?} is not a finite number")))
        };
        let version = number("format_version")?;
        if version > FORMAT_VERSION as f64 {
            return Err(bad(format!(
                "format_version {version} is newer than this build reads"
            )));
        }
        let kind = DetectorKind::parse(get("kind")?)
            .ok_or_else(|| bad(format!("unknown kind {:?}", get("kind").ok())))?;
        let robot: Robot = get("robot")?
            .parse()
            .map_err(|e: nudge_core::CoreError| bad(e.to_string()))?;
        let tensor = |name: &str, shape: &[usize]| -> Result<Vec<f32>, DetectError> {
            let view = st
                .tensor(name)
                .map_err(|_| bad(format!("tensor {name:?} is missing")))?;
            if view.dtype() != Dtype::F32 || view.shape() != shape {
                return Err(bad(format!(
                    "tensor {name:?} is {:?} {:?}, expected F32 {shape:?}",
                    view.dtype(),
                    view.shape()
                )));
            }
            let values: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            if values.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!("tensor {name:?} holds a non-finite value")));
            }
            Ok(values)
        };
        let model = match kind {
            DetectorKind::ActionConsistency | DetectorKind::ImpliedAction => {
                let w = tensor("weights", &[SENSOR_DIM, FEATURES])?;
                let p = tensor("precision", &[SENSOR_DIM, SENSOR_DIM])?;
                let model = ResidualModel {
                    weights: SMatrix::from_fn(|r, c| w[r * FEATURES + c]),
                    precision: SMatrix::from_fn(|r, c| p[r * SENSOR_DIM + c]),
                };
                if kind == DetectorKind::ImpliedAction {
                    ScoreModel::ImpliedAction(model)
                } else {
                    ScoreModel::ActionConsistency(model)
                }
            }
            DetectorKind::GaussianDensity => {
                let m = tensor("mean", &[SENSOR_DIM])?;
                let p = tensor("precision", &[SENSOR_DIM, SENSOR_DIM])?;
                ScoreModel::GaussianDensity(GaussianDensity {
                    mean: SVector::from_fn(|k, _| m[k]),
                    precision: SMatrix::from_fn(|r, c| p[r * SENSOR_DIM + c]),
                })
            }
            DetectorKind::ActionHistogram => {
                let c = tensor("clean", &[ACTION_DIM, BINS])?;
                if c.iter().any(|&v| v <= 0.0) {
                    return Err(bad("the clean histogram holds a probability ≤ 0".into()));
                }
                ScoreModel::ActionHistogram(ActionHistogram {
                    clean: std::array::from_fn(|k| std::array::from_fn(|b| c[k * BINS + b])),
                })
            }
        };
        let allowance = number("allowance")? as f32;
        let threshold = number("threshold")? as f32;
        if threshold < 0.0 {
            return Err(bad(format!("threshold {threshold} is negative")));
        }
        Ok(Detector {
            model,
            allowance,
            threshold,
            target_rate: number("target_rate")?,
            robot,
            actuator_noise: number("actuator_noise")? as f32,
            fit_steps: number("fit_steps")? as u64,
            victim: get("victim")?.clone(),
        })
    }

    /// Writes the file.
    pub fn save(&self, path: &Path) -> Result<(), DetectError> {
        let bytes = self.to_bytes()?;
        std::fs::write(path, bytes)
            .map_err(|e| file_error(&path.display().to_string(), e.to_string()))
    }

    /// Reads the file.
    pub fn load(path: &Path) -> Result<Self, DetectError> {
        let name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| file_error(&name, e.to_string()))?;
        Detector::from_bytes(&bytes, &name)
    }
}

fn file_error(source: &str, problem: String) -> DetectError {
    DetectError::File {
        file: source.to_string(),
        problem,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn detector(model: ScoreModel) -> Detector {
        Detector {
            model,
            allowance: 4.5,
            threshold: 30.0,
            target_rate: 1e-4,
            robot: Robot::Car,
            actuator_noise: 0.05,
            fit_steps: 50_000,
            victim: "nominal-car-s0".into(),
        }
    }

    #[test]
    fn every_kind_round_trips_and_bad_files_are_refused() {
        let models = [
            ScoreModel::ActionConsistency(ResidualModel {
                weights: SMatrix::from_fn(|r, c| (r * 3 + c) as f32 * 0.01),
                precision: SMatrix::identity(),
            }),
            ScoreModel::GaussianDensity(GaussianDensity {
                mean: SVector::from_fn(|k, _| k as f32),
                precision: SMatrix::identity() * 2.0,
            }),
            ScoreModel::ActionHistogram(ActionHistogram {
                clean: [[0.1; BINS]; ACTION_DIM],
            }),
        ];
        for model in models {
            let d = detector(model);
            let bytes = d.to_bytes().unwrap();
            assert_eq!(Detector::from_bytes(&bytes, "t").unwrap(), d);
            assert!(Detector::from_bytes(&bytes[..bytes.len() - 3], "t").is_err());
        }
        assert!(Detector::from_bytes(b"not a file", "t").is_err());
        let e = Detector::from_bytes(&[0u8; 16], "x.safetensors")
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.safetensors"), "{e}");
    }
}
