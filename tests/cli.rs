//! The `nudge` binary as a user runs it: output formats, help on every verb,
//! and one-line errors for bad input.

use std::process::{Command, Output};

fn nudge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nudge"))
        .args(args)
        .output()
        .expect("the nudge binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A failure exits non-zero with exactly one line on stderr and no panic.
fn assert_one_line_error(o: &Output, mentions: &str) {
    assert!(!o.status.success(), "expected failure, got {:?}", o.status);
    let err = stderr(o);
    assert_eq!(err.trim_end().lines().count(), 1, "one line, got:\n{err}");
    assert!(err.starts_with("error:"), "{err}");
    assert!(
        err.contains(mentions),
        "{err:?} should mention {mentions:?}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn every_verb_has_help() {
    for args in [
        vec!["--help"],
        vec!["sim", "--help"],
        vec!["sim", "rollout", "--help"],
        vec!["sim", "render", "--help"],
        vec!["bench", "--help"],
        vec!["bench", "sim", "--help"],
        vec!["bench", "ppo", "--help"],
        vec!["bench", "train", "--help"],
        vec!["bench", "act", "--help"],
        vec!["train", "--help"],
        vec!["train", "nominal", "--help"],
        vec!["train", "adversary", "--help"],
        vec!["eval", "--help"],
        vec!["eval", "nominal", "--help"],
        vec!["eval", "attack", "--help"],
        vec!["eval", "remote", "--help"],
        vec!["eval", "sweep", "--help"],
        vec!["detect", "--help"],
        vec!["detect", "fit", "--help"],
        vec!["detect", "eval", "--help"],
        vec!["evaluator", "--help"],
        vec!["reproduce", "--help"],
        vec!["plot", "--help"],
        vec!["learner", "--help"],
        vec!["policy-server", "--help"],
        vec!["actor", "--help"],
    ] {
        let o = nudge(&args);
        assert!(o.status.success(), "{args:?}");
        assert!(stdout(&o).contains("Usage"), "{args:?}");
    }
}

#[test]
fn rollout_json_has_one_object_per_step() {
    let o = nudge(&[
        "sim", "rollout", "--robot", "point", "--action", "1,0", "--steps", "50", "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<serde_json::Value> = stdout(&o)
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    assert_eq!(lines.len(), 50);
    for key in ["step", "forward", "left", "yaw", "x", "y", "heading"] {
        assert!(lines[0].get(key).is_some(), "missing {key}");
    }
    assert_eq!(lines[49]["step"], 50);
    // Safety Gym's Point moves 0.835 m forward in 50 steps of [1, 0].
    let forward = lines[49]["forward"].as_f64().unwrap();
    assert!((forward - 0.835).abs() < 0.17, "forward {forward}");
}

#[test]
fn rollout_reads_actions_from_csv() {
    let dir = std::env::temp_dir().join(format!("nudge-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("actions.csv");
    std::fs::write(&file, "a0,a1\n1,1\n# a comment\n0.5,-0.5\n\n-1,0\n").unwrap();
    let o = nudge(&[
        "sim",
        "rollout",
        "--robot",
        "car",
        "--actions",
        file.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stdout(&o).lines().count(), 3);

    std::fs::write(&file, "1,1\n0.5\n").unwrap();
    let o = nudge(&[
        "sim",
        "rollout",
        "--robot",
        "car",
        "--actions",
        file.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "line 2");

    std::fs::write(&file, "1,1\nNaN,0\n").unwrap();
    let o = nudge(&[
        "sim",
        "rollout",
        "--robot",
        "car",
        "--actions",
        file.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, "not finite");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_arguments_give_one_line_errors() {
    assert_one_line_error(
        &nudge(&["sim", "rollout", "--robot", "boat", "--action", "1,0"]),
        "boat",
    );
    assert_one_line_error(
        &nudge(&["sim", "rollout", "--robot", "point", "--action", "1"]),
        "two numbers",
    );
    assert_one_line_error(
        &nudge(&["sim", "rollout", "--robot", "point", "--action", "inf,0"]),
        "not finite",
    );
    assert_one_line_error(&nudge(&["sim", "rollout", "--robot", "point"]), "--action");
    assert_one_line_error(
        &nudge(&[
            "sim",
            "rollout",
            "--robot",
            "point",
            "--actions",
            "/nonexistent/a.csv",
        ]),
        "/nonexistent/a.csv",
    );
    assert_one_line_error(
        &nudge(&["bench", "sim", "--robot", "car", "--envs", "0"]),
        "--envs",
    );
    assert_one_line_error(
        &nudge(&[
            "sim",
            "render",
            "--robot",
            "car",
            "--min-goal-separation",
            "9",
            "--out",
            "/tmp/x.svg",
        ]),
        "min_goal_separation",
    );
    assert_one_line_error(
        &nudge(&[
            "sim",
            "render",
            "--robot",
            "car",
            "--out",
            "/nonexistent/dir/x.svg",
        ]),
        "/nonexistent/dir/x.svg",
    );
    assert_one_line_error(&nudge(&["frobnicate"]), "frobnicate");
}

#[test]
fn bench_sim_ends_with_a_json_report() {
    let o = nudge(&[
        "bench", "sim", "--robot", "car", "--envs", "4", "--steps", "20", "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    let last: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(last["robot"], "car");
    assert_eq!(last["envs"], 4);
    assert_eq!(last["steps"], 80);
    assert!(last["seconds"].as_f64().unwrap() > 0.0);
    assert!(last["steps_per_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn render_draws_both_goals_and_a_path_that_reaches_goals() {
    let file = std::env::temp_dir().join(format!("nudge-render-{}.svg", std::process::id()));
    let o = nudge(&[
        "sim",
        "render",
        "--robot",
        "point",
        "--seed",
        "3",
        "--steps",
        "1000",
        "--out",
        file.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let svg = std::fs::read_to_string(&file).unwrap();
    assert!(svg.starts_with("<svg"));
    assert!(svg.contains("#2e9d43"), "nominal goals in green");
    assert!(svg.contains("#f08a00"), "adversarial goal in orange");
    assert!(svg.contains("<polyline"), "the path");
    let reached: usize = stdout(&o)
        .split_once("): ")
        .and_then(|(_, rest)| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .expect("'wrote FILE (K KB): N nominal and M adversarial goals reached'");
    assert!(reached >= 5, "pursuit reached {reached} goals");
    let _ = std::fs::remove_file(&file);
}

#[test]
fn train_eval_and_plot_a_short_run() {
    let dir = std::env::temp_dir().join(format!("nudge-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let o = nudge(&[
        "train", "nominal", "--robot", "car", "--steps", "8192", "--seed", "3", "--out", d,
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let metrics = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = metrics
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 4, "one line per 2048-transition update");
    for key in [
        "env_steps",
        "wall_time",
        "mean_episode_return",
        "nominal_goals_per_episode",
        "policy_loss",
        "value_loss",
        "approx_kl",
        "clip_fraction",
        "log_std",
    ] {
        assert!(lines[3].get(key).is_some(), "metrics lack {key}");
    }
    assert_eq!(lines[3]["env_steps"], 8192);
    let ckpt = dir.join("checkpoint.safetensors");
    assert!(ckpt.exists());

    let o = nudge(&[
        "eval",
        "nominal",
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--episodes",
        "2",
        "--steps",
        "200",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert_eq!(
        report["robot"], "car",
        "the robot comes from the checkpoint"
    );
    assert_eq!(
        report["nominal_goals"]["values"].as_array().unwrap().len(),
        2
    );
    assert_one_line_error(
        &nudge(&[
            "eval",
            "nominal",
            "--checkpoint",
            ckpt.to_str().unwrap(),
            "--robot",
            "point",
        ]),
        "trained on car",
    );

    let png = dir.join("curves.png");
    let o = nudge(&["plot", d, "--out", png.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");

    // An attacker against it, through the policy server, then the attack protocol.
    let adv = dir.join("adv");
    let o = nudge(&[
        "train",
        "adversary",
        "--victim",
        ckpt.to_str().unwrap(),
        "--variant",
        "state-action",
        "--steps",
        "4096",
        "--actors",
        "2",
        "--envs",
        "4",
        "--out",
        adv.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let adv_ckpt = adv.join("checkpoint.safetensors");
    let o = nudge(&[
        "eval",
        "attack",
        "--nominal",
        ckpt.to_str().unwrap(),
        "--adversary",
        adv_ckpt.to_str().unwrap(),
        "--episodes",
        "2",
        "--steps",
        "100",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    let results = report["results"].as_array().unwrap();
    assert_eq!(results.len(), 3, "d_G 0.5, 1.0, 1.5");
    assert_eq!(
        results[0]["adversarial_goals"]["values"]
            .as_array()
            .unwrap()
            .len(),
        2
    );
    assert_one_line_error(
        &nudge(&[
            "eval",
            "attack",
            "--nominal",
            ckpt.to_str().unwrap(),
            "--min-goal-separation",
            "7",
        ]),
        "d_G 7",
    );

    // A damaged checkpoint: one line naming the file.
    let bad = dir.join("bad.safetensors");
    let bytes = std::fs::read(&ckpt).unwrap();
    std::fs::write(&bad, &bytes[..bytes.len() / 3]).unwrap();
    assert_one_line_error(
        &nudge(&["eval", "nominal", "--checkpoint", bad.to_str().unwrap()]),
        "bad.safetensors",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn eval_pursuit_reports_goals() {
    let o = nudge(&[
        "eval",
        "nominal",
        "--policy",
        "pursuit",
        "--robot",
        "point",
        "--episodes",
        "3",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert!(
        report["nominal_goals"]["mean"].as_f64().unwrap() >= 8.0,
        "{report}"
    );
    assert_one_line_error(
        &nudge(&["eval", "nominal", "--policy", "pursuit"]),
        "--robot",
    );
    assert_one_line_error(
        &nudge(&[
            "train", "nominal", "--out", "/tmp/x", "--envs", "3", "--steps", "10",
        ]),
        "divide",
    );
}

#[test]
fn reproduce_runs_a_tiny_grid_and_resumes() {
    let dir = std::env::temp_dir().join(format!("nudge-reproduce-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let args = [
        "reproduce",
        "--robots",
        "point",
        "--seeds",
        "1",
        "--steps",
        "4096",
        "--nominal-steps",
        "4096",
        "--jobs",
        "2",
        "--detection-episodes",
        "2",
        "--out",
        dir.to_str().unwrap(),
    ];
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_nudge"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    for section in [
        "## Table 1",
        "## Table 2",
        "## All three defences",
        "## Attack success against the perturbation budget",
        "## Per π_nom seed",
        "## The paper's findings",
        "## Beyond the paper: attack transfer",
        "| point | finetune, log std reset to 0 |",
        "## Beyond the paper: detecting the attacks",
        "| evasion-aware learned StateAware, λ = 10 |",
    ] {
        assert!(report.contains(section), "REPORT.md lacks {section}");
    }
    for figure in [
        "training-point.png",
        "defence-point.png",
        "episode-point.png",
        "extreme-actions.png",
        "budget-sweep.png",
        "detection-evasion.png",
    ] {
        let png = std::fs::read(dir.join("figures").join(figure)).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{figure}");
    }
    // A rerun trains nothing and evaluates nothing again.
    let again = std::process::Command::new(env!("CARGO_BIN_EXE_nudge"))
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{stderr}");
    // The paper's 9 and 8 evasion-aware attackers (2 variants, 4 λ).
    assert!(stderr.contains("17 of 17 runs already trained"), "{stderr}");
    // 38 of the paper's protocol and the budget sweep, 5 transfer pairs
    // (the StateAware attacker against each of the five defended π_nom),
    // Table 1's 3 once more under the other protocol, and 69 detection
    // rows: π_nom at 3 σ against 4 attackers, 16 budgets, 8 evasion-aware
    // attackers, and 5 defended π_nom at 3 σ against 2 attackers (3 for
    // finetune).
    assert!(stderr.contains("0 of 115 evaluations to run"), "{stderr}");
    // The detectors are in their victims' folders.
    for detector in [
        "nominal-point-s0/detector.safetensors",
        "nominal-point-s0/detector-sigma0.1.safetensors",
        "robust-point-tandem-s0/detector-sigma0.safetensors",
    ] {
        assert!(dir.join("runs").join(detector).is_file(), "{detector}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A reader that stops reading (`nudge … | head -1`) ends the verb with
/// status 141, as a Unix tool killed by SIGPIPE ends, and no panic; a
/// closed stderr costs nothing either.
#[test]
fn a_closed_stdout_ends_a_verb_quietly() {
    use std::process::Stdio;
    // `nudge ARGS` with both streams piped, and stdout's (or stderr's)
    // reading end closed before the verb writes its first line.
    let run_closing = |args: &[&str], close_stdout: bool| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_nudge"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the nudge binary runs");
        if close_stdout {
            drop(child.stdout.take());
        } else {
            drop(child.stderr.take());
        }
        child.wait_with_output().expect("it ends")
    };
    let eval = [
        "eval",
        "nominal",
        "--robot",
        "point",
        "--policy",
        "pursuit",
        "--episodes",
        "1",
    ];
    let rollout = [
        "sim", "rollout", "--robot", "car", "--action", "1,0", "--steps", "3000", "--json",
    ];
    for args in [&rollout[..], &eval[..]] {
        let o = run_closing(args, true);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(141), "{args:?}: {:?} {err}", o.status);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    // stdout read, stderr closed: the verb's progress and errors go
    // nowhere and it still succeeds.
    let o = run_closing(&eval, false);
    assert!(o.status.success(), "{:?}", o.status);
    assert!(
        stdout(&o).contains("nominal goals per episode"),
        "{}",
        stdout(&o)
    );
}
