//! On-policy jobs on fewer env copies than they planned, with real
//! processes: an actor whose rounds are all the learner gets goes on at
//! once instead of waiting for a version no other actor will help make;
//! with two actors, each waits for the other's round, which ends its wait;
//! live actors short of the plan are said (WARN) and shown (a gauge).

mod common;

use std::time::{Duration, Instant};

use common::{Proc, free_port, http_get, metric_sum, nominal_job, nudge, start_learner, temp_dir};

/// An actor of 2 env copies serving its metrics on a port of its own;
/// with the metrics URL.
fn actor(url: &str, id: &str) -> (Proc, String) {
    let metrics = format!("127.0.0.1:{}", free_port());
    let proc = common::spawn_actor(&[
        "--learner",
        url,
        "--id",
        id,
        "--envs",
        "2",
        "--metrics-listen",
        &metrics,
    ]);
    (proc, format!("http://{metrics}/metrics"))
}

/// The learner's version, from `nudge status --json`.
fn version(url: &str) -> u64 {
    let out = nudge(&["status", "--learner", url, "--json"]);
    serde_json::from_slice::<serde_json::Value>(&out.stdout)
        .ok()
        .and_then(|s| s["version"].as_u64())
        .unwrap_or(0)
}

/// Waits until the learner reaches `target` (a generous bound: this is a
/// liveness check, not a speed figure).
fn wait_version(url: &str, target: u64) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while version(url) < target {
        assert!(
            Instant::now() < deadline,
            "the learner stays below version {target}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The actor's waits that ran out, or `None` while its page is not up.
fn idle_waits(metrics: &str) -> Option<f64> {
    let page = http_get(metrics).ok()?.1;
    page.contains("nudge_actor_idle_waits")
        .then(|| metric_sum(&page, "nudge_actor_idle_waits_total", &[]))
}

#[test]
fn an_actor_alone_on_a_job_planned_for_more_copies_never_waits_on_a_timer() {
    let dir = temp_dir("on-policy-alone");
    // 8 copies planned, 64 steps each a round: this actor's 2 copies
    // bring a quarter of a batch per round.
    let job = nominal_job(&dir, "alone", 8, 512, 0);
    let (_learner, url) = start_learner(&job, &[]);
    let (_actor, metrics) = actor(&url, "alone");
    wait_version(&url, 4);
    let waits = idle_waits(&metrics).expect("the actor's metrics page");
    assert_eq!(
        waits, 0.0,
        "an actor alone waited for versions no one else makes"
    );

    // A second actor: now each expects the other's round, and gets it.
    let (_other, other_metrics) = actor(&url, "other");
    let from = version(&url);
    wait_version(&url, from + 4);
    for page in [&metrics, &other_metrics] {
        assert_eq!(idle_waits(page), Some(0.0), "{page}: a wait ran out");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn live_actors_short_of_the_plan_are_said_and_shown() {
    let dir = temp_dir("on-policy-plan");
    let job = dir.join("job.toml");
    std::fs::write(
        &job,
        format!(
            "job_id = \"planned\"\nkind = \"nominal\"\nrobot = \"point\"\nsteps = 100000000\nactors = 3\nenvs = 2\nstore = {:?}\n[ppo]\nupdate_interval = 384\nminibatch_size = 192\nepochs = 1\n",
            dir.join("store").display().to_string()
        ),
    )
    .unwrap();
    let metrics = format!("127.0.0.1:{}", free_port());
    let (_learner, url, rx) = common::start_logged_learner(&[
        "--config",
        job.to_str().unwrap(),
        "--listen",
        "127.0.0.1:0",
        "--quiet",
        "--actor-lease",
        "1",
        "--metrics-listen",
        &metrics,
    ]);
    let page = http_get(&format!("http://{metrics}/metrics")).unwrap().1;
    assert_eq!(metric_sum(&page, "nudge_job_planned_actors", &[]), 3.0);
    let (_actor, _) = actor(&url, "only-one");
    let deadline = Instant::now() + Duration::from_secs(20);
    let said = loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(line) if line.contains("planned for 3 actors") => break line,
            Ok(_) => {}
            Err(_) => panic!("the learner never said its live actors are short of the plan"),
        }
    };
    assert!(
        said.contains(" WARN ") && said.contains("1 are live"),
        "{said}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
