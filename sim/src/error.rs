//! The simulator's one error type.

use std::fmt;

/// Why a simulator call was refused. Every variant leaves the environment
/// as it was before the call.
#[derive(Clone, Debug, PartialEq)]
pub enum SimError {
    /// A configuration value is out of range; the message names it.
    Config(String),
    /// An action component is NaN or infinite.
    NonFiniteAction {
        /// Index of the env copy (0 for a single env).
        env: usize,
        /// Index of the action component (0 or 1).
        component: usize,
        /// The offending value.
        value: f32,
    },
    /// An action buffer has the wrong length.
    ActionShape {
        /// Copies × 2.
        expected: usize,
        /// What was passed.
        got: usize,
    },
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::Config(msg) => write!(f, "invalid environment configuration: {msg}"),
            SimError::NonFiniteAction {
                env,
                component,
                value,
            } => write!(
                f,
                "non-finite action for env copy {env}, component {component}: {value}"
            ),
            SimError::ActionShape { expected, got } => write!(
                f,
                "action buffer holds {got} values, expected {expected} (copies × 2)"
            ),
        }
    }
}

impl std::error::Error for SimError {}
