//! Every policy slot handled alike, against a real learner process: a
//! tandem defence job trains π_nom (the trained slot) and π_adv (the
//! adversary slot). When π_adv's store refuses writes for a while, π_adv
//! holds its update, retries and advances again once the store takes it,
//! without a restart; `Status`, `nudge status` and `/metrics` report both
//! slots. A nominal job's one slot holds its pushes the same way while its
//! store refuses writes.

use std::path::Path;
use std::time::{Duration, Instant};

use nudge_proto::v1::{PolicySlot, RolloutFragment, StatusRequest, StatusResponse};

mod common;
use common::{
    LearnerClient, http_get, learner_client, nominal_job, nudge, rollout_fragment, runtime,
    start_learner_service, temp_dir,
};

const JOB: &str = "slots";

/// A tandem job whose update batch is 64 transitions (4 env copies × 16
/// steps), with a numbered snapshot every version.
fn tandem_job(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("job.toml");
    std::fs::write(
        &path,
        format!(
            "job_id = {JOB:?}\nkind = \"robust\"\nvariant = \"tandem\"\nrobot = \"point\"\nsteps = 100000000\nenvs = 4\nstore = {:?}\nsnapshot_every = 1\n[ppo]\nupdate_interval = 64\nminibatch_size = 32\nepochs = 1\n",
            dir.join("store").display().to_string()
        ),
    )
    .unwrap();
    path
}

/// One round of the job's four env copies: π_nom's fragments acted by
/// `nominal` and π_adv's (StateUnaware, 18 values a row) by `adversary`.
fn round(nominal: u64, adversary: u64) -> Vec<RolloutFragment> {
    let trained = (0..4).map(|_| rollout_fragment(JOB, 16, nominal));
    let attacker = (0..4).map(|_| {
        let mut f = rollout_fragment(JOB, 16, adversary);
        f.obs_dim = 18;
        f.observations = (0..16 * 18).map(|i| (i as f32 * 0.02).cos()).collect();
        f.bootstrap_observation = vec![0.0; 18];
        f.slot = PolicySlot::Adversary as i32;
        f
    });
    trained.chain(attacker).collect()
}

async fn status(c: &mut LearnerClient) -> StatusResponse {
    c.status(StatusRequest {}).await.unwrap().into_inner()
}

/// The adversary slot's status.
fn adversary(s: &StatusResponse) -> &nudge_proto::v1::SlotStatus {
    s.slots
        .iter()
        .find(|p| p.slot == PolicySlot::Adversary as i32)
        .expect("a tandem job reports its adversary slot")
}

