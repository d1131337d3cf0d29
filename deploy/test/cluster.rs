//! The compose cluster as separate hosts: the image built from this
//! checkout (`deploy/image/build.sh`), `deploy/compose/compose.yaml` up on
//! its own private network, and faults injected with the Docker CLI —
//! kill, pause, SIGKILL, recreate, disconnect, scale, down — checked from
//! the host through `nudge status` and `/metrics`.
//!
//! Skips (saying so) when no Docker daemon or no `docker-compose` answers.
//! Every step has a deadline; the project (containers, network, volume)
//! and the test's image tag are removed at the end, pass or fail.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

#[path = "../../tests/common/mod.rs"]
mod common;

const NUDGE: &str = env!("CARGO_BIN_EXE_nudge");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");
/// The lease the cluster's learner gives actors (s).
const LEASE: u64 = 5;

fn run(program: &str, args: &[&str]) -> Output {
    Command::new(program)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{program}: {e}"))
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn docker(args: &[&str]) -> Output {
    run("docker", args)
}

/// `docker ARGS`, which must succeed; its stdout, trimmed.
fn docker_ok(args: &[&str]) -> String {
    let out = docker(args);
    assert!(out.status.success(), "docker {args:?}: {}", text(&out));
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// A free port on the host's loopback.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Waits until `check` gives a value, or fails the test after `limit`.
fn wait_for<T>(what: &str, limit: Duration, mut check: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(v) = check() {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out ({limit:?}): {what}");
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// One compose project: its files, settings and host ports.
struct Cluster {
    project: String,
    files: Vec<PathBuf>,
    env: Vec<(String, String)>,
    learner_port: u16,
    learner_metrics: u16,
    policy_port: u16,
    /// Client flags for `nudge status` (TLS and token).
    client_flags: Vec<String>,
    scheme: &'static str,
}

impl Cluster {
    fn new(project: &str, image: &str, job: &str) -> Self {
        let (learner_port, learner_metrics, policy_port) = (free_port(), free_port(), free_port());
        let env = vec![
            ("NUDGE_IMAGE".into(), image.into()),
            ("NUDGE_JOB".into(), job.into()),
            ("NUDGE_ENVS".into(), "4".into()),
            ("NUDGE_ACTOR_LEASE".into(), LEASE.to_string()),
            ("NUDGE_LEARNER_PORT".into(), learner_port.to_string()),
            (
                "NUDGE_LEARNER_METRICS_PORT".into(),
                learner_metrics.to_string(),
            ),
            ("NUDGE_POLICY_PORT".into(), policy_port.to_string()),
            ("NUDGE_POLICY_METRICS_PORT".into(), free_port().to_string()),
            ("NUDGE_EVALUATOR_PORT".into(), free_port().to_string()),
            (
                "NUDGE_EVALUATOR_METRICS_PORT".into(),
                free_port().to_string(),
            ),
        ];
        Cluster {
            project: project.into(),
            files: vec![Path::new(ROOT).join("deploy/compose/compose.yaml")],
            env,
            learner_port,
            learner_metrics,
            policy_port,
            client_flags: Vec::new(),
            scheme: "http",
        }
    }

    /// The TLS + token overlay, with certificates in `certs`.
    fn with_tls(mut self, certs: &Path) -> Self {
        self.files
            .push(Path::new(ROOT).join("deploy/compose/compose.tls.yaml"));
        self.env
            .push(("NUDGE_CERTS".into(), certs.display().to_string()));
        self.client_flags = vec![
            "--tls-ca".into(),
            certs.join("ca.pem").display().to_string(),
            "--token-file".into(),
            certs.join("token").display().to_string(),
        ];
        self.scheme = "https";
        self
    }

    fn compose(&self, args: &[&str]) -> Output {
        let mut command = Command::new("docker-compose");
        command.args(["--ansi", "never", "-p", &self.project]);
        for f in &self.files {
            command.arg("-f").arg(f);
        }
        command.args(args);
        for (k, v) in &self.env {
            command.env(k, v);
        }
        command.output().expect("docker-compose runs")
    }

    fn compose_ok(&self, args: &[&str]) -> String {
        let out = self.compose(args);
        assert!(out.status.success(), "compose {args:?}: {}", text(&out));
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    }

    fn network(&self) -> String {
        format!("{}_default", self.project)
    }

    /// Container ids of a service (running or not).
    fn containers(&self, service: &str) -> Vec<String> {
        self.compose_ok(&["ps", "-q", service])
            .lines()
            .map(str::to_string)
            .filter(|l| !l.is_empty())
            .collect()
    }

    fn learner_url(&self) -> String {
        format!("{}://127.0.0.1:{}", self.scheme, self.learner_port)
    }

    /// `nudge status --json` from the host, if the learner answers.
    fn status(&self) -> Option<serde_json::Value> {
        let url = self.learner_url();
        let mut args = vec!["status", "--learner", &url, "--json"];
        args.extend(self.client_flags.iter().map(String::as_str));
        let out = run(NUDGE, &args);
        if !out.status.success() {
            return None;
        }
        serde_json::from_slice(&out.stdout).ok()
    }

    /// The learner's `/metrics` samples (series → value).
    fn metrics(&self) -> Option<HashMap<String, f64>> {
        let (code, page) = common::http_get(&format!(
            "http://127.0.0.1:{}/metrics",
            self.learner_metrics
        ))
        .ok()?;
        (code == 200).then(|| {
            page.lines()
                .filter(|l| !l.starts_with('#'))
                .filter_map(|l| {
                    let (k, v) = l.rsplit_once(' ')?;
                    Some((k.to_string(), v.parse().ok()?))
                })
                .collect()
        })
    }

    /// The version the policy server serves (it follows the learner).
    fn policy_version(&self) -> Option<u64> {
        use nudge_proto::v1::DescribeRequest;
        use nudge_proto::v1::policy_service_client::PolicyServiceClient;
        let url = format!("http://127.0.0.1:{}", self.policy_port);
        common::runtime().block_on(async move {
            let mut client = PolicyServiceClient::connect(url).await.ok()?;
            let d = client.describe(DescribeRequest {}).await.ok()?;
            Some(d.into_inner().version)
        })
    }

    fn refused_stale(&self) -> f64 {
        self.metrics()
            .map(|m| {
                m.iter()
                    .filter(|(k, _)| {
                        k.starts_with("nudge_fragments_refused_total")
                            && k.contains("failed_precondition")
                    })
                    .map(|(_, v)| v)
                    .sum()
            })
            .unwrap_or(0.0)
    }

    fn down(&self) {
        let _ = self.compose(&["down", "-v", "--remove-orphans", "--timeout", "5"]);
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        self.down();
    }
}

/// The actors' leases in a status: (id, state, fragments used).
fn leases(s: &serde_json::Value) -> Vec<(String, String, u64)> {
    s["actors"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|l| {
                    (
                        l["actor_id"].as_str().unwrap_or("").to_string(),
                        l["state"].as_str().unwrap_or("").to_string(),
                        l["accepted_fragments"].as_u64().unwrap_or(0),
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

fn live(s: &serde_json::Value) -> usize {
    leases(s).iter().filter(|l| l.1 == "live").count()
}

fn version(s: &serde_json::Value) -> u64 {
    s["version"].as_u64().unwrap_or(0)
}

/// An actor container's id as the learner knows it: its host name and PID 1.
fn actor_id(container: &str) -> String {
    format!(
        "{}-1",
        &docker_ok(&["inspect", "-f", "{{.Config.Hostname}}", container])
    )
}

fn lease_of(s: &serde_json::Value, id: &str) -> Option<(String, u64)> {
    leases(s)
        .into_iter()
        .find(|l| l.0 == id)
        .map(|l| (l.1, l.2))
}

/// Waits until the version passes `after` (the learner trains on).
fn advances(cluster: &Cluster, after: u64, limit: Duration) -> serde_json::Value {
    wait_for(&format!("the version passes {after}"), limit, || {
        cluster.status().filter(|s| version(s) > after)
    })
}

fn inspect(container: &str, format: &str) -> String {
    docker_ok(&["inspect", "-f", format, container])
}

/// The test's image: built once from the binary cargo built.
struct Image(String);

impl Drop for Image {
    fn drop(&mut self) {
        let _ = docker(&["rmi", "-f", &self.0]);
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
    let started = Instant::now();
    let step = |name: &str| eprintln!("[{:>5.1} s] {name}", started.elapsed().as_secs_f64());
    let pid = std::process::id();
    let image = Image(format!("nudge:cluster-test-{pid}"));
    step("image");
    let built = run(
        &format!("{ROOT}/deploy/image/build.sh"),
        &["--binary", NUDGE, "--tag", &image.0],
    );
    assert!(built.status.success(), "build.sh: {}", text(&built));
    // No shell, uid 65532, and the binary runs.
    assert_eq!(inspect(&image.0, "{{.Config.User}}"), "65532:65532");
    let shell = docker(&[
        "run",
        "--rm",
        "--entrypoint",
        "/bin/sh",
        &image.0,
        "-c",
        "true",
    ]);
    assert!(!shell.status.success(), "the image has a shell");
    let version_line = docker_ok(&["run", "--rm", &image.0, "--version"]);
    assert!(version_line.starts_with("nudge "), "{version_line}");

    let cluster = Cluster::new(&format!("nudgetest{pid}"), &image.0, "cluster");
    step("config");
    cluster.compose_ok(&["config", "-q"]);

    step("up --scale actor=2");
    cluster.compose_ok(&["up", "-d", "--scale", "actor=2"]);
    let learner = cluster.containers("learner").pop().expect("a learner");
    wait_for("the learner is healthy", Duration::from_secs(30), || {
        (inspect(&learner, "{{.State.Health.Status}}") == "healthy").then_some(())
    });
    let s = wait_for(
        "two live actors and version 2",
        Duration::from_secs(90),
        || cluster.status().filter(|s| live(s) == 2 && version(s) >= 2),
    );
    // The processes run as the image's user.
    let top = docker_ok(&["top", &learner, "-eo", "pid,uid,comm"]);
    assert!(
        top.lines()
            .skip(1)
            .all(|l| l.split_whitespace().nth(1) == Some("65532")),
        "{top}"
    );
    let ids: Vec<String> = leases(&s).into_iter().map(|l| l.0).collect();
    assert_ne!(ids[0], ids[1]);
    let actors = cluster.containers("actor");
    assert_eq!(actors.len(), 2);

    step("docker kill one actor");
    let killed = &actors[0];
    let killed_id = actor_id(killed);
    docker_ok(&["kill", killed]);
    let s = wait_for("its lease expires", Duration::from_secs(LEASE + 15), || {
        cluster
            .status()
            .filter(|s| lease_of(s, &killed_id).is_some_and(|l| l.0 == "expired"))
    });
    advances(&cluster, version(&s), Duration::from_secs(60));
    cluster.compose_ok(&["up", "-d", "--scale", "actor=2", "--no-recreate"]);
    wait_for("scaling back restores it", Duration::from_secs(60), || {
        cluster
            .status()
            .filter(|s| lease_of(s, &killed_id).is_some_and(|l| l.0 == "live") && live(s) == 2)
    });

    step("docker pause an actor past its lease");
    let paused = &actors[1];
    let paused_id = actor_id(paused);
    let mut stale_refused = false;
    for _attempt in 1..=3 {
        let refused_before = cluster.refused_stale();
        docker_ok(&["pause", paused]);
        let s = wait_for(
            "the paused actor expires",
            Duration::from_secs(LEASE + 10),
            || {
                cluster
                    .status()
                    .filter(|s| lease_of(s, &paused_id).is_some_and(|l| l.0 == "expired"))
            },
        );
        let used = lease_of(&s, &paused_id).map_or(0, |l| l.1);
        advances(&cluster, version(&s) + 2, Duration::from_secs(60));
        docker_ok(&["unpause", paused]);
        wait_for(
            "the unpaused actor rejoins",
            Duration::from_secs(60),
            || {
                cluster.status().filter(|s| {
                    lease_of(s, &paused_id).is_some_and(|l| l.0 == "live" && l.1 > used)
                })
            },
        );
        if cluster.refused_stale() > refused_before {
            stale_refused = true;
            break;
        }
    }
    assert!(
        stale_refused,
        "no stale push was refused after three pauses"
    );

    step("SIGKILL the learner's process (the restart policy brings it back)");
    let before = cluster.status().expect("status");
    let (v0, steps0) = (version(&before), before["env_steps"].as_u64().unwrap_or(0));
    let actor_starts: Vec<String> = actors
        .iter()
        .map(|a| inspect(a, "{{.State.StartedAt}}"))
        .collect();
    let policy_server = cluster
        .containers("policy-server")
        .pop()
        .expect("a policy server");
    let policy_started = inspect(&policy_server, "{{.State.StartedAt}}");
    let host_pid = inspect(&learner, "{{.State.Pid}}");
    assert!(run("kill", &["-KILL", &host_pid]).status.success());
    let s = wait_for("the learner is back", Duration::from_secs(60), || {
        cluster.status().filter(|s| version(s) >= v0)
    });
    assert_eq!(inspect(&learner, "{{.RestartCount}}"), "1");
    let s = advances(&cluster, version(&s), Duration::from_secs(90));
    assert!(
        s["env_steps"].as_u64().unwrap_or(0) >= steps0,
        "env steps went back: {steps0} → {}",
        s["env_steps"]
    );

    step("remove and recreate the learner's container (a new address)");
    let old_ip = inspect(
        &learner,
        "{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}",
    );
    let v1 = version(&s);
    cluster.compose_ok(&["rm", "-s", "-f", "learner"]);
    // Another container takes the freed address (docker hands out the
    // lowest free one), so the new learner gets another one and the actors
    // must look the name up again.
    let squatter = docker_ok(&[
        "run",
        "-d",
        "--rm",
        "--network",
        &cluster.network(),
        &image.0,
        "policy-server",
        "--follow-learner",
        "http://nowhere.invalid:1",
    ]);
    cluster.compose_ok(&["up", "-d", "--no-deps", "learner"]);
    let _ = docker(&["rm", "-f", &squatter]);
    let learner = cluster.containers("learner").pop().expect("a learner");
    let new_ip = inspect(
        &learner,
        "{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}",
    );
    assert_ne!(old_ip, new_ip, "the learner kept its address");
    eprintln!("learner address {old_ip} → {new_ip}");
    let s = wait_for(
        "the recreated learner resumes",
        Duration::from_secs(60),
        || cluster.status().filter(|s| version(s) >= v1),
    );
    let s = advances(&cluster, version(&s), Duration::from_secs(90));
    assert!(s["env_steps"].as_u64().unwrap_or(0) >= steps0);
    wait_for(
        "both actors contribute to it",
        Duration::from_secs(60),
        || cluster.status().filter(|s| live(s) == 2),
    );
    let now_starts: Vec<String> = actors
        .iter()
        .map(|a| inspect(a, "{{.State.StartedAt}}"))
        .collect();
    assert_eq!(actor_starts, now_starts, "an actor was restarted");
    // The policy server followed the learner across both and serves its
    // newer versions, without a restart either.
    let served = version(&s);
    wait_for(
        "the policy server follows the new learner",
        Duration::from_secs(60),
        || cluster.policy_version().filter(|v| *v >= served),
    );
    assert_eq!(
        inspect(&policy_server, "{{.State.StartedAt}}"),
        policy_started
    );

    step("disconnect an actor for 30 s");
    let network = cluster.network();
    let cut = &actors[0];
    let cut_id = actor_id(cut);
    docker_ok(&["network", "disconnect", &network, cut]);
    wait_for(
        "the cut-off actor expires",
        Duration::from_secs(LEASE + 15),
        || {
            cluster
                .status()
                .filter(|s| lease_of(s, &cut_id).is_some_and(|l| l.0 == "expired"))
        },
    );
    std::thread::sleep(Duration::from_secs(25));
    let used = cluster
        .status()
        .and_then(|s| lease_of(&s, &cut_id))
        .map_or(0, |l| l.1);
    docker_ok(&["network", "connect", "--alias", "actor", &network, cut]);
    wait_for("it rejoins", Duration::from_secs(90), || {
        cluster
            .status()
            .filter(|s| lease_of(s, &cut_id).is_some_and(|l| l.0 == "live" && l.1 > used))
    });

    step("disconnect the learner for 30 s");
    let v2 = version(&cluster.status().expect("status"));
    docker_ok(&["network", "disconnect", &network, &learner]);
    std::thread::sleep(Duration::from_secs(30));
    for a in &actors {
        assert_eq!(inspect(a, "{{.State.Running}}"), "true", "an actor exited");
    }
    docker_ok(&[
        "network", "connect", "--alias", "learner", &network, &learner,
    ]);
    advances(&cluster, v2, Duration::from_secs(90));
    wait_for("both actors back", Duration::from_secs(90), || {
        cluster.status().filter(|s| live(s) == 2)
    });
    for a in &actors {
        assert_eq!(inspect(a, "{{.RestartCount}}"), "0", "an actor restarted");
    }

    step("scale to 4, then to 1");
    cluster.compose_ok(&["up", "-d", "--scale", "actor=4", "--no-recreate"]);
    wait_for("four live actors", Duration::from_secs(60), || {
        cluster.status().filter(|s| live(s) == 4)
    });
    let four = cluster.containers("actor");
    for a in &four[1..] {
        docker_ok(&["stop", "-t", "15", a]);
        assert_eq!(inspect(a, "{{.State.ExitCode}}"), "0", "SIGTERM exit");
    }
    cluster.compose_ok(&["up", "-d", "--scale", "actor=1", "--no-recreate"]);
    assert_eq!(cluster.containers("actor").len(), 1);
    wait_for("one live actor", Duration::from_secs(LEASE + 15), || {
        cluster.status().filter(|s| live(s) == 1)
    });

    step("down, then up: the store resumes");
    let v3 = version(&cluster.status().expect("status"));
    cluster.compose_ok(&["down", "--timeout", "10"]);
    cluster.compose_ok(&["up", "-d", "--scale", "actor=1"]);
    wait_for("resumed from the volume", Duration::from_secs(60), || {
        cluster.status().filter(|s| version(s) >= v3)
    });
    step("down -v, then up: a fresh store");
    cluster.compose_ok(&["down", "-v", "--timeout", "10"]);
    cluster.compose_ok(&["up", "-d", "--scale", "actor=0"]);
    let s = wait_for("a fresh learner", Duration::from_secs(60), || {
        cluster.status()
    });
    assert_eq!(version(&s), 0, "{s}");
    drop(cluster);

    step("TLS + token: a stranger is refused, the cluster trains the job to its end");
    let certs_dir = common::temp_dir("cluster-certs");
    let certs = common::dev_certs(&certs_dir);
    // The containers run as uid 65532 and read the files through bind
    // mounts: readable by all (development certificates only).
    for entry in std::fs::read_dir(&certs).unwrap() {
        use std::os::unix::fs::PermissionsExt;
        let path = entry.unwrap().path();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
    }
    let tls = Cluster::new(&format!("nudgetls{pid}"), &image.0, "smoke").with_tls(&certs);
    tls.compose_ok(&["config", "-q"]);
    tls.compose_ok(&["up", "-d", "--scale", "actor=0"]);
    let s = wait_for("the TLS learner answers", Duration::from_secs(60), || {
        tls.status()
    });
    let ca_mount = format!("{}:/certs:ro", certs.display());
    let stranger = docker(&[
        "run",
        "--rm",
        "--network",
        &tls.network(),
        "-v",
        &ca_mount,
        &image.0,
        "actor",
        "--learner",
        "https://learner:50051",
        "--tls-ca",
        "/certs/ca.pem",
    ]);
    assert_eq!(stranger.status.code(), Some(1), "{}", text(&stranger));
    assert!(
        text(&stranger).contains("bearer token"),
        "{}",
        text(&stranger)
    );
    let after = tls.status().expect("status");
    assert_eq!(
        (version(&s), s["env_steps"].clone(), leases(&s).len()),
        (
            version(&after),
            after["env_steps"].clone(),
            leases(&after).len()
        )
    );
    tls.compose_ok(&["up", "-d", "--scale", "actor=2"]);
    wait_for(
        "the job reaches its step count",
        Duration::from_secs(180),
        || tls.status().filter(|s| s["finished"] == true),
    );
    let actors = tls.containers("actor");
    for a in &actors {
        wait_for("the actor exits", Duration::from_secs(60), || {
            (inspect(a, "{{.State.Status}}") == "exited").then_some(())
        });
        assert_eq!(inspect(a, "{{.State.ExitCode}}"), "0");
    }
    drop(tls);
    std::fs::remove_dir_all(&certs_dir).ok();
    step("done");
}
