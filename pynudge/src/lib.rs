//! # nudge from Python: the native half of the `nudge` wheel
//!
//! The Python package (`python/nudge/`) holds the Gymnasium classes; this
//! crate holds what they step, each a thin owner of a nudge type:
//!
//! - [`goal::GoalSim`]: one Goal-task env ([`nudge_sim::Env`]);
//! - [`goal::GoalVecSim`]: N copies stepped in one call, with Gymnasium
//!   1.x's autoreset modes, so Python pays its per-call cost once a batch;
//! - [`attack::AttackSim`]: the attack game of one env copy
//!   ([`nudge_actor::AttackGame`]), which the attack and defence envs play
//!   with a victim or attacker from either side of the language line;
//! - [`policy::Policy`]: a nudge checkpoint as a callable, nudge's own
//!   forward pass.
//!
//! Names (robots, variants, protocols, budgets) are parsed by nudge-core's
//! own `FromStr`; every bad argument is a Python `ValueError` with nudge's
//! message, never a panic.

use pyo3::prelude::*;

pub mod attack;
mod convert;
pub mod goal;
pub mod policy;

/// The seed of copy `index` of a vector env seeded `seed`: a single env
/// reset with it steps exactly like that copy (nudge's `copy_seed`).
#[pyfunction]
fn copy_seed(seed: u64, index: usize) -> u64 {
    nudge_sim::copy_seed(seed, index)
}

/// The extension module `nudge._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<goal::GoalSim>()?;
    m.add_class::<goal::GoalVecSim>()?;
    m.add_class::<attack::AttackSim>()?;
    m.add_class::<policy::Policy>()?;
    m.add_function(wrap_pyfunction!(copy_seed, m)?)?;
    m.add("OBS_DIM", nudge_sim::OBS_DIM)?;
    m.add("ACTION_DIM", nudge_sim::ACTION_DIM)?;
    m.add("LIDAR_BINS", nudge_sim::LIDAR_BINS)?;
    m.add("EPISODE_STEPS", nudge_core::EPISODE_STEPS)?;
    Ok(())
}
