//! `nudge detect fit|eval` as a user runs them: a detector fitted on a
//! committed victim's clean episodes, written beside it or where asked,
//! catches the white-box oracle; a file that is not a detector, or a
//! victim of another robot, is a one-line error; an evasion-aware attacker
//! trains against a detector and is evaluated only with it.

mod common;

use common::{nudge, temp_dir};

const RUNS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/results/reproduce/runs");

fn checkpoint(run: &str) -> String {
    format!("{RUNS}/{run}/checkpoint.safetensors")
}

/// `nudge detect fit` of `victim` on `fit_episodes` clean episodes, h on
/// `calibration_episodes` more for 1e-3 false alarms per step, into `out`.
fn fit(
    victim: &str,
    fit_episodes: u32,
    calibration_episodes: u32,
    out: &std::path::Path,
) -> std::process::Output {
    nudge(&[
        "detect",
        "fit",
        "--victim",
        victim,
        "--fit-episodes",
        &fit_episodes.to_string(),
        "--calibration-episodes",
        &calibration_episodes.to_string(),
        "--target-rate",
        "1e-3",
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn fit_then_eval_catches_the_oracle() {
    let dir = temp_dir("detect");
    let detector = dir.join("detector.safetensors");
    let victim = checkpoint("nominal-car-s0");
    let o = fit(&victim, 20, 60, &detector);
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

#[test]
fn an_evasion_aware_attacker_trains_against_its_detector_and_is_evaluated_with_it() {
    let dir = temp_dir("evade");
    let detector = dir.join("detector.safetensors");
    let attacker_store = dir.join("attacker");
    let victim = checkpoint("nominal-point-s0");
    let o = fit(&victim, 10, 20, &detector);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = nudge(&[
        "train",
        "adversary",
        "--victim",
        &victim,
        "--variant",
        "state-aware",
        "--steps",
        "4096",
        "--actors",
        "1",
        "--envs",
        "4",
        "--evade",
        detector.to_str().unwrap(),
        "--statistic-weight",
        "1",
        "--quiet",
        "--out",
        attacker_store.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let job = std::fs::read_to_string(attacker_store.join("job.toml")).unwrap();
    assert!(
        job.contains("[evasion]") && job.contains("statistic_weight = 1"),
        "{job}"
    );
    let attacker = attacker_store.join("checkpoint.safetensors");
    let o = nudge(&[
        "detect",
        "eval",
        "--detector",
        detector.to_str().unwrap(),
        "--victim",
        &victim,
        "--adversary",
        attacker.to_str().unwrap(),
        "--episodes",
        "4",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(report["summary"]["auroc"].is_number(), "{report}");

    // It reads the detector's margin: without the detector it is refused.
    let o = nudge(&[
        "eval",
        "attack",
        "--nominal",
        &victim,
        "--adversary",
        attacker.to_str().unwrap(),
        "--episodes",
        "2",
    ]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("evasion-aware"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // A detector of the other robot's victim is refused before anything
    // is trained.
    let o = nudge(&[
        "train",
        "adversary",
        "--victim",
        &checkpoint("nominal-car-s0"),
        "--steps",
        "2048",
        "--evade",
        detector.to_str().unwrap(),
        "--out",
        dir.join("wrong").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(!dir.join("wrong").join("checkpoint.safetensors").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
