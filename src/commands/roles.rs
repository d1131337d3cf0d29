//! `nudge learner`, `nudge policy-server`, `nudge actor`, `nudge evaluator`:
//! the roles as separate services; `nudge health` and `nudge status`,
//! their probes.

use crate::output::{noteln, outln};

use std::time::Duration;

use tokio::sync::watch;

use super::CommandResult;
use super::train::runtime;
use crate::cli::{ActorArgs, EvaluatorArgs, LearnerArgs, MetricsArgs, PolicyServerArgs};
use nudge_learner::{JobConfig, open_job};
use nudge_service::actor::{ActorOptions, run_actor};
use nudge_service::client::Follow;
use nudge_service::learner::LearnerServer;
use nudge_service::metrics::Telemetry;
use nudge_service::policy_server::{PolicyServer, ServedPolicy};
use nudge_service::security::{ClientFiles, ClientSecurity, ServerSecurity};
use nudge_service::{bind, serve};
use tracing::Instrument as _;

/// The process's telemetry, served when `--metrics-listen` is given.
async fn telemetry(args: &MetricsArgs, stop: &watch::Receiver<bool>) -> anyhow::Result<Telemetry> {
    let telemetry = Telemetry::new();
    if let Some(address) = &args.metrics_listen {
        telemetry.spawn(address, stop.clone()).await?;
    }
    Ok(telemetry)
}

/// Runs a role to its end, then gives work still running off the async
/// workers (an evaluation being cancelled) a moment to stop: a stopped
/// service exits within seconds, whatever its clients do.
fn run(role: impl std::future::Future<Output = CommandResult>) -> CommandResult {
    let runtime = runtime()?;
    let result = runtime.block_on(role);
    runtime.shutdown_timeout(Duration::from_secs(2));
    result
}

/// A stop signal that turns true on Ctrl-C (or SIGTERM).
fn stop_on_signal() -> watch::Receiver<bool> {
    let (tx, rx) = watch::channel(false);
    tokio::spawn(async move {
        #[cfg(unix)]
        {
            let mut term =
                match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                    Ok(t) => t,
                    Err(_) => {
                        let _ = tokio::signal::ctrl_c().await;
                        let _ = tx.send(true);
                        return;
                    }
                };
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
        }
        #[cfg(not(unix))]
        let _ = tokio::signal::ctrl_c().await;
        let _ = tx.send(true);
    });
    rx
}

/// How often a learner logs its progress (while versions advance).
const PROGRESS_EVERY: Duration = Duration::from_secs(10);

