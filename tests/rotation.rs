//! Certificates and tokens rotate under a running job, without a restart:
//! the learner's certificate, key and token are swapped the way
//! Kubernetes updates a mounted Secret (a new folder, then the `..data`
//! symlink switched to it); new connections get the new certificate (a
//! client trusting only the new CA connects, one trusting only the old CA
//! no longer does), the new token is admitted and the replaced one still
//! is for its grace, and the actor connected before trains on. Real
//! processes on loopback.

use std::os::unix::fs::symlink;
use std::path::Path;
use std::time::{Duration, Instant};

mod common;
use common::{nominal_job, nudge, spawn_actor, start_service, temp_dir};

/// Puts `files` (name, source) into `mount/..NAME` and points
/// `mount/..data` at it (atomically, by renaming a new symlink over it);
/// `mount/NAME` links into `..data` as Kubernetes lays a Secret out.
fn publish(mount: &Path, version: &str, files: &[(&str, &Path)]) {
    let folder = mount.join(format!("..{version}"));
    std::fs::create_dir_all(&folder).unwrap();
    for (name, source) in files {
        std::fs::copy(source, folder.join(name)).unwrap();
    }
    let next = mount.join("..data_tmp");
    let _ = std::fs::remove_file(&next);
    symlink(format!("..{version}"), &next).unwrap();
    std::fs::rename(&next, mount.join("..data")).unwrap();
    for (name, _) in files {
        let link = mount.join(name);
        if std::fs::symlink_metadata(&link).is_err() {
            symlink(format!("..data/{name}"), &link).unwrap();
        }
    }
}

fn status(url: &str, ca: &Path, token: &Path) -> Option<serde_json::Value> {
    let out = nudge(&[
        "status",
        "--learner",
        url,
        "--json",
        "--tls-ca",
        ca.to_str().unwrap(),
        "--token-file",
        token.to_str().unwrap(),
    ]);
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).ok())?
}

#[test]
fn certificates_and_tokens_rotate_under_a_running_job() {
    let dir = temp_dir("rotation");
    let old = common::dev_certs(&dir.join("old"));
    let new = {
        let out = dir.join("new-certs");
        let done = nudge(&["certs", "--out", out.to_str().unwrap()]);
        assert!(done.status.success());
        out
    };
    let mount = dir.join("secret");
    std::fs::create_dir_all(&mount).unwrap();
    publish(
        &mount,
        "v1",
        &[
            ("tls.crt", &old.join("learner.pem")),
            ("tls.key", &old.join("learner.key")),
            ("token", &old.join("token")),
        ],
    );
    let job = nominal_job(&dir, "rotated", 4, 512, 0);
    let file = |p: &Path| p.to_str().unwrap().to_string();
    let learner = start_service(&[
        "learner",
        "--config",
        &file(&job),
        "--listen",
        "127.0.0.1:0",
        "--quiet",
        "--tls-cert",
        &file(&mount.join("tls.crt")),
        "--tls-key",
        &file(&mount.join("tls.key")),
        "--token-file",
        &file(&mount.join("token")),
    ]);
    let url = learner.url.clone();
    let (old_ca, old_token) = (old.join("ca.pem"), old.join("token"));
    let (new_ca, new_token) = (new.join("ca.pem"), new.join("token"));
    let _actor = spawn_actor(&[
        "--learner",
        &url,
        "--envs",
        "4",
        "--tls-ca",
        &file(&old_ca),
        "--token-file",
        &file(&old_token),
    ]);
    let version =
        |ca: &Path, token: &Path| status(&url, ca, token).and_then(|s| s["version"].as_u64());
    let deadline = Instant::now() + Duration::from_secs(60);
    while version(&old_ca, &old_token).unwrap_or(0) < 2 {
        assert!(Instant::now() < deadline, "the job does not train");
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        status(&url, &new_ca, &new_token).is_none(),
        "the new CA before the swap"
    );

    // The swap: another CA's certificate for the learner, a new token.
    publish(
        &mount,
        "v2",
        &[
            ("tls.crt", &new.join("learner.pem")),
            ("tls.key", &new.join("learner.key")),
            ("token", &new_token),
        ],
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    let rotated = loop {
        if let Some(s) = status(&url, &new_ca, &new_token) {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "the learner kept its old certificate or token"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(
        status(&url, &old_ca, &old_token).is_none(),
        "new connections still get the old certificate"
    );
    assert!(
        status(&url, &new_ca, &old_token).is_some(),
        "the replaced token is admitted for its grace"
    );
    // The actor connected before the swap trains on.
    let before = rotated["version"].as_u64().unwrap_or(0);
    let deadline = Instant::now() + Duration::from_secs(30);
    while version(&new_ca, &new_token).unwrap_or(0) < before + 2 {
        assert!(
            Instant::now() < deadline,
            "training stopped at the rotation"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    drop(learner);
    std::fs::remove_dir_all(&dir).ok();
}
