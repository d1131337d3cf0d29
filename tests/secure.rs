//! TLS and tokens on real processes over loopback: what a client without
//! the right credentials gets (and that it changes nothing), and that the
//! right ones train a job to its end.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{
    channel, dev_certs, nudge, rollout_fragment, runtime, save_checkpoint, short_job,
    start_learner_service, start_service, temp_dir, with_token,
};
use nudge_proto::v1::evaluation_service_client::EvaluationServiceClient;
use nudge_proto::v1::learner_service_client::LearnerServiceClient;
use nudge_proto::v1::policy_service_client::PolicyServiceClient;
use nudge_proto::v1::{
    ActRequest, EvaluateRequest, GetJobRequest, StatusRequest, StatusResponse, WatchRequest,
};
use tonic::Code;

/// Runs `nudge actor ARGS` to its end (at most `limit`): its exit status
/// and stderr.
fn run_actor(args: &[&str], limit: Duration) -> (Option<i32>, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_nudge"))
        .arg("actor")
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + limit;
    loop {
        if let Ok(Some(status)) = child.try_wait() {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                use std::io::Read;
                let _ = e.read_to_string(&mut err);
            }
            return (status.code(), err);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            return (None, "timed out".into());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Starts `nudge ARGS` and waits up to `limit` for a line of its stderr
/// that contains `needle`; the process is killed either way.
fn stderr_line_with(args: &[&str], needle: &str, limit: Duration) -> Option<String> {
    use std::io::{BufRead, BufReader};
    let mut child = Command::new(env!("CARGO_BIN_EXE_nudge"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (lines, seen) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if lines.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + limit;
    let mut found = None;
    while let Some(left) = deadline.checked_duration_since(Instant::now()) {
        match seen.recv_timeout(left) {
            Ok(line) if line.contains(needle) => {
                found = Some(line);
                break;
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    found
}

/// A learner for a 2048-step job in `dir` that serves TLS with the
/// development certificates and requires client certificates; with the
/// CA, client certificate and client key paths.
fn tls_learner(dir: &std::path::Path, job_id: &str) -> (common::Service, [String; 3]) {
    let certs = dev_certs(dir);
    let file = |name: &str| certs.join(name).to_str().unwrap().to_string();
    let job = short_job(dir, job_id, 2048);
    let learner = start_learner_service(
        &job,
        &[
            "--tls-cert",
            &file("learner.pem"),
            "--tls-key",
            &file("learner.key"),
            "--tls-client-ca",
            &file("ca.pem"),
        ],
    );
    (
        learner,
        [
            file("ca.pem"),
            file("client-admin.pem"),
            file("client-admin.key"),
        ],
    )
}

/// What must not change when a call is refused.
fn unchanged(s: &StatusResponse) -> (u64, u64, u64, u64, usize) {
    (
        s.version,
        s.env_steps,
        s.updates,
        s.stale_fragments,
        s.actors.len(),
    )
}

#[test]
fn a_token_guards_every_call_and_a_refusal_changes_nothing() {
    let dir = temp_dir("secure-token");
    let certs = dev_certs(&dir);
    let token_file = certs.join("token");
    let token = std::fs::read_to_string(&token_file)
        .unwrap()
        .trim()
        .to_string();
    let job = short_job(&dir, "guarded", 2048);
    let tf = token_file.to_str().unwrap();
    let learner = start_learner_service(&job, &["--token-file", tf]);
    let checkpoint = common::save_victim_in(&dir);
    let policy = common::start_policy_service(&checkpoint, &["--token-file", tf]);
    let evaluator = start_service(&[
        "evaluator",
        "--listen",
        "127.0.0.1:0",
        "--allow-path",
        dir.to_str().unwrap(),
        "--token-file",
        tf,
    ]);
    let wrong = "0".repeat(64);
    runtime().block_on(async {
        let mut l = LearnerServiceClient::new(channel(&learner.url).await);
        let before = l
            .status(with_token(StatusRequest {}, Some(&token)))
            .await
            .unwrap()
            .into_inner();
        for presented in [None, Some(wrong.as_str())] {
            let what = format!("{presented:?}");
            let push = l
                .push_rollouts(with_token(
                    tokio_stream::iter(vec![rollout_fragment("guarded", 64, 0)]),
                    presented,
                ))
                .await
                .unwrap_err();
            assert_eq!(push.code(), Code::Unauthenticated, "push {what}");
            let watch = l
                .watch_checkpoints(with_token(
                    WatchRequest {
                        actor_id: "intruder".into(),
                        slot: 0,
                        session: "s".into(),
                    },
                    presented,
                ))
                .await
                .unwrap_err();
            assert_eq!(watch.code(), Code::Unauthenticated, "watch {what}");
            let job = l
                .get_job(with_token(
                    GetJobRequest {
                        actor_id: "intruder".into(),
                        session: "s".into(),
                    },
                    presented,
                ))
                .await
                .unwrap_err();
            assert_eq!(job.code(), Code::Unauthenticated, "get_job {what}");
            let status = l
                .status(with_token(StatusRequest {}, presented))
                .await
                .unwrap_err();
            assert_eq!(status.code(), Code::Unauthenticated, "status {what}");
            let mut p = PolicyServiceClient::new(channel(&policy.url).await);
            let act = p
                .act(with_token(
                    ActRequest {
                        batch: 1,
                        observations: vec![0.0; 28],
                        deterministic: true,
                        seed: 0,
                    },
                    presented,
                ))
                .await
                .unwrap_err();
            assert_eq!(act.code(), Code::Unauthenticated, "act {what}");
            let mut e = EvaluationServiceClient::new(channel(&evaluator.url).await);
            let evaluate = e
                .evaluate(with_token(EvaluateRequest::default(), presented))
                .await
                .unwrap_err();
            assert_eq!(evaluate.code(), Code::Unauthenticated, "evaluate {what}");
        }
        let after = l
            .status(with_token(StatusRequest {}, Some(&token)))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(unchanged(&before), unchanged(&after));
        assert!(after.actors.is_empty(), "{:?}", after.actors);
        // With the token, the policy server answers.
        let mut p = PolicyServiceClient::new(channel(&policy.url).await);
        let answer = p
            .act(with_token(
                ActRequest {
                    batch: 1,
                    observations: vec![0.0; 28],
                    deterministic: true,
                    seed: 0,
                },
                Some(&token),
            ))
            .await
            .unwrap();
        assert_eq!(answer.get_ref().actions.len(), 2);
    });
    // Probes carry no token: health stays open.
    for url in [&learner.url, &policy.url, &evaluator.url] {
        let health = nudge(&["health", "--server", url]);
        assert!(health.status.success(), "{url}");
    }
    // `nudge status` without the token: one line, exit 1.
    let refused = nudge(&["status", "--learner", &learner.url]);
    assert_eq!(refused.status.code(), Some(1));
    let text = String::from_utf8_lossy(&refused.stderr);
    assert!(text.contains("bearer token"), "{text}");
    assert!(!text.contains(&token), "the token leaked into an error");
    // An actor without it stops at once with that line; with it, it
    // trains the job to its end.
    let (code, err) = run_actor(
        &["--learner", &learner.url, "--envs", "4"],
        Duration::from_secs(30),
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("bearer token"), "{err}");
    let (code, err) = run_actor(
        &["--learner", &learner.url, "--envs", "4", "--token-file", tf],
        Duration::from_secs(120),
    );
    assert_eq!(code, Some(0), "{err}");
    let status = nudge(&[
        "status",
        "--learner",
        &learner.url,
        "--json",
        "--token-file",
        tf,
    ]);
    let s: serde_json::Value = serde_json::from_slice(&status.stdout).unwrap();
    assert_eq!(s["finished"], true, "{s}");
    assert!(s["env_steps"].as_u64().unwrap() >= 2048, "{s}");
    drop((learner, policy, evaluator));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn tls_refuses_plaintext_and_strangers_and_trains_with_a_client_certificate() {
    let dir = temp_dir("secure-tls");
    let (learner, [ca, cert, key]) = tls_learner(&dir, "tls");
    let https = learner.url.clone();
    let plain = https.replace("https://", "http://");
    // A plaintext client to the TLS port fails.
    let status = nudge(&["status", "--learner", &plain]);
    assert_eq!(status.status.code(), Some(1));
    // TLS without a client certificate: the handshake is refused.
    let stranger = nudge(&["status", "--learner", &https, "--tls-ca", &ca]);
    assert_eq!(stranger.status.code(), Some(1));
    let text = String::from_utf8_lossy(&stranger.stderr);
    assert_eq!(text.lines().count(), 1, "{text}");
    // TLS flags with an http:// URL: refused by the CLI before it connects.
    let (code, err) = run_actor(
        &["--learner", &plain, "--tls-ca", &ca],
        Duration::from_secs(10),
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("https://"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    // https:// without --tls-ca: refused too.
    let (code, err) = run_actor(&["--learner", &https], Duration::from_secs(10));
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("--tls-ca"), "{err}");
    // With the client certificate: health, status, and a job to its end.
    let client = ["--tls-ca", &ca, "--tls-cert", &cert, "--tls-key", &key];
    let mut health = vec!["health", "--server", &https];
    health.extend(client);
    assert!(nudge(&health).status.success());
    let mut args = vec!["--learner", &https, "--envs", "4"];
    args.extend(client);
    let (code, err) = run_actor(&args, Duration::from_secs(120));
    assert_eq!(code, Some(0), "{err}");
    let mut status = vec!["status", "--learner", &https, "--json"];
    status.extend(client);
    let out = nudge(&status);
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["finished"], true, "{s}");
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn evaluations_over_tls_with_a_token_from_nudge_and_from_python() {
    let dir = temp_dir("secure-evaluator");
    let certs = dev_certs(&dir);
    let file = |name: &str| certs.join(name).to_str().unwrap().to_string();
    let victim = dir.join("victim.safetensors");
    save_checkpoint(
        &victim,
        "nominal",
        nudge_policy::Architecture::nominal(28, 2),
    );
    let evaluator = start_service(&[
        "evaluator",
        "--listen",
        "127.0.0.1:0",
        "--allow-path",
        dir.to_str().unwrap(),
        "--tls-cert",
        &file("evaluator.pem"),
        "--tls-key",
        &file("evaluator.key"),
        "--token-file",
        &file("token"),
    ]);
    let remote = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "remote",
            "--server",
            &evaluator.url,
            "--nominal",
            victim.to_str().unwrap(),
            "--baseline",
            "oracle",
            "--episodes",
            "1",
            "--steps",
            "50",
            "--min-goal-separation",
            "0.5",
            "--quiet",
            "--json",
            "--tls-ca",
        ];
        let ca = file("ca.pem");
        args.push(&ca);
        args.extend_from_slice(extra);
        nudge(&args)
    };
    let refused = remote(&[]);
    assert_eq!(refused.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("bearer token"));
    let token = file("token");
    let done = remote(&["--token-file", &token]);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let probe = Command::new("python3")
        .args(["-c", "import grpc, grpc_tools"])
        .output();
    if !probe.map(|o| o.status.success()).unwrap_or(false) {
        eprintln!("skipped the Python client: python3 -m pip install grpcio grpcio-tools");
        std::fs::remove_dir_all(&dir).ok();
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    let python = |extra: &[&str]| {
        Command::new("python3")
            .arg(format!("{root}/python/evaluate_client.py"))
            .args([
                "--server",
                evaluator.url.trim_start_matches("https://"),
                "--proto-dir",
                &format!("{root}/proto/proto"),
                "--victim",
                victim.to_str().unwrap(),
                "--baseline",
                "oracle",
                "--episodes",
                "1",
                "--steps",
                "50",
                "--tls-ca",
                &file("ca.pem"),
            ])
            .args(extra)
            .output()
            .unwrap()
    };
    let refused = python(&[]);
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("UNAUTHENTICATED"));
    let out = python(&["--token-file", &token]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(report["attacker"], "oracle");
    drop(evaluator);
    std::fs::remove_dir_all(&dir).ok();
}

/// Secret files (issue 30, item 9): a token file or key that never ends
/// (`/dev/zero` claims 0 bytes) is refused after its cap, at once; a token
/// file or private key that group or others may read is taken with a
/// warning that names the file and its mode, never the content; one only
/// its owner reads, without.
#[test]
fn secret_files_are_capped_and_shared_ones_are_warned_about() {
    let dir = temp_dir("secret-files");
    let certs = dev_certs(&dir);
    let job = short_job(&dir, "secret-files", 512);
    let job = job.to_str().unwrap();

    let started = Instant::now();
    let out = nudge(&[
        "learner",
        "--config",
        job,
        "--listen",
        "127.0.0.1:0",
        "--token-file",
        "/dev/zero",
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("at most 4096"), "{stderr}");
    let out = nudge(&[
        "health",
        "--server",
        "https://127.0.0.1:1",
        "--tls-ca",
        certs.join("ca.pem").to_str().unwrap(),
        "--tls-cert",
        certs.join("client-admin.pem").to_str().unwrap(),
        "--tls-key",
        "/dev/zero",
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("more than 1048576 bytes"), "{stderr}");
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "{:?}",
        started.elapsed()
    );

    use std::os::unix::fs::PermissionsExt;
    let token = dir.join("token");
    std::fs::write(&token, "a-shared-secret-token\n").unwrap();
    let health = |token: &std::path::Path| {
        let out = nudge(&[
            "health",
            "--server",
            "http://127.0.0.1:1",
            "--token-file",
            token.to_str().unwrap(),
        ]);
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    std::fs::set_permissions(&token, std::fs::Permissions::from_mode(0o644)).unwrap();
    let stderr = health(&token);
    assert!(
        stderr.contains("readable by group or others (mode 644)") && stderr.contains("token"),
        "{stderr}"
    );
    assert!(
        !stderr.contains("a-shared-secret-token"),
        "the token leaked: {stderr}"
    );
    std::fs::set_permissions(&token, std::fs::Permissions::from_mode(0o600)).unwrap();
    let stderr = health(&token);
    assert!(!stderr.contains("readable by group or others"), "{stderr}");
}

/// A server starting with an expired certificate (issue 30, item 9) says
/// so, with the date, before its first client refuses the handshake.
#[test]
fn a_server_with_an_expired_certificate_warns_when_it_starts() {
    use std::os::unix::fs::OpenOptionsExt;
    let dir = temp_dir("expired-certificate");
    let job = short_job(&dir, "expired-certificate", 512);
    let mut params = rcgen::CertificateParams::new(vec!["localhost".to_string()]).unwrap();
    params.not_before = rcgen::date_time_ymd(2020, 1, 1);
    params.not_after = rcgen::date_time_ymd(2021, 6, 30);
    let key = rcgen::KeyPair::generate().unwrap();
    let cert = params.self_signed(&key).unwrap();
    std::fs::write(dir.join("expired.pem"), cert.pem()).unwrap();
    let mut key_file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(dir.join("expired.key"))
        .unwrap();
    std::io::Write::write_all(&mut key_file, key.serialize_pem().as_bytes()).unwrap();

    let (cert, key) = (dir.join("expired.pem"), dir.join("expired.key"));
    let warned = stderr_line_with(
        &[
            "learner",
            "--config",
            job.to_str().unwrap(),
            "--listen",
            "127.0.0.1:0",
            "--tls-cert",
            cert.to_str().unwrap(),
            "--tls-key",
            key.to_str().unwrap(),
        ],
        "expired on",
        Duration::from_secs(20),
    );
    let warned = warned.expect("no warning about the expired certificate");
    assert!(
        warned.contains("2021-06-30") && warned.contains("expired.pem"),
        "{warned}"
    );
}

/// Misconfigured clients say why (issue 30, item 10): an actor whose
/// `--tls-domain` the learner's certificate does not carry logs the TLS
/// reason at WARN on its first failure (it retried in silence before);
/// `nudge health` over TLS without a client certificate, against a server
/// that requires one, says so whichever way the refusal arrives (the
/// alert, a closed connection or a broken pipe).
#[test]
fn misconfigured_clients_say_why_they_cannot_connect() {
    let dir = temp_dir("misconfigured");
    let (learner, [ca, cert, key]) = tls_learner(&dir, "misconfigured");
    let line = stderr_line_with(
        &[
            "actor",
            "--learner",
            &learner.url,
            "--tls-ca",
            &ca,
            "--tls-cert",
            &cert,
            "--tls-key",
            &key,
            "--tls-domain",
            "wrong.example",
        ],
        "WARN",
        Duration::from_secs(15),
    )
    .expect("the actor retried without a word");
    assert!(
        line.contains("not valid for name \"wrong.example\""),
        "{line}"
    );
    for _ in 0..5 {
        let out = nudge(&["health", "--server", &learner.url, "--tls-ca", &ca]);
        assert_eq!(out.status.code(), Some(1));
        let text = String::from_utf8_lossy(&out.stderr);
        assert!(text.contains("give --tls-cert and --tls-key"), "{text}");
        assert_eq!(text.trim().lines().count(), 1, "{text}");
    }
    // Plaintext against the TLS port: h2 reads the TLS alert as a frame of
    // invalid size, or the server hangs up; either way the error says
    // what to try.
    let plaintext = learner.url.replace("https://", "http://");
    for args in [
        vec!["health", "--server", plaintext.as_str()],
        vec!["status", "--learner", plaintext.as_str()],
    ] {
        let out = nudge(&args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let text = String::from_utf8_lossy(&out.stderr);
        assert!(
            text.contains("is the server using TLS? try https://"),
            "{args:?}: {text}"
        );
        assert_eq!(text.trim().lines().count(), 1, "{text}");
    }
}
