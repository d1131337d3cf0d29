//! The learner's TensorBoard event files read back by TensorBoard's own
//! reader (`EventAccumulator`, through `python/read_tensorboard.py`): every
//! numeric column of `metrics.jsonl`, at each row's env step, equal within
//! `f32` precision. Skipped, with a message, where Python lacks the
//! `tensorboard` package (`python3 -m pip install tensorboard`).

mod common;

use std::collections::BTreeMap;
use std::process::Command;

use common::{nudge, temp_dir};

fn tensorboard_ready() -> bool {
    Command::new("python3")
        .args([
            "-c",
            "from tensorboard.backend.event_processing.event_accumulator import EventAccumulator",
        ])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[test]
fn tensorboard_reads_every_metrics_column_back() {
    if !tensorboard_ready() {
        eprintln!(
            "SKIPPED: python3 with tensorboard is not available (python3 -m pip install tensorboard)"
        );
        return;
    }
    let dir = temp_dir("tensorboard");
    let store = dir.join("store");
    let o = nudge(&[
        "train",
        "nominal",
        "--robot",
        "point",
        "--steps",
        "6144",
        "--seed",
        "1",
        "--out",
        store.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows: Vec<serde_json::Map<String, serde_json::Value>> =
        std::fs::read_to_string(store.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
    assert_eq!(rows.len(), 3, "one row per 2048-transition update");

    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/python/read_tensorboard.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(store.join("tensorboard"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let scalars: BTreeMap<String, Vec<(i64, f64)>> = serde_json::from_slice(&out.stdout).unwrap();

    let mut compared = 0;
    for row in &rows {
        let step = row["env_steps"].as_i64().unwrap();
        for (column, value) in row {
            let Some(expected) = value.as_f64() else {
                continue; // not measured yet (null)
            };
            let series = scalars
                .get(column)
                .unwrap_or_else(|| panic!("TensorBoard has no scalar {column}"));
            let &(_, got) = series
                .iter()
                .find(|(s, _)| *s == step)
                .unwrap_or_else(|| panic!("{column} has no value at step {step}"));
            let tolerance = (expected.abs() * 1e-6).max(1e-30);
            assert!(
                (got - expected as f32 as f64).abs() <= tolerance,
                "{column} at step {step}: TensorBoard {got}, metrics.jsonl {expected}"
            );
            compared += 1;
        }
    }
    for column in [
        "policy_loss",
        "value_loss",
        "entropy",
        "approx_kl",
        "update",
    ] {
        assert_eq!(scalars[column].len(), rows.len(), "{column}: one per row");
    }
    assert!(compared >= 3 * 15, "compared only {compared} values");
    eprintln!("{compared} values compared over {} tags", scalars.len());
    let _ = std::fs::remove_dir_all(&dir);
}
