//! Checkpoint files round-trip exactly, and every kind of damage gives an
//! error that names the file and the problem.

use nudge_policy::{ActorCritic, Architecture, Checkpoint, CheckpointMeta, OptimizerState};

fn sample() -> Checkpoint {
    let mut model = ActorCritic::new(&Architecture::nominal(28, 2), 5);
    model.log_std = vec![-0.5, -0.25];
    let batch: Vec<f32> = (0..28 * 10)
        .map(|i| (i as f32 * 0.37).sin() * 3.0)
        .collect();
    model.normalizer.update(&batch);
    let sizes = model.param_sizes();
    let optimizer = OptimizerState {
        step: 17,
        first_moment: sizes
            .iter()
            .map(|&n| (0..n).map(|i| i as f32 * 1e-3).collect())
            .collect(),
        second_moment: sizes
            .iter()
            .map(|&n| (0..n).map(|i| i as f32 * 1e-6).collect())
            .collect(),
    };
    Checkpoint {
        meta: CheckpointMeta {
            role: nudge_core::Role::Nominal,
            run_id: "test-run".into(),
            version: 3,
            env_steps: 6144,
            created_at: nudge_policy::checkpoint::now_rfc3339(),
            robot: Some(nudge_core::Robot::Point),
            extra: [("ppo.seed".to_string(), "4".to_string())].into(),
        },
        model,
        optimizer: Some(optimizer),
    }
}

fn temp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("nudge-ckpt-{}-{name}", std::process::id()))
}

#[test]
fn round_trip_is_exact() {
    let ckpt = sample();
    let path = temp("roundtrip.safetensors");
    ckpt.save(&path).unwrap();
    let back = Checkpoint::load(&path).unwrap();
    assert_eq!(back, ckpt);
    let obs: Vec<f32> = (0..28).map(|i| i as f32 * 0.1).collect();
    assert_eq!(back.model.mean_action(&obs), ckpt.model.mean_action(&obs));
    let _ = std::fs::remove_file(path);
}

#[test]
fn truncated_and_corrupt_files_are_refused_with_the_file_name() {
    let bytes = sample().to_bytes().unwrap();
    for (name, data) in [
        ("truncated", bytes[..bytes.len() / 2].to_vec()),
        ("tiny", bytes[..5].to_vec()),
        ("empty", Vec::new()),
        (
            "garbage",
            (0..4000u32).map(|i| (i * 7919 % 251) as u8).collect(),
        ),
    ] {
        let path = temp(name);
        std::fs::write(&path, &data).unwrap();
        let e = Checkpoint::load(&path).unwrap_err();
        let text = e.to_string();
        assert!(text.contains(&path.display().to_string()), "{text}");
        let _ = std::fs::remove_file(path);
    }
    let e = Checkpoint::load(std::path::Path::new("/nonexistent/x.safetensors")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/x.safetensors"));
}

#[test]
fn shape_and_value_damage_is_named() {
    // Claim a wider first hidden layer than the tensors hold.
    let mut ckpt = sample();
    ckpt.optimizer = None;
    let mut bytes = ckpt.to_bytes().unwrap();
    let needle = b"\"policy_hidden\":\"64,64\"";
    let at = bytes
        .windows(needle.len())
        .position(|w| w == needle)
        .expect("the metadata is in the header");
    bytes[at + needle.len() - 5] = b'5'; // "64,64" -> "65,64": same length
    let e = Checkpoint::from_bytes(&bytes, "wide.safetensors").unwrap_err();
    assert!(
        e.to_string().contains("policy.0.weight") && e.to_string().contains("shape"),
        "{e}"
    );

    // A NaN weight.
    let mut ckpt = sample();
    ckpt.model.policy.layers[1].weight[(3, 4)] = f32::NAN;
    let bytes = ckpt.to_bytes().unwrap();
    let e = Checkpoint::from_bytes(&bytes, "nan.safetensors").unwrap_err();
    assert!(
        e.to_string().contains("non-finite") && e.to_string().contains("policy.1.weight"),
        "{e}"
    );

    // Not ours: valid safetensors without our metadata.
    let other = safetensors::serialize(
        Vec::<(String, safetensors::tensor::TensorView)>::new(),
        None,
    )
    .unwrap();
    let e = Checkpoint::from_bytes(&other, "other.safetensors").unwrap_err();
    assert!(e.to_string().contains("metadata"), "{e}");
}
