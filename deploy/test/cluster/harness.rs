//! The compose cluster test's harness: running docker and docker-compose,
//! one compose project with its host ports, and reading the learner's
//! state from the host (`nudge status --json`, `/metrics`, `Describe`).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use super::common;

pub const NUDGE: &str = env!("CARGO_BIN_EXE_nudge");
pub const ROOT: &str = env!("CARGO_MANIFEST_DIR");
/// The lease the cluster's learner gives actors (s).
pub const LEASE: u64 = 5;

pub fn run(program: &str, args: &[&str]) -> Output {
    Command::new(program)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{program}: {e}"))
}

pub fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

pub fn docker(args: &[&str]) -> Output {
    run("docker", args)
}

/// `docker ARGS`, which must succeed; its stdout, trimmed.
pub fn docker_ok(args: &[&str]) -> String {
    let out = docker(args);
    assert!(out.status.success(), "docker {args:?}: {}", text(&out));
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// A free port on the host's loopback.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Waits until `check` gives a value, or fails the test after `limit`.
pub fn wait_for<T>(what: &str, limit: Duration, mut check: impl FnMut() -> Option<T>) -> T {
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
pub struct Cluster {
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
    pub fn new(project: &str, image: &str, job: &str) -> Self {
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
            ("NUDGE_PROMETHEUS_PORT".into(), free_port().to_string()),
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
    pub fn with_tls(mut self, certs: &Path) -> Self {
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

    /// The value of one of the cluster's settings.
    pub fn setting(&self, key: &str) -> Option<&str> {
        self.env
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// Adds a setting (an image tag) for the next commands.
    pub fn set(&mut self, key: &str, value: &str) {
        self.env.retain(|(k, _)| k != key);
        self.env.push((key.to_string(), value.to_string()));
    }

    /// Runs the job file `jobs/JOB.toml` from the next `up` on.
    pub fn set_job(&mut self, job: &str) {
        for (key, value) in &mut self.env {
            if key == "NUDGE_JOB" {
                *value = job.to_string();
            }
        }
    }

    pub fn compose(&self, args: &[&str]) -> Output {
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

    pub fn compose_ok(&self, args: &[&str]) -> String {
        let out = self.compose(args);
        assert!(out.status.success(), "compose {args:?}: {}", text(&out));
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    }

    pub fn network(&self) -> String {
        format!("{}_default", self.project)
    }

    /// Container ids of a service (running or not).
    pub fn containers(&self, service: &str) -> Vec<String> {
        self.compose_ok(&["ps", "-q", service])
            .lines()
            .map(str::to_string)
            .filter(|l| !l.is_empty())
            .collect()
    }

    /// The evaluator's URL from the host.
    pub fn evaluator_url(&self) -> String {
        let port = self.setting("NUDGE_EVALUATOR_PORT").unwrap_or("50053");
        format!("{}://127.0.0.1:{port}", self.scheme)
    }

    /// The flags a host client needs (TLS and the admin token, when set).
    pub fn client_flags(&self) -> Vec<&str> {
        self.client_flags.iter().map(String::as_str).collect()
    }

    pub fn learner_url(&self) -> String {
        format!("{}://127.0.0.1:{}", self.scheme, self.learner_port)
    }

    /// `nudge status --json` from the host, if the learner answers.
    pub fn status(&self) -> Option<serde_json::Value> {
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
    pub fn metrics(&self) -> Option<HashMap<String, f64>> {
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
    pub fn policy_version(&self) -> Option<u64> {
        use nudge_proto::v1::DescribeRequest;
        use nudge_proto::v1::policy_service_client::PolicyServiceClient;
        let url = format!("http://127.0.0.1:{}", self.policy_port);
        common::runtime().block_on(async move {
            let mut client = PolicyServiceClient::connect(url).await.ok()?;
            let d = client.describe(DescribeRequest {}).await.ok()?;
            Some(d.into_inner().version)
        })
    }

    pub fn refused_stale(&self) -> f64 {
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

    pub fn down(&self) {
        // With the observability profile, so that its Prometheus and its
        // volume go too.
        let _ = self.compose(&[
            "--profile",
            "observability",
            "down",
            "-v",
            "--remove-orphans",
            "--timeout",
            "5",
        ]);
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        self.down();
    }
}

/// The actors' leases in a status: (id, state, fragments used).
pub fn leases(s: &serde_json::Value) -> Vec<(String, String, u64)> {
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

pub fn live(s: &serde_json::Value) -> usize {
    leases(s).iter().filter(|l| l.1 == "live").count()
}

pub fn version(s: &serde_json::Value) -> u64 {
    s["version"].as_u64().unwrap_or(0)
}

/// An actor container's id as the learner knows it: its host name and PID 1.
pub fn actor_id(container: &str) -> String {
    format!(
        "{}-1",
        &docker_ok(&["inspect", "-f", "{{.Config.Hostname}}", container])
    )
}

pub fn lease_of(s: &serde_json::Value, id: &str) -> Option<(String, u64)> {
    leases(s)
        .into_iter()
        .find(|l| l.0 == id)
        .map(|l| (l.1, l.2))
}

/// Waits until the version passes `after` (the learner trains on).
pub fn advances(cluster: &Cluster, after: u64, limit: Duration) -> serde_json::Value {
    wait_for(&format!("the version passes {after}"), limit, || {
        cluster.status().filter(|s| version(s) > after)
    })
}

pub fn inspect(container: &str, format: &str) -> String {
    docker_ok(&["inspect", "-f", format, container])
}

/// The test's image: built once from the binary cargo built.
pub struct Image(pub String);

impl Drop for Image {
    fn drop(&mut self) {
        let _ = docker(&["rmi", "-f", &self.0]);
    }
}
