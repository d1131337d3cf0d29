//! What an operator needs before putting the services on a network (so
//! far: probes without a shell, a status verb, actors that tell themselves
//! apart), against real processes on loopback.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::{Proc, nominal_job, start_learner, temp_dir};

fn nudge(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_nudge"))
        .args(args)
        .output()
        .unwrap()
}

fn write_job(dir: &std::path::Path) -> std::path::PathBuf {
    nominal_job(dir, "exposure", 2, 256, 0)
}

#[test]
fn health_and_status_answer_in_one_line_with_the_right_exit_code() {
    let dir = temp_dir("exposure-health");
    let job = write_job(&dir);
    let (_learner, url) = start_learner(&job, &[]);
    let ok = nudge(&["health", "--server", &url]);
    assert!(ok.status.success());
    assert_eq!(
        String::from_utf8_lossy(&ok.stdout).trim(),
        format!("{url}: SERVING")
    );
    let service = nudge(&[
        "health",
        "--server",
        &url,
        "--service",
        "nudge.v1.LearnerService",
    ]);
    assert!(service.status.success());
    let unknown = nudge(&["health", "--server", &url, "--service", "nudge.v1.Nothing"]);
    assert_eq!(unknown.status.code(), Some(1));
    let nobody = nudge(&["health", "--server", "http://127.0.0.1:9"]);
    assert_eq!(nobody.status.code(), Some(1));
    assert_eq!(String::from_utf8_lossy(&nobody.stderr).lines().count(), 1);
    let status = nudge(&["status", "--learner", &url, "--json"]);
    assert!(status.status.success());
    let s: serde_json::Value = serde_json::from_slice(&status.stdout).unwrap();
    assert_eq!(
        (s["job_id"].as_str(), s["version"].as_u64()),
        (Some("exposure"), Some(0))
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Starts an actor with no `--id` and no `--seed`; returns it and the line
/// it says its id and seed in.
fn actor(learner: &str) -> (Proc, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_nudge"))
        .args(["actor", "--learner", learner, "--envs", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if line.starts_with("actor ") {
                let _ = tx.send(line);
            }
        }
    });
    let line = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("the actor says its id and seed");
    (Proc(child), line)
}

#[test]
fn actors_started_alike_get_distinct_ids_and_seeds() {
    let dir = temp_dir("exposure-actors");
    let job = write_job(&dir);
    let (_learner, url) = start_learner(&job, &[]);
    let (_a, first) = actor(&url);
    let (_b, second) = actor(&url);
    let field = |line: &str, after: &str| {
        line.split(after)
            .nth(1)
            .and_then(|rest| rest.split([' ', ':', ',']).next())
            .unwrap_or("")
            .to_string()
    };
    assert_ne!(
        field(&first, "actor "),
        field(&second, "actor "),
        "{first} / {second}"
    );
    assert_ne!(
        field(&first, "seed "),
        field(&second, "seed "),
        "{first} / {second}"
    );
    assert!(first.contains("assigned by the learner"), "{first}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn reflection_answers_in_v1alpha_too() {
    use tonic_reflection::pb::v1alpha::ServerReflectionRequest;
    use tonic_reflection::pb::v1alpha::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1alpha::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1alpha::server_reflection_response::MessageResponse;
    let dir = temp_dir("exposure-reflection");
    let job = write_job(&dir);
    let (_learner, url) = start_learner(&job, &[]);
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let channel = tonic::transport::Endpoint::from_shared(url.clone())
            .unwrap()
            .connect()
            .await
            .unwrap();
        let mut client = ServerReflectionClient::new(channel);
        let ask = |m: MessageRequest| ServerReflectionRequest {
            host: String::new(),
            message_request: Some(m),
        };
        let requests = vec![
            ask(MessageRequest::ListServices(String::new())),
            ask(MessageRequest::FileContainingSymbol("nudge.v1.PolicyService".into())),
        ];
        let mut answers = client
            .server_reflection_info(tokio_stream::iter(requests))
            .await
            .unwrap()
            .into_inner();
        let list = answers.message().await.unwrap().unwrap();
        let Some(MessageResponse::ListServicesResponse(list)) = list.message_response else {
            panic!("no service list");
        };
        let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
        assert!(names.iter().any(|n| n == "nudge.v1.LearnerService"), "{names:?}");
        let file = answers.message().await.unwrap().unwrap();
        assert!(
            matches!(file.message_response, Some(MessageResponse::FileDescriptorResponse(f)) if !f.file_descriptor_proto.is_empty()),
            "Act's file resolves"
        );
    });
    std::fs::remove_dir_all(&dir).ok();
}
