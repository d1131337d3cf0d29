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

pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nudge-svc-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Starts `nudge ARGS` and waits for its "listening on ADDR" line.
pub fn start_server(args: &[&str]) -> (Proc, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_nudge"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("nudge starts");
    let stdout = child.stdout.take().unwrap();
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line).unwrap();
    let addr = line.trim().rsplit(' ').next().unwrap_or("").to_string();
    assert!(addr.starts_with("127.0.0.1:"), "no address in {line:?}");
    (Proc(child), format!("http://{addr}"))
}

/// A fresh checkpoint of `arch` with `role` for the Point robot at `path`
/// (its folder made).
pub fn save_checkpoint(path: &std::path::Path, role: &str, arch: nudge_policy::Architecture) {
    use nudge_policy::{ActorCritic, Checkpoint, CheckpointMeta};
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    Checkpoint {
        meta: CheckpointMeta {
            role: role.into(),
            version: 3,
            robot: "point".into(),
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
    start_server(&args)
}

/// Starts `nudge policy-server` serving `checkpoint` on a free port.
pub fn start_policy_server(checkpoint: &std::path::Path, extra: &[&str]) -> (Proc, String) {
    let file = checkpoint.to_str().unwrap();
    let mut args = vec![
        "policy-server",
        "--checkpoint",
        file,
        "--listen",
        "127.0.0.1:0",
    ];
    args.extend_from_slice(extra);
    start_server(&args)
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
        slot: String::new(),
        session: String::new(),
    }
}
