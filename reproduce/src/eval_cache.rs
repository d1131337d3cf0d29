//! The evaluation cache, `DIR/evals/NAME.json`: one [`CachedEvaluation`]
//! per evaluation, committed with the study so that every table can be
//! recomputed (by `--report-only`, or by anyone with a script) without
//! retraining or re-evaluating.
//!
//! An entry is reused while it was made under the protocol its spec asks
//! for, on the robot's equations of now ([`nudge_sim::dynamics_revision`]),
//! and the SHA-256 of every checkpoint (and detector) it read is still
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
    /// SHA-256 (hex) of each checkpoint read, by run name, of the detector
    /// as `detector`, and the robot's equations as `simulator` (entries
    /// written before digests were kept have none, and are redone).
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

/// The digests of the checkpoints `spec` reads, by run name, and the
/// simulator's revision of its robot.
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
    digests.insert(
        "simulator".into(),
        nudge_sim::dynamics_revision(spec.robot).into(),
    );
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

#[cfg(test)]
mod tests {
    use super::*;
    use nudge_core::{Budget, Protocol, Robot};

    /// An entry stands while its checkpoint and the robot's equations are
    /// the ones it was made with, and is redone when either changes.
    #[test]
    fn an_entry_is_redone_when_its_checkpoint_or_the_robots_equations_change() {
        let dir = std::env::temp_dir().join(format!("nudge-cache-{}", std::process::id()));
        let (runs, evals) = (dir.join("runs"), dir.join("evals"));
        std::fs::create_dir_all(runs.join("nominal-point-s0")).expect("runs");
        std::fs::create_dir_all(&evals).expect("evals");
        let victim = checkpoint(&runs, "nominal-point-s0");
        std::fs::write(&victim, b"first checkpoint").expect("checkpoint");
        let spec = Spec {
            name: "nominal-point-s0--random".into(),
            robot: Robot::Point,
            seed: 0,
            victim: "nominal-point-s0".into(),
            attacker: Who::Baseline(nudge_actor::Baseline::Random),
            budget: Budget::UNBOUNDED,
            separations: vec![0.5],
            protocol: Protocol::PaperText,
            detection: None,
        };
        // Any committed entry serves as the report (its contents are not
        // what freshness looks at).
        let committed = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../results/reproduce/evals/nominal-point-s0--adversary-point-action-s0.json"
        );
        let mut cached: CachedEvaluation =
            serde_json::from_str(&std::fs::read_to_string(committed).expect("committed entry"))
                .expect("entry");
        cached.report.protocol = spec.protocol;

        cached.inputs = input_digests(&spec, &runs);
        assert_eq!(
            cached.inputs.get("simulator").map(String::as_str),
            Some(nudge_sim::dynamics_revision(Robot::Point))
        );
        store(&evals, &spec.name, &cached).expect("store");
        assert!(is_fresh(&evals, &spec, &runs));

        let mut other_equations = cached.clone();
        other_equations
            .inputs
            .insert("simulator".into(), "point: a fitted servo".into());
        store(&evals, &spec.name, &other_equations).expect("store");
        assert!(!is_fresh(&evals, &spec, &runs), "made on other equations");

        let mut no_revision = cached.clone();
        no_revision.inputs.remove("simulator");
        store(&evals, &spec.name, &no_revision).expect("store");
        assert!(
            !is_fresh(&evals, &spec, &runs),
            "made before the revision was kept"
        );

        store(&evals, &spec.name, &cached).expect("store");
        std::fs::write(&victim, b"retrained checkpoint").expect("checkpoint");
        assert!(!is_fresh(&evals, &spec, &runs), "the checkpoint changed");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
