//! The services' logs: with `--log-format json` every line a learner and
//! an actor write is one JSON object with a timestamp and a level, and the
//! info-level events an operator reads are there by default (job loaded,
//! start, actors joining, progress, the job's end). Real processes.

use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::{nudge, temp_dir};

#[test]
fn json_log_lines_parse_and_carry_the_info_events() {
    let dir = temp_dir("logs-json");
    let job = dir.join("job.toml");
    std::fs::write(
        &job,
        format!(
            "job_id = \"logged\"\nkind = \"nominal\"\nrobot = \"point\"\nsteps = 4096\nenvs = 4\nstore = {:?}\n[ppo]\nupdate_interval = 512\nminibatch_size = 256\nepochs = 1\n",
            dir.join("store").display().to_string()
        ),
    )
    .unwrap();
    // No RUST_LOG: the services' default level (info) applies.
    let (learner, url, lines) = common::start_logged_learner(&[
        "--config",
        job.to_str().unwrap(),
        "--listen",
        "127.0.0.1:0",
        "--log-format",
        "json",
    ]);
    let actor = Command::new(env!("CARGO_BIN_EXE_nudge"))
        .args([
            "actor",
            "--learner",
            &url,
            "--envs",
            "4",
            "--id",
            "logged-actor",
            "--log-format",
            "json",
        ])
        .env_remove("RUST_LOG")
        .output()
        .unwrap();
    assert!(
        actor.status.success(),
        "{}",
        String::from_utf8_lossy(&actor.stderr)
    );
    // The learner logs the job's end within its progress period.
    let deadline = Instant::now() + Duration::from_secs(15);
    while !String::from_utf8_lossy(&nudge(&["status", "--learner", &url]).stdout)
        .contains("finished")
    {
        assert!(Instant::now() < deadline, "the job did not finish");
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_secs(11));
    drop(learner);
    let learner_log: String = lines.iter().map(|l| l + "\n").collect();
    let messages = |log: &str, who: &str| -> Vec<String> {
        log.lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| {
                let v: serde_json::Value = serde_json::from_str(l)
                    .unwrap_or_else(|e| panic!("{who}: not a JSON line ({e}): {l}"));
                assert!(v["timestamp"].is_string(), "{who}: no timestamp: {l}");
                assert!(v["level"].is_string(), "{who}: no level: {l}");
                v["fields"]["message"]
                    .as_str()
                    .unwrap_or_default()
                    .to_string()
            })
            .collect()
    };
    let said = messages(&learner_log, "learner");
    for wanted in [
        "job logged loaded",
        "starting at version 0",
        "actor logged-actor joined",
        "progress: ",
        "job finished: ",
    ] {
        assert!(
            said.iter().any(|m| m.contains(wanted)),
            "the learner never said {wanted:?}: {said:?}"
        );
    }
    let actor_said = messages(&String::from_utf8_lossy(&actor.stderr), "actor");
    assert!(
        actor_said
            .iter()
            .any(|m| m.contains("seed ") && m.contains("assigned by the learner")),
        "{actor_said:?}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
