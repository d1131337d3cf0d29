//! nudge's side of the Python check: the mean action of a checkpoint for
//! observations given as JSON rows on stdin; prints JSON rows, like
//! `python/mean_action.py`.
//!
//! `cargo run --release -p nudge-policy --example mean_action -- FILE < obs.json`

use std::io::Read;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: mean_action CHECKPOINT < observations.json")?;
    let ckpt = nudge_policy::Checkpoint::load(std::path::Path::new(&path))?;
    let mut input = String::new();
    std::io::stdin().read_to_string(&mut input)?;
    let observations: Vec<Vec<f32>> = serde_json::from_str(&input)?;
    let actions: Vec<Vec<f32>> = observations
        .iter()
        .map(|o| ckpt.model.mean_action(o))
        .collect();
    println!("{}", serde_json::to_string(&actions)?);
    Ok(())
}
