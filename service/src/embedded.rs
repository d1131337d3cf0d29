//! `nudge train --config FILE`: the learner, the policy server (when the
//! job has a victim) and K actors in one process, talking gRPC over
//! loopback: the same code as the separate services. Ctrl-C stops
//! everything; the store then holds the newest version for `--resume`.
//! Loopback, so plaintext and no token unless [`Loopback`] says otherwise
//! (`nudge bench train --tls --token` measures what they cost); all roles
//! count into one [`Telemetry`], each under its `role` label.

use std::io::Write as _;
use std::time::{Duration, Instant};

use tokio::sync::watch;

use nudge_core::Slot;
use nudge_learner::{JobConfig, open_job};

use super::actor::{ActorOptions, run_actor};
use super::client::Follow;
use super::convert::Watched;
use super::learner::LearnerServer;
use super::metrics::Telemetry;
use super::policy_server::{FrozenCheckpoint, PolicyServer, ServedPolicy};
use super::security::{ClientSecurity, ServerSecurity};
use super::{bind, serve};
use crate::connections::ConnectionLimits;
use crate::error::{ServiceError, invalid};

/// How the in-process roles talk to each other.
#[derive(Clone, Debug, Default)]
pub struct Loopback {
    /// The learner's and the policy server's TLS and token.
    pub server: ServerSecurity,
    /// The actors' and the following policy server's (certificates must
    /// name 127.0.0.1).
    pub client: ClientSecurity,
}

/// Runs a whole job in this process; returns when it is finished or stopped.
pub async fn train(
    job: JobConfig,
    resume: bool,
    quiet: bool,
    telemetry: &Telemetry,
    loopback: &Loopback,
) -> Result<nudge_learner::LearnerStatus, ServiceError> {
    let scheme = if loopback.client.tls() {
        "https"
    } else {
        "http"
    };
    let (stop_tx, stop_rx) = watch::channel(false);
    // The frozen policy first: a bad one should not leave a store behind.
    let frozen = FrozenCheckpoint::of_job(&job)?.map(|f| f.policy);
    let slots = open_job(&job, resume)?;
    let learner = LearnerServer::start(job.clone(), slots, stop_rx.clone(), telemetry)?;
    let (listener, learner_addr) = bind("127.0.0.1:0").await?;
    let learner_task = tokio::spawn(serve(
        listener,
        learner.clone().into_service(),
        "learner",
        loopback.server.clone(),
        ConnectionLimits::default(),
        telemetry.connections("learner"),
        stop_rx.clone(),
    ));
    telemetry.readiness("learner").set(true);

    // Tandem: the policy server starts from π_adv's first version and
    // follows the learner's adversary stream, as a separate one would.
    let following = match learner.checkpoint(Slot::Adversary) {
        Some(published) => Some(ServedPolicy::from_bytes(&published.bytes, "adversary")?),
        None => None,
    };
    let mut policy_url = None;
    let mut policy_task = None;
    if let Some(policy) = frozen.or(following) {
        let (listener, addr) = bind("127.0.0.1:0").await?;
        policy_url = Some(format!("{scheme}://{addr}"));
        let server = PolicyServer::new(policy, telemetry);
        if learner.checkpoint(Slot::Adversary).is_some() {
            server.follow_learner(
                format!("{scheme}://{learner_addr}"),
                Follow::Only(Watched::Slot(Slot::Adversary)),
                loopback.client.clone(),
                stop_rx.clone(),
            );
        }
        policy_task = Some(tokio::spawn(serve(
            listener,
            server.into_service(),
            "policy server",
            loopback.server.clone(),
            ConnectionLimits::default(),
            telemetry.connections("policy server"),
            stop_rx.clone(),
        )));
    }

    let mut actors = Vec::new();
    for k in 0..job.actors {
        let options = ActorOptions {
            learner: format!("{scheme}://{learner_addr}"),
            policy_server: policy_url.clone(),
            envs: job.envs,
            seed: Some(k as u64),
            actor_id: format!("embedded-{k}"),
            security: loopback.client.clone(),
            telemetry: telemetry.clone(),
        };
        actors.push(tokio::spawn(run_actor(options, stop_rx.clone())));
    }

    let start = Instant::now();
    let interrupted = loop {
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(500)) => {}
            _ = tokio::signal::ctrl_c() => break true,
        }
        let s = learner.status();
        if !quiet {
            let _ = write!(std::io::stderr(), "\r{} ", progress_line(&job, &s));
        }
        if s.finished || actors.iter().all(|a| a.is_finished()) || learner.failure().is_some() {
            break false;
        }
    };
    let _ = stop_tx.send(true);
    for a in actors {
        match tokio::time::timeout(Duration::from_secs(5), a).await {
            Ok(Ok(Err(e))) if !interrupted => return Err(invalid(format!("actor failed: {e}"))),
            _ => {}
        }
    }
    let _ = tokio::time::timeout(Duration::from_secs(5), learner_task).await;
    if let Some(t) = policy_task {
        let _ = tokio::time::timeout(Duration::from_secs(5), t).await;
    }
    if let Some(why) = learner.failure() {
        return Err(ServiceError::Precondition(why));
    }
    let s = learner.status();
    if !quiet {
        let _ = writeln!(std::io::stderr());
        let _ = writeln!(
            std::io::stdout(),
            "{} {}: {} env steps, version {}, {:.1} s; checkpoint {}",
            job.job_id,
            if interrupted { "stopped" } else { "finished" },
            s.env_steps,
            s.version,
            start.elapsed().as_secs_f64(),
            job.store().latest().display()
        );
    }
    Ok(s)
}

/// One progress line: steps, speed, version, policy lag, return, goals.
fn progress_line(job: &JobConfig, s: &nudge_learner::LearnerStatus) -> String {
    let goals = if job.kind != nudge_core::JobKind::Nominal {
        format!(
            "goals adv {:>5.2} nom {:>5.2}",
            s.mean_adversarial_goals, s.mean_nominal_goals
        )
    } else {
        format!("goals {:>5.2}", s.mean_nominal_goals)
    };
    format!(
        "[{}] {:.2}M/{:.2}M steps ({:>3.0}%) {:>6.0} steps/s  v{}  lag {:.2}  return {:>7.2}  {goals}",
        job.job_id,
        s.env_steps as f64 / 1e6,
        job.steps as f64 / 1e6,
        s.env_steps as f64 / job.steps as f64 * 100.0,
        s.steps_per_second,
        s.version,
        s.policy_lag,
        s.mean_episode_return,
    )
}
