//! What an operator needs before putting the services on a network:
//! probes without a shell, a status verb, actors that tell themselves
//! apart, leases that notice a stopped actor, Prometheus metrics and
//! reflection for every client, against real processes on loopback.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::{
    Proc, http_get, nominal_job, nudge, save_checkpoint, start_learner, start_learner_service,
    start_policy_server, temp_dir,
};

/// Tests that run actors take turns: on two cores, several at once would
/// starve each other's actors past their leases.
fn heavy() -> std::sync::MutexGuard<'static, ()> {
    static HEAVY: std::sync::Mutex<()> = std::sync::Mutex::new(());
    HEAVY.lock().unwrap_or_else(|e| e.into_inner())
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
            // An INFO line: `TIMESTAMP  INFO target: actor ID: job ...`.
            if let Some(at) = line.find(": actor ")
                && line.contains(" INFO ")
            {
                let _ = tx.send(line[at + 2..].to_string());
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
    let _alone = heavy();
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
    // Distinct seeds, distinct episodes: the first episode each finished
    // has its own return.
    let deadline = std::time::Instant::now() + Duration::from_secs(90);
    let returns = loop {
        let s = status_json(&url);
        let actors = s["actors"].as_array().cloned().unwrap_or_default();
        let firsts: Vec<f64> = actors
            .iter()
            .filter(|a| a["episodes"].as_u64().unwrap_or(0) > 0)
            .filter_map(|a| a["first_episode_return"].as_f64())
            .collect();
        if firsts.len() == 2 {
            break firsts;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "two actors never finished an episode: {s}"
        );
        std::thread::sleep(Duration::from_millis(300));
    };
    assert_ne!(returns[0], returns[1]);
    std::fs::remove_dir_all(&dir).ok();
}

