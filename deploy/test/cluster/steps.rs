//! The compose cluster test's steps, one function each, in the order the
//! test runs them: each starts from the cluster the step before left and
//! leaves it training for the next.

use std::time::Duration;

use super::common;
use super::harness::{
    Cluster, LEASE, NUDGE, ROOT, actor_id, advances, docker, docker_ok, inspect, lease_of, leases,
    live, run, text, version, wait_for,
};

/// The cluster as the steps pass it on: the learner's container and the
/// two actors' (the ones the fault steps act on).
pub struct Running<'a> {
    pub cluster: &'a Cluster,
    pub image: &'a str,
    pub learner: String,
    pub actors: Vec<String>,
}

/// The image: built by `deploy/image/build.sh` from the binary cargo
/// built; no shell, uid 65532, and the binary runs.
pub fn image(tag: &str) {
    let built = run(
        &format!("{ROOT}/deploy/image/build.sh"),
        &["--binary", NUDGE, "--tag", tag],
    );
    assert!(built.status.success(), "build.sh: {}", text(&built));
    assert_eq!(inspect(tag, "{{.Config.User}}"), "65532:65532");
    let shell = docker(&["run", "--rm", "--entrypoint", "/bin/sh", tag, "-c", "true"]);
    assert!(!shell.status.success(), "the image has a shell");
    let version_line = docker_ok(&["run", "--rm", tag, "--version"]);
    assert!(version_line.starts_with("nudge "), "{version_line}");
}

/// `up --scale actor=2`: a healthy learner, two live actors with distinct
/// ids, the job training, every process as the image's user.
pub fn up<'a>(cluster: &'a Cluster, image: &'a str) -> Running<'a> {
    cluster.compose_ok(&["config", "-q"]);
    cluster.compose_ok(&["up", "-d", "--scale", "actor=2"]);
    let learner = cluster.containers("learner").pop().expect("a learner");
    wait_for("the learner is healthy", Duration::from_secs(30), || {
        (inspect(&learner, "{{.State.Health.Status}}") == "healthy").then_some(())
    });
    let s = wait_for(
        "two live actors and version 2",
        Duration::from_secs(90),
        || cluster.status().filter(|s| live(s) == 2 && version(s) >= 2),
    );
    let top = docker_ok(&["top", &learner, "-eo", "pid,uid,comm"]);
    assert!(
        top.lines()
            .skip(1)
            .all(|l| l.split_whitespace().nth(1) == Some("65532")),
        "{top}"
    );
    let ids: Vec<String> = leases(&s).into_iter().map(|l| l.0).collect();
    assert_ne!(ids[0], ids[1]);
    // The learner's log, at its default level: the job, and each actor.
    let log = cluster.compose_ok(&["logs", "--no-color", "learner"]);
    for wanted in ["job cluster loaded", "starting at version 0", " INFO "] {
        assert!(
            log.contains(wanted),
            "the learner's log lacks {wanted:?}: {log}"
        );
    }
    for container in cluster.containers("actor") {
        let id = actor_id(&container);
        assert!(
            log.contains(&format!("actor {id} joined")),
            "{id} never joined: {log}"
        );
    }
    let actors = cluster.containers("actor");
    assert_eq!(actors.len(), 2);
    Running {
        cluster,
        image,
        learner,
        actors,
    }
}

/// `docker kill` one actor: its lease expires, the job goes on, and
/// scaling back restores it.
pub fn kill_an_actor(r: &Running) {
    let cluster = r.cluster;
    let killed = &r.actors[0];
    let killed_id = actor_id(killed);
    docker_ok(&["kill", killed]);
    let s = wait_for("its lease expires", Duration::from_secs(LEASE + 15), || {
        cluster
            .status()
            .filter(|s| lease_of(s, &killed_id).is_some_and(|l| l.0 == "expired"))
    });
    advances(cluster, version(&s), Duration::from_secs(60));
    cluster.compose_ok(&["up", "-d", "--scale", "actor=2", "--no-recreate"]);
    wait_for("scaling back restores it", Duration::from_secs(60), || {
        cluster
            .status()
            .filter(|s| lease_of(s, &killed_id).is_some_and(|l| l.0 == "live") && live(s) == 2)
    });
}

