//! The frozen policy a job needs comes from the job: a policy server
//! following the learner (its default, `--slot job`) serves an adversary
//! job's victim and a defence job's attacker, read by the learner from the
//! files its job names, and an actor trains each job to its end with
//! nothing else wired; a learner restarted on another job is followed to
//! it; a job naming a missing victim does not start. Real processes on
//! loopback.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

mod common;
use common::{free_port, nudge, runtime, save_checkpoint, start_service, temp_dir};
use nudge_policy::Architecture;
use nudge_proto::v1::DescribeRequest;
use nudge_proto::v1::policy_service_client::PolicyServiceClient;

/// A job file `name.toml` in `dir` whose store is `dir/name`, of `steps`
/// env steps, with `fields` (kind, variant, victim, attacker).
fn job(dir: &Path, name: &str, fields: &str, steps: u64) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    let text = format!(
        "job_id = {name:?}\n{fields}\nrobot = \"point\"\nsteps = {steps}\nenvs = 4\nstore = {:?}\n[ppo]\nupdate_interval = 256\nminibatch_size = 128\nepochs = 1\n",
        dir.join(name).display().to_string()
    );
    std::fs::write(&path, text).unwrap();
    path
}

fn learner(job: &Path, listen: &str) -> common::Service {
    start_service(&[
        "learner",
        "--config",
        job.to_str().unwrap(),
        "--listen",
        listen,
        "--quiet",
    ])
}

/// What the policy server at `url` serves: (role, obs_dim, version).
fn described(url: &str) -> (i32, u32, u64) {
    runtime().block_on(async {
        let channel = tonic::transport::Endpoint::from_shared(url.to_string())
            .unwrap()
            .connect()
            .await
            .unwrap();
        let d = PolicyServiceClient::new(channel)
            .describe(DescribeRequest {})
            .await
            .unwrap()
            .into_inner();
        (d.role, d.obs_dim, d.version)
    })
}

/// Runs an actor against the learner and the policy server to the job's
/// end; panics with its stderr if it fails.
fn train_to_the_end(learner: &str, policy_server: &str) {
    let done = nudge(&[
        "actor",
        "--learner",
        learner,
        "--policy-server",
        policy_server,
        "--envs",
        "4",
    ]);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
}

const NOMINAL_ROLE: i32 = nudge_proto::v1::Role::Nominal as i32;
const ADVERSARY_ROLE: i32 = nudge_proto::v1::Role::Adversary as i32;