/// Polls `Status` until `done` holds, for at most 20 s.
async fn wait_until(
    c: &mut LearnerClient,
    what: &str,
    done: impl Fn(&StatusResponse) -> bool,
) -> StatusResponse {
    let start = Instant::now();
    loop {
        let s = status(c).await;
        if done(&s) {
            return s;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "{what}: {s:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[test]
fn the_adversary_slot_survives_a_store_outage_without_a_restart() {
    let dir = temp_dir("slots-store");
    let job = tandem_job(&dir);
    let learner = start_learner_service(&job, &["--metrics-listen", "127.0.0.1:0"]);
    let url = learner.url.clone();
    let metrics = learner.metrics.clone().expect("a metrics port");
    let snapshots = dir.join("store/adversary/checkpoints");
    runtime().block_on(async {
        let mut c = learner_client(&url).await;
        let s = status(&mut c).await;
        let slots: Vec<i32> = s.slots.iter().map(|p| p.slot).collect();
        assert_eq!(
            slots,
            [PolicySlot::Trained as i32, PolicySlot::Adversary as i32]
        );

        // π_adv's store stops taking snapshots: its folder is now a file.
        std::fs::remove_dir_all(&snapshots).unwrap();
        std::fs::write(&snapshots, b"in the way").unwrap();
        let pusher = {
            let url = url.clone();
            tokio::spawn(async move {
                let mut c = learner_client(&url).await;
                c.push_rollouts(tokio_stream::iter(round(0, 0))).await
            })
        };
        let broken = wait_until(&mut c, "no store error for the adversary slot", |s| {
            !adversary(s).store_error.is_empty()
        })
        .await;
        assert_eq!(
            adversary(&broken).version,
            0,
            "nothing unstored is published"
        );
        assert_eq!(broken.version, 1, "π_nom's store took its update");
        // The learner thread is not stuck in the retry: it still sweeps
        // leases and serves its metrics, which say which slot is failing.
        let (code, text) = http_get(&format!("{metrics}/metrics")).unwrap();
        assert_eq!(code, 200);
        assert!(
            text.contains("nudge_store_failing{role=\"learner\",slot=\"adversary\"} 1"),
            "{text}"
        );
        assert!(
            !pusher.is_finished(),
            "the push waits while a store refuses"
        );

        // The store takes writes again: π_adv's update is published, the
        // waiting push answers, and π_adv goes on learning.
        std::fs::remove_file(&snapshots).unwrap();
        std::fs::create_dir_all(&snapshots).unwrap();
        let summary = tokio::time::timeout(Duration::from_secs(20), pusher)
            .await
            .expect("the push answers once the store is back")
            .unwrap()
            .unwrap()
            .into_inner();
        assert_eq!(summary.accepted_fragments, 8);
        let s = status(&mut c).await;
        assert_eq!(
            (adversary(&s).version, adversary(&s).store_error.as_str()),
            (1, "")
        );
        assert!(snapshots.join("v000001.safetensors").exists());

        c.push_rollouts(tokio_stream::iter(round(1, 1)))
            .await
            .unwrap();
        let s = wait_until(&mut c, "π_adv did not advance again", |s| {
            adversary(s).version >= 2 && s.version >= 2
        })
        .await;
        assert_eq!(adversary(&s).updates, 2);
    });

    // `nudge status` shows both slots, in words and in JSON.
    let text = nudge(&["status", "--learner", &url]);
    let text = String::from_utf8_lossy(&text.stdout);
    for slot in ["trained   version 2", "adversary version 2"] {
        assert!(text.contains(slot), "{slot:?} not in {text}");
    }
    let json = nudge(&["status", "--learner", &url, "--json"]);
    let json: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    let names: Vec<&str> = json["slots"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|p| p["slot"].as_str())
        .collect();
    assert_eq!(names, ["trained", "adversary"]);
    let (_, text) = http_get(&format!("{metrics}/metrics")).unwrap();
    for line in [
        "nudge_learner_version{role=\"learner\",slot=\"trained\"} 2",
        "nudge_learner_version{role=\"learner\",slot=\"adversary\"} 2",
        "nudge_store_failing{role=\"learner\",slot=\"adversary\"} 0",
    ] {
        assert!(text.contains(line), "{line:?} not in {text}");
    }
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_store_that_refuses_writes_holds_the_job_until_it_takes_them() {
    let dir = temp_dir("slots-nominal-store");
    let job = nominal_job(&dir, JOB, 4, 256, 1);
    let learner = start_learner_service(&job, &[]);
    let url = learner.url.clone();
    let snapshots = dir.join("store/checkpoints");
    runtime().block_on(async {
        let mut c = learner_client(&url).await;
        // The store stops taking snapshots: its folder is now a file.
        std::fs::remove_dir_all(&snapshots).unwrap();
        std::fs::write(&snapshots, b"in the way").unwrap();
        let pusher = {
            let url = url.clone();
            tokio::spawn(async move {
                let mut c = learner_client(&url).await;
                c.push_rollouts(tokio_stream::iter(vec![rollout_fragment(JOB, 64, 0); 4]))
                    .await
                    .map(|r| r.into_inner())
            })
        };
        let broken = wait_until(&mut c, "no store error in Status", |s| {
            !s.store_error.is_empty()
        })
        .await;
        assert_eq!(
            broken.version, 0,
            "nothing published the store did not take"
        );
        // The store takes writes again: the update is published, the
        // waiting push answers, and the job goes on.
        std::fs::remove_file(&snapshots).unwrap();
        std::fs::create_dir_all(&snapshots).unwrap();
        let summary = tokio::time::timeout(Duration::from_secs(20), pusher)
            .await
            .expect("the push answers once the store is back")
            .unwrap()
            .unwrap();
        assert_eq!(summary.learner_version, 1);
        let s = status(&mut c).await;
        assert_eq!((s.version, s.store_error.as_str()), (1, ""));
        assert!(snapshots.join("v000001.safetensors").exists());
        c.push_rollouts(tokio_stream::iter(vec![rollout_fragment(JOB, 64, 1); 4]))
            .await
            .unwrap();
        wait_until(&mut c, "the job stopped", |s| s.version >= 2).await;
    });
    std::fs::remove_dir_all(&dir).ok();
}
