//! The compose cluster as separate hosts: the image built from this
//! checkout (`deploy/image/build.sh`), `deploy/compose/compose.yaml` up on
//! its own private network, and faults injected with the Docker CLI —
//! kill, pause, SIGKILL, recreate, disconnect, scale, down — checked from
//! the host through `nudge status` and `/metrics`.
//!
//! Skips (saying so) when no Docker daemon or no `docker-compose` answers.
//! Every step has a deadline, and a failure names its step; the project
//! (containers, network, volume) and the test's image tag are removed at
//! the end, pass or fail. One cluster serves every step (bringing one up
//! costs most of a minute), so the steps run in order in one test: each is
//! a function of `cluster/steps.rs`.

use std::process::Command;
use std::time::Instant;

#[path = "../../tests/common/mod.rs"]
mod common;
#[path = "cluster/harness.rs"]
mod harness;
#[path = "cluster/steps.rs"]
mod steps;

use harness::{Cluster, Image, docker};

/// Runs one step, timed on stderr; a failure inside it fails the test
/// with the step's name before its message.
fn step<T>(started: Instant, name: &str, body: impl FnOnce() -> T) -> T {
    eprintln!("[{:>5.1} s] {name}", started.elapsed().as_secs_f64());
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(body)) {
        Ok(value) => value,
        Err(cause) => {
            let message = cause
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| cause.downcast_ref::<&str>().copied())
                .unwrap_or("(no message)");
            panic!("step \"{name}\" failed: {message}");
        }
    }
}

#[test]
fn the_compose_cluster_survives_its_faults() {
    let daemon = docker(&["info", "--format", "{{.ServerVersion}}"]);
    let compose = Command::new("docker-compose").arg("version").output();
    if !daemon.status.success() || !compose.map(|o| o.status.success()).unwrap_or(false) {
        eprintln!("skipped: no Docker daemon or no docker-compose answers here");
        return;
    }
    let t = Instant::now();
    let pid = std::process::id();
    let image = Image(format!("nudge:cluster-test-{pid}"));
    step(t, "the image", || steps::image(&image.0));
    let cluster = Cluster::new(&format!("nudgetest{pid}"), &image.0, "cluster");
    let mut running = step(t, "up --scale actor=2", || steps::up(&cluster, &image.0));
    step(t, "docker kill one actor", || {
        steps::kill_an_actor(&running)
    });
    step(t, "docker pause an actor past its lease", || {
        steps::pause_an_actor(&running)
    });
    let before = step(t, "SIGKILL the learner's process", || {
        steps::sigkill_the_learner(&running)
    });
    step(t, "remove and recreate the learner's container", || {
        steps::recreate_the_learner(&mut running, &before)
    });
    step(t, "disconnect an actor for 30 s", || {
        steps::disconnect_an_actor(&running)
    });
    step(t, "disconnect the learner for 30 s", || {
        steps::disconnect_the_learner(&running)
    });
    step(t, "scale to 4, then to 1", || steps::scale(&running));
    step(
        t,
        "down and up: the store resumes, then a fresh one",
        || steps::down_and_up(&cluster),
    );
    drop(running);
    let mut cluster = cluster;
    step(
        t,
        "the shipped nominal, adversary and defence jobs, one after another",
        || steps::adversary_then_defence(&mut cluster, true),
    );
    step(
        t,
        "the on-policy bench job on fewer env copies than planned",
        || steps::on_policy_on_fewer_copies(&mut cluster),
    );
    step(
        t,
        "Prometheus (profile observability) scrapes every role",
        || steps::prometheus_scrapes_every_role(&mut cluster),
    );
    drop(cluster);
    step(t, "TLS and a token", || {
        steps::tls_and_token(&image.0, &format!("nudgetls{pid}"))
    });
    step(t, "done", || ());
}
