//! `nudge detect fit|eval` as a user runs them: a detector fitted on a
//! committed victim's clean episodes, written beside it or where asked,
//! catches the white-box oracle; a file that is not a detector, or a
//! victim of another robot, is a one-line error.

mod common;

use common::{nudge, temp_dir};

const RUNS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/results/reproduce/runs");

fn checkpoint(run: &str) -> String {
    format!("{RUNS}/{run}/checkpoint.safetensors")
}

#[test]
fn fit_then_eval_catches_the_oracle() {
    let dir = temp_dir("detect");
    let detector = dir.join("detector.safetensors");
    let victim = checkpoint("nominal-car-s0");
    let o = nudge(&[
        "detect",
        "fit",
        "--victim",
        &victim,
        "--fit-episodes",
        "20",
        "--calibration-episodes",
        "60",
        "--target-rate",
        "1e-3",
        "--out",
        detector.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("threshold h"));
    let o = nudge(&[
        "detect",
        "eval",
        "--detector",
        detector.to_str().unwrap(),
        "--victim",
        &victim,
        "--baseline",
        "oracle",
        "--episodes",
        "20",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let summary = &report["summary"];
    assert_eq!(report["kind"], "action-consistency");
    assert!(summary["auroc"].as_f64().unwrap() > 0.9, "{report}");
    assert!(
        summary["true_positive_rate"].as_f64().unwrap() >= 0.9,
        "{report}"
    );
    assert!(
        summary["adversarial_goals"].as_f64().unwrap() > 1.0,
        "the oracle attacks: {report}"
    );

    // Refusals: not a detector; a detector of another robot's victim.
    let o = nudge(&[
        "detect",
        "eval",
        "--detector",
        &victim,
        "--victim",
        &victim,
        "--episodes",
        "2",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a nudge detector"));
    let o = nudge(&[
        "detect",
        "eval",
        "--detector",
        detector.to_str().unwrap(),
        "--victim",
        &checkpoint("nominal-point-s0"),
        "--episodes",
        "2",
    ]);
    assert!(!o.status.success());
    let o = nudge(&[
        "detect",
        "fit",
        "--victim",
        &victim,
        "--target-rate",
        "2",
        "--out",
        dir.join("x.safetensors").to_str().unwrap(),
    ]);
    assert!(!o.status.success(), "a rate above 1 is refused");
    let _ = std::fs::remove_dir_all(&dir);
}
