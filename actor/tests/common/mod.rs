//! What the actor's tests share: the committed victim they watch.

use nudge_policy::Checkpoint;

/// The committed seed-0 Point π_nom.
pub fn point_victim() -> Checkpoint {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../results/reproduce/runs/nominal-point-s0/checkpoint.safetensors"
    );
    Checkpoint::load(std::path::Path::new(path)).unwrap()
}
