//! What one misbehaving client can do to a running learner, and what it
//! cannot (issue 30), against real `nudge` processes on loopback: absurd
//! actions and log-probabilities are refused at intake; a fragment that
//! still poisons an update is dropped alone, blamed on its sender, and the
//! rest of its batch is used; a push's summary says what the learner used
//! of it; an actor id claimed while its actor was paused is waited for,
//! not given up; a full lease table makes room from expired ids; a store
//! taken over stops its learner, a lock that cannot be refreshed does not;
//! an actor cut off mid-round starts the round over. (Connections before
//! authentication: `tests/connections.rs`.)

use nudge_proto::v1::learner_service_client::LearnerServiceClient;
use tonic::transport::Channel;

mod common;
use common::{
    actor_fragment as fragment, free_port, learner_client, learner_status as status, nominal_job,
    start_learner, temp_dir,
};

#[test]
fn absurd_actions_and_log_probabilities_are_refused_at_intake() {
    let dir = temp_dir("hardening-intake");
    let job = nominal_job(&dir, "intake", 2, 256, 0);
    let (learner, url) = start_learner(&job, &[]);
    common::runtime().block_on(async {
        let mut client = learner_client(&url).await;
        let honest = fragment("intake", "honest", 128, 0);
        let mut wild = fragment("intake", "wild", 128, 0);
        wild.actions[7] = 3e38;
        let mut unlikely = fragment("intake", "unlikely", 128, 0);
        unlikely.log_probs[3] = -1000.0;
        for (bad, says) in [
            (wild, "action value 7 is"),
            (unlikely, "log-probability 3 is"),
        ] {
            let refused = client
                .push_rollouts(tokio_stream::iter(vec![honest.clone(), bad]))
                .await
                .expect_err("refused");
            assert_eq!(refused.code(), tonic::Code::InvalidArgument, "{refused}");
            assert!(refused.message().contains(says), "{}", refused.message());
        }
        let s = status(&mut client).await;
        assert_eq!((s.version, s.env_steps, s.refused_updates), (0, 0, 0));
        // Nothing of the refused pushes waits in the batch: one honest
        // batch makes exactly one update.
        let summary = client
            .push_rollouts(tokio_stream::iter(vec![honest.clone(), honest]))
            .await
            .expect("taken")
            .into_inner();
        assert_eq!(
            (summary.accepted_transitions, summary.learner_version),
            (256, 1)
        );
    });
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_poisoned_fragment_is_dropped_alone_and_counted_against_its_sender() {
    let dir = temp_dir("hardening-poison");
    let job = nominal_job(&dir, "poison", 2, 256, 0);
    // Limits wide enough to let an absurd log-probability through, so that
    // the update itself meets it.
    let mut text = std::fs::read_to_string(&job).unwrap();
    text.push_str("[limits]\nmin_log_prob = -1e30\n");
    std::fs::write(&job, text).unwrap();
    let (learner, url) = start_learner(&job, &[]);
    common::runtime().block_on(async {
        let mut client = learner_client(&url).await;
        let honest = fragment("poison", "honest", 64, 0);
        let mut liar = fragment("poison", "liar", 64, 0);
        liar.log_probs.fill(-1000.0);
        let pushed = client
            .push_rollouts(tokio_stream::iter(vec![
                honest.clone(),
                honest.clone(),
                honest,
            ]))
            .await
            .expect("taken")
            .into_inner();
        assert_eq!(pushed.accepted_fragments, 3);
        let completed = client
            .push_rollouts(tokio_stream::iter(vec![liar]))
            .await
            .expect("taken at intake")
            .into_inner();
        assert_eq!(completed.learner_version, 1, "the honest 3/4 updated");
        let s = status(&mut client).await;
        assert_eq!(
            (
                s.version,
                s.env_steps,
                s.refused_updates,
                s.poisoned_fragments
            ),
            (1, 192, 0, 1)
        );
        let lease = |id: &str| {
            s.actors
                .iter()
                .find(|a| a.actor_id == id)
                .unwrap_or_else(|| panic!("no lease for {id}: {:?}", s.actors))
                .clone()
        };
        assert_eq!(lease("liar").refused_fragments, 1);
        assert_eq!(lease("honest").refused_fragments, 0);
        assert_eq!(lease("honest").accepted_fragments, 3);
    });
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_push_summary_counts_the_fragments_that_went_stale_inside_it() {
    let dir = temp_dir("hardening-summary");
    // max_policy_lag 0 (the default): once a batch completes, the rest of
    // the push trails the new version.
    let job = nominal_job(&dir, "summary", 2, 256, 0);
    let (learner, url) = start_learner(&job, &[]);
    common::runtime().block_on(async {
        let mut client = learner_client(&url).await;
        let push: Vec<_> = (0..8)
            .map(|_| fragment("summary", "bulk", 128, 0))
            .collect();
        let summary = client
            .push_rollouts(tokio_stream::iter(push))
            .await
            .expect("taken")
            .into_inner();
        let s = status(&mut client).await;
        assert_eq!(s.version, 1);
        assert_eq!(
            (
                summary.accepted_fragments,
                summary.accepted_transitions,
                summary.stale_fragments
            ),
            (2, 256, 6),
            "{summary:?}"
        );
        assert_eq!(s.stale_fragments, 6);
        assert_eq!(s.env_steps, 256);
    });
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

/// Polls `Status` until `id` holds a lease.
async fn wait_for_lease(client: &mut LearnerServiceClient<Channel>, id: &str) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while !status(client).await.actors.iter().any(|a| a.actor_id == id) {
        assert!(std::time::Instant::now() < deadline, "{id} never came");
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
}

/// Sends `signal` (STOP, CONT) to a process.
fn signal(process: &common::Proc, signal: &str) {
    let sent = std::process::Command::new("kill")
        .args([&format!("-{signal}"), &process.0.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
}

#[test]
fn an_actor_whose_id_was_claimed_while_it_was_paused_waits_and_gets_it_back() {
    use nudge_proto::v1::GetJobRequest;
    let dir = temp_dir("hardening-twin");
    let job = nominal_job(&dir, "twin", 2, 256, 0);
    let (learner, url) = start_learner(&job, &["--actor-lease", "1"]);
    let mut actor = common::spawn_actor(&["--learner", &url, "--envs", "2", "--id", "victim"]);
    common::runtime().block_on(async {
        let mut client = learner_client(&url).await;
        wait_for_lease(&mut client, "victim").await;
        // Paused past its lease, the actor's id is claimed by another
        // session.
        signal(&actor, "STOP");
        tokio::time::sleep(std::time::Duration::from_millis(1500)).await;
        client
            .get_job(GetJobRequest {
                actor_id: "victim".into(),
                session: "intruder".into(),
            })
            .await
            .expect("an expired lease may be claimed");
        signal(&actor, "CONT");
        // Refused while the intruder's lease is live, the actor waits
        // instead of exiting, and takes its id back once the intruder
        // goes quiet.
        tokio::time::sleep(std::time::Duration::from_millis(500)).await;
        assert!(actor.0.try_wait().unwrap().is_none(), "the actor waits");
        let used = |s: &nudge_proto::v1::StatusResponse| {
            s.actors
                .iter()
                .find(|a| a.actor_id == "victim")
                .map_or(0, |a| a.accepted_fragments)
        };
        let before = used(&status(&mut client).await);
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
        while used(&status(&mut client).await) <= before {
            assert!(
                std::time::Instant::now() < deadline,
                "never got its id back"
            );
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        }
    });
    assert!(actor.0.try_wait().unwrap().is_none(), "still running");
    drop((actor, learner));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_full_lease_table_frees_expired_ids_at_once_and_sessionless_calls_renew_no_claim() {
    use nudge_proto::v1::GetJobRequest;
    let dir = temp_dir("hardening-leases");
    let job = nominal_job(&dir, "leases", 2, 256, 0);
    let (learner, url) = start_learner(&job, &["--actor-lease", "1"]);
    common::runtime().block_on(async {
        let mut client = learner_client(&url).await;
        let claim = |id: String, session: &str| GetJobRequest {
            actor_id: id,
            session: session.into(),
        };
        for i in 0..1024 {
            client
                .get_job(claim(format!("made-up-{i}"), "s"))
                .await
                .expect("room for 1024");
        }
        let full = client
            .get_job(claim("latecomer".into(), "s"))
            .await
            .expect_err("full");
        assert_eq!(full.code(), tonic::Code::ResourceExhausted, "{full}");
        // The made-up ids' leases run out after 1 s: the latecomer gets in
        // then, not after the 300 s an id takes to be forgotten.
        tokio::time::sleep(std::time::Duration::from_millis(1500)).await;
        client
            .get_job(claim("latecomer".into(), "s"))
            .await
            .expect("expired leases make room");
        // A caller without a session cannot keep a claimed id alive.
        client
            .get_job(claim("ghost".into(), "ghost-session"))
            .await
            .unwrap();
        for _ in 0..10 {
            client.get_job(claim("ghost".into(), "")).await.unwrap();
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        }
        let s = status(&mut client).await;
        let ghost = s.actors.iter().find(|a| a.actor_id == "ghost").unwrap();
        assert_eq!(
            ghost.state(),
            nudge_proto::v1::LeaseState::Expired,
            "{ghost:?}"
        );
    });
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

/// Waits up to `limit` for `process` to exit; its exit code.
fn exit_code(process: &mut common::Proc, limit: std::time::Duration) -> Option<i32> {
    let deadline = std::time::Instant::now() + limit;
    while std::time::Instant::now() < deadline {
        if let Some(status) = process.0.try_wait().unwrap() {
            return status.code();
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    None
}

#[test]
fn a_learner_whose_store_is_taken_over_writes_nothing_more_and_exits_non_zero() {
    let dir = temp_dir("hardening-takeover");
    let job = nominal_job(&dir, "takeover", 2, 256, 0);
    let (mut learner, url) = start_learner(&job, &[]);
    let store = nudge_core::StoreLayout::new(dir.join("store"));
    common::runtime().block_on(async {
        let mut client = learner_client(&url).await;
        let batch = vec![fragment("takeover", "a", 128, 0); 2];
        let first = client
            .push_rollouts(tokio_stream::iter(batch))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(first.learner_version, 1);
        // Another learner takes the store over (its claim replaces ours).
        std::fs::write(store.lock_file(), "1 another-host other-learner\n").unwrap();
        let next = vec![fragment("takeover", "a", 128, 1); 2];
        let refused = client
            .push_rollouts(tokio_stream::iter(next))
            .await
            .expect_err("the learner stops instead of writing");
        assert_eq!(refused.code(), tonic::Code::Unavailable, "{refused}");
    });
    let code = exit_code(&mut learner, std::time::Duration::from_secs(10));
    assert!(matches!(code, Some(c) if c != 0), "exit code {code:?}");
    let on_disk = nudge_policy::Checkpoint::load(&store.latest()).unwrap();
    assert_eq!(
        on_disk.meta.version, 1,
        "nothing written after the takeover"
    );
    assert_eq!(
        std::fs::read_to_string(store.lock_file()).unwrap(),
        "1 another-host other-learner\n",
        "the other learner's claim is left alone"
    );
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_lock_that_cannot_be_refreshed_is_said_and_training_goes_on() {
    let dir = temp_dir("hardening-lock");
    let job = nominal_job(&dir, "lock", 2, 256, 0);
    let learner = common::start_learner_service(&job, &["--metrics-listen", "127.0.0.1:0"]);
    let metrics = learner.metrics.clone().unwrap();
    let store = nudge_core::StoreLayout::new(dir.join("store"));
    let ready = || common::http_get(&format!("{metrics}/readyz")).map(|(code, _)| code);
    common::runtime().block_on(async {
        let mut client = learner_client(&learner.url).await;
        assert_eq!(ready(), Ok(200));
        // The lock cannot be read (a directory in its place) for longer
        // than a refresh.
        let ours = std::fs::read(store.lock_file()).unwrap();
        std::fs::remove_file(store.lock_file()).unwrap();
        std::fs::create_dir(store.lock_file()).unwrap();
        let deadline = std::time::Instant::now() + nudge_core::store::LOCK_REFRESH * 2;
        while status(&mut client).await.lock_error.is_empty() {
            assert!(std::time::Instant::now() < deadline, "never said");
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        }
        assert_eq!(ready(), Ok(503));
        // It is not a takeover: the learner still trains.
        let pushed = client
            .push_rollouts(tokio_stream::iter(vec![fragment("lock", "a", 128, 0); 2]))
            .await
            .expect("still taking fragments")
            .into_inner();
        assert_eq!(pushed.learner_version, 1);
        // Readable again: said so at the next refresh.
        std::fs::remove_dir(store.lock_file()).unwrap();
        std::fs::write(store.lock_file(), ours).unwrap();
        let deadline = std::time::Instant::now() + nudge_core::store::LOCK_REFRESH * 2;
        while !status(&mut client).await.lock_error.is_empty() {
            assert!(std::time::Instant::now() < deadline, "never recovered");
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        }
        assert_eq!(ready(), Ok(200));
    });
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_actor_cut_off_mid_round_starts_the_round_over_and_sends_no_over_long_fragment() {
    let dir = temp_dir("hardening-round");
    let victim = dir.join("victim.safetensors");
    common::save_checkpoint(
        &victim,
        "nominal",
        nudge_policy::Architecture::nominal(28, 2),
    );
    let job = dir.join("job.toml");
    std::fs::write(
        &job,
        format!(
            "job_id = \"round\"\nkind = \"adversary\"\nvariant = \"state-unaware\"\nrobot = \"point\"\nvictim = {:?}\nsteps = 100000000\nenvs = 2\nstore = {:?}\n[ppo]\nupdate_interval = 256\nminibatch_size = 128\nepochs = 1\n",
            victim.display().to_string(),
            dir.join("store").display().to_string()
        ),
    )
    .unwrap();
    let learner = common::start_learner_service(&job, &["--metrics-listen", "127.0.0.1:0"]);
    let metrics = learner.metrics.clone().unwrap();
    let port = free_port().to_string();
    let listen = format!("127.0.0.1:{port}");
    let policy_server = |listen: &str| {
        common::start_server(&[
            "policy-server",
            "--checkpoint",
            victim.to_str().unwrap(),
            "--listen",
            listen,
        ])
        .0
    };
    let victim_url = format!("http://{listen}");
    let first_server = policy_server(&listen);
    let actor = common::spawn_actor(&[
        "--learner",
        &learner.url,
        "--policy-server",
        &victim_url,
        "--envs",
        "2",
        "--id",
        "cut-off",
    ]);
    let served = common::runtime().block_on(async {
        let client = learner_client(&learner.url).await;
        let version = || {
            let mut client = client.clone();
            async move { status(&mut client).await.version }
        };
        let reaches = |target: u64| async move {
            let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
            while version().await < target {
                assert!(
                    std::time::Instant::now() < deadline,
                    "never reached v{target}"
                );
                tokio::time::sleep(std::time::Duration::from_millis(100)).await;
            }
        };
        reaches(2).await;
        // The policy server goes away in the middle of rounds and comes
        // back on the same address; then the actor is paused and resumed.
        drop(first_server);
        tokio::time::sleep(std::time::Duration::from_millis(800)).await;
        let served = policy_server(&listen);
        reaches(version().await + 2).await;
        signal(&actor, "STOP");
        tokio::time::sleep(std::time::Duration::from_millis(800)).await;
        signal(&actor, "CONT");
        reaches(version().await + 2).await;
        served
    });
    let (_, page) = common::http_get(&format!("{metrics}/metrics")).unwrap();
    assert_eq!(
        common::metric_sum(
            &page,
            "nudge_fragments_refused_total",
            &["code=\"invalid_argument\""]
        ),
        0.0,
        "no fragment was refused as malformed:\n{page}"
    );
    drop((actor, served, learner));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn pushes_held_open_take_at_most_their_places_and_give_them_back() {
    let dir = temp_dir("hardening-places");
    let job = nominal_job(&dir, "places", 2, 4096, 0);
    let (learner, url) = start_learner(&job, &[]);
    common::runtime().block_on(async {
        let most = nudge_service::learner::MAX_CONCURRENT_PUSHES;
        // Two connections (a connection carries at most 32 calls at once),
        // each with half the places' worth of pushes held open.
        let mut senders = Vec::new();
        let mut calls = Vec::new();
        for connection in 0..2 {
            let client = learner_client(&url).await;
            for i in 0..most / 2 {
                let (tx, rx) = tokio::sync::mpsc::channel(1);
                let id = format!("held-{connection}-{i}");
                tx.send(fragment("places", &id, 128, 0)).await.unwrap();
                let mut client = client.clone();
                calls.push(tokio::spawn(async move {
                    client
                        .push_rollouts(tokio_stream::wrappers::ReceiverStream::new(rx))
                        .await
                }));
                senders.push(tx);
            }
        }
        let mut other = learner_client(&url).await;
        // Every held push is in once its first fragment's actor is heard.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
        loop {
            let s = status(&mut other).await;
            let held = s
                .actors
                .iter()
                .filter(|a| a.actor_id.starts_with("held-"))
                .count();
            if held == most {
                break;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "only {held} held pushes came in"
            );
            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        }
        let one_more = || vec![fragment("places", "one-more", 128, 0)];
        let refused = other
            .push_rollouts(tokio_stream::iter(one_more()))
            .await
            .expect_err("no place left");
        assert_eq!(refused.code(), tonic::Code::ResourceExhausted, "{refused}");
        // Ended, the held pushes are taken and give their places back.
        drop(senders);
        for call in calls {
            let summary = call.await.unwrap().expect("taken").into_inner();
            assert_eq!(summary.accepted_fragments, 1);
        }
        other
            .push_rollouts(tokio_stream::iter(one_more()))
            .await
            .expect("a place again");
    });
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

/// Writes `token` to `path` as Kubernetes updates a mounted Secret: a new
/// file renamed over the old, mode 0600.
fn rotate(path: &std::path::Path, token: &str) {
    use std::os::unix::fs::PermissionsExt;
    let next = path.with_extension("next");
    std::fs::write(&next, format!("{token}\n")).unwrap();
    std::fs::set_permissions(&next, std::fs::Permissions::from_mode(0o600)).unwrap();
    std::fs::rename(&next, path).unwrap();
}

#[test]
fn tokens_rotate_under_a_running_job_without_a_restart() {
    use nudge_proto::v1::GetJobRequest;
    let dir = temp_dir("hardening-rotation");
    let job = nominal_job(&dir, "rotation", 2, 256, 0);
    let (server_token, actor_token) = (dir.join("server-token"), dir.join("actor-token"));
    rotate(&server_token, "first-token");
    rotate(&actor_token, "first-token");
    let (learner, url) = start_learner(&job, &["--token-file", server_token.to_str().unwrap()]);
    let actor = common::spawn_actor(&[
        "--learner",
        &url,
        "--envs",
        "2",
        "--id",
        "rotating",
        "--token-file",
        actor_token.to_str().unwrap(),
    ]);
    common::runtime().block_on(async {
        let ask = |token: &'static str| {
            let url = url.clone();
            async move {
                let mut client = learner_client(&url).await;
                let mut request = tonic::Request::new(GetJobRequest {
                    actor_id: format!("asker-{token}"),
                    session: String::new(),
                });
                request
                    .metadata_mut()
                    .insert("authorization", format!("Bearer {token}").parse().unwrap());
                client
                    .get_job(request)
                    .await
                    .map(|_| ())
                    .map_err(|e| e.code())
            }
        };
        let version = || {
            let url = url.clone();
            async move {
                let mut client = learner_client(&url).await;
                let mut request = tonic::Request::new(nudge_proto::v1::StatusRequest {});
                request
                    .metadata_mut()
                    .insert("authorization", "Bearer second-token".parse().unwrap());
                client
                    .status(request)
                    .await
                    .map_or(0, |s| s.into_inner().version)
            }
        };
        assert_eq!(ask("first-token").await, Ok(()));
        // The server's file changes: the new token is taken within a
        // second, the old one still admitted (its grace), others not.
        rotate(&server_token, "second-token");
        tokio::time::sleep(std::time::Duration::from_millis(1500)).await;
        assert_eq!(ask("second-token").await, Ok(()));
        assert_eq!(ask("first-token").await, Ok(()), "within the grace");
        assert_eq!(ask("other-token").await, Err(tonic::Code::Unauthenticated));
        // The actor's file changes later; it trains on throughout.
        let before = version().await;
        rotate(&actor_token, "second-token");
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
        while version().await < before + 3 {
            assert!(std::time::Instant::now() < deadline, "training stopped");
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        }
    });
    let mut actor = actor;
    assert!(
        actor.0.try_wait().unwrap().is_none(),
        "the actor is running"
    );
    drop((actor, learner));
    std::fs::remove_dir_all(&dir).ok();
}
