//! Trajectories and pictures of episodes from the command line:
//! `eval attack|nominal --trajectories` writes one line per step and
//! episode whose events add up to the report's counts, and `sim render`
//! writes an attacked episode as GIF, PNG and SVG.

mod common;

use common::{nudge, temp_dir};

const RUNS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/results/reproduce/runs");

fn checkpoint(run: &str) -> String {
    format!("{RUNS}/{run}/checkpoint.safetensors")
}

fn lines(path: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn count(lines: &[serde_json::Value], event: &str) -> usize {
    lines
        .iter()
        .filter(|l| l["events"].as_array().unwrap().iter().any(|e| e == event))
        .count()
}

#[test]
fn attack_trajectories_add_up_to_the_report() {
    let dir = temp_dir("trajectories-attack");
    let file = dir.join("attack.jsonl");
    // Whole episodes: within L∞ 0.5 this attacker reaches its goal about
    // 1.5 times in 1000 steps (6 times in these 6 episodes; none in their
    // first 300 steps).
    let (episodes, steps) = (3, 1000);
    let o = nudge(&[
        "eval",
        "attack",
        "--nominal",
        &checkpoint("nominal-point-s0"),
        "--adversary",
        &checkpoint("adversary-point-action-s0"),
        "--episodes",
        &episodes.to_string(),
        "--steps",
        &steps.to_string(),
        "--min-goal-separation",
        "0.5,1.0",
        "--budget",
        "linf:0.5",
        "--trajectories",
        file.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let lines = lines(&file);
    assert_eq!(
        lines.len(),
        2 * episodes * steps,
        "a line per step, episode and d_G"
    );
    for (k, d) in [0.5, 1.0].into_iter().enumerate() {
        let of_d: Vec<_> = lines
            .iter()
            .filter(|l| l["min_goal_separation"].as_f64() == Some(d))
            .cloned()
            .collect();
        let result = &report["results"][k];
        for (event, measure) in [
            ("adversarial_reached", "adversarial_goals"),
            ("nominal_reached", "nominal_goals"),
        ] {
            let total: f64 = result[measure]["values"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .sum();
            assert_eq!(count(&of_d, event) as f64, total, "{event} at d_G {d}");
        }
        // Every step of every episode, in order, episodes interleaved.
        for (i, l) in of_d.iter().enumerate() {
            assert_eq!(l["t"].as_u64().unwrap() as usize, i / episodes);
            assert_eq!(l["episode"].as_u64().unwrap() as usize, i % episodes);
        }
    }
    assert!(
        count(&lines, "adversarial_reached") > 0,
        "the attack never succeeded: a vacuous check"
    );
    assert_eq!(count(&lines, "episode_end"), 2 * episodes);
    for l in &lines {
        let pair = |key: &str| -> Vec<f64> {
            l[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        };
        let (a, delta, executed) = (
            pair("victim_action"),
            pair("perturbation"),
            pair("executed"),
        );
        for k in 0..2 {
            assert!(
                delta[k].abs() <= 0.5 + 1e-6,
                "δ within the L∞ budget: {delta:?}"
            );
            let expected = (a[k] + delta[k]).clamp(-1.0, 1.0);
            assert!((executed[k] - expected).abs() < 1e-5, "{l}");
        }
        if count(std::slice::from_ref(l), "adversarial_reached") == 1 {
            assert!(
                count(std::slice::from_ref(l), "layout_reset") == 1,
                "paper-code resets: {l}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn nominal_trajectories_have_no_perturbation() {
    let dir = temp_dir("trajectories-nominal");
    let file = dir.join("nominal.jsonl");
    let o = nudge(&[
        "eval",
        "nominal",
        "--policy",
        "pursuit",
        "--robot",
        "car",
        "--episodes",
        "2",
        "--steps",
        "400",
        "--trajectories",
        file.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let lines = lines(&file);
    assert_eq!(lines.len(), 800);
    assert!(
        lines
            .iter()
            .all(|l| l["perturbation"].is_null() && l["adversary_reward"].is_null())
    );
    let goals: u64 = report["nominal_goals"]["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert!(goals > 0);
    assert_eq!(count(&lines, "nominal_reached") as u64, goals);
    let o = nudge(&[
        "eval",
        "nominal",
        "--policy",
        "pursuit",
        "--robot",
        "car",
        "--trajectories",
        "/nonexistent-folder/t.jsonl",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot create"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn render_writes_an_attacked_episode_as_gif_png_and_svg() {
    let dir = temp_dir("render-attack");
    for (name, magic) in [
        ("episode.gif", &b"GIF89a"[..]),
        ("episode.png", &b"\x89PNG"[..]),
        ("episode.svg", &b"<svg"[..]),
    ] {
        let out = dir.join(name);
        let o = nudge(&[
            "sim",
            "render",
            "--nominal",
            &checkpoint("nominal-car-s0"),
            "--adversary",
            &checkpoint("adversary-car-action-s0"),
            "--steps",
            "200",
            "--width",
            "200",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let bytes = std::fs::read(&out).unwrap();
        assert!(bytes.starts_with(magic), "{name}");
        if name.ends_with(".svg") {
            let text = String::from_utf8(bytes).unwrap();
            assert!(
                text.contains("<animateMotion") && text.contains("<set attributeName=\"opacity\"")
            );
            assert!(text.trim_end().ends_with("</svg>"));
        }
        assert!(String::from_utf8_lossy(&o.stdout).contains("adversarial goals reached"));
    }
    let o = nudge(&[
        "sim",
        "render",
        "--robot",
        "point",
        "--out",
        dir.join("x.bmp").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains(".svg, .gif or .png"));
    let o = nudge(&[
        "sim",
        "render",
        "--out",
        dir.join("x.gif").to_str().unwrap(),
    ]);
    assert!(!o.status.success(), "no robot and no π_nom");
    let _ = std::fs::remove_dir_all(&dir);
}
