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
}
