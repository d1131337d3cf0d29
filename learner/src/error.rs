//! The one error type of `nudge-learner`.

use std::path::PathBuf;

use nudge_core::{CoreError, IoError};

/// I/O errors with their context, as every crate makes them.
pub(crate) use nudge_core::io;
use nudge_policy::CheckpointError;

/// Why a job could not be read or opened, or an update not made or kept.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// A job's field, a PPO knob or a limit out of range, or values that
    /// do not fit together; the message names it.
    #[error("{0}")]
    Invalid(String),
    /// A value of the shared vocabulary refused (a name, a budget), or a
    /// store's record or lock.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// A checkpoint that does not load (a resume, a finetune start) or
    /// cannot be encoded.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// A file that cannot be read or written.
    #[error(transparent)]
    Io(#[from] IoError),
    /// A job file that does not read; the cause says why.
    #[error("{}: {source}", path.display())]
    JobFile {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<LearnerError>,
    },
    /// The store refused update `version`'s files (a full or read-only
    /// disk): the update is held in memory, and
    /// [`crate::LearnerCore::retry_publish`] writes it once the store
    /// takes it.
    #[error("the store refused update {version}: {source}")]
    StoreRefused {
        /// The held update's version.
        version: u64,
        /// Why the store refused it.
        #[source]
        source: Box<LearnerError>,
    },
    /// The store's lock is no longer this learner's (another learner took
    /// the store over, or the lock was removed): it must not write the
    /// store again, and stops.
    #[error("{0}")]
    LostStore(String),
    /// The store has not taken the last update's files yet: nothing more
    /// is taken until it does ([`crate::LearnerCore::retry_publish`]).
    #[error("the store has not taken the last update yet")]
    Unpublished,
}

/// An [`LearnerError::Invalid`] with `message`.
pub(crate) fn invalid(message: impl Into<String>) -> LearnerError {
    LearnerError::Invalid(message.into())
}
