//! A learner restarted on its store, with real processes: an actor that
//! outlives its learner keeps the seed it plays with, so the restarted
//! learner must give its id the same index again (status shows the seed it
//! uses) and a new actor an index no actor was given; and the metrics tell
//! the job's progress across the restart, while this process's counters
//! start from 0.

mod common;

use std::time::{Duration, Instant};

use common::{
    Proc, Service, free_port, http_get, metric_sum, nominal_job, nudge, spawn_actor, start_service,
    temp_dir,
};

/// `nudge status --json`, or `None` while the learner does not answer.
fn status(url: &str) -> Option<serde_json::Value> {
    let out = nudge(&["status", "--learner", url, "--json"]);
    if !out.status.success() {
        return None;
    }
    serde_json::from_slice(&out.stdout).ok()
}

/// The seed index of each live actor.
fn live_seeds(status: &serde_json::Value) -> Vec<(String, u64)> {
    let mut seeds: Vec<(String, u64)> = status["actors"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|a| a["state"] == "live")
        .map(|a| {
            (
                a["actor_id"].as_str().unwrap_or("").to_string(),
                a["seed_index"].as_u64().unwrap_or(u64::MAX),
            )
        })
        .collect();
    seeds.sort();
    seeds
}

/// Waits until exactly the actors `ids` are live; their seed indexes.
fn wait_live(url: &str, ids: &[&str]) -> Vec<(String, u64)> {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(s) = status(url) {
            let seeds = live_seeds(&s);
            let live: Vec<&str> = seeds.iter().map(|(id, _)| id.as_str()).collect();
            if live == ids {
                return seeds;
            }
            assert!(Instant::now() < deadline, "waiting for {ids:?}, live: {s}");
        }
        assert!(
            Instant::now() < deadline,
            "the learner at {url} does not answer"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// `nudge learner` for `job` on `listen`, quiet, with `extra` flags.
fn learner(job: &std::path::Path, listen: &str, extra: &[&str]) -> Service {
    let job = job.to_str().unwrap();
    let mut args = vec!["learner", "--config", job, "--listen", listen, "--quiet"];
    args.extend_from_slice(extra);
    start_service(&args)
}

fn actor(url: &str, id: &str) -> Proc {
    spawn_actor(&["--learner", url, "--id", id, "--envs", "2"])
}

#[test]
fn actors_keep_their_seed_indexes_across_a_learner_restart() {
    let dir = temp_dir("seeds-restart");
    let job = nominal_job(&dir, "seeds", 2, 256, 1);
    let listen = format!("127.0.0.1:{}", free_port());
    let mut first = learner(&job, &listen, &["--actor-lease", "3"]);
    let url = first.url.clone();
    // One at a time, so that the indexes are a 0, b 1, c 2.
    let mut a = actor(&url, "a");
    wait_live(&url, &["a"]);
    let _b = actor(&url, "b");
    wait_live(&url, &["a", "b"]);
    let _c = actor(&url, "c");
    let before = wait_live(&url, &["a", "b", "c"]);
    assert_eq!(
        before,
        [("a".into(), 0), ("b".into(), 1), ("c".into(), 2)],
        "first come, first numbered"
    );

    // a stops for good; the learner is killed and comes back on its store.
    let _ = a.0.kill();
    let _ = a.0.wait();
    let _ = first.process.0.kill();
    let _ = first.process.0.wait();
    let again = learner(&job, &listen, &["--actor-lease", "3", "--resume"]);
    assert_eq!(again.url, url, "the learner is back on its address");

    // b and c reconnect with the seeds they kept: status shows those.
    let after = wait_live(&url, &["b", "c"]);
    assert_eq!(after, [("b".into(), 1), ("c".into(), 2)]);
    // A new actor gets an index no actor was given (not a's 0, not 2).
    let _d = actor(&url, "d");
    let with_d = wait_live(&url, &["b", "c", "d"]);
    assert_eq!(with_d[2], ("d".into(), 3), "{with_d:?}");
    drop(again);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The learner's metrics page.
fn metrics(learner: &Service) -> String {
    let url = format!("{}/metrics", learner.metrics.as_deref().expect("metrics"));
    http_get(&url).expect("the metrics page").1
}

#[test]
fn job_progress_gauges_carry_across_a_restart_while_counters_start_again() {
    let dir = temp_dir("progress-restart");
    let job = nominal_job(&dir, "progress", 2, 256, 1);
    let listen = format!("127.0.0.1:{}", free_port());
    let flags = ["--metrics-listen", "127.0.0.1:0"];
    let mut first = learner(&job, &listen, &flags);
    let page = metrics(&first);
    // Present from the start: the target, and nothing done yet.
    assert_eq!(
        metric_sum(&page, "nudge_job_target_env_steps", &[]),
        1e8,
        "{page}"
    );
    assert_eq!(metric_sum(&page, "nudge_job_env_steps", &[]), 0.0, "{page}");
    let _actor = actor(&first.url, "a");
    let deadline = Instant::now() + Duration::from_secs(60);
    let counted = loop {
        let page = metrics(&first);
        let counted = metric_sum(&page, "nudge_env_steps_total", &[]);
        if metric_sum(&page, "nudge_learner_version", &["slot=\"trained\""]) >= 2.0 {
            break counted;
        }
        assert!(Instant::now() < deadline, "no progress: {page}");
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(counted > 0.0);
    drop(_actor);
    let _ = first.process.0.kill();
    let _ = first.process.0.wait();

    let mut resumed = flags.to_vec();
    resumed.push("--resume");
    let again = learner(&job, &listen, &resumed);
    let page = metrics(&again);
    let done = metric_sum(&page, "nudge_job_env_steps", &[]);
    let status = status(&again.url).expect("status");
    assert_eq!(Some(done as u64), status["env_steps"].as_u64(), "{page}");
    // Two updates of 256 steps were written before the restart.
    assert!(
        done >= 512.0,
        "progress kept: {done} (this process counted {counted})"
    );
    assert_eq!(
        metric_sum(&page, "nudge_env_steps_total", &[]),
        0.0,
        "{page}"
    );
    assert_eq!(metric_sum(&page, "nudge_job_target_env_steps", &[]), 1e8);
    drop(again);
    let _ = std::fs::remove_dir_all(&dir);
}