/// `docker pause` an actor past its lease: it expires, rejoins when
/// unpaused, and its stale push is refused (within three tries: the pause
/// must catch it between a round and its push).
pub fn pause_an_actor(r: &Running) {
    let cluster = r.cluster;
    let paused = &r.actors[1];
    let paused_id = actor_id(paused);
    for _attempt in 1..=3 {
        let refused_before = cluster.refused_stale();
        docker_ok(&["pause", paused]);
        let s = wait_for(
            "the paused actor expires",
            Duration::from_secs(LEASE + 10),
            || {
                cluster
                    .status()
                    .filter(|s| lease_of(s, &paused_id).is_some_and(|l| l.0 == "expired"))
            },
        );
        let used = lease_of(&s, &paused_id).map_or(0, |l| l.1);
        advances(cluster, version(&s) + 2, Duration::from_secs(60));
        docker_ok(&["unpause", paused]);
        wait_for(
            "the unpaused actor rejoins",
            Duration::from_secs(60),
            || {
                cluster.status().filter(|s| {
                    lease_of(s, &paused_id).is_some_and(|l| l.0 == "live" && l.1 > used)
                })
            },
        );
        if cluster.refused_stale() > refused_before {
            return;
        }
    }
    panic!("no stale push was refused after three pauses");
}

/// What the learner restarts must leave as it was.
pub struct BeforeRestarts {
    steps: u64,
    /// Each actor's seed index before the restarts.
    seeds: Vec<(String, u64)>,
    actor_starts: Vec<String>,
    policy_server: String,
    policy_started: String,
}

