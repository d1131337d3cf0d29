//! What can go wrong fitting, reading or using a detector.

/// A detector error; says what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    /// The data cannot make a detector.
    #[error("cannot fit the detector: {0}")]
    Fit(String),
    /// A detector file that does not read.
    #[error("{file}: not a nudge detector: {problem}")]
    File {
        /// The file (or `<bytes>`).
        file: String,
        /// What is wrong.
        problem: String,
    },
}
