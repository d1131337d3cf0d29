//! The evaluation cache, `DIR/evals/NAME.json`: one [`CachedEvaluation`]
//! per evaluation, committed with the study so that every table can be
//! recomputed (by `--report-only`, or by anyone with a script) without
//! retraining or re-evaluating.
//!
//! An entry is reused while it was made under the protocol its spec asks
//! for and the SHA-256 of every checkpoint (and detector) it read is still
//! that of the file on disk. Content, not file times: the times of a fresh clone
//! say nothing about which file came first.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use nudge_actor::EvaluationReport;
use nudge_actor::detection::DetectionSummary;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{ReproduceError, io};
use crate::evaluations::{Spec, Who};
use crate::grid::checkpoint;

/// One cached evaluation: the evaluation's report, the runs it read and
/// the digests of their checkpoints.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CachedEvaluation {
    /// The report.
    #[serde(flatten)]
    pub report: EvaluationReport,
    /// The victim's run.
    pub victim: String,
    /// The attacker's run, when a trained π_adv attacked.
    pub attacker_run: Option<String>,
    /// SHA-256 (hex) of each checkpoint read, by run name, and of the
    /// detector as `detector` (entries written before digests were kept
    /// have none, and are redone).
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    /// A detection evaluation's row: what the victim's detector made of the
    /// clean and the attacked episodes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detection: Option<DetectionSummary>,
}

/// The SHA-256 of a file, in hex; `None` when it cannot be read.
fn digest(path: &Path) -> Option<String> {
    let mut file = std::fs::File::open(path).ok()?;
    let mut hasher = Sha256::new();
    let mut buffer = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buffer).ok()?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
    }
    Some(
        hasher
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect(),
    )
}

/// The digests of the checkpoints `spec` reads, by run name.
pub fn input_digests(spec: &Spec, runs: &Path) -> BTreeMap<String, String> {
    let mut inputs = vec![spec.victim.as_str()];
    if let Who::Run(n) = &spec.attacker {
        inputs.push(n);
    }
    let mut digests: BTreeMap<String, String> = inputs
        .into_iter()
        .filter_map(|run| Some((run.to_string(), digest(&checkpoint(runs, run))?)))
        .collect();
    if let Some(detection) = &spec.detection
        && let Some(d) = digest(&detection.detector.path(runs))
    {
        digests.insert("detector".into(), d);
    }
    digests
}

fn path(evals: &Path, name: &str) -> std::path::PathBuf {
    evals.join(format!("{name}.json"))
}

fn read(evals: &Path, name: &str) -> Option<CachedEvaluation> {
    let text = std::fs::read_to_string(path(evals, name)).ok()?;
    serde_json::from_str(&text).ok()
}

/// Whether `spec`'s cached entry can stand: it exists, was made under
/// `spec`'s protocol, and read the checkpoints now on disk.
pub fn is_fresh(evals: &Path, spec: &Spec, runs: &Path) -> bool {
    let Some(cached) = read(evals, &spec.name) else {
        return false;
    };
    let digests = input_digests(spec, runs);
    cached.report.protocol == spec.protocol && !cached.inputs.is_empty() && cached.inputs == digests
}

/// Writes `cached` as evaluation `name`.
pub fn store(evals: &Path, name: &str, cached: &CachedEvaluation) -> Result<(), ReproduceError> {
    let out = path(evals, name);
    let text = serde_json::to_string(cached)
        .map_err(|e| ReproduceError::Invalid(format!("cannot encode {name}: {e}")))?;
    std::fs::write(&out, text).map_err(io(format!("cannot write {}", out.display())))?;
    Ok(())
}

/// A cached evaluation's report, if there is one.
pub fn load(evals: &Path, name: &str) -> Option<EvaluationReport> {
    read(evals, name).map(|c| c.report)
}

/// A cached detection evaluation's report and row, if there is one.
pub fn load_detection(evals: &Path, name: &str) -> Option<(EvaluationReport, DetectionSummary)> {
    read(evals, name).and_then(|c| Some((c.report, c.detection?)))
}
