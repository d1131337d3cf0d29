//! The one error type of `nudge-actor`.

use nudge_sim::SimError;

/// Why a rollout step, a round or an evaluation was refused or stopped.
/// Every refusal leaves the worker, round or evaluation as it was.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ActorError {
    /// A request or an answer that does not fit: sizes, non-finite
    /// values, d_G out of range, a name that is not known; the message
    /// says what.
    #[error("{0}")]
    Invalid(String),
    /// A call out of the protocol's order (acting twice, a round already
    /// over); the message says which.
    #[error("{0}")]
    OutOfOrder(String),
    /// The simulator refused a step or a configuration.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The progress callback asked to stop.
    #[error("evaluation cancelled")]
    Cancelled,
}

/// An [`ActorError::Invalid`] with `message`.
pub(crate) fn invalid(message: impl Into<String>) -> ActorError {
    ActorError::Invalid(message.into())
}

/// An [`ActorError::OutOfOrder`] with `message`.
pub(crate) fn out_of_order(message: impl Into<String>) -> ActorError {
    ActorError::OutOfOrder(message.into())
}
