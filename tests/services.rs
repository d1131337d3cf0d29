//! The roles as real OS processes on ephemeral loopback ports: bad input is
//! refused with the right gRPC status and changes nothing, a killed actor
//! costs nothing, and a learner killed with SIGKILL resumes from its store
//! while its actors reconnect by themselves.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nudge_policy::{ActorCritic, Architecture, Checkpoint, CheckpointMeta};
use nudge_proto::v1::learner_service_client::LearnerServiceClient;
use nudge_proto::v1::policy_service_client::PolicyServiceClient;
use nudge_proto::v1::{ActRequest, DescribeRequest, GetJobRequest, RolloutFragment, StatusRequest};
use tonic::Code;

mod common;
use common::{
    LearnerClient, Proc, learner_client, nominal_job, rollout_fragment, runtime, spawn_actor,
    start_server, temp_dir,
};

fn start_actor(learner: &str, seed: u64) -> Proc {
    spawn_actor(&[
        "--learner",
        learner,
        "--envs",
        "4",
        "--seed",
        &seed.to_string(),
    ])
}

/// A small nominal job: updates every 256 transitions.
fn write_job(dir: &Path) -> PathBuf {
    nominal_job(dir, "test-job", 4, 256, 0)
}

fn fragment(len: usize, version: u64) -> RolloutFragment {
    rollout_fragment("test-job", len, version)
}

async fn push(client: &mut LearnerClient, f: RolloutFragment) -> Result<(), tonic::Status> {
    client
        .push_rollouts(tokio_stream::iter(vec![f]))
        .await
        .map(|_| ())
}