#[test]
fn the_policy_server_serves_what_the_job_needs_and_follows_a_new_job() {
    let dir = temp_dir("follow-frozen");
    // The victim (version 3 on disk) and a fixed attacker, as files the
    // job files name.
    let victim = dir.join("victim.safetensors");
    save_checkpoint(&victim, "nominal", Architecture::nominal(28, 2));
    let attacker = dir.join("attacker.safetensors");
    save_checkpoint(&attacker, "adversary", Architecture::adversary(18, 2));
    let nominal = job(&dir, "nominal", "kind = \"nominal\"", 100_000_000);
    let adversary = job(
        &dir,
        "adversary",
        &format!(
            "kind = \"adversary\"\nvariant = \"state-unaware\"\nvictim = {:?}",
            victim.display().to_string()
        ),
        2048,
    );
    let defence = job(
        &dir,
        "defence",
        &format!(
            "kind = \"robust\"\nvariant = \"scratch\"\nattacker = {:?}",
            attacker.display().to_string()
        ),
        2048,
    );
    let listen = format!("127.0.0.1:{}", free_port());
    let url = format!("http://{listen}");

    // A nominal job: the policy server serves the π_nom it trains.
    let mut first = learner(&nominal, &listen);
    let policy = start_service(&[
        "policy-server",
        "--follow-learner",
        &url,
        "--listen",
        "127.0.0.1:0",
    ]);
    let (role, obs, _) = described(&policy.url);
    assert_eq!((role, obs), (NOMINAL_ROLE, 28));
    // The learner comes back on an adversary job: the same policy server,
    // untouched, now serves the job's victim (version 3, from its file),
    // and an actor trains π_adv to the end.
    first.process.0.kill().unwrap();
    let _ = first.process.0.wait();
    let second = learner(&adversary, &listen);
    let deadline = Instant::now() + Duration::from_secs(20);
    while described(&policy.url).2 != 3 {
        assert!(
            Instant::now() < deadline,
            "the policy server kept the old job's policy"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    assert_eq!(described(&policy.url).0, NOMINAL_ROLE, "the victim");
    train_to_the_end(&second.url, &policy.url);
    drop((second, policy));

    // A defence job: a fresh policy server following the learner serves
    // the fixed attacker, and π_nom trains against it.
    let third = learner(&defence, "127.0.0.1:0");
    let policy = start_service(&[
        "policy-server",
        "--follow-learner",
        &third.url,
        "--listen",
        "127.0.0.1:0",
    ]);
    assert_eq!(described(&policy.url), (ADVERSARY_ROLE, 18, 3));
    train_to_the_end(&third.url, &policy.url);
    // Asked for a frozen policy a nominal job has none of: one line, exit 1.
    drop((third, policy));
    let fourth = learner(&nominal, "127.0.0.1:0");
    let refused = nudge(&[
        "policy-server",
        "--follow-learner",
        &fourth.url,
        "--slot",
        "frozen",
        "--listen",
        "127.0.0.1:0",
    ]);
    assert_eq!(refused.status.code(), Some(1));
    let text = String::from_utf8_lossy(&refused.stderr);
    assert!(text.contains("has no frozen policy"), "{text}");
    drop(fourth);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_job_whose_victim_is_missing_or_of_the_wrong_width_does_not_start() {
    let dir = temp_dir("follow-missing");
    let missing = job(
        &dir,
        "missing",
        "kind = \"adversary\"\nvariant = \"state-unaware\"\nvictim = \"/nonexistent/victim.safetensors\"",
        2048,
    );
    let wrong = dir.join("wrong.safetensors");
    save_checkpoint(&wrong, "adversary", Architecture::adversary(18, 2));
    let wrong_width = job(
        &dir,
        "wrong",
        &format!(
            "kind = \"adversary\"\nvariant = \"state-unaware\"\nvictim = {:?}",
            wrong.display().to_string()
        ),
        2048,
    );
    for (job, says) in [(missing, "cannot read"), (wrong_width, "reads 18 values")] {
        let out = nudge(&[
            "learner",
            "--config",
            job.to_str().unwrap(),
            "--listen",
            "127.0.0.1:0",
            "--quiet",
        ]);
        assert_eq!(out.status.code(), Some(1));
        // One error line (the log's INFO lines before it aside).
        let text = String::from_utf8_lossy(&out.stderr);
        let errors: Vec<&str> = text.lines().filter(|l| l.starts_with("error: ")).collect();
        assert!(errors.len() == 1 && errors[0].contains(says), "{text}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// An actor in the middle of an on-policy job whose learner comes back on
/// another job (a fresh store: versions start again at 0) starts over
/// with the new job instead of waiting for a version that will never
/// come, and trains it to its end.
#[test]
fn an_actor_follows_its_learner_to_another_job() {
    let dir = temp_dir("follow-actor");
    // Long updates (8192 transitions, 20 epochs): most of the time the
    // actor waits for the next version, which is when it must notice.
    let first_job = dir.join("first.toml");
    std::fs::write(
        &first_job,
        format!(
            "job_id = \"first\"\nkind = \"nominal\"\nmax_policy_lag = 0\nrobot = \"point\"\nsteps = 100000000\nenvs = 4\nstore = {:?}\n[ppo]\nupdate_interval = 8192\nminibatch_size = 128\nepochs = 20\n",
            dir.join("first").display().to_string()
        ),
    )
    .unwrap();
    let second_job = job(
        &dir,
        "second",
        "kind = \"nominal\"\nmax_policy_lag = 0",
        4096,
    );
    let listen = format!("127.0.0.1:{}", free_port());
    let url = format!("http://{listen}");
    let mut first = learner(&first_job, &listen);
    let mut actor = common::spawn_actor(&["--learner", &url, "--envs", "4"]);
    let version = || {
        let out = nudge(&["status", "--learner", &url, "--json"]);
        serde_json::from_slice::<serde_json::Value>(&out.stdout)
            .ok()
            .and_then(|s| Some((s["job_id"].as_str()?.to_string(), s["version"].as_u64()?)))
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    while version().is_none_or(|(_, v)| v < 2) {
        assert!(Instant::now() < deadline, "the first job does not train");
        std::thread::sleep(Duration::from_millis(100));
    }
    first.process.0.kill().unwrap();
    let _ = first.process.0.wait();
    let _second = learner(&second_job, &listen);
    // The actor trains the second job to its end and exits 0 (well within
    // its 30 s wait for weights it can use).
    let deadline = Instant::now() + Duration::from_secs(60);
    let exit = loop {
        if let Some(status) = actor.0.try_wait().unwrap() {
            break status;
        }
        assert!(
            Instant::now() < deadline,
            "the actor is stuck on the old job: {:?}",
            version()
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(exit.success(), "{exit:?}");
    assert_eq!(version().map(|(job, _)| job), Some("second".to_string()));
    std::fs::remove_dir_all(&dir).ok();
}
