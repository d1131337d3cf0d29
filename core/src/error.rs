//! The one error type of `nudge-core`.

/// Why a value of the shared vocabulary was refused.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// A name (robot, variant, defence, norm, kind) that is not one of the
    /// known ones.
    #[error("unknown {what} {name:?}: expected one of {expected}")]
    UnknownName {
        /// What was named (`robot`, `defence`, ...).
        what: &'static str,
        /// The name given.
        name: String,
        /// The names that are known, comma-separated.
        expected: String,
    },
    /// A value out of its range, or values that do not fit together; the
    /// message names the value.
    #[error("{0}")]
    Invalid(String),
    /// A file of a store that cannot be read or written.
    #[error(transparent)]
    Io(#[from] IoError),
    /// A record of a store that does not read (or cannot be written).
    #[error("{context}: {source}")]
    Record {
        /// Which record.
        context: String,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
    /// The store is claimed by another learner; the message says which.
    #[error("{0}")]
    Locked(String),
}

/// A file (or a process) that could not be read, written or made: what
/// was being done, to which file, and the cause. Every crate's error enum
/// carries it as its `Io` variant.
#[derive(Debug, thiserror::Error)]
#[error("{context}: {source}")]
pub struct IoError {
    /// What was being done, and to which file.
    pub context: String,
    /// Why it failed.
    #[source]
    pub source: std::io::Error,
}

/// Maps an I/O error to an [`IoError`] with `context` (for `map_err`).
pub fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> IoError {
    let context = context.into();
    move |source| IoError { context, source }
}
