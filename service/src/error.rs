//! The one error type of `nudge-service`. Refusals a server sends become
//! gRPC statuses in `convert.rs`; these are the errors of starting,
//! connecting and running the roles.

use nudge_actor::ActorError;
use nudge_core::{CoreError, IoError};

/// I/O errors with their context, as every crate makes them.
pub(crate) use nudge_core::io;
use nudge_learner::LearnerError;
use nudge_policy::CheckpointError;

/// Why a role could not start, connect, or go on.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// A flag, a file's contents, a URL or a wire message that does not
    /// check; the message says which and why.
    #[error("{0}")]
    Invalid(String),
    /// A file that cannot be read or written.
    #[error(transparent)]
    Io(#[from] IoError),
    /// A server that cannot be reached, bound or served, or that refused a
    /// call for good (a wrong token, an id another actor holds).
    #[error("{0}")]
    Unavailable(String),
    /// Something the caller named that this server does not have (a job,
    /// a slot, a run).
    #[error("{0}")]
    NotFound(String),
    /// An actor id another live session holds.
    #[error("{0}")]
    Taken(String),
    /// Over a bound the server keeps (fragments or transitions a push,
    /// leases, message size, evaluations at once).
    #[error("{0}")]
    Exhausted(String),
    /// A caller that went quiet in the middle of a call.
    #[error("{0}")]
    TimedOut(String),
    /// A call at the wrong time: data too old to use from an actor whose
    /// lease ran out, a version the learner has not published.
    #[error("{0}")]
    Precondition(String),
    /// Work the server started that did not come back (a task that
    /// panicked or was dropped).
    #[error("{0}")]
    Task(String),
    /// A call that failed with this status (the wire layer's, passed on).
    #[error("{}", .0.message())]
    Call(tonic::Status),
    /// A job that does not check, or a learner core that cannot open.
    #[error(transparent)]
    Learner(#[from] LearnerError),
    /// A round or an evaluation the protocol refused.
    #[error(transparent)]
    Actor(#[from] ActorError),
    /// A checkpoint that does not load.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// A value of the shared vocabulary refused.
    #[error(transparent)]
    Core(#[from] CoreError),
}

/// A [`ServiceError::Invalid`] with `message`.
pub(crate) fn invalid(message: impl Into<String>) -> ServiceError {
    ServiceError::Invalid(message.into())
}

/// A [`ServiceError::Unavailable`] with `message`.
pub(crate) fn unavailable(message: impl Into<String>) -> ServiceError {
    ServiceError::Unavailable(message.into())
}
