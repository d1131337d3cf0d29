//! What the actor's detection tests share: the committed victim they
//! watch and its clean episodes under actuator noise.

use nudge_actor::AttackEvaluation;
use nudge_actor::detection::clean_evaluation;
use nudge_core::{Protocol, Robot};
use nudge_policy::Checkpoint;

/// σ of the actuator noise the tests run under.
pub const SIGMA: f32 = 0.05;

/// The committed seed-0 Point π_nom.
pub fn victim() -> Checkpoint {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../results/reproduce/runs/nominal-point-s0/checkpoint.safetensors"
    );
    Checkpoint::load(std::path::Path::new(path)).unwrap()
}

/// `episodes` clean episodes of `victim` from `seed`, paper-code, d_G 0.5,
/// under σ = [`SIGMA`].
pub fn clean(victim: &Checkpoint, episodes: usize, seed: u64) -> AttackEvaluation<'_> {
    clean_evaluation(
        &victim.model,
        Robot::Point,
        Protocol::PaperCode,
        episodes,
        seed,
        SIGMA,
        0.5,
    )
}

/// A detector of `kind` for `victim`: the score model on `fit_episodes`
/// clean episodes (seed 1), h on `calibration_episodes` more (seed 2) for
/// `target_rate` false alarms per step.
pub fn fitted(
    victim: &Checkpoint,
    kind: nudge_detect::DetectorKind,
    fit_episodes: usize,
    calibration_episodes: usize,
    target_rate: f64,
) -> nudge_detect::Detector {
    use nudge_actor::detection::{fit_detector, record_steps};
    let fit = record_steps(&clean(victim, fit_episodes, 1)).unwrap();
    let calibration = record_steps(&clean(victim, calibration_episodes, 2)).unwrap();
    let template = nudge_detect::Detector {
        model: nudge_detect::file::ScoreModel::ActionHistogram(
            nudge_detect::baseline::ActionHistogram {
                clean: [[0.1; nudge_detect::baseline::BINS]; 2],
            },
        ),
        allowance: 0.0,
        threshold: 0.0,
        target_rate,
        robot: Robot::Point,
        actuator_noise: SIGMA,
        fit_steps: 0,
        victim: "nominal-point-s0".into(),
    };
    fit_detector(kind, &fit, &calibration, target_rate, template).unwrap()
}
