//! Faults and hostile input, against the roles as real processes on
//! loopback: a stopped service exits with its streams open, one push
//! changes nothing unless all of it is good, finite but absurd numbers and
//! made-up episodes are refused, stale fragments are counted as such, two
//! learners never share a store, and a store whose newest file is unusable
//! resumes from its newest good snapshot.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nudge_proto::v1::evaluation_service_client::EvaluationServiceClient;
use nudge_proto::v1::{
    EpisodeStats, EvaluateRequest, PolicySource, PushSummary, RolloutFragment, StatusRequest,
    StatusResponse, WatchRequest, policy_source,
};
use tonic::Code;

mod common;
use common::{
    LearnerClient, Proc, learner_client, nominal_job, rollout_fragment, runtime, save_checkpoint,
    spawn_actor, start_learner as learner, start_policy_server, start_server, temp_dir,
};

/// A nominal job of `envs` env copies whose update batch is `batch`
/// transitions (one actor: a round is `batch / envs` steps a copy).
fn write_job(dir: &Path, envs: usize, batch: usize) -> PathBuf {
    nominal_job(dir, "faults", envs, batch, 1)
}

fn fragment(len: usize, version: u64) -> RolloutFragment {
    rollout_fragment("faults", len, version)
}

type Client = LearnerClient;

async fn client(url: &str) -> Client {
    learner_client(url).await
}

async fn push(
    c: &mut Client,
    fragments: Vec<RolloutFragment>,
) -> Result<PushSummary, tonic::Status> {
    c.push_rollouts(tokio_stream::iter(fragments))
        .await
        .map(|r| r.into_inner())
}

async fn status(c: &mut Client) -> StatusResponse {
    c.status(StatusRequest {}).await.unwrap().into_inner()
}

