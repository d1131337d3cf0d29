//! The documented Python snippet (`python/mean_action.py`) reads a nudge
//! checkpoint with the `safetensors` package and computes the same mean
//! action as nudge to 1e-5. Skipped, with a message, where Python lacks
//! `safetensors` or `numpy` (`python3 -m pip install safetensors numpy`).

use std::io::Write;
use std::process::{Command, Stdio};

use nudge_policy::{ActorCritic, Architecture, Checkpoint, CheckpointMeta};

fn python_ready() -> bool {
    Command::new("python3")
        .args(["-c", "import safetensors, numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[test]
fn python_snippet_gives_the_same_mean_action() {
    if !python_ready() {
        eprintln!(
            "SKIPPED: python3 with safetensors and numpy is not available (python3 -m pip install safetensors numpy)"
        );
        return;
    }
    let mut model = ActorCritic::new(&Architecture::nominal(28, 2), 21);
    // Weights of a trained scale, not the tiny initial output layer.
    for w in model.policy.layers[2].weight.iter_mut() {
        *w *= 80.0;
    }
    let data: Vec<f32> = (0..28 * 50)
        .map(|i| ((i * 31 % 97) as f32 * 0.21).sin() * 2.0 + 0.3)
        .collect();
    model.normalizer.update(&data);
    let path =
        std::env::temp_dir().join(format!("nudge-python-{}.safetensors", std::process::id()));
    Checkpoint {
        meta: CheckpointMeta {
            role: nudge_core::Role::Nominal,
            ..Default::default()
        },
        model: model.clone(),
        optimizer: None,
    }
    .save(&path)
    .unwrap();
    let observations: Vec<Vec<f32>> = (0..20)
        .map(|j| {
            (0..28)
                .map(|k| ((j * 28 + k) as f32 * 0.37).cos() * 3.0)
                .collect()
        })
        .collect();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/python/mean_action.py");
    let mut child = Command::new("python3")
        .arg(script)
        .arg(&path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(serde_json::to_string(&observations).unwrap().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let python: Vec<Vec<f64>> = serde_json::from_slice(&out.stdout).unwrap();
    let mut worst = 0.0f64;
    for (obs, theirs) in observations.iter().zip(&python) {
        let ours = model.mean_action(obs);
        for (a, b) in ours.iter().zip(theirs) {
            worst = worst.max((*a as f64 - b).abs());
        }
    }
    eprintln!("worst |nudge − python| mean action difference: {worst:.2e}");
    assert!(worst < 1e-5, "worst difference {worst}");
    let _ = std::fs::remove_file(path);
}