/// Each actor's seed index in a status, by id (sorted).
fn seeds(s: &serde_json::Value) -> Vec<(String, u64)> {
    let mut seeds: Vec<(String, u64)> = s["actors"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|l| {
                    (
                        l["actor_id"].as_str().unwrap_or("").to_string(),
                        l["seed_index"].as_u64().unwrap_or(u64::MAX),
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    seeds.sort();
    seeds
}

fn started_at(containers: &[String]) -> Vec<String> {
    containers
        .iter()
        .map(|a| inspect(a, "{{.State.StartedAt}}"))
        .collect()
}

/// SIGKILL the learner's process: the restart policy brings it back, it
/// resumes from its store and trains on.
pub fn sigkill_the_learner(r: &Running) -> BeforeRestarts {
    let cluster = r.cluster;
    let before = cluster.status().expect("status");
    let (v0, steps) = (version(&before), before["env_steps"].as_u64().unwrap_or(0));
    let policy_server = cluster
        .containers("policy-server")
        .pop()
        .expect("a policy server");
    let kept = BeforeRestarts {
        steps,
        seeds: seeds(&before),
        actor_starts: started_at(&r.actors),
        policy_started: inspect(&policy_server, "{{.State.StartedAt}}"),
        policy_server,
    };
    let host_pid = inspect(&r.learner, "{{.State.Pid}}");
    assert!(run("kill", &["-KILL", &host_pid]).status.success());
    let s = wait_for("the learner is back", Duration::from_secs(60), || {
        cluster.status().filter(|s| version(s) >= v0)
    });
    assert_eq!(inspect(&r.learner, "{{.RestartCount}}"), "1");
    let s = advances(cluster, version(&s), Duration::from_secs(90));
    assert!(
        s["env_steps"].as_u64().unwrap_or(0) >= steps,
        "env steps went back: {steps} → {}",
        s["env_steps"]
    );
    kept
}

/// Remove and recreate the learner's container at a new address: it
/// resumes, both actors find it again without a restart, and the policy
/// server follows it.
pub fn recreate_the_learner(r: &mut Running, before: &BeforeRestarts) {
    let cluster = r.cluster;
    let address = "{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}";
    let old_ip = inspect(&r.learner, address);
    let v1 = version(&cluster.status().expect("status"));
    cluster.compose_ok(&["rm", "-s", "-f", "learner"]);
    // Another container takes the freed address (docker hands out the
    // lowest free one), so the new learner gets another one and the actors
    // must look the name up again.
    let squatter = docker_ok(&[
        "run",
        "-d",
        "--rm",
        "--network",
        &cluster.network(),
        r.image,
        "policy-server",
        "--follow-learner",
        "http://nowhere.invalid:1",
    ]);
    cluster.compose_ok(&["up", "-d", "--no-deps", "learner"]);
    let _ = docker(&["rm", "-f", &squatter]);
    r.learner = cluster.containers("learner").pop().expect("a learner");
    let new_ip = inspect(&r.learner, address);
    assert_ne!(old_ip, new_ip, "the learner kept its address");
    eprintln!("learner address {old_ip} → {new_ip}");
    let s = wait_for(
        "the recreated learner resumes",
        Duration::from_secs(60),
        || cluster.status().filter(|s| version(s) >= v1),
    );
    let s = advances(cluster, version(&s), Duration::from_secs(90));
    assert!(s["env_steps"].as_u64().unwrap_or(0) >= before.steps);
    wait_for(
        "both actors contribute to it",
        Duration::from_secs(60),
        || cluster.status().filter(|s| live(s) == 2),
    );
    assert_eq!(
        before.actor_starts,
        started_at(&r.actors),
        "an actor was restarted"
    );
    // Each actor keeps its seed index across the SIGKILL and the new
    // container (the store's seed book), so no two play the same episodes.
    let after = seeds(&cluster.status().expect("status"));
    assert_eq!(
        before.seeds, after,
        "seed indexes changed across the restarts"
    );
    assert_eq!(before.seeds.len(), 2);
    assert_ne!(
        before.seeds[0].1, before.seeds[1].1,
        "two actors share a seed"
    );
    // The policy server followed the learner across both and serves its
    // newer versions, without a restart either.
    let served = version(&s);
    wait_for(
        "the policy server follows the new learner",
        Duration::from_secs(60),
        || cluster.policy_version().filter(|v| *v >= served),
    );
    assert_eq!(
        inspect(&before.policy_server, "{{.State.StartedAt}}"),
        before.policy_started
    );
}

/// Disconnect an actor for 30 s: it expires, and rejoins once connected.
pub fn disconnect_an_actor(r: &Running) {
    let cluster = r.cluster;
    let network = cluster.network();
    let cut = &r.actors[0];
    let cut_id = actor_id(cut);
    docker_ok(&["network", "disconnect", &network, cut]);
    wait_for(
        "the cut-off actor expires",
        Duration::from_secs(LEASE + 15),
        || {
            cluster
                .status()
                .filter(|s| lease_of(s, &cut_id).is_some_and(|l| l.0 == "expired"))
        },
    );
    std::thread::sleep(Duration::from_secs(25));
    let used = cluster
        .status()
        .and_then(|s| lease_of(&s, &cut_id))
        .map_or(0, |l| l.1);
    docker_ok(&["network", "connect", "--alias", "actor", &network, cut]);
    wait_for("it rejoins", Duration::from_secs(90), || {
        cluster
            .status()
            .filter(|s| lease_of(s, &cut_id).is_some_and(|l| l.0 == "live" && l.1 > used))
    });
}

/// Disconnect the learner for 30 s: the actors wait (neither exits nor
/// restarts) and training goes on once it is back.
pub fn disconnect_the_learner(r: &Running) {
    let cluster = r.cluster;
    let network = cluster.network();
    let v2 = version(&cluster.status().expect("status"));
    docker_ok(&["network", "disconnect", &network, &r.learner]);
    std::thread::sleep(Duration::from_secs(30));
    for a in &r.actors {
        assert_eq!(inspect(a, "{{.State.Running}}"), "true", "an actor exited");
    }
    docker_ok(&[
        "network", "connect", "--alias", "learner", &network, &r.learner,
    ]);
    advances(cluster, v2, Duration::from_secs(90));
    wait_for("both actors back", Duration::from_secs(90), || {
        cluster.status().filter(|s| live(s) == 2)
    });
    for a in &r.actors {
        assert_eq!(inspect(a, "{{.RestartCount}}"), "0", "an actor restarted");
    }
}

/// Scale to 4 actors, then stop three (SIGTERM, exit 0) and scale to 1.
pub fn scale(r: &Running) {
    let cluster = r.cluster;
    cluster.compose_ok(&["up", "-d", "--scale", "actor=4", "--no-recreate"]);
    wait_for("four live actors", Duration::from_secs(60), || {
        cluster.status().filter(|s| live(s) == 4)
    });
    let four = cluster.containers("actor");
    for a in &four[1..] {
        docker_ok(&["stop", "-t", "15", a]);
        assert_eq!(inspect(a, "{{.State.ExitCode}}"), "0", "SIGTERM exit");
    }
    cluster.compose_ok(&["up", "-d", "--scale", "actor=1", "--no-recreate"]);
    assert_eq!(cluster.containers("actor").len(), 1);
    wait_for("one live actor", Duration::from_secs(LEASE + 15), || {
        cluster.status().filter(|s| live(s) == 1)
    });
}

/// `down` then `up`: the store resumes from its volume; `down -v` then
/// `up`: a fresh store.
pub fn down_and_up(cluster: &Cluster) {
    let v3 = version(&cluster.status().expect("status"));
    cluster.compose_ok(&["down", "--timeout", "10"]);
    cluster.compose_ok(&["up", "-d", "--scale", "actor=1"]);
    wait_for("resumed from the volume", Duration::from_secs(60), || {
        cluster.status().filter(|s| version(s) >= v3)
    });
    cluster.compose_ok(&["down", "-v", "--timeout", "10"]);
    cluster.compose_ok(&["up", "-d", "--scale", "actor=0"]);
    let s = wait_for("a fresh learner", Duration::from_secs(60), || {
        cluster.status()
    });
    assert_eq!(version(&s), 0, "{s}");
}

/// The shipped job files, one after another, as the compose README says:
/// `nominal` until it has a checkpoint, then `adversary` (its victim the
/// nominal job's checkpoint on the volume) and, with `defence`, a
/// finetune against the adversary job's π_adv. Only the learner is
/// recreated each time (`NUDGE_JOB=... up -d`); the policy server, left
/// alone, follows the learner to what each job needs (the victim, the
/// attacker), which the actors must get to train at all.
pub fn adversary_then_defence(cluster: &mut Cluster, defence: bool) {
    let mut jobs = vec!["nominal", "adversary"];
    if defence {
        jobs.push("defence");
    }
    for job in jobs {
        cluster.set_job(job);
        cluster.compose_ok(&["up", "-d", "--scale", "actor=2"]);
        wait_for(
            &format!("the {job} job trains (version 2, two live actors)"),
            Duration::from_secs(120),
            || {
                cluster
                    .status()
                    .filter(|s| s["job_id"] == job && version(s) >= 2 && live(s) == 2)
            },
        );
    }
    if !defence {
        return;
    }
    // The attack evaluated from the host, as the compose README says; the
    // evaluator logs it with its duration.
    let server = cluster.evaluator_url();
    let mut args = vec![
        "eval",
        "remote",
        "--server",
        &server,
        "--nominal",
        "run:nominal",
        "--adversary",
        "run:adversary",
        "--episodes",
        "1",
        "--steps",
        "100",
        "--json",
    ];
    args.extend(cluster.client_flags());
    let evaluated = run(NUDGE, &args);
    assert!(evaluated.status.success(), "{}", text(&evaluated));
    let log = cluster.compose_ok(&["logs", "--no-color", "evaluator"]);
    assert!(log.contains("evaluation completed in "), "{log}");
}

/// The `observability` profile: Prometheus, from an image built here out
/// of Debian's package, scrapes every role, both actors among them, and
/// loads nudge's rules. Skipped (said) without the `prometheus` binary;
/// CI installs it.
pub fn prometheus_scrapes_every_role(cluster: &mut Cluster) {
    if run("sh", &["-c", "command -v prometheus"]).status.code() != Some(0) {
        eprintln!("skipped: no prometheus binary here (apt-get install prometheus)");
        return;
    }
    let tag = format!("nudge-prometheus:cluster-test-{}", std::process::id());
    let script = format!("{ROOT}/deploy/observability/build.sh");
    let built = run(&script, &["--tag", &tag]);
    assert!(built.status.success(), "{}", text(&built));
    let _image = super::harness::Image(tag.clone());
    cluster.set("NUDGE_PROMETHEUS_IMAGE", &tag);
    // A job that runs for the whole step (the bench job before it ends on
    // its own, and its actors with it).
    cluster.set_job("cluster");
    cluster.compose_ok(&[
        "--profile",
        "observability",
        "up",
        "-d",
        "--scale",
        "actor=2",
    ]);
    let port = cluster
        .setting("NUDGE_PROMETHEUS_PORT")
        .expect("a port")
        .to_string();
    let mut looks = 0;
    wait_for("the cluster job trains", Duration::from_secs(90), || {
        let s = cluster.status();
        looks += 1;
        if looks % 20 == 0 {
            eprintln!("status: {s:?}");
            eprintln!(
                "{}",
                text(&cluster.compose(&["logs", "--no-color", "--tail", "5"]))
            );
        }
        s.filter(|s| s["job_id"] == "cluster" && version(s) >= 1 && live(s) == 2)
    });
    let query = |q: &str| -> Option<serde_json::Value> {
        let (code, body) =
            common::http_get(&format!("http://127.0.0.1:{port}/api/v1/query?query={q}")).ok()?;
        (code == 200).then(|| serde_json::from_str(&body).ok())?
    };
    let ups = wait_for(
        "Prometheus finds every role up (both actors)",
        Duration::from_secs(90),
        || {
            let answer = query("up")?;
            let results = answer["data"]["result"].as_array()?.clone();
            let up = |job: &str| {
                results
                    .iter()
                    .filter(|r| r["metric"]["job"] == job && r["value"][1] == "1")
                    .count()
            };
            (up("learner") == 1
                && up("policy-server") == 1
                && up("evaluator") == 1
                && up("actor") == 2)
                .then_some(results)
        },
    );
    assert_eq!(ups.len(), 5, "{ups:?}");
    // Its rules loaded, and a series of nudge's through them.
    let rules = common::http_get(&format!("http://127.0.0.1:{port}/api/v1/rules"))
        .expect("rules")
        .1;
    assert!(rules.contains("NudgeLearnerNotAdvancing"), "{rules}");
    wait_for(
        "the learner's env steps scraped",
        Duration::from_secs(60),
        || {
            query("nudge_env_steps_total")?["data"]["result"][0]["value"][1]
                .as_str()
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|v| *v > 0.0)
        },
    );
    wait_for(
        "a recorded rate of env steps",
        Duration::from_secs(60),
        || {
            query("nudge:env_steps:rate1m")?["data"]["result"][0]["value"][1]
                .as_str()
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|v| *v > 0.0)
        },
    );
    cluster.compose_ok(&["--profile", "observability", "rm", "-s", "-f", "prometheus"]);
}

/// The on-policy `bench` job (planned for 2 actors × 8 env copies) on 2
/// actors × 4: it trains without an actor's wait for the next version
/// ever running out (each waits only while the other has yet to push),
/// read from each actor's own metrics port.
pub fn on_policy_on_fewer_copies(cluster: &mut Cluster) {
    cluster.set_job("bench");
    cluster.compose_ok(&["up", "-d", "--scale", "actor=2"]);
    wait_for(
        "the bench job reaches version 8",
        Duration::from_secs(120),
        || {
            cluster
                .status()
                .filter(|s| s["job_id"] == "bench" && version(s) >= 8 && live(s) == 2)
        },
    );
    let address = "{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}";
    for actor in cluster.containers("actor") {
        let url = format!("http://{}:9090/metrics", inspect(&actor, address));
        let page = common::http_get(&url).expect("the actor's metrics").1;
        let waits = common::metric_sum(&page, "nudge_actor_idle_waits_total", &[]);
        assert_eq!(waits, 0.0, "{actor} waited on a timer: {page}");
    }
}

/// TLS and a token: a stranger without the token is refused and changes
/// nothing; the cluster trains the job to its end and the actors exit 0.
pub fn tls_and_token(image: &str, project: &str) {
    let certs_dir = common::temp_dir("cluster-certs");
    let certs = common::dev_certs(&certs_dir);
    // The containers run as uid 65532 and read the files through bind
    // mounts: readable by all (development certificates only).
    for entry in std::fs::read_dir(&certs).unwrap() {
        use std::os::unix::fs::PermissionsExt;
        let path = entry.unwrap().path();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
    }
    let tls = Cluster::new(project, image, "smoke").with_tls(&certs);
    tls.compose_ok(&["config", "-q"]);
    tls.compose_ok(&["up", "-d", "--scale", "actor=0"]);
    let s = wait_for("the TLS learner answers", Duration::from_secs(60), || {
        tls.status()
    });
    let ca_mount = format!("{}:/certs:ro", certs.display());
    let stranger = docker(&[
        "run",
        "--rm",
        "--network",
        &tls.network(),
        "-v",
        &ca_mount,
        image,
        "actor",
        "--learner",
        "https://learner:50051",
        "--tls-ca",
        "/certs/ca.pem",
    ]);
    assert_eq!(stranger.status.code(), Some(1), "{}", text(&stranger));
    assert!(
        text(&stranger).contains("bearer token"),
        "{}",
        text(&stranger)
    );
    let after = tls.status().expect("status");
    assert_eq!(
        (version(&s), s["env_steps"].clone(), leases(&s).len()),
        (
            version(&after),
            after["env_steps"].clone(),
            leases(&after).len()
        )
    );
    tls.compose_ok(&["up", "-d", "--scale", "actor=2"]);
    wait_for(
        "the job reaches its step count",
        Duration::from_secs(180),
        || tls.status().filter(|s| s["finished"] == true),
    );
    for a in &tls.containers("actor") {
        wait_for("the actor exits", Duration::from_secs(60), || {
            (inspect(a, "{{.State.Status}}") == "exited").then_some(())
        });
        assert_eq!(inspect(a, "{{.State.ExitCode}}"), "0");
    }
    // The shipped adversary and defence jobs under TLS and the roles'
    // tokens.
    let mut tls = tls;
    adversary_then_defence(&mut tls, true);
    drop(tls);
    std::fs::remove_dir_all(&certs_dir).ok();
}
