//! The one error type of `nudge-reproduce`.

use nudge_actor::ActorError;
use nudge_core::{CoreError, IoError};

/// I/O errors with their context, as every crate makes them.
pub(crate) use nudge_core::io;
use nudge_learner::LearnerError;
use nudge_policy::CheckpointError;

/// Why the study could not plan, train, evaluate or write its report.
#[derive(Debug, thiserror::Error)]
pub enum ReproduceError {
    /// A file or a process that could not be made, written or read.
    #[error(transparent)]
    Io(#[from] IoError),
    /// A record (an evaluation, a session line, the previous grid) that
    /// does not read or cannot be written.
    #[error("{context}: {source}")]
    Record {
        /// Which record.
        context: String,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
    /// A figure that could not be drawn or encoded.
    #[error("drawing a figure: {0}")]
    Figure(String),
    /// A job of the grid that does not check.
    #[error(transparent)]
    Job(#[from] LearnerError),
    /// An evaluation or an episode the protocol refused.
    #[error(transparent)]
    Evaluation(#[from] ActorError),
    /// A run's checkpoint that does not load.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// A value of the shared vocabulary refused.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// Anything else that does not fit; the message says what.
    #[error("{0}")]
    Invalid(String),
}

/// Maps a drawing or encoding error to [`ReproduceError::Figure`].
pub(crate) fn figure(e: impl std::fmt::Display) -> ReproduceError {
    ReproduceError::Figure(e.to_string())
}

/// Maps a JSON error to [`ReproduceError::Record`] with `context`.
pub(crate) fn record(
    context: impl Into<String>,
) -> impl FnOnce(serde_json::Error) -> ReproduceError {
    let context = context.into();
    move |source| ReproduceError::Record { context, source }
}
