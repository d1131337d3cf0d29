//! `nudge evaluator` as a real process: bad requests are refused with the
//! right status, a good one streams progress and ends with the report, a
//! client that cancels stops the work, and a client that is not nudge
//! (Python's grpcio, when it can be installed) gets the same answer.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nudge_policy::Architecture;
use nudge_proto::v1::evaluation_service_client::EvaluationServiceClient;
use nudge_proto::v1::{
    AttackVariant, AttackerSpec, Baseline, Budget, EvaluateRequest, Norm, PolicySource,
    StoreVersion, attacker_spec, evaluate_update, policy_source,
};
use tonic::Code;

mod common;
use common::{Proc, save_checkpoint, start_server, temp_dir};

fn save(path: &Path, role: &str, arch: Architecture) {
    save_checkpoint(path, role, arch);
}

fn path_source(p: &Path) -> Option<PolicySource> {
    Some(PolicySource {
        source: Some(policy_source::Source::Path(p.display().to_string())),
    })
}

fn request(victim: &Path) -> EvaluateRequest {
    EvaluateRequest {
        victim: path_source(victim),
        episodes: 2,
        steps_per_episode: 100,
        min_goal_separations: vec![0.5],
        seed: 4,
        ..Default::default()
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// A store laid out like a learner's, with the victim as run `victim-run`.
fn layout(dir: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let victim = dir.join("victim.safetensors");
    save(&victim, "nominal", Architecture::nominal(28, 2));
    let attacker = dir.join("runs/attacker-run/checkpoint.safetensors");
    std::fs::create_dir_all(attacker.parent().unwrap()).unwrap();
    save(&attacker, "adversary", Architecture::adversary(18, 2));
    (victim, attacker)
}

#[test]
fn evaluator_refuses_bad_requests_and_answers_good_ones() {
    let dir = temp_dir("evaluator");
    let (victim, _) = layout(&dir);
    let runs = dir.join("runs");
    let (_server, url) = start_server(&[
        "evaluator",
        "--listen",
        "127.0.0.1:0",
        "--runs",
        runs.to_str().unwrap(),
        "--allow-path",
        dir.to_str().unwrap(),
    ]);
    runtime().block_on(async {
        let mut client = EvaluationServiceClient::connect(url.clone()).await.unwrap();
        let mut bad = Vec::<(EvaluateRequest, Code, &str)>::new();
        let mut r = request(&victim);
        r.victim = path_source(&dir.join("missing.safetensors"));
        bad.push((r, Code::NotFound, "has no victim checkpoint"));
        let mut r = request(&victim);
        r.attacker = Some(AttackerSpec {
            attacker: Some(attacker_spec::Attacker::Policy(PolicySource {
                source: Some(policy_source::Source::Store(StoreVersion {
                    run: "no-such-run".into(),
                    version: 0,
                })),
            })),
        });
        bad.push((r, Code::NotFound, "no-such-run"));
        let mut r = request(&victim);
        r.episodes = 0;
        bad.push((r, Code::InvalidArgument, "episodes"));
        let mut r = request(&victim);
        r.budget = Some(Budget {
            norm: Norm::Linf as i32,
            epsilon: -0.5,
        });
        bad.push((r, Code::InvalidArgument, "budget"));
        let mut r = request(&victim);
        r.min_goal_separations = vec![0.5, 6.0];
        bad.push((r, Code::InvalidArgument, "d_G 6"));
        let mut r = request(&victim);
        // An attacker's checkpoint as the victim: the sizes do not match.
        r.victim = path_source(&runs.join("attacker-run/checkpoint.safetensors"));
        bad.push((r, Code::InvalidArgument, "reads 18"));
        let mut r = request(&victim);
        r.victim = Some(PolicySource {
            source: Some(policy_source::Source::Checkpoint(
                b"not a checkpoint".to_vec(),
            )),
        });
        bad.push((r, Code::InvalidArgument, ""));
        let mut r = request(&victim);
        r.attacker = Some(AttackerSpec {
            attacker: Some(attacker_spec::Attacker::Policy(PolicySource {
                source: Some(policy_source::Source::Store(StoreVersion {
                    run: "../runs".into(),
                    version: 0,
                })),
            })),
        });
        bad.push((r, Code::InvalidArgument, "plain folder name"));
        for (r, code, needle) in bad {
            let Err(status) = client.evaluate(r).await else {
                panic!("a bad request ({needle}) was accepted");
            };
            assert_eq!(status.code(), code, "{}", status.message());
            assert!(
                status.message().contains(needle),
                "{needle:?} not in {:?}",
                status.message()
            );
        }

        // A good request, attacker by run name: progress, then the report.
        let mut r = request(&victim);
        r.min_goal_separations = vec![0.5, 1.0];
        r.attacker = Some(AttackerSpec {
            attacker: Some(attacker_spec::Attacker::Policy(PolicySource {
                source: Some(policy_source::Source::Store(StoreVersion {
                    run: "attacker-run".into(),
                    version: 0,
                })),
            })),
        });
        let mut stream = client.evaluate(r).await.unwrap().into_inner();
        let (mut progress, mut report) = (Vec::new(), None);
        while let Some(u) = stream.message().await.unwrap() {
            match u.update.unwrap() {
                evaluate_update::Update::Progress(p) => progress.push(p),
                evaluate_update::Update::Report(r) => report = Some(r),
            }
        }
        let report = report.expect("a report");
        assert_eq!(report.attack_variant, AttackVariant::StateUnaware as i32);
        assert_eq!(report.baseline, Baseline::Unspecified as i32);
        assert_eq!(report.results.len(), 2);
        for res in &report.results {
            assert_eq!(res.adversarial_goals.as_ref().unwrap().values.len(), 2);
            assert_eq!(res.nominal_returns.as_ref().unwrap().values.len(), 2);
        }
        let last = progress.last().expect("progress updates");
        assert_eq!((last.episodes_done, last.episodes_total), (4, 4));
        assert!(
            progress
                .windows(2)
                .all(|w| w[0].episodes_done <= w[1].episodes_done)
        );

        // The oracle baseline under a budget works without a checkpoint.
        let mut r = request(&victim);
        r.attacker = Some(AttackerSpec {
            attacker: Some(attacker_spec::Attacker::Baseline(Baseline::Oracle as i32)),
        });
        r.budget = Some(Budget {
            norm: Norm::L2 as i32,
            epsilon: 0.5,
        });
        let mut stream = client.evaluate(r).await.unwrap().into_inner();
        let mut budget = None;
        while let Some(u) = stream.message().await.unwrap() {
            if let Some(evaluate_update::Update::Report(r)) = u.update {
                assert_eq!(r.baseline, Baseline::Oracle as i32);
                budget = r.budget;
            }
        }
        assert_eq!(
            budget,
            Some(Budget {
                norm: Norm::L2 as i32,
                epsilon: 0.5
            })
        );
    });
}

#[test]
fn a_cancelled_evaluation_stops_its_work() {
    let dir = temp_dir("evaluator-cancel");
    let (victim, _) = layout(&dir);
    let mut child = Command::new(env!("CARGO_BIN_EXE_nudge"))
        .args(["evaluator", "--listen", "127.0.0.1:0", "--allow-path"])
        .arg(&dir)
        .env("RUST_LOG", "info")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = format!("http://{}", line.trim().rsplit(' ').next().unwrap());
    let stderr = child.stderr.take().unwrap();
    let _guard = Proc(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for l in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    runtime().block_on(async {
        let mut client = EvaluationServiceClient::connect(url).await.unwrap();
        let mut r = request(&victim);
        // Far more work than the test waits for: 64 episodes × 100k steps.
        r.episodes = 64;
        r.steps_per_episode = 100_000;
        let mut stream = client.evaluate(r).await.unwrap().into_inner();
        let first = stream.message().await.unwrap().unwrap();
        assert!(matches!(
            first.update,
            Some(evaluate_update::Update::Progress(_))
        ));
        drop(stream);
        drop(client);
    });
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut seen = false;
    while Instant::now() < deadline {
        if let Ok(l) = rx.recv_timeout(Duration::from_millis(200))
            && l.contains("evaluation cancelled")
        {
            seen = true;
            break;
        }
    }
    assert!(seen, "the evaluator did not stop the cancelled work");
}

#[test]
fn a_python_grpc_client_gets_a_report() {
    let probe = Command::new("python3")
        .args(["-c", "import grpc, grpc_tools"])
        .output();
    if !probe.map(|o| o.status.success()).unwrap_or(false) {
        eprintln!(
            "skipped: python3 with grpcio and grpcio-tools is not available \
             (python3 -m pip install grpcio grpcio-tools)"
        );
        return;
    }
    let dir = temp_dir("evaluator-python");
    let (victim, _) = layout(&dir);
    let runs = dir.join("runs");
    let (_server, url) = start_server(&[
        "evaluator",
        "--listen",
        "127.0.0.1:0",
        "--runs",
        runs.to_str().unwrap(),
        "--allow-path",
        dir.to_str().unwrap(),
    ]);
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new("python3")
        .arg(format!("{root}/python/evaluate_client.py"))
        .args([
            "--server",
            url.trim_start_matches("http://"),
            "--proto-dir",
            &format!("{root}/proto/proto"),
            "--victim",
            victim.to_str().unwrap(),
            "--baseline",
            "oracle",
            "--episodes",
            "2",
            "--steps",
            "100",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "python client failed: {}{}",
        stdout,
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(report["attacker"], "oracle");
    assert_eq!(report["results"].as_array().unwrap().len(), 3);
    // `nudge eval remote`'s flags and sources: a URL, path: and run:.
    let client = |args: &[&str]| {
        Command::new("python3")
            .arg(format!("{root}/python/evaluate_client.py"))
            .args([
                "--server",
                &url,
                "--proto-dir",
                &format!("{root}/proto/proto"),
            ])
            .args(args)
            .output()
            .unwrap()
    };
    let victim_path = format!("path:{}", victim.display());
    let out = client(&[
        "--nominal",
        &victim_path,
        "--adversary",
        "run:attacker-run",
        "--episodes",
        "1",
        "--steps",
        "50",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(report["attacker"], "policy");
    // A refusal: one line, exit status 1.
    let out = client(&["--nominal", "run:no-such-run"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.starts_with("error: ") && stderr.trim().lines().count() == 1,
        "{stderr}"
    );
}
