//! Helpers shared by the end-to-end tests: child processes that die with
//! the test, private temp folders, and servers started on port 0.

#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

/// A child process killed when dropped.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A free port on 127.0.0.1 (bound, then released for a server to take):
/// for a server that must come back on the same address.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nudge-svc-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Starts `nudge ARGS` and waits for its "listening on ADDR" line.
pub fn start_server(args: &[&str]) -> (Proc, String) {
    let server = start_service(args);
    (server.process, server.url)
}

/// A server process, its URL (`http://`; `https://` when started with
/// `--tls-cert`) and its metrics URL (with `--metrics-listen`).
pub struct Service {
    pub process: Proc,
    pub url: String,
    pub metrics: Option<String>,
}

/// Starts `nudge ARGS` and reads its address lines ("metrics on URL",
/// "... listening on ADDR"); the rest of its output is drained.
pub fn start_service(args: &[&str]) -> Service {
    let mut child = Command::new(env!("CARGO_BIN_EXE_nudge"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("nudge starts");
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut metrics = None;
    let addr = loop {
        let mut line = String::new();
        if stdout.read_line(&mut line).unwrap_or(0) == 0 {
            panic!("nudge {args:?} ended before it said where it listens");
        }
        if let Some(url) = line.trim().strip_prefix("metrics on ") {
            metrics = Some(url.trim_end_matches("/metrics").to_string());
        } else if line.contains("listening on ") {
            break line.trim().rsplit(' ').next().unwrap_or("").to_string();
        }
    };
    // Keep reading, so a later line never meets a closed pipe.
    std::thread::spawn(move || {
        let mut sink = String::new();
        while stdout.read_line(&mut sink).unwrap_or(0) > 0 {
            sink.clear();
        }
    });
    assert!(addr.starts_with("127.0.0.1:"), "no address: {addr:?}");
    let scheme = if args.contains(&"--tls-cert") {
        "https"
    } else {
        "http"
    };
    Service {
        process: Proc(child),
        url: format!("{scheme}://{addr}"),
        metrics,
    }
}

/// Starts `nudge learner ARGS` at its default log level (RUST_LOG unset),
/// its stderr read line by line: the process, its URL and its log lines.
pub fn start_logged_learner(args: &[&str]) -> (Proc, String, std::sync::mpsc::Receiver<String>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_nudge"))
        .arg("learner")
        .args(args)
        .env_remove("RUST_LOG")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("nudge starts");
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let url = loop {
        let mut line = String::new();
        if stdout.read_line(&mut line).unwrap_or(0) == 0 {
            panic!("nudge learner {args:?} ended before it said where it listens");
        }
        if let Some(addr) = line.trim().strip_prefix("learner listening on ") {
            break format!("http://{addr}");
        }
    };
    let (tx, rx) = std::sync::mpsc::channel();
    let stderr = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        use std::io::BufRead as _;
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    (Proc(child), url, rx)
}

/// A nominal Point job of `steps` env steps in `dir` (store `dir/store`),
/// updating every 256 transitions.
pub fn short_job(dir: &std::path::Path, job_id: &str, steps: u64) -> PathBuf {
    let path = dir.join("job.toml");
    let text = format!(
        "job_id = {job_id:?}\nkind = \"nominal\"\nrobot = \"point\"\nsteps = {steps}\nenvs = 4\nstore = {:?}\n[ppo]\nupdate_interval = 256\nminibatch_size = 128\nepochs = 1\n",
        dir.join("store").display().to_string()
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// `message` with `authorization: Bearer TOKEN` (when given).
pub fn with_token<T>(message: T, token: Option<&str>) -> tonic::Request<T> {
    let mut request = tonic::Request::new(message);
    if let Some(t) = token {
        let value: tonic::metadata::MetadataValue<_> = format!("Bearer {t}").parse().unwrap();
        request.metadata_mut().insert("authorization", value);
    }
    request
}

/// A plaintext channel to `url`.
pub async fn channel(url: &str) -> tonic::transport::Channel {
    tonic::transport::Endpoint::from_shared(url.to_string())
        .unwrap()
        .connect()
        .await
        .unwrap()
}

/// `nudge ARGS`, run to its end.
pub fn nudge(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_nudge"))
        .args(args)
        .output()
        .unwrap()
}

/// Development certificates and a token in `dir` (`nudge certs`).
pub fn dev_certs(dir: &std::path::Path) -> PathBuf {
    let out = dir.join("certs");
    let done = nudge(&["certs", "--out", out.to_str().unwrap()]);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    out
}

/// A GET of `url` over plain HTTP/1.1: (status code, body).
pub fn http_get(url: &str) -> Result<(u16, String), String> {
    use std::io::{Read, Write};
    let rest = url.strip_prefix("http://").ok_or("not http://")?;
    let (host, path) = rest.split_once('/').unwrap_or((rest, ""));
    let mut stream = std::net::TcpStream::connect(host).map_err(|e| e.to_string())?;
    stream
        .set_read_timeout(Some(std::time::Duration::from_secs(5)))
        .ok();
    write!(
        stream,
        "GET /{path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
    )
    .map_err(|e| e.to_string())?;
    let mut response = String::new();
    stream
        .read_to_string(&mut response)
        .map_err(|e| e.to_string())?;
    let (head, body) = response.split_once("\r\n\r\n").ok_or("no body")?;
    let code = head
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .ok_or("no status")?;
    Ok((code, body.to_string()))
}

/// A fresh checkpoint of `arch` with `role` for the Point robot at `path`
/// (its folder made).
pub fn save_checkpoint(path: &std::path::Path, role: &str, arch: nudge_policy::Architecture) {
    use nudge_policy::{ActorCritic, Checkpoint, CheckpointMeta};
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    Checkpoint {
        meta: CheckpointMeta {
            role: role.parse().expect("a role name"),
            version: 3,
            robot: Some(nudge_core::Robot::Point),
            ..CheckpointMeta::default()
        },
        model: ActorCritic::new(&arch, 5),
        optimizer: None,
    }
    .save(path)
    .unwrap();
}

/// A small nominal job file in `dir` (store `dir/store`): `envs` env
/// copies, an update every `batch` transitions, a snapshot every
/// `snapshot_every` versions.
pub fn nominal_job(
    dir: &std::path::Path,
    job_id: &str,
    envs: usize,
    batch: usize,
    snapshot_every: u64,
) -> PathBuf {
    let path = dir.join("job.toml");
    let text = format!(
        "job_id = {job_id:?}\nkind = \"nominal\"\nrobot = \"point\"\nsteps = 100000000\nenvs = {envs}\nstore = {:?}\nsnapshot_every = {snapshot_every}\n[ppo]\nupdate_interval = {batch}\nminibatch_size = {}\nepochs = 1\n",
        dir.join("store").display().to_string(),
        batch / 2
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// A learner client over plain HTTP/2.
pub type LearnerClient =
    nudge_proto::v1::learner_service_client::LearnerServiceClient<tonic::transport::Channel>;

/// Connects to the learner at `url`, retrying for up to 5 s while it comes
/// up; pushes may carry up to 64 MiB.
pub async fn learner_client(url: &str) -> LearnerClient {
    for _ in 0..100 {
        if let Ok(c) = LearnerClient::connect(url.to_string()).await {
            return c.max_encoding_message_size(64 << 20);
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    panic!("cannot connect to {url}");
}

/// A one-thread tokio runtime for a test's client calls.
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

/// Starts `nudge learner` for the job file `job` on a free port, quiet,
/// with `extra` flags.
pub fn start_learner(job: &std::path::Path, extra: &[&str]) -> (Proc, String) {
    let learner = start_learner_service(job, extra);
    (learner.process, learner.url)
}

/// [`start_learner`], with the metrics URL when `extra` asks for one.
pub fn start_learner_service(job: &std::path::Path, extra: &[&str]) -> Service {
    let job = job.to_str().unwrap();
    let mut args = vec![
        "learner",
        "--config",
        job,
        "--listen",
        "127.0.0.1:0",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    start_service(&args)
}

/// Starts `nudge policy-server` serving `checkpoint` on a free port.
pub fn start_policy_server(checkpoint: &std::path::Path, extra: &[&str]) -> (Proc, String) {
    let policy = start_policy_service(checkpoint, extra);
    (policy.process, policy.url)
}

/// [`start_policy_server`], with the metrics URL when `extra` asks for one.
pub fn start_policy_service(checkpoint: &std::path::Path, extra: &[&str]) -> Service {
    let file = checkpoint.to_str().unwrap();
    let mut args = vec![
        "policy-server",
        "--checkpoint",
        file,
        "--listen",
        "127.0.0.1:0",
    ];
    args.extend_from_slice(extra);
    start_service(&args)
}

/// A fresh Point π_nom (28 observations, 2 actions) at
/// `dir/victim.safetensors`: the victim a test's policy server serves.
pub fn save_victim_in(dir: &std::path::Path) -> PathBuf {
    let path = dir.join("victim.safetensors");
    save_checkpoint(&path, "nominal", nudge_policy::Architecture::nominal(28, 2));
    path
}

/// Starts `nudge actor ARGS`, its output discarded.
pub fn spawn_actor(args: &[&str]) -> Proc {
    Proc(
        Command::new(env!("CARGO_BIN_EXE_nudge"))
            .arg("actor")
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("actor starts"),
    )
}

/// A well-formed fragment of job `job_id`: `len` transitions of π_nom
/// acted by `version`.
pub fn rollout_fragment(
    job_id: &str,
    len: usize,
    version: u64,
) -> nudge_proto::v1::RolloutFragment {
    nudge_proto::v1::RolloutFragment {
        job_id: job_id.into(),
        actor_id: "test".into(),
        behaviour_version: version,
        obs_dim: 28,
        act_dim: 2,
        observations: (0..len * 28).map(|i| (i as f32 * 0.01).sin()).collect(),
        actions: vec![0.1; len * 2],
        log_probs: vec![-1.8; len],
        rewards: vec![0.01; len],
        terminated: false,
        truncated: false,
        bootstrap_observation: vec![0.0; 28],
        episodes: vec![],
        slot: 0,
        session: String::new(),
    }
}

/// [`rollout_fragment`] as actor `actor_id` sends it, in a session of its
/// own.
pub fn actor_fragment(
    job_id: &str,
    actor_id: &str,
    len: usize,
    version: u64,
) -> nudge_proto::v1::RolloutFragment {
    let mut f = rollout_fragment(job_id, len, version);
    f.actor_id = actor_id.into();
    f.session = format!("{actor_id}-session");
    f
}

/// The learner's `Status`.
pub async fn learner_status(client: &mut LearnerClient) -> nudge_proto::v1::StatusResponse {
    client
        .status(nudge_proto::v1::StatusRequest {})
        .await
        .expect("status answers")
        .into_inner()
}

/// The sum of a Prometheus text page's samples of `name` whose labels
/// include every one of `labels` (`key="value"`); 0 when there are none.
pub fn metric_sum(page: &str, name: &str, labels: &[&str]) -> f64 {
    page.lines()
        .filter(|l| !l.starts_with('#'))
        .filter(|l| {
            l.split(['{', ' ']).next() == Some(name) && labels.iter().all(|label| l.contains(label))
        })
        .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
        .sum()
}
