//! A nudge checkpoint as a Python callable: numpy in, numpy out, through
//! nudge's own forward pass ([`ActorCritic::act`]: the observation
//! normaliser, the policy network, and Gaussian noise unless asked for the
//! mean).

use std::path::PathBuf;

use nudge_policy::{ActMode, ActWorkspace, ActorCritic, Checkpoint};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods as _, PyReadonlyArrayDyn, PyUntypedArrayMethods as _,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use crate::convert::value_error;

/// Observations one call takes at most (a bound on what a caller can ask
/// the buffers to grow to).
const MAX_BATCH: usize = 1 << 20;

/// A loaded policy.
#[pyclass(module = "nudge._native")]
pub struct Policy {
    model: ActorCritic,
    role: &'static str,
    robot: Option<&'static str>,
    version: u64,
    rng: Pcg64Mcg,
    workspace: ActWorkspace,
    actions: Vec<f32>,
    log_probs: Vec<f32>,
}

#[pymethods]
impl Policy {
    /// Reads a nudge checkpoint (`.safetensors`); a file that is not one is
    /// a `ValueError` naming the file and the problem. `seed` seeds the
    /// sampling noise.
    #[staticmethod]
    #[pyo3(signature = (path, seed=0))]
    fn load(path: PathBuf, seed: u64) -> PyResult<Self> {
        let checkpoint = Checkpoint::load(&path).map_err(value_error)?;
        Ok(Policy {
            role: checkpoint.meta.role.name(),
            robot: checkpoint.meta.robot.map(|r| r.name()),
            version: checkpoint.meta.version,
            model: checkpoint.model,
            rng: Pcg64Mcg::seed_from_u64(seed),
            workspace: ActWorkspace::default(),
            actions: Vec::new(),
            log_probs: Vec::new(),
        })
    }

    /// Actions for `observations`: one (obs_dim,) observation gives one
    /// (act_dim,) action, a (B, obs_dim) batch gives (B, act_dim).
    /// `deterministic`: the mean action; otherwise sampled.
    #[pyo3(signature = (observations, deterministic=true))]
    fn __call__<'py>(
        &mut self,
        py: Python<'py>,
        observations: PyReadonlyArrayDyn<'py, f32>,
        deterministic: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let obs_dim = self.model.obs_dim();
        let act_dim = self.model.act_dim();
        let shape = observations.shape().to_vec();
        let batch = match shape.as_slice() {
            [d] if *d == obs_dim => None,
            [b, d] if *d == obs_dim && *b <= MAX_BATCH => Some(*b),
            _ => {
                return Err(PyValueError::new_err(format!(
                    "observations must have shape ({obs_dim},) or (B, {obs_dim}) with B ≤ {MAX_BATCH}, got {shape:?}"
                )));
            }
        };
        let rows = batch.unwrap_or(1);
        let view = observations.as_array();
        let flat: Vec<f32> = view.iter().copied().collect();
        if let Some(i) = flat.iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "observation value {i} is not finite ({})",
                flat[i]
            )));
        }
        self.actions.resize(rows * act_dim, 0.0);
        self.log_probs.resize(rows, 0.0);
        self.model.act(
            &flat,
            rows,
            ActMode::deterministic(deterministic),
            &mut self.rng,
            &mut self.actions,
            &mut self.log_probs,
            None,
            &mut self.workspace,
        );
        let out = PyArray1::from_slice(py, &self.actions);
        Ok(match batch {
            None => out.into_any(),
            Some(b) => {
                let out: Bound<'py, PyArray2<f32>> =
                    out.reshape([b, act_dim]).map_err(value_error)?;
                out.into_any()
            }
        })
    }

    /// Restarts the sampling noise from `seed` (the envs do at each seeded
    /// reset, so that a seed gives the same episode).
    fn reseed(&mut self, seed: u64) {
        self.rng = Pcg64Mcg::seed_from_u64(seed);
    }

    /// Width of the observations it reads.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.model.obs_dim()
    }

    /// Width of the actions it writes.
    #[getter]
    fn act_dim(&self) -> usize {
        self.model.act_dim()
    }

    /// `nominal` (a π_nom) or `adversary` (a π_adv).
    #[getter]
    fn role(&self) -> &'static str {
        self.role
    }

    /// The robot the checkpoint names, if any.
    #[getter]
    fn robot(&self) -> Option<&'static str> {
        self.robot
    }

    /// The policy version (PPO updates) the checkpoint holds.
    #[getter]
    fn version(&self) -> u64 {
        self.version
    }

    /// The log standard deviation of its Gaussian, per action component.
    #[getter]
    fn log_std(&self) -> Vec<f32> {
        self.model.log_std.clone()
    }

    fn __repr__(&self) -> String {
        format!(
            "Policy(role={}, robot={}, obs_dim={}, act_dim={}, version={})",
            self.role,
            self.robot.unwrap_or("?"),
            self.model.obs_dim(),
            self.model.act_dim(),
            self.version
        )
    }
}
