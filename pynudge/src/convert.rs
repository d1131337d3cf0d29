//! Names and arrays from Python, checked: every refusal is a `ValueError`
//! carrying nudge's own message.

use std::str::FromStr;

use nudge_actor::Phase;
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A value of a nudge-core name type (robot, variant, protocol, budget).
pub fn parse<T: FromStr>(text: &str) -> PyResult<T>
where
    T::Err: std::fmt::Display,
{
    T::from_str(text).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// What part of the study an env serves, by its name.
pub fn phase(text: &str) -> PyResult<Phase> {
    Ok(match text {
        "nominal-training" => Phase::NominalTraining,
        "attack-training" => Phase::AttackTraining,
        "defence-training" => Phase::DefenceTraining,
        "nominal-evaluation" => Phase::NominalEvaluation,
        "attack-evaluation" => Phase::AttackEvaluation,
        other => {
            return Err(PyValueError::new_err(format!(
                "unknown phase {other:?}: expected nominal-training, attack-training, \
                 defence-training, nominal-evaluation or attack-evaluation"
            )));
        }
    })
}

/// Any error as a `ValueError` (nudge's errors say what was wrong).
pub fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A length-2 `float32` array as an action; other lengths are refused.
/// Non-finite components are the simulator's to refuse.
pub fn action(array: &PyReadonlyArray1<'_, f32>, what: &str) -> PyResult<[f32; 2]> {
    let a = array.as_array();
    if a.len() != 2 {
        return Err(PyValueError::new_err(format!(
            "{what} must hold 2 values, got {}",
            a.len()
        )));
    }
    Ok([a[0], a[1]])
}

/// A new 1-D `float32` array holding `values`.
pub fn array<'py>(py: Python<'py>, values: &[f32]) -> Bound<'py, PyArray1<f32>> {
    PyArray1::from_slice(py, values)
}