pub fn learner(args: LearnerArgs) -> CommandResult {
    let job = JobConfig::load(&args.config)?;
    let security = ServerSecurity::from_files(&args.security.files())?;
    security.check_exposure(&args.listen, "learner", args.security.insecure)?;
    // Every event of the learner's own tasks carries its job.
    let span = tracing::info_span!("learner", job = %job.job_id);
    let progress_span = span.clone();
    run(async move {
        let slots = open_job(&job, args.resume)?;
        tracing::info!(
            job = %job.job_id,
            kind = job.kind.kind_name(),
            robot = %job.robot,
            steps = job.steps,
            store = %job.store().root().display(),
            "job {} loaded ({} on {}, {} env steps)",
            job.job_id,
            job.kind.kind_name(),
            job.robot,
            job.steps
        );
        let signal = stop_on_signal();
        // The server stops on a signal, or when the learner lost its store
        // to another learner (then the process exits non-zero).
        let (stop_tx, stop) = watch::channel(false);
        let telemetry = telemetry(&args.metrics, &stop).await?;
        let ready = telemetry.readiness("learner");
        let server = LearnerServer::start(job.clone(), slots, stop.clone(), &telemetry)?
            .with_idle_timeout(Duration::from_secs(args.idle_timeout))
            .with_actor_lease(Duration::from_secs(args.actor_lease));
        let start = server.status();
        if start.version > 0 {
            tracing::info!(
                job = %job.job_id,
                version = start.version,
                env_steps = start.env_steps,
                "resumed from version {} ({} env steps done)",
                start.version,
                start.env_steps
            );
        } else {
            tracing::info!(job = %job.job_id, "starting at version 0");
        }
        let mut failures = server.failures();
        tokio::spawn(async move {
            let mut signal = signal;
            tokio::select! {
                _ = signal.wait_for(|stop| *stop) => {}
                _ = failures.wait_for(Option::is_some) => {}
            }
            let _ = stop_tx.send(true);
        });
        let (listener, addr) = bind(&args.listen).await?;
        // Job read, checkpoint loaded, port bound: the learner can work.
        ready.set(true);
        // The bound address on stdout (one line) so scripts and tests can
        // use port 0.
        noteln!("learner listening on {addr}");
        let status_server = server.clone();
        let quiet = args.quiet;
        let job_id = job.job_id.clone();
        let target = job.steps;
        tokio::spawn(async move {
            // Progress at INFO every PROGRESS_EVERY while versions advance
            // (not with --quiet), and the job's end once.
            let mut said = (u64::MAX, false);
            loop {
                let s = status_server.status();
                if !quiet && s.version != said.0 {
                    tracing::info!(
                        job = %job_id,
                        version = s.version,
                        env_steps = s.env_steps,
                        steps_per_second = s.steps_per_second.round(),
                        policy_lag = s.policy_lag,
                        mean_return = s.mean_episode_return,
                        nominal_goals = s.mean_nominal_goals,
                        adversarial_goals = s.mean_adversarial_goals,
                        "progress: {}/{target} env steps, version {}, {:.0} steps/s",
                        s.env_steps,
                        s.version,
                        s.steps_per_second
                    );
                    said.0 = s.version;
                }
                if s.finished && !said.1 {
                    tracing::info!(job = %job_id, version = s.version, env_steps = s.env_steps, "job finished: {} env steps, version {}", s.env_steps, s.version);
                    said.1 = true;
                }
                tokio::time::sleep(PROGRESS_EVERY).await;
            }
        }
        .instrument(progress_span));
        let served = serve(
            listener,
            server.clone().into_service(),
            "learner",
            security,
            args.connections.limits(),
            telemetry.connections("learner"),
            stop,
        )
        .await;
        // The learner thread takes the stop within a second and releases
        // the store's lock; a process that exited first would leave it.
        let waiting = server.clone();
        let _ =
            tokio::task::spawn_blocking(move || waiting.wait_stopped(Duration::from_secs(5))).await;
        if let Some(why) = server.failure() {
            return Err(anyhow::Error::msg(why));
        }
        Ok(served?)
    }
    .instrument(span))
}

pub fn policy_server(args: PolicyServerArgs) -> CommandResult {
    let security = ServerSecurity::from_files(&args.security.files())?;
    security.check_exposure(&args.listen, "policy server", args.security.insecure)?;
    // Following a learner: its own credentials for that (a policy-server
    // role), else those it serves with.
    let (follow_cert, follow_key) = match &args.learner_tls_cert {
        Some(cert) => (Some(cert.clone()), args.learner_tls_key.clone()),
        None => (
            args.security.tls_cert.clone(),
            args.security.tls_key.clone(),
        ),
    };
    let follower = ClientSecurity::from_files(&ClientFiles {
        tls_ca: args.tls_ca.clone(),
        tls_cert: args.tls_ca.as_ref().and(follow_cert),
        tls_key: args.tls_ca.as_ref().and(follow_key),
        tls_domain: args.tls_domain.clone(),
        token_file: args
            .learner_token_file
            .clone()
            .or_else(|| args.security.token_file.clone()),
    })?;
    if let Some(url) = &args.follow_learner {
        follower.check_url(url)?;
    }
    let from_file = match &args.checkpoint {
        Some(path) => Some(ServedPolicy::load(path)?),
        None => None,
    };
    run(async move {
        let stop = stop_on_signal();
        let telemetry = telemetry(&args.metrics, &stop).await?;
        let ready = telemetry.readiness("policy-server");
        let policy = match (from_file, &args.follow_learner) {
            (Some(p), _) => p,
            (None, Some(url)) => first_broadcast(url, args.slot, &follower, &stop).await?,
            (None, None) => {
                return Err(anyhow::Error::msg(
                    "give --checkpoint FILE or --follow-learner URL",
                ));
            }
        };
        let server = PolicyServer::new(policy, &telemetry).with_max_batch(args.max_batch);
        if let Some(path) = &args.checkpoint {
            server.watch_file(path.clone(), Duration::from_millis(500));
        }
        if let Some(url) = &args.follow_learner {
            server.follow_learner(url.clone(), args.slot, follower, stop.clone());
        }
        let (listener, addr) = bind(&args.listen).await?;
        noteln!("policy server listening on {addr}");
        ready.set(true);
        Ok(serve(
            listener,
            server.into_service(),
            "policy server",
            security,
            args.connections.limits(),
            telemetry.connections("policy server"),
            stop,
        )
        .await?)
    })
}

