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
    #[error("{context}: {source}")]
    Io {
        /// What was being done, and to which file.
        context: String,
        /// Why it failed.
        #[source]
        source: std::io::Error,
    },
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

impl CoreError {
    /// An [`CoreError::Io`] error of `context`.
    pub fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> CoreError {
        let context = context.into();
        move |source| CoreError::Io { context, source }
    }
}