#[test]
fn learner_refuses_bad_fragments_and_stays_unaffected() {
    let dir = temp_dir("refusals");
    let job = write_job(&dir);
    let (_learner, url) = start_server(&[
        "learner",
        "--config",
        job.to_str().unwrap(),
        "--listen",
        "127.0.0.1:0",
        "--quiet",
    ]);
    runtime().block_on(async {
        let mut c = learner_client(&url).await;
        let job = c
            .get_job(GetJobRequest {
                actor_id: "t".into(),
                session: String::new(),
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(job.job_id, "test-job");

        let mut short = fragment(16, 0);
        short.observations.pop();
        let mut nan = fragment(16, 0);
        nan.rewards[3] = f32::NAN;
        let mut wide = fragment(16, 0);
        wide.obs_dim = 30;
        let mut other_job = fragment(16, 0);
        other_job.job_id = "someone-else".into();
        let future = fragment(16, 7);
        let mut no_such_slot = fragment(16, 0);
        no_such_slot.slot = nudge_proto::v1::PolicySlot::Adversary as i32;
        for (bad, code, words) in [
            (no_such_slot, Code::InvalidArgument, "trains no adversary"),
            (short, Code::InvalidArgument, "observation values"),
            (nan, Code::InvalidArgument, "reward value 3"),
            (wide, Code::InvalidArgument, "obs_dim 30"),
            (other_job, Code::NotFound, "someone-else"),
            (future, Code::FailedPrecondition, "newer"),
        ] {
            let status = push(&mut c, bad).await.unwrap_err();
            assert_eq!(status.code(), code, "{}", status.message());
            assert!(
                status.message().contains(words),
                "{:?} should mention {words:?}",
                status.message()
            );
        }
        // Too big for the bounded message size (16 MiB).
        let huge = fragment(200_000, 0);
        let status = push(&mut c, huge).await.unwrap_err();
        assert_eq!(status.code(), Code::ResourceExhausted, "{status:?}");

        let s = c.status(StatusRequest {}).await.unwrap().into_inner();
        assert_eq!((s.env_steps, s.version), (0, 0), "refusals changed nothing");
        // Good fragments still make an update: 4 × 64 = 256 transitions.
        for _ in 0..4 {
            push(&mut c, fragment(64, 0)).await.unwrap();
        }
        let s = c.status(StatusRequest {}).await.unwrap().into_inner();
        assert_eq!((s.env_steps, s.version), (256, 1));

        // A client that gives up on its push and drops the call: depending
        // on how the drop reaches the learner (a reset, or the end of the
        // stream) it takes the push whole or not at all, never in part.
        let hanging = tokio_stream::StreamExt::chain(
            tokio_stream::iter(vec![fragment(64, 1), fragment(64, 1), fragment(64, 1)]),
            tokio_stream::pending(),
        );
        let mut c2 = learner_client(&url).await;
        let abandoned =
            tokio::time::timeout(Duration::from_millis(500), c2.push_rollouts(hanging)).await;
        assert!(abandoned.is_err(), "the hanging stream never completes");
        drop(c2);
        push(&mut c, fragment(64, 1)).await.unwrap();
        let s = c.status(StatusRequest {}).await.unwrap().into_inner();
        assert!(
            matches!((s.env_steps, s.version), (256, 1) | (512, 2)),
            "all of the abandoned push or none of it: {} env steps, version {}",
            s.env_steps,
            s.version
        );
    });
}

#[test]
fn policy_server_refuses_bad_observations_and_keeps_serving() {
    let dir = temp_dir("policy");
    let path = dir.join("victim.safetensors");
    Checkpoint {
        meta: CheckpointMeta {
            role: nudge_core::Role::Nominal,
            version: 12,
            robot: Some(nudge_core::Robot::Point),
            ..Default::default()
        },
        model: ActorCritic::new(&Architecture::nominal(28, 2), 3),
        optimizer: None,
    }
    .save(&path)
    .unwrap();
    let (_server, url) = start_server(&[
        "policy-server",
        "--checkpoint",
        path.to_str().unwrap(),
        "--listen",
        "127.0.0.1:0",
    ]);
    runtime().block_on(async {
        let mut c = None;
        for _ in 0..100 {
            if let Ok(client) = PolicyServiceClient::connect(url.clone()).await {
                c = Some(client);
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let mut c = c.expect("connects");
        let d = c.describe(DescribeRequest {}).await.unwrap().into_inner();
        assert_eq!((d.obs_dim, d.act_dim, d.version), (28, 2, 12));
        let good = ActRequest {
            batch: 64,
            observations: vec![0.5; 64 * 28],
            deterministic: true,
            seed: 1,
        };
        let bad_size = ActRequest {
            batch: 64,
            observations: vec![0.5; 64 * 27],
            deterministic: true,
            seed: 1,
        };
        let mut nan = good.clone();
        nan.observations[100] = f32::NAN;
        let zero = ActRequest {
            batch: 0,
            observations: vec![],
            deterministic: true,
            seed: 1,
        };
        for bad in [bad_size, nan, zero] {
            let status = c.act(bad).await.unwrap_err();
            assert_eq!(status.code(), Code::InvalidArgument, "{}", status.message());
        }
        let r = c.act(good.clone()).await.unwrap().into_inner();
        assert_eq!((r.actions.len(), r.policy_version), (128, 12));
        // Health service answers too.
        let channel = tonic::transport::Endpoint::from_shared(url.clone())
            .unwrap()
            .connect()
            .await
            .unwrap();
        let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
        let h = health
            .check(tonic_health::pb::HealthCheckRequest {
                service: "nudge.v1.PolicyService".into(),
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(
            h.status,
            tonic_health::pb::health_check_response::ServingStatus::Serving as i32
        );

        // A newer file is picked up while calls keep flowing; none fails.
        Checkpoint {
            meta: CheckpointMeta {
                role: nudge_core::Role::Nominal,
                version: 13,
                robot: Some(nudge_core::Robot::Point),
                ..Default::default()
            },
            model: ActorCritic::new(&Architecture::nominal(28, 2), 4),
            optimizer: None,
        }
        .save(&path)
        .unwrap();
        let start = Instant::now();
        let mut seen_new = false;
        while start.elapsed() < Duration::from_secs(10) {
            let r = c
                .act(good.clone())
                .await
                .expect("no call fails during the swap")
                .into_inner();
            assert_eq!(r.actions.len(), 128);
            if r.policy_version == 13 {
                seen_new = true;
                break;
            }
        }
        assert!(seen_new, "the newer checkpoint was served within 10 s");
    });
}

/// Polls the learner's status until `pred` holds or `timeout` passes.
async fn wait_for(
    url: &str,
    timeout: Duration,
    pred: impl Fn(&nudge_proto::v1::StatusResponse) -> bool,
) -> nudge_proto::v1::StatusResponse {
    let start = Instant::now();
    loop {
        if let Ok(mut c) = LearnerServiceClient::connect(url.to_string()).await
            && let Ok(s) = c.status(StatusRequest {}).await
        {
            let s = s.into_inner();
            if pred(&s) {
                return s;
            }
            if start.elapsed() > timeout {
                panic!("timed out; last status {s:?}");
            }
        } else if start.elapsed() > timeout {
            panic!("timed out waiting for {url}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[test]
fn killed_actor_and_killed_learner_lose_nothing() {
    let dir = temp_dir("faults");
    let job = write_job(&dir);
    // A fixed port, so the restarted learner is where the actors look.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let listen = format!("127.0.0.1:{port}");
    let url = format!("http://{listen}");
    let (learner, _) = start_server(&[
        "learner",
        "--config",
        job.to_str().unwrap(),
        "--listen",
        &listen,
        "--quiet",
    ]);
    let rt = runtime();

    // An actor killed mid-run: the learner goes on with another.
    let first = start_actor(&url, 1);
    rt.block_on(wait_for(&url, Duration::from_secs(60), |s| s.version >= 2));
    drop(first); // SIGKILL, possibly mid-stream
    let survivor = start_actor(&url, 2);
    let before = rt
        .block_on(wait_for(&url, Duration::from_secs(60), |s| s.version >= 2))
        .version;
    let after = rt.block_on(wait_for(&url, Duration::from_secs(60), move |s| {
        s.version >= before + 3
    }));
    assert!(after.version >= before + 3);

    // SIGKILL the learner; every published version is on disk.
    let published = after.version;
    drop(learner);
    let on_disk = Checkpoint::load(&dir.join("store/checkpoint.safetensors")).unwrap();
    assert!(
        on_disk.meta.version >= published,
        "disk v{} < published v{published}",
        on_disk.meta.version
    );
    let (_learner, _) = start_server(&[
        "learner",
        "--config",
        job.to_str().unwrap(),
        "--listen",
        &listen,
        "--resume",
        "--quiet",
    ]);
    let resumed = rt.block_on(wait_for(&url, Duration::from_secs(30), |_| true));
    assert!(
        resumed.version >= on_disk.meta.version,
        "resumed at v{}, disk had v{}",
        resumed.version,
        on_disk.meta.version
    );
    // The surviving actor reconnects by itself and training continues.
    let start_version = resumed.version;
    rt.block_on(wait_for(&url, Duration::from_secs(60), move |s| {
        s.version >= start_version + 3
    }));
    drop(survivor);
}

#[test]
fn tandem_defence_trains_both_policies_across_processes() {
    let dir = temp_dir("tandem");
    let job = dir.join("job.toml");
    std::fs::write(
        &job,
        format!(
            "job_id = \"tandem-job\"\nkind = \"robust\"\nvariant = \"tandem\"\nrobot = \"point\"\nsteps = 100000000\nenvs = 4\nstore = {:?}\nsnapshot_every = 0\n[ppo]\nupdate_interval = 256\nminibatch_size = 128\nepochs = 2\n",
            dir.join("store").display().to_string()
        ),
    )
    .unwrap();
    let (_learner, learner_url) = start_server(&[
        "learner",
        "--config",
        job.to_str().unwrap(),
        "--listen",
        "127.0.0.1:0",
        "--quiet",
    ]);
    // The policy server serves π_adv as the learner publishes it.
    let (_policy, policy_url) = start_server(&[
        "policy-server",
        "--follow-learner",
        &learner_url,
        "--slot",
        "adversary",
        "--listen",
        "127.0.0.1:0",
    ]);
    let _actor = spawn_actor(&[
        "--learner",
        &learner_url,
        "--policy-server",
        &policy_url,
        "--envs",
        "4",
    ]);
    runtime().block_on(async {
        wait_for(&learner_url, Duration::from_secs(60), |s| s.version >= 4).await;
        // π_adv learned too, and the policy server moved on from version 0.
        let start = Instant::now();
        loop {
            let mut c = PolicyServiceClient::connect(policy_url.clone())
                .await
                .unwrap();
            let d = c.describe(DescribeRequest {}).await.unwrap().into_inner();
            assert_eq!(d.obs_dim, 18, "the policy server serves π_adv");
            if d.version >= 2 {
                break;
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "π_adv never advanced: version {}",
                d.version
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
    let adversary = Checkpoint::load(&dir.join("store/adversary/checkpoint.safetensors")).unwrap();
    assert_eq!(adversary.meta.role, nudge_core::Role::Adversary);
    assert!(adversary.meta.version >= 2);
}
