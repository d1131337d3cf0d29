//! `EvaluationService.Evaluate` with detection, against a real `nudge
//! evaluator`: a detector fitted by `nudge detect fit` (sent as bytes, or
//! named as a store run's `detector.safetensors`) watches clean and
//! attacked episodes and the report carries what it made of them, per
//! d_G; a detector that is not one, or of another robot, is refused with
//! INVALID_ARGUMENT; `nudge eval remote --detector` prints it.

use nudge_proto::v1::evaluation_service_client::EvaluationServiceClient;
use nudge_proto::v1::{
    AttackerSpec, Baseline, DetectionRequest, EvaluateRequest, PolicySource, StoreVersion,
    attacker_spec, evaluate_update, policy_source,
};
use tonic::Code;

mod common;
use common::{nudge, runtime, start_server, temp_dir};

const RUNS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/results/reproduce/runs");

fn bytes(path: &std::path::Path) -> Option<PolicySource> {
    Some(PolicySource {
        source: Some(policy_source::Source::Checkpoint(
            std::fs::read(path).unwrap(),
        )),
    })
}

#[test]
fn evaluate_with_detection_reports_it_per_separation() {
    let dir = temp_dir("evaluator-detection");
    let victim = std::path::PathBuf::from(format!("{RUNS}/nominal-car-s0/checkpoint.safetensors"));
    // The detector lives in a store run of the evaluator's runs folder.
    let run = dir.join("runs").join("car-victim");
    std::fs::create_dir_all(&run).unwrap();
    let detector = run.join("detector.safetensors");
    let o = nudge(&[
        "detect",
        "fit",
        "--victim",
        victim.to_str().unwrap(),
        "--fit-episodes",
        "20",
        "--calibration-episodes",
        "40",
        "--target-rate",
        "1e-3",
        "--out",
        detector.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (_server, url) = start_server(&[
        "evaluator",
        "--listen",
        "127.0.0.1:0",
        "--runs",
        dir.join("runs").to_str().unwrap(),
    ]);
    let request = |detector: Option<PolicySource>| EvaluateRequest {
        victim: bytes(&victim),
        attacker: Some(AttackerSpec {
            attacker: Some(attacker_spec::Attacker::Baseline(Baseline::Oracle as i32)),
        }),
        episodes: 10,
        steps_per_episode: 600,
        min_goal_separations: vec![0.5, 1.0],
        seed: 9,
        detection: Some(DetectionRequest {
            detector,
            onset_first: 50,
            onset_last: 200,
        }),
        ..Default::default()
    };
    runtime().block_on(async {
        let mut client = EvaluationServiceClient::connect(url.clone()).await.unwrap();
        for source in [
            bytes(&detector),
            Some(PolicySource {
                source: Some(policy_source::Source::Store(StoreVersion {
                    run: "car-victim".into(),
                    version: 0,
                })),
            }),
        ] {
            let mut stream = client.evaluate(request(source)).await.unwrap().into_inner();
            let mut progress = 0;
            let report = loop {
                match stream.message().await.unwrap().unwrap().update.unwrap() {
                    evaluate_update::Update::Progress(p) => {
                        assert_eq!(p.episodes_total, 40, "clean and attacked, two d_G");
                        progress += 1;
                    }
                    evaluate_update::Update::Report(r) => break r,
                }
            };
            assert!(progress > 0);
            let detection = report.detection.expect("the report carries detection");
            assert_eq!(detection.kind, "action-consistency");
            assert_eq!((detection.onset_first, detection.onset_last), (50, 200));
            assert_eq!(detection.results.len(), 2);
            assert_eq!(report.results.len(), 2);
            for (r, s) in detection.results.iter().zip(&report.results) {
                assert_eq!(r.min_goal_separation, s.min_goal_separation);
                assert_eq!(r.episodes, 10);
                assert!(r.auroc > 0.9, "the oracle is loud: {r:?}");
                assert!(r.true_positive_rate >= 0.9, "{r:?}");
                let goals = s.adversarial_goals.as_ref().unwrap().mean;
                assert!(
                    (r.adversarial_goals - goals).abs() < 1e-9,
                    "one set of attacked episodes"
                );
            }
        }
        // The same d_G twice is two blocks of episodes, not one.
        let mut twice = request(bytes(&detector));
        twice.min_goal_separations = vec![0.5, 0.5];
        twice.episodes = 3;
        let mut stream = client.evaluate(twice).await.unwrap().into_inner();
        let report = loop {
            if let evaluate_update::Update::Report(r) =
                stream.message().await.unwrap().unwrap().update.unwrap()
            {
                break r;
            }
        };
        assert_eq!(report.detection.unwrap().results.len(), 2);
        // Refusals: not a detector; another robot's detector.
        let Err(not_a_detector) = client.evaluate(request(bytes(&victim))).await else {
            panic!("a checkpoint is not a detector");
        };
        assert_eq!(not_a_detector.code(), Code::InvalidArgument);
        assert!(
            not_a_detector.message().contains("not a nudge detector"),
            "{}",
            not_a_detector.message()
        );
        let mut other = request(bytes(&detector));
        other.victim = bytes(std::path::Path::new(&format!(
            "{RUNS}/nominal-point-s0/checkpoint.safetensors"
        )));
        let Err(e) = client.evaluate(other).await else {
            panic!("another robot's detector");
        };
        assert_eq!(e.code(), Code::InvalidArgument);
        assert!(e.message().contains("watches the car"), "{}", e.message());
        let mut missing = request(None);
        missing.detection.as_mut().unwrap().detector = None;
        let Err(e) = client.evaluate(missing).await else {
            panic!("no detector");
        };
        assert_eq!(e.code(), Code::InvalidArgument);
    });
    // The same asked from the command line.
    let o = nudge(&[
        "eval",
        "remote",
        "--server",
        &url,
        "--nominal",
        victim.to_str().unwrap(),
        "--baseline",
        "oracle",
        "--episodes",
        "5",
        "--steps",
        "400",
        "--min-goal-separation",
        "0.5",
        "--detector",
        "run:car-victim",
        "--quiet",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        out["detection"]["results"].as_array().unwrap().len(),
        1,
        "{out}"
    );
    // And from Python's grpcio, through the repository's client.
    let root = env!("CARGO_MANIFEST_DIR");
    let ready = std::process::Command::new("python3")
        .args(["-c", "import grpc, grpc_tools"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if ready {
        let o = std::process::Command::new("python3")
            .arg(format!("{root}/python/evaluate_client.py"))
            .args([
                "--server",
                &url,
                "--proto-dir",
                &format!("{root}/proto/proto"),
                "--nominal",
                victim.to_str().unwrap(),
                "--baseline",
                "oracle",
                "--episodes",
                "4",
                "--steps",
                "400",
                "--detector",
                "run:car-victim",
                "--onset",
                "50,150",
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let out: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(
            out["detection"]["onset"],
            serde_json::json!([50, 150]),
            "{out}"
        );
        assert!(
            out["detection"]["results"][0]["auroc"].as_f64().is_some(),
            "{out}"
        );
    } else {
        eprintln!("skipped the Python client: python3 -m pip install grpcio grpcio-tools");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