/// `nudge status --json` of the learner at `url`.
fn status_json(url: &str) -> serde_json::Value {
    let out = nudge(&["status", "--learner", url, "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The lease of `id` in a status.
fn lease(status: &serde_json::Value, id: &str) -> Option<serde_json::Value> {
    status["actors"]
        .as_array()?
        .iter()
        .find(|a| a["actor_id"] == id)
        .cloned()
}

#[test]
fn a_second_actor_under_a_live_id_waits_for_it_and_takes_over_when_it_is_gone() {
    let _alone = heavy();
    use nudge_proto::v1::GetJobRequest;
    use nudge_proto::v1::learner_service_client::LearnerServiceClient;
    let dir = temp_dir("exposure-duplicate");
    let job = write_job(&dir);
    let (_learner, url) = start_learner(&job, &["--actor-lease", "2"]);
    let first = common::spawn_actor(&["--learner", &url, "--envs", "2", "--id", "twin"]);
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while lease(&status_json(&url), "twin").is_none() {
        assert!(
            std::time::Instant::now() < deadline,
            "the first twin never came"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let mut second = Proc(
        Command::new(env!("CARGO_BIN_EXE_nudge"))
            .args(["actor", "--learner", &url, "--envs", "2", "--id", "twin"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let (lines, said) = std::sync::mpsc::channel();
    let stderr = second.0.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = lines.send(line);
        }
    });
    let waiting = loop {
        match said.recv_timeout(Duration::from_secs(20)) {
            Ok(line) if line.contains("held by another live actor") => break line,
            Ok(_) => {}
            Err(_) => panic!("the second twin never said why it waits"),
        }
    };
    assert!(
        waiting.contains("WARN") && waiting.contains("waiting"),
        "{waiting}"
    );
    assert!(
        second.0.try_wait().unwrap().is_none(),
        "it waits, it does not exit"
    );
    // On the wire: ALREADY_EXISTS for another session under the id.
    common::runtime().block_on(async {
        let mut client = LearnerServiceClient::connect(url.clone()).await.unwrap();
        let refused = client
            .get_job(GetJobRequest {
                actor_id: "twin".into(),
                session: "someone-else".into(),
            })
            .await
            .unwrap_err();
        assert_eq!(refused.code(), tonic::Code::AlreadyExists);
    });
    // The first goes: once its lease runs out the second takes the id and
    // its pushes are used.
    let used = |status: &serde_json::Value| {
        lease(status, "twin").map_or(0, |l| l["accepted_fragments"].as_u64().unwrap_or(0))
    };
    drop(first);
    let at_kill = used(&status_json(&url));
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while used(&status_json(&url)) <= at_kill {
        assert!(
            std::time::Instant::now() < deadline,
            "the second twin never took over"
        );
        std::thread::sleep(Duration::from_millis(300));
    }
    assert!(second.0.try_wait().unwrap().is_none());
    drop(second);
    std::fs::remove_dir_all(&dir).ok();
}

/// Sends a signal to a process.
fn signal(process: &Proc, name: &str) {
    let done = Command::new("kill")
        .args([name, &process.0.id().to_string()])
        .status()
        .unwrap();
    assert!(done.success());
}

/// Samples in a Prometheus text page, checked strictly: every line a
/// `# HELP`, `# TYPE` or `# UNIT` of a declared family, a sample
/// `name{labels} value` of a declared family, or the final `# EOF`.
fn parse_metrics(text: &str) -> std::collections::HashMap<String, f64> {
    let mut samples = std::collections::HashMap::new();
    let mut families: Vec<(String, String)> = Vec::new();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.last(), Some(&"# EOF"), "no # EOF at the end");
    for line in &lines[..lines.len() - 1] {
        if let Some(rest) = line.strip_prefix("# ") {
            let mut parts = rest.splitn(3, ' ');
            let (kind, name, value) = (
                parts.next().unwrap_or(""),
                parts.next().unwrap_or(""),
                parts.next().unwrap_or(""),
            );
            assert!(
                name.starts_with("nudge_") || name.starts_with("process_"),
                "a family without the nudge_ (or process_) prefix: {line}"
            );
            match kind {
                "HELP" | "UNIT" => {}
                "TYPE" => {
                    assert!(["counter", "gauge", "histogram"].contains(&value), "{line}");
                    families.push((name.to_string(), value.to_string()));
                }
                _ => panic!("unexpected comment: {line}"),
            }
            continue;
        }
        let (series, value) = line.rsplit_once(' ').expect("a sample has a value");
        let value: f64 = value
            .parse()
            .unwrap_or_else(|_| panic!("bad value: {line}"));
        let name = series.split('{').next().unwrap();
        if let Some(labels) = series.strip_prefix(name)
            && !labels.is_empty()
        {
            assert!(labels.starts_with('{') && labels.ends_with('}'), "{line}");
            for pair in labels[1..labels.len() - 1].split(',') {
                let (k, v) = pair.split_once('=').expect("label=value");
                assert!(k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
                assert!(v.starts_with('"') && v.ends_with('"'), "{line}");
            }
        }
        let family = families
            .iter()
            .rev()
            .find(|(f, _)| name.starts_with(f.as_str()))
            .unwrap_or_else(|| panic!("a sample of no declared family: {line}"));
        if family.1 == "counter" {
            assert!(name.ends_with("_total"), "a counter without _total: {line}");
        }
        samples.insert(series.to_string(), value);
    }
    samples
}

/// The sum of the samples whose series starts with `prefix` and
/// contains every one of `labels`.
fn sample(samples: &std::collections::HashMap<String, f64>, prefix: &str, labels: &[&str]) -> f64 {
    samples
        .iter()
        .filter(|(k, _)| k.starts_with(prefix) && labels.iter().all(|l| k.contains(l)))
        .map(|(_, v)| v)
        .sum()
}

/// Runs Python's strict OpenMetrics parser on `text`, when
/// `prometheus_client` is installed; false when it is not.
fn python_parses(text: &str) -> bool {
    use std::io::Write;
    let probe = Command::new("python3")
        .args(["-c", "import prometheus_client"])
        .output();
    if !probe.map(|o| o.status.success()).unwrap_or(false) {
        eprintln!("skipped the Python parse: python3 -m pip install prometheus_client");
        return false;
    }
    let mut child = Command::new("python3")
        .args([
            "-c",
            "import sys\nfrom prometheus_client.openmetrics.parser import text_string_to_metric_families as parse\nfamilies = list(parse(sys.stdin.read()))\nprint(len(families))",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "prometheus_client refused the page: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    true
}

#[test]
fn a_stopped_actor_expires_its_stale_pushes_are_refused_and_it_comes_back() {
    let dir = temp_dir("exposure-lease");
    let job = dir.join("job.toml");
    std::fs::write(
        &job,
        format!(
            // Long rounds (half of a 16384-step batch each) and a lag of
            // one version: each actor plays back to back, so it is almost
            // always in the middle of a round when it is stopped.
            "job_id = \"lease\"\nkind = \"nominal\"\nrobot = \"point\"\nsteps = 100000000\nactors = 2\nenvs = 8\nmax_policy_lag = 1\nstore = {:?}\nsnapshot_every = 0\n[ppo]\nupdate_interval = 16384\nminibatch_size = 8192\nepochs = 1\n",
            dir.join("store").display().to_string()
        ),
    )
    .unwrap();
    let _alone = heavy();
    let lease_seconds = 4;
    let learner = start_learner_service(
        &job,
        &[
            "--actor-lease",
            &lease_seconds.to_string(),
            "--metrics-listen",
            "127.0.0.1:0",
        ],
    );
    let url = learner.url.clone();
    let metrics_url = learner.metrics.clone().expect("a metrics address");
    // Before any actor: live, and ready (job and checkpoint loaded).
    assert_eq!(http_get(&format!("{metrics_url}/livez")).unwrap().0, 200);
    assert_eq!(http_get(&format!("{metrics_url}/readyz")).unwrap().0, 200);
    let mut steps_seen = Vec::new();
    let mut scrape = || {
        let (code, text) = http_get(&format!("{metrics_url}/metrics")).unwrap();
        assert_eq!(code, 200);
        let samples = parse_metrics(&text);
        steps_seen.push(sample(&samples, "nudge_env_steps_total", &[]));
        (samples, text)
    };
    // Before any actor, the series a dashboard reads exist (at zero where
    // nothing happened yet), with the process's own and the build's.
    let (first, _) = scrape();
    for series in [
        "nudge_build_info{version=",
        "process_cpu_seconds_total",
        "process_resident_memory_bytes",
        "process_open_fds",
        "nudge_episode_return_mean{role=\"learner\",slot=\"trained\"}",
        "nudge_episode_adversarial_goals_mean{role=\"learner\",slot=\"trained\"}",
        "nudge_fragments_refused_total{role=\"learner\",code=\"invalid_argument\"}",
        "nudge_stale_fragments_total{role=\"learner\",slot=\"trained\"}",
        "nudge_job_target_env_steps{role=\"learner\"}",
    ] {
        assert!(
            first.keys().any(|k| k.starts_with(series)),
            "{series} is missing: {:?}",
            first.keys().collect::<Vec<_>>()
        );
    }
    assert!(sample(&first, "process_resident_memory_bytes", &[]) > 0.0);
    let _steady = common::spawn_actor(&["--learner", &url, "--envs", "8", "--id", "steady"]);
    let sleeper = common::spawn_actor(&["--learner", &url, "--envs", "8", "--id", "sleeper"]);
    let wait = |what: &str, limit: Duration, pred: &dyn Fn(&serde_json::Value) -> bool| {
        let deadline = std::time::Instant::now() + limit;
        loop {
            let s = status_json(&url);
            if pred(&s) {
                return s;
            }
            assert!(std::time::Instant::now() < deadline, "{what}: {s}");
            std::thread::sleep(Duration::from_millis(200));
        }
    };
    let used = |s: &serde_json::Value, id: &str| {
        lease(s, id).map_or(0, |l| l["accepted_fragments"].as_u64().unwrap_or(0))
    };
    wait("both actors contribute", Duration::from_secs(60), &|s| {
        used(s, "steady") > 0 && used(s, "sleeper") > 0 && s["version"].as_u64() >= Some(2)
    });
    scrape();
    // A stop lands in the middle of a round nearly always, not always (the
    // actor may be pushing): the stop is repeated, up to three times, until
    // the round it held comes back stale. Every stop must expire the lease
    // and leave the learner going on.
    let mut refused_after = 0;
    for attempt in 1..=3 {
        signal(&sleeper, "-STOP");
        let s = wait(
            "the stopped actor expires",
            Duration::from_secs(lease_seconds + 10),
            &|s| lease(s, "sleeper").is_some_and(|l| l["state"] == "expired"),
        );
        assert_eq!(lease(&s, "steady").unwrap()["state"], "live", "{s}");
        let (samples, _) = scrape();
        assert_eq!(
            sample(&samples, "nudge_actors", &["state=\"expired\""]),
            1.0
        );
        // The learner goes on without it, past the lag its round allows.
        let version = s["version"].as_u64().unwrap();
        wait("the version advances", Duration::from_secs(30), &|s| {
            s["version"].as_u64() > Some(version + 2)
        });
        let sleeper_used = used(&status_json(&url), "sleeper");
        signal(&sleeper, "-CONT");
        // It reconnects, fetches new weights and contributes again.
        let s = wait(
            "the actor contributes again",
            Duration::from_secs(60),
            &|s| {
                used(s, "sleeper") > sleeper_used
                    && lease(s, "sleeper").is_some_and(|l| l["state"] == "live")
            },
        );
        let (samples, _) = scrape();
        let refused = sample(
            &samples,
            "nudge_fragments_refused_total",
            &["code=\"failed_precondition\""],
        );
        if refused > 0.0 {
            assert!(lease(&s, "sleeper").unwrap()["refused_fragments"].as_u64() > Some(0));
            assert!(s["stale_fragments"].as_u64() > Some(0), "{s}");
            refused_after = attempt;
            eprintln!("a stale push came back after stop {attempt}");
            break;
        }
    }
    assert!(
        refused_after > 0,
        "no stale push came back after three stops"
    );
    let (_, page) = scrape();
    python_parses(&page);
    assert!(
        steps_seen.windows(2).all(|w| w[0] <= w[1]),
        "nudge_env_steps_total went down: {steps_seen:?}"
    );
    assert!(steps_seen.last() > steps_seen.first(), "{steps_seen:?}");
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn python_reflection_v1alpha_resolves_the_policy_service() {
    let probe = Command::new("python3")
        .args([
            "-c",
            "import grpc_reflection.v1alpha.proto_reflection_descriptor_database",
        ])
        .output();
    if !probe.map(|o| o.status.success()).unwrap_or(false) {
        eprintln!("skipped: python3 -m pip install grpcio grpcio-reflection");
        return;
    }
    let dir = temp_dir("exposure-python-reflection");
    let checkpoint = dir.join("victim.safetensors");
    save_checkpoint(
        &checkpoint,
        "nominal",
        nudge_policy::Architecture::nominal(28, 2),
    );
    let (_server, url) = start_policy_server(&checkpoint, &[]);
    let script = "import sys, grpc\n\
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase\n\
from google.protobuf.descriptor_pool import DescriptorPool\n\
database = ProtoReflectionDescriptorDatabase(grpc.insecure_channel(sys.argv[1]))\n\
services = list(database.get_services())\n\
assert 'nudge.v1.PolicyService' in services, services\n\
act = DescriptorPool(database).FindServiceByName('nudge.v1.PolicyService').FindMethodByName('Act')\n\
print(act.input_type.full_name)\n";
    let out = Command::new("python3")
        .args(["-c", script, url.trim_start_matches("http://")])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        "nudge.v1.ActRequest"
    );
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

#[test]
fn an_expired_actors_stale_push_is_refused_whole_and_counted() {
    use nudge_proto::v1::StatusRequest;
    use nudge_proto::v1::learner_service_client::LearnerServiceClient;
    let dir = temp_dir("exposure-expiry");
    let job = nominal_job(&dir, "expiry", 2, 256, 0);
    let learner = start_learner_service(
        &job,
        &["--actor-lease", "1", "--metrics-listen", "127.0.0.1:0"],
    );
    let metrics = learner.metrics.clone().unwrap();
    let fragment = |len: usize, version: u64| {
        let mut f = common::rollout_fragment("expiry", len, version);
        f.actor_id = "hand".into();
        f.session = "session-1".into();
        f
    };
    common::runtime().block_on(async {
        let mut client = LearnerServiceClient::connect(learner.url.clone())
            .await
            .unwrap();
        let status = |mut c: LearnerServiceClient<tonic::transport::Channel>| async move {
            c.status(StatusRequest {}).await.unwrap().into_inner()
        };
        // A full batch from a live actor: taken, one update.
        let summary = client
            .push_rollouts(tokio_stream::iter(vec![fragment(128, 0), fragment(128, 0)]))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(summary.accepted_fragments, 2);
        assert_eq!(summary.learner_version, 1);
        // Quiet for longer than the lease (1 s) and a sweep.
        tokio::time::sleep(Duration::from_millis(2500)).await;
        let s = status(client.clone()).await;
        assert_eq!(
            (s.expired_actors, s.actors[0].state()),
            (1, nudge_proto::v1::LeaseState::Expired)
        );
        // Back with a round of the old version: refused as a whole.
        let refused = client
            .push_rollouts(tokio_stream::iter(vec![fragment(64, 1), fragment(64, 0)]))
            .await
            .unwrap_err();
        assert_eq!(refused.code(), tonic::Code::FailedPrecondition);
        let s = status(client.clone()).await;
        assert_eq!((s.version, s.env_steps, s.stale_fragments), (1, 256, 1));
        assert_eq!(
            s.actors[0].state(),
            nudge_proto::v1::LeaseState::Live,
            "the push renewed the lease"
        );
        assert_eq!(s.actors[0].refused_fragments, 2);
        assert_eq!(s.actors[0].accepted_fragments, 2);
        // Live again: a stale fragment is only counted, a fresh one taken.
        let summary = client
            .push_rollouts(tokio_stream::iter(vec![fragment(64, 0), fragment(64, 1)]))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(
            (summary.accepted_fragments, summary.stale_fragments),
            (1, 1)
        );
    });
    let (_, page) = http_get(&format!("{metrics}/metrics")).unwrap();
    let samples = parse_metrics(&page);
    assert_eq!(
        sample(
            &samples,
            "nudge_fragments_refused_total",
            &["code=\"failed_precondition\""]
        ),
        2.0
    );
    python_parses(&page);
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}
