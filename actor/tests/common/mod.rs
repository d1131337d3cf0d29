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
