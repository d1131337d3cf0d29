//! A server's connections before anyone is authenticated, against real
//! `nudge` processes on loopback (issue 30): sockets that never speak are
//! closed in time and cost no more than the server's places, even under a
//! low open-file limit; a slow sender on the metrics port holds its place
//! no longer than the bound; a public address without TLS and a token is
//! refused unless `--insecure` says otherwise.

mod common;
use common::{
    actor_fragment as fragment, learner_client, learner_status as status, nominal_job, temp_dir,
};

/// Whether the server closed `socket` (a read ends or fails) within
/// `limit`; what it sends before (an HTTP/2 server's SETTINGS) is read and
/// dropped.
fn closed_within(socket: &mut std::net::TcpStream, limit: std::time::Duration) -> bool {
    use std::io::Read;
    let deadline = std::time::Instant::now() + limit;
    let mut buf = [0u8; 256];
    while let Some(left) = deadline.checked_duration_since(std::time::Instant::now()) {
        socket
            .set_read_timeout(Some(left.max(std::time::Duration::from_millis(1))))
            .unwrap();
        match socket.read(&mut buf) {
            Ok(0) => return true,
            Ok(_) => {}
            Err(e) => {
                return !matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                );
            }
        }
    }
    false
}

#[test]
fn silent_connections_are_closed_in_time_and_training_goes_on_past_the_cap() {
    let dir = temp_dir("hardening-silent");
    let job = nominal_job(&dir, "silent", 2, 256, 0);
    let learner = common::start_learner_service(
        &job,
        &[
            "--max-connections",
            "96",
            "--first-request-timeout",
            "2",
            "--metrics-listen",
            "127.0.0.1:0",
        ],
    );
    // The learner's own open-file limit as low as the probe set it.
    let pid = learner.process.0.id().to_string();
    let limited = std::process::Command::new("prlimit")
        .args(["--pid", &pid, "--nofile=256:256"])
        .status()
        .unwrap();
    assert!(limited.success());
    let addr = learner.url.trim_start_matches("http://").to_string();
    common::runtime().block_on(async {
        // An actor connected before the flood keeps training through it.
        let mut client = learner_client(&learner.url).await;
        status(&mut client).await;
        let mut silent: Vec<_> = (0..192)
            .map(|_| std::net::TcpStream::connect(&addr).unwrap())
            .collect();
        for version in 0..3 {
            let pushed = client
                .push_rollouts(tokio_stream::iter(vec![
                    fragment(
                        "silent", "a", 128, version
                    );
                    2
                ]))
                .await
                .expect("training goes on")
                .into_inner();
            assert_eq!(pushed.learner_version, version + 1);
        }
        // Every silent socket is closed at its deadline (2 s), or at once
        // beyond the 96 places.
        let started = std::time::Instant::now();
        for socket in &mut silent {
            assert!(closed_within(socket, std::time::Duration::from_secs(5)));
        }
        assert!(started.elapsed() < std::time::Duration::from_secs(5));
        // New clients get in again.
        let mut later = learner_client(&learner.url).await;
        assert_eq!(status(&mut later).await.version, 3);
    });
    let metrics = learner.metrics.clone().unwrap();
    let (_, page) = common::http_get(&format!("{metrics}/metrics")).unwrap();
    let closed = |reason: &str| {
        let reason = format!("reason=\"{reason}\"");
        common::metric_sum(
            &page,
            "nudge_connections_closed_total",
            &["server=\"learner\"", &reason],
        )
    };
    assert!(closed("full") >= 96.0, "{page}");
    assert!(closed("no_request") >= 90.0, "{page}");
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_slow_sender_on_the_metrics_port_holds_its_place_no_longer_than_the_bound() {
    use std::io::Write;
    let dir = temp_dir("hardening-slowloris");
    let job = nominal_job(&dir, "slowloris", 2, 256, 0);
    let learner = common::start_learner_service(&job, &["--metrics-listen", "127.0.0.1:0"]);
    let metrics = learner.metrics.clone().unwrap();
    let addr = metrics.trim_start_matches("http://").to_string();
    let mut slow: Vec<_> = (0..20)
        .map(|_| std::net::TcpStream::connect(&addr).unwrap())
        .collect();
    let started = std::time::Instant::now();
    let bound = nudge_service::connections::DEFAULT_FIRST_REQUEST_TIMEOUT;
    // A header byte a second, past the bound.
    let mut open = slow.len();
    while open > 0 && started.elapsed() < bound + std::time::Duration::from_secs(5) {
        open = 0;
        for socket in &mut slow {
            if socket.write_all(b"G").is_ok() {
                open += 1;
            }
        }
        std::thread::sleep(std::time::Duration::from_secs(1));
    }
    for socket in &mut slow {
        assert!(closed_within(socket, std::time::Duration::from_secs(1)));
    }
    assert!(started.elapsed() < bound + std::time::Duration::from_secs(5));
    // The port still answers.
    let (code, _) = common::http_get(&format!("{metrics}/livez")).unwrap();
    assert_eq!(code, 200);
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_server_refuses_a_public_address_without_tls_and_a_token_unless_told() {
    let dir = temp_dir("hardening-exposure");
    let job = nominal_job(&dir, "exposure", 2, 256, 0);
    let token = dir.join("token");
    std::fs::write(&token, "a-token-of-some-length").unwrap();
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&token, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    let job = job.to_str().unwrap();
    let token = token.to_str().unwrap();
    for (args, missing) in [
        (
            vec!["learner", "--config", job, "--listen", "0.0.0.0:0"],
            "without TLS and a token",
        ),
        (
            vec![
                "learner",
                "--config",
                job,
                "--listen",
                "0.0.0.0:0",
                "--token-file",
                token,
            ],
            "without TLS",
        ),
        (
            vec!["evaluator", "--listen", "0.0.0.0:0", "--runs", job],
            "without TLS and a token",
        ),
    ] {
        let out = common::nudge(&args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("refusing to listen on 0.0.0.0:0") && err.contains(missing),
            "{err}"
        );
        assert!(err.contains("--insecure"), "says how to: {err}");
        assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    }
    assert!(!dir.join("store").exists(), "nothing was created");
    std::fs::remove_dir_all(&dir).ok();
}