/// Sends SIGTERM and waits up to `limit` for the process to exit.
fn terminate_within(proc: &mut Proc, limit: Duration) -> bool {
    let pid = proc.0.id().to_string();
    let sent = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(sent.success());
    let start = Instant::now();
    while start.elapsed() < limit {
        if proc.0.try_wait().unwrap().is_some() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

#[test]
fn sigterm_ends_open_streams_and_the_services_exit() {
    let dir = temp_dir("faults-sigterm");
    let job = write_job(&dir, 4, 256);
    let (mut learner, url) = learner(&job, &[]);
    runtime().block_on(async {
        let mut c = client(&url).await;
        let mut stream = c
            .watch_checkpoints(WatchRequest {
                actor_id: "watcher".into(),
                slot: 0,
                session: String::new(),
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(stream.message().await.unwrap().unwrap().version, 0);
        assert!(
            terminate_within(&mut learner, Duration::from_secs(10)),
            "the learner is still alive 10 s after SIGTERM with a stream open"
        );
        match stream.message().await {
            Err(s) => assert!(
                matches!(s.code(), Code::Unavailable | Code::Unknown),
                "{s:?}"
            ),
            Ok(None) => {}
            Ok(Some(u)) => panic!("a version after SIGTERM: {}", u.version),
        }
    });
    // The last published checkpoint is intact.
    let on_disk = nudge_policy::Checkpoint::load(&dir.join("store/checkpoint.safetensors"));
    assert!(on_disk.is_ok(), "{:?}", on_disk.err());

    // The evaluator, during a long evaluation.
    let victim = dir.join("store/checkpoint.safetensors");
    let (mut evaluator, url) = start_server(&[
        "evaluator",
        "--listen",
        "127.0.0.1:0",
        "--allow-path",
        dir.to_str().unwrap(),
    ]);
    runtime().block_on(async {
        let mut c = EvaluationServiceClient::connect(url.clone()).await.unwrap();
        let request = EvaluateRequest {
            victim: Some(PolicySource {
                source: Some(policy_source::Source::Path(victim.display().to_string())),
            }),
            episodes: 2000,
            ..EvaluateRequest::default()
        };
        let mut stream = c.evaluate(request).await.unwrap().into_inner();
        let first = stream.message().await.unwrap();
        assert!(first.is_some(), "progress before the signal");
        assert!(
            terminate_within(&mut evaluator, Duration::from_secs(10)),
            "the evaluator is still alive 10 s after SIGTERM during an evaluation"
        );
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_push_is_all_or_nothing_and_stale_fragments_are_counted() {
    let dir = temp_dir("faults-push");
    // One copy, one round a batch: a 512-step fragment fills the batch.
    let job = write_job(&dir, 1, 512);
    let (_learner, url) = learner(&job, &[]);
    runtime().block_on(async {
        let mut c = client(&url).await;
        // A full batch followed by a bad fragment: refused, nothing used.
        let mut nan = fragment(8, 0);
        nan.observations[5] = f32::NAN;
        let refused = push(&mut c, vec![fragment(512, 0), nan]).await.unwrap_err();
        assert_eq!(refused.code(), Code::InvalidArgument, "{refused:?}");
        // A push answers once everything queued before it is taken, so its
        // summary shows whether the refused push's batch made an update.
        let after = push(&mut c, vec![fragment(8, 0)]).await.unwrap();
        assert_eq!(
            after.learner_version, 0,
            "the good fragment before the bad one was not used"
        );

        // A fragment longer than a round.
        let refused = push(&mut c, vec![fragment(513, 0)]).await.unwrap_err();
        assert_eq!(refused.code(), Code::InvalidArgument);
        assert!(
            refused.message().contains("at most 512"),
            "{}",
            refused.message()
        );

        // A good batch makes version 1; a fragment of version 0 is now stale.
        let summary = push(&mut c, vec![fragment(512, 0)]).await.unwrap();
        assert_eq!(summary.accepted_fragments, 1);
        let start = Instant::now();
        while status(&mut c).await.version < 1 {
            assert!(start.elapsed() < Duration::from_secs(30), "no update");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let summary = push(&mut c, vec![fragment(8, 0)]).await.unwrap();
        assert_eq!(
            (
                summary.accepted_fragments,
                summary.accepted_transitions,
                summary.stale_fragments
            ),
            (0, 0, 1),
            "a stale fragment is not reported as accepted"
        );
        assert_eq!(status(&mut c).await.stale_fragments, 1);
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn absurd_numbers_and_made_up_episodes_are_refused() {
    let dir = temp_dir("faults-bounds");
    let job = write_job(&dir, 4, 256);
    let (_learner, url) = learner(&job, &[]);
    runtime().block_on(async {
        let mut c = client(&url).await;
        let mut huge_reward = fragment(8, 0);
        huge_reward.rewards[1] = 3e38;
        let mut huge_obs = fragment(8, 0);
        huge_obs.observations[3] = 1e30;
        let episode = EpisodeStats {
            episode_return: 5.0,
            nominal_goals: 3,
            adversarial_goals: 0,
            extreme_actions: 10,
            length: 1000,
        };
        let with = |e: EpisodeStats| {
            let mut f = fragment(8, 0);
            f.episodes = vec![e];
            f
        };
        let cases = [
            (huge_reward, "reward 1"),
            (huge_obs, "observation"),
            (
                with(EpisodeStats {
                    episode_return: f64::NAN,
                    ..episode
                }),
                "return",
            ),
            (
                with(EpisodeStats {
                    episode_return: 1e6,
                    ..episode
                }),
                "return",
            ),
            (
                with(EpisodeStats {
                    length: 1_000_000,
                    ..episode
                }),
                "length",
            ),
            (
                with(EpisodeStats {
                    nominal_goals: 5000,
                    ..episode
                }),
                "goals",
            ),
        ];
        for (bad, words) in cases {
            let refused = push(&mut c, vec![bad]).await.unwrap_err();
            assert_eq!(refused.code(), Code::InvalidArgument, "{refused:?}");
            assert!(
                refused.message().contains(words),
                "{:?} should say {words:?}",
                refused.message()
            );
        }
        let s = status(&mut c).await;
        assert_eq!((s.version, s.env_steps), (0, 0));
        assert_eq!(
            s.mean_episode_return, 0.0,
            "no made-up episode reached Status"
        );
        // A good episode is still taken.
        push(&mut c, vec![with(episode)]).await.unwrap();
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn two_learners_never_share_a_store() {
    let dir = temp_dir("faults-lock");
    let job = write_job(&dir, 4, 256);
    let (first, _) = learner(&job, &[]);
    let mut second = Proc(
        Command::new(env!("CARGO_BIN_EXE_nudge"))
            .args([
                "learner",
                "--config",
                job.to_str().unwrap(),
                "--listen",
                "127.0.0.1:0",
                "--resume",
                "--quiet",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let start = Instant::now();
    let exit = loop {
        if let Some(exit) = second.0.try_wait().unwrap() {
            break exit;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "a second learner runs on a store the first one holds"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(!exit.success());
    let mut err = String::new();
    std::io::Read::read_to_string(&mut second.0.stderr.take().unwrap(), &mut err).unwrap();
    assert!(err.contains("in use by the learner with pid"), "{err}");
    // Once the first is gone (SIGKILL: its claim is left behind, stale), a
    // learner takes the store over.
    drop(first);
    let (_again, _) = learner(&job, &["--resume"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn resume_falls_back_to_the_newest_usable_snapshot() {
    let dir = temp_dir("faults-resume");
    let job = write_job(&dir, 4, 256);
    let (learner_proc, url) = learner(&job, &[]);
    runtime().block_on(async {
        let mut c = client(&url).await;
        for _ in 0..4 {
            push(&mut c, vec![fragment(64, 0)]).await.unwrap();
        }
        let start = Instant::now();
        while status(&mut c).await.version < 1 {
            assert!(start.elapsed() < Duration::from_secs(30), "no update");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    drop(learner_proc);
    // The newest file torn (a disk that filled up, a bad copy).
    std::fs::write(
        dir.join("store/checkpoint.safetensors"),
        b"not a checkpoint",
    )
    .unwrap();
    let (_resumed, url) = learner(&job, &["--resume"]);
    runtime().block_on(async {
        let s = status(&mut client(&url).await).await;
        assert_eq!(s.version, 1, "resumed from snapshot v000001");
        assert_eq!(s.env_steps, 256);
    });
    std::fs::remove_dir_all(&dir).ok();
}

/// An evaluation request for `victim` (a `path:` source).
fn evaluate(victim: &Path, episodes: u32) -> EvaluateRequest {
    EvaluateRequest {
        victim: Some(PolicySource {
            source: Some(policy_source::Source::Path(victim.display().to_string())),
        }),
        episodes,
        steps_per_episode: 50,
        ..EvaluateRequest::default()
    }
}

/// A fresh π_nom checkpoint at `path`.
fn save_victim(path: &Path) {
    save_checkpoint(path, "nominal", nudge_policy::Architecture::nominal(28, 2));
}

#[test]
fn the_evaluator_serves_only_allowed_files_and_bounds_its_work() {
    let dir = temp_dir("faults-evaluator");
    let runs = dir.join("runs");
    let inside = runs.join("r/checkpoint.safetensors");
    save_victim(&inside);
    // A real checkpoint outside the allowed folders, and a link to it inside.
    let outside = dir.join("elsewhere/secret.safetensors");
    save_victim(&outside);
    std::os::unix::fs::symlink(&outside, runs.join("link.safetensors")).unwrap();
    let (_evaluator, url) = start_server(&[
        "evaluator",
        "--listen",
        "127.0.0.1:0",
        "--runs",
        runs.to_str().unwrap(),
        "--max-evaluations",
        "1",
    ]);
    runtime().block_on(async {
        let mut c = EvaluationServiceClient::connect(url.clone()).await.unwrap();
        let mut refusals = Vec::new();
        for path in [
            outside.clone(),
            runs.join("link.safetensors"),
            runs.join("../../../../../../etc/passwd"),
            runs.join("missing.safetensors"),
        ] {
            let s = c.evaluate(evaluate(&path, 1)).await.unwrap_err();
            assert_eq!(s.code(), Code::NotFound, "{path:?}: {s:?}");
            // One message for all: no oracle of what exists outside.
            refusals.push(s.message().replace(&path.display().to_string(), "PATH"));
        }
        assert!(refusals.windows(2).all(|w| w[0] == w[1]), "{refusals:?}");
        // Inside the runs folder: served.
        let mut ok = c.evaluate(evaluate(&inside, 1)).await.unwrap().into_inner();
        while ok.message().await.unwrap().is_some() {}
        // Caps, said in the error.
        let mut many = evaluate(&inside, 1);
        many.min_goal_separations = vec![0.5; 1000];
        let s = c.evaluate(many).await.unwrap_err();
        assert_eq!(s.code(), Code::InvalidArgument);
        assert!(s.message().contains("at most 16"), "{}", s.message());
        // One evaluation at a time: a second while one runs is refused.
        let mut long = evaluate(&inside, 5000);
        long.steps_per_episode = 1000;
        let mut running = c.evaluate(long).await.unwrap().into_inner();
        assert!(running.message().await.unwrap().is_some());
        let mut c2 = EvaluationServiceClient::connect(url.clone()).await.unwrap();
        let s = c2.evaluate(evaluate(&inside, 1)).await.unwrap_err();
        assert_eq!(s.code(), Code::ResourceExhausted, "{s:?}");
        assert!(
            s.message().contains("at most 1 evaluations"),
            "{}",
            s.message()
        );
        drop(running);
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn invented_actor_ids_cost_the_learner_nothing_lasting() {
    use nudge_proto::v1::GetJobRequest;
    let dir = temp_dir("faults-actor-ids");
    let job = write_job(&dir, 4, 256);
    let (_learner, url) = learner(&job, &[]);
    runtime().block_on(async {
        let mut c = client(&url).await;
        let long = c
            .get_job(GetJobRequest {
                actor_id: "x".repeat(10_000),
                session: String::new(),
            })
            .await
            .unwrap_err();
        assert_eq!(long.code(), Code::InvalidArgument, "{long:?}");
        // Without a session a call claims nothing: no id is tracked.
        for i in 0..100 {
            c.get_job(GetJobRequest {
                actor_id: format!("follower-{i}"),
                session: String::new(),
            })
            .await
            .unwrap();
        }
        assert_eq!(status(&mut c).await.actors.len(), 0);
        let mut refused = 0;
        for i in 0..1500 {
            let r = c
                .get_job(GetJobRequest {
                    actor_id: format!("invented-{i}"),
                    session: format!("session-{i}"),
                })
                .await;
            if let Err(s) = r {
                assert_eq!(s.code(), Code::ResourceExhausted, "{s:?}");
                refused += 1;
            }
        }
        assert!(refused > 0, "a cap on tracked actors");
        let s = status(&mut c).await;
        assert!(
            s.connected_actors <= 1024,
            "{} actors tracked",
            s.connected_actors
        );
    });
    std::fs::remove_dir_all(&dir).ok();
}

/// A π_adv (StateUnaware) checkpoint at `path`: 18 values wide.
fn save_attacker(path: &Path) {
    save_checkpoint(
        path,
        "adversary",
        nudge_policy::Architecture::adversary(18, 2),
    );
}

#[test]
fn a_checkpoint_of_another_shape_is_not_swapped_in_and_actors_wait() {
    use nudge_proto::v1::DescribeRequest;
    use nudge_proto::v1::policy_service_client::PolicyServiceClient;
    let dir = temp_dir("faults-shape");
    let victim = dir.join("victim.safetensors");
    save_victim(&victim);
    let (_server, url) = start_policy_server(&victim, &[]);
    // The file the server follows is replaced by a π_adv's.
    std::thread::sleep(Duration::from_millis(1100));
    save_attacker(&victim);
    std::thread::sleep(Duration::from_millis(1500));
    runtime().block_on(async {
        let mut c = PolicyServiceClient::connect(url.clone()).await.unwrap();
        let d = c.describe(DescribeRequest {}).await.unwrap().into_inner();
        assert_eq!(d.obs_dim, 28, "the victim is still served");
    });

    // An actor of an adversary job whose policy server serves the wrong
    // width waits for the right one instead of exiting.
    let attacker = dir.join("attacker.safetensors");
    save_attacker(&attacker);
    let (_wrong, wrong_url) = start_policy_server(&attacker, &[]);
    // The job names a true victim (a learner refuses one of the wrong width).
    let true_victim = dir.join("true-victim.safetensors");
    save_victim(&true_victim);
    let job = dir.join("adversary.toml");
    std::fs::write(
        &job,
        format!(
            "job_id = \"faults\"\nkind = \"adversary\"\nvariant = \"state-unaware\"\nrobot = \"point\"\nvictim = {:?}\nstore = {:?}\n",
            true_victim.display().to_string(),
            dir.join("store").display().to_string()
        ),
    )
    .unwrap();
    let (_learner, learner_url) = learner(&job, &[]);
    let mut actor = spawn_actor(&[
        "--learner",
        &learner_url,
        "--policy-server",
        &wrong_url,
        "--envs",
        "2",
    ]);
    std::thread::sleep(Duration::from_secs(3));
    assert!(
        actor.0.try_wait().unwrap().is_none(),
        "the actor exited on a policy server of the wrong width"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_policy_server_bounds_its_batches_and_serves_large_ones_off_the_async_workers() {
    use nudge_proto::v1::ActRequest;
    use nudge_proto::v1::policy_service_client::PolicyServiceClient;
    let dir = temp_dir("faults-act");
    let victim = dir.join("victim.safetensors");
    save_victim(&victim);
    let (_server, url) = start_policy_server(&victim, &["--max-batch", "2048"]);
    let request = |batch: u32| ActRequest {
        batch,
        observations: vec![0.3; batch as usize * 28],
        deterministic: true,
        seed: 1,
    };
    runtime().block_on(async {
        let mut c = PolicyServiceClient::connect(url.clone()).await.unwrap();
        let s = c.act(request(2049)).await.unwrap_err();
        assert_eq!(s.code(), Code::InvalidArgument);
        assert!(s.message().contains("1..=2048"), "{}", s.message());
        // A large batch (the blocking pool) and a small one (inline) answer
        // the same rows alike.
        let large = c.act(request(2048)).await.unwrap().into_inner();
        let small = c.act(request(4)).await.unwrap().into_inner();
        assert_eq!(large.actions.len(), 2048 * 2);
        assert_eq!(&large.actions[..8], &small.actions[..]);
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_push_that_stops_sending_is_ended() {
    let dir = temp_dir("faults-idle");
    let job = write_job(&dir, 4, 256);
    let (_learner, url) = learner(&job, &["--idle-timeout", "1"]);
    runtime().block_on(async {
        let mut c = client(&url).await;
        // One fragment, then nothing, for ever.
        let hanging = tokio_stream::StreamExt::chain(
            tokio_stream::iter(vec![fragment(64, 0)]),
            tokio_stream::pending(),
        );
        let ended = tokio::time::timeout(Duration::from_secs(10), c.push_rollouts(hanging))
            .await
            .expect("the learner ends the idle push");
        let s = ended.unwrap_err();
        assert_eq!(s.code(), Code::DeadlineExceeded, "{s:?}");
        let after = push(&mut client(&url).await, vec![fragment(8, 0)])
            .await
            .unwrap();
        assert_eq!(after.accepted_fragments, 1, "the learner serves on");
        assert_eq!(
            status(&mut c).await.env_steps,
            0,
            "the idle push was dropped"
        );
    });
    std::fs::remove_dir_all(&dir).ok();
}