/// The learner's current version of what `follow` names, waiting for the
/// learner to come up.
async fn first_broadcast(
    url: &str,
    follow: Follow,
    security: &ClientSecurity,
    stop: &watch::Receiver<bool>,
) -> anyhow::Result<ServedPolicy> {
    use nudge_proto::v1::WatchRequest;
    use nudge_proto::v1::learner_service_client::LearnerServiceClient;
    let watcher_id = format!("policy-server-{}", follow.name());
    loop {
        let channel = nudge_service::client::connect(url, security, stop).await?;
        let mut client = LearnerServiceClient::new(channel)
            .max_decoding_message_size(nudge_service::convert::MAX_MESSAGE_BYTES);
        let watched = nudge_service::client::resolve(&mut client, follow, &watcher_id).await;
        let stream = match watched {
            Ok(watched) => {
                let request = WatchRequest {
                    actor_id: watcher_id.clone(),
                    slot: watched.to_proto() as i32,
                    session: String::new(),
                };
                client.watch_checkpoints(request).await
            }
            Err(e) => Err(e),
        };
        match stream {
            Ok(response) => {
                if let Ok(Some(update)) = response.into_inner().message().await {
                    return Ok(ServedPolicy::from_bytes(
                        &update.checkpoint,
                        "learner stream",
                    )?);
                }
            }
            Err(e)
                if matches!(
                    e.code(),
                    tonic::Code::NotFound
                        | tonic::Code::Unauthenticated
                        | tonic::Code::PermissionDenied
                ) =>
            {
                return Err(anyhow::Error::msg(format!("{url}: {}", e.message())));
            }
            Err(_) => {}
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

pub fn actor(args: ActorArgs) -> CommandResult {
    let security = ClientSecurity::from_files(&args.security.files())?;
    security.check_url(&args.learner)?;
    if let Some(url) = &args.policy_server {
        security.check_url(url)?;
    }
    let metrics = args.metrics.clone();
    let mut options = ActorOptions {
        learner: args.learner,
        policy_server: args.policy_server,
        envs: args.envs,
        seed: args.seed,
        // Distinct for every replica: a container's PID is always 1, its
        // host name is not; Kubernetes names the pod.
        actor_id: args.id.unwrap_or_else(|| {
            std::env::var("POD_NAME").unwrap_or_else(|_| {
                format!("{}-{}", nudge_core::store::host_name(), std::process::id())
            })
        }),
        security,
        telemetry: Telemetry::new(),
    };
    // Every event of the actor's own loop carries its id.
    let span = tracing::info_span!("actor", id = %options.actor_id);
    run(async move {
        let stop = stop_on_signal();
        options.telemetry = telemetry(&metrics, &stop).await?;
        Ok(run_actor(options, stop).await?)
    }
    .instrument(span))
}

pub fn evaluator(args: EvaluatorArgs) -> CommandResult {
    let security = ServerSecurity::from_files(&args.security.files())?;
    security.check_exposure(&args.listen, "evaluator", args.security.insecure)?;
    run(async move {
        let stop = stop_on_signal();
        let telemetry = telemetry(&args.metrics, &stop).await?;
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        let server = nudge_service::evaluator::EvaluatorServer::new(
            args.runs.clone(),
            &args.allow_paths,
            args.max_evaluations.unwrap_or(cores),
            &telemetry,
        );
        let (listener, addr) = bind(&args.listen).await?;
        noteln!("evaluator listening on {addr}");
        telemetry.readiness("evaluator").set(true);
        Ok(serve(
            listener,
            server.into_service(),
            "evaluator",
            security,
            args.connections.limits(),
            telemetry.connections("evaluator"),
            stop,
        )
        .await?)
    })
}

/// Connects to `url` once, with a one-line error.
async fn channel(
    url: &str,
    security: &ClientSecurity,
) -> anyhow::Result<nudge_service::security::AuthChannel> {
    Ok(security.connect(url, Duration::from_secs(5)).await?)
}

pub fn health(args: crate::cli::HealthArgs) -> CommandResult {
    use tonic_health::pb::HealthCheckRequest;
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::health_client::HealthClient;
    let url = args.server.clone();
    let security = ClientSecurity::from_files(&args.security.files())?;
    security.check_url(&url)?;
    let status = runtime()?.block_on(async move {
        let mut client = HealthClient::new(channel(&args.server, &security).await?);
        let request = HealthCheckRequest {
            service: args.service.clone(),
        };
        client
            .check(request)
            .await
            .map(|r| r.into_inner().status)
            .map_err(|e| {
                anyhow::Error::msg(format!("{}: {}", args.server, security.call_error(&e)))
            })
    })?;
    let name = ServingStatus::try_from(status)
        .map(|s| s.as_str_name())
        .unwrap_or("UNKNOWN");
    if status == ServingStatus::Serving as i32 {
        outln!("{url}: {name}");
        Ok(())
    } else {
        Err(anyhow::Error::msg(format!("{url}: {name}")))
    }
}

pub fn status(args: crate::cli::StatusArgs) -> CommandResult {
    use nudge_proto::v1::StatusRequest;
    use nudge_proto::v1::learner_service_client::LearnerServiceClient;
    let security = ClientSecurity::from_files(&args.security.files())?;
    security.check_url(&args.learner)?;
    let s = runtime()?.block_on(async {
        let mut client = LearnerServiceClient::new(channel(&args.learner, &security).await?);
        client
            .status(StatusRequest {})
            .await
            .map(|r| r.into_inner())
            .map_err(|e| {
                anyhow::Error::msg(format!("{}: {}", args.learner, security.call_error(&e)))
            })
    })?;
    let lease_state = |a: &nudge_proto::v1::ActorLease| match a.state() {
        nudge_proto::v1::LeaseState::Live => "live",
        nudge_proto::v1::LeaseState::Expired => "expired",
        nudge_proto::v1::LeaseState::Unspecified => "unknown",
    };
    let slot_name = |slot: &nudge_proto::v1::SlotStatus| {
        nudge_service::convert::slot_from_proto(slot.slot).map_or("unknown", |s| s.name())
    };
    if args.json {
        let actors: Vec<_> = s
            .actors
            .iter()
            .map(|a| {
                serde_json::json!({
                    "actor_id": a.actor_id, "state": lease_state(a), "idle_seconds": a.idle_seconds,
                    "seed_index": a.seed_index, "accepted_fragments": a.accepted_fragments,
                    "refused_fragments": a.refused_fragments, "episodes": a.episodes,
                    "first_episode_return": a.first_episode_return,
                })
            })
            .collect();
        let slots: Vec<_> = s
            .slots
            .iter()
            .map(|p| {
                serde_json::json!({
                    "slot": slot_name(p), "version": p.version, "updates": p.updates,
                    "env_steps": p.env_steps, "stale_fragments": p.stale_fragments,
                    "refused_updates": p.refused_updates, "store_error": p.store_error,
                    "poisoned_fragments": p.poisoned_fragments, "lock_error": p.lock_error,
                    "policy_lag": p.policy_lag, "mean_episode_return": p.mean_episode_return,
                })
            })
            .collect();
        outln!(
            "{}",
            serde_json::json!({
                "job_id": s.job_id, "version": s.version, "env_steps": s.env_steps,
                "updates": s.updates, "connected_actors": s.connected_actors,
                "expired_actors": s.expired_actors,
                "steps_per_second": s.steps_per_second, "policy_lag": s.policy_lag,
                "mean_episode_return": s.mean_episode_return, "finished": s.finished,
                "stale_fragments": s.stale_fragments, "refused_updates": s.refused_updates,
                "store_error": s.store_error, "poisoned_fragments": s.poisoned_fragments,
                "lock_error": s.lock_error, "slots": slots, "actors": actors,
            })
        );
    } else {
        outln!(
            "{}: {} env steps ({:.0}/s), {} live and {} expired actors{}",
            s.job_id,
            s.env_steps,
            s.steps_per_second,
            s.connected_actors,
            s.expired_actors,
            if s.finished { ", finished" } else { "" },
        );
        for p in &s.slots {
            outln!(
                "  {:<9} version {}, {} updates, lag {:.2}, return {:.2}, {} stale fragments, {} refused updates, {} poisoned fragments{}{}",
                slot_name(p),
                p.version,
                p.updates,
                p.policy_lag,
                p.mean_episode_return,
                p.stale_fragments,
                p.refused_updates,
                p.poisoned_fragments,
                if p.store_error.is_empty() {
                    String::new()
                } else {
                    format!(", store error: {}", p.store_error)
                },
                if p.lock_error.is_empty() {
                    String::new()
                } else {
                    format!(", lock error: {}", p.lock_error)
                }
            );
        }
        for a in &s.actors {
            outln!(
                "  {:<32} {:<7} heard {:>5.1} s ago, seed index {}, {} fragments used, {} refused",
                a.actor_id,
                lease_state(a),
                a.idle_seconds,
                a.seed_index,
                a.accepted_fragments,
                a.refused_fragments
            );
        }
    }
    Ok(())
}
