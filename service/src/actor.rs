//! The actor role over gRPC: asks the learner for the job, keeps the newest
//! broadcast weights, plays rounds of `nudge_actor::Round` (answering its
//! questions through the policy server, one batched call for all copies),
//! streams the fragments, and reconnects with backoff when a server goes
//! away. The game and the rollout loop are `nudge-actor`'s; this file is
//! connections, retries and messages.

use std::sync::Arc;
use std::time::Duration;

use nudge_actor::{Query, RolloutWorker, Round, RoundOutput, RoundStep};
use nudge_core::{ActorJob, FrozenPolicy, Slot, within_policy_lag};
use nudge_policy::ActorCritic;
use nudge_proto::v1;
use nudge_proto::v1::learner_service_client::LearnerServiceClient;
use nudge_proto::v1::policy_service_client::PolicyServiceClient;
use nudge_proto::v1::{ActRequest, DescribeRequest, GetJobRequest};
use tokio::sync::watch;

use super::client::{Follow, Watcher, connect, follow_checkpoints, is_final};
use super::convert::{
    FragmentOrigin, MAX_MESSAGE_BYTES, fragment_to_proto, job_from_proto, slot_from_proto,
};
use super::metrics::Telemetry;
use super::security::{AuthChannel, ClientSecurity};
use crate::convert::Watched;
use crate::error::{ServiceError, invalid, unavailable};

/// How an actor is started.
#[derive(Clone, Debug)]
pub struct ActorOptions {
    /// The learner's URL (`http://host:port`).
    pub learner: String,
    /// The policy server's URL, for jobs with a victim.
    pub policy_server: Option<String>,
    /// Env copies.
    pub envs: usize,
    /// Seed of the envs and action noise (mixed with the job's seed);
    /// `None`: the one the learner assigns this actor.
    pub seed: Option<u64>,
    /// Name reported to the learner.
    pub actor_id: String,
    /// TLS and token for both servers.
    pub security: ClientSecurity,
    /// Where the actor counts its steps and reconnects, and says whether
    /// it is connected (`/readyz`).
    pub telemetry: Telemetry,
}

/// How long an on-policy actor waits for the next version before it
/// collects another round with the current one.
const SAME_VERSION_WAIT: Duration = Duration::from_secs(2);

/// The newest weights an actor has: version and networks.
type Latest = Option<(u64, Arc<ActorCritic>)>;

/// A random session for this actor process: its lease on its id.
fn new_session() -> String {
    let mut bytes = [0u8; 16];
    if getrandom::fill(&mut bytes).is_err() {
        // No OS randomness: the clock and PID still tell processes apart.
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        bytes = (t ^ ((std::process::id() as u128) << 64)).to_le_bytes();
    }
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The policy server's client, checked to serve what the job needs.
type FrozenClient = PolicyServiceClient<AuthChannel>;

/// Connects to the policy server for `job`'s frozen policy, if it has one,
/// and checks that it serves a policy of the right width.
async fn frozen_client(
    job: &ActorJob,
    options: &ActorOptions,
    stop: &watch::Receiver<bool>,
) -> Result<Option<FrozenClient>, Retry> {
    let Some(frozen) = job.kind.frozen_policy() else {
        return Ok(None);
    };
    let url = options.policy_server.clone().ok_or_else(|| {
        Retry::Fatal(invalid(format!(
            "this job needs its frozen {}: pass --policy-server URL",
            frozen.describe()
        )))
    })?;
    let channel = connect(&url, &options.security, stop)
        .await
        .map_err(Retry::Fatal)?;
    let mut client = PolicyServiceClient::new(channel)
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    match client.describe(DescribeRequest {}).await {
        Ok(d) if d.get_ref().obs_dim as usize == frozen.obs_dim() => Ok(Some(client)),
        // Another shape (a server restarted on the wrong file, say): wait
        // for it to serve the right policy rather than give up.
        Ok(d) => Err(Retry::Later(invalid(format!(
            "the policy server's policy reads {} values, this job's frozen {} must read {}",
            d.get_ref().obs_dim,
            frozen.describe(),
            frozen.obs_dim()
        )))),
        Err(e) if is_final(e.code()) => Err(Retry::Fatal(unavailable(format!(
            "policy server {url}: {}",
            e.message()
        )))),
        Err(e) => Err(Retry::Later(unavailable(format!(
            "policy server Describe: {}",
            e.message()
        )))),
    }
}

/// Why a connection attempt did not give a working session.
enum Retry {
    /// Try again after a backoff.
    Later(ServiceError),
    /// Give up: the actor cannot do this job.
    Fatal(ServiceError),
}

/// Answers a round's questions through the policy server.
struct Answerer {
    client: Option<FrozenClient>,
    calls: u64,
    seed: u64,
}

impl Answerer {
    /// Plays one round to its end, asking the policy server whatever the
    /// round asks. An RPC failure ends the round (the caller reconnects).
    async fn play(
        &mut self,
        mut round: Round<'_>,
    ) -> Result<Result<RoundOutput, ServiceError>, ServiceError> {
        loop {
            let (request, victim) = match round.next_step()? {
                RoundStep::Done(out) => return Ok(Ok(out)),
                RoundStep::Query(q) => {
                    let (batch, observations, victim) = match q {
                        Query::VictimActions {
                            batch,
                            observations,
                        } => (batch, observations, true),
                        Query::Perturbations {
                            batch,
                            observations,
                        } => (batch, observations, false),
                    };
                    self.calls += 1;
                    let request = ActRequest {
                        batch: batch as u32,
                        observations: observations.to_vec(),
                        deterministic: false,
                        seed: self.calls ^ self.seed.rotate_left(32),
                    };
                    (request, victim)
                }
            };
            let Some(client) = self.client.as_mut() else {
                return Err(invalid(
                    "the round asked a frozen policy this job does not have",
                ));
            };
            let answer = match client.act(request).await {
                Ok(r) => r.into_inner(),
                Err(e) => {
                    return Ok(Err(unavailable(format!(
                        "policy server Act: {}",
                        e.message()
                    ))));
                }
            };
            let taken = if victim {
                round.answer_victim(&answer.actions)
            } else {
                round.answer_perturbations(
                    &answer.actions,
                    &answer.log_probs,
                    answer.policy_version,
                )
            };
            if let Err(e) = taken {
                return Ok(Err(e.into()));
            }
        }
    }
}

/// The round's fragments as one push: the trained policy's (carrying the
/// round's finished episodes) and, in tandem jobs, π_adv's.
fn round_messages(
    out: RoundOutput,
    job: &ActorJob,
    actor_id: &str,
    session: &str,
) -> Vec<v1::RolloutFragment> {
    // The round's episodes ride with the trained policy's first fragment.
    let mut episodes = Some(out.episodes);
    out.fragments
        .into_iter()
        .map(|(slot, f)| {
            let origin = FragmentOrigin {
                job_id: &job.job_id,
                actor_id,
                session,
                slot,
            };
            let (obs_dim, eps) = match slot {
                Slot::Trained => (job.trained_obs_dim(), episodes.take().unwrap_or_default()),
                Slot::Adversary => (FrozenPolicy::LearningAttacker.obs_dim(), Vec::new()),
            };
            fragment_to_proto(f, &origin, obs_dim, &eps)
        })
        .collect()
}

/// Runs an actor until the job finishes or `stop` turns true.
pub async fn run_actor(
    options: ActorOptions,
    stop: watch::Receiver<bool>,
) -> Result<(), ServiceError> {
    let session = new_session();
    let metrics = options.telemetry.actor();
    let ready = options.telemetry.readiness("actor");
    let mut latest_rx = follow_trained(&options, &session, &stop);
    let mut worker: Option<(String, RolloutWorker)> = None;
    let mut answerer = Answerer {
        client: None,
        calls: 0,
        seed: options.seed.unwrap_or(0),
    };
    let mut backoff = Duration::from_millis(100);
    let mut first = true;
    // Sessions: connect, learn the job, play rounds until an RPC fails
    // (then reconnect after a backoff) or the job ends.
    loop {
        if *stop.borrow() {
            return Ok(());
        }
        if !first {
            metrics.reconnects.inc();
        }
        first = false;
        ready.set(false);
        let channel = connect(&options.learner, &options.security, &stop).await?;
        let mut learner = LearnerServiceClient::new(channel)
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES);
        let Some((job, seed)) = fetch_job(&mut learner, &options, &session).await? else {
            tokio::time::sleep(backoff).await;
            backoff = (backoff * 2).min(Duration::from_secs(2));
            continue;
        };
        answerer.seed = seed;
        if worker.as_ref().is_none_or(|(id, _)| id != &job.job_id) {
            worker = Some((job.job_id.clone(), new_worker(&job, &options, seed)?));
        }
        let Some((_, worker)) = worker.as_mut() else {
            return Err(invalid("no rollout worker"));
        };
        answerer.client = match frozen_client(&job, &options, &stop).await {
            Ok(client) => client,
            Err(Retry::Fatal(e)) => return Err(e),
            Err(Retry::Later(e)) => {
                crate::warn_limited!("{e}; retrying");
                tokio::time::sleep(backoff).await;
                continue;
            }
        };
        // Wait for the first weights.
        while latest_rx.borrow().is_none() {
            if latest_rx.changed().await.is_err() {
                return Err(invalid(format!(
                    "{}: cannot follow the learner's checkpoints (see the log)",
                    options.actor_id
                )));
            }
        }
        ready.set(true);
        let rounds = Rounds {
            learner: &mut learner,
            job: &job,
            options: &options,
            session: &session,
            latest_rx: &mut latest_rx,
            answerer: &mut answerer,
            worker,
            metrics: &metrics,
            stop: &stop,
            backoff: &mut backoff,
        };
        match rounds.play().await? {
            SessionEnd::Done => return Ok(()),
            SessionEnd::Lost(failure) => {
                crate::warn_limited!("{}: {failure}; reconnecting", options.actor_id);
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_secs(2));
            }
        }
    }
}

/// Follows the learner's trained slot; the receiver holds the newest
/// weights (none until the first arrive).
fn follow_trained(
    options: &ActorOptions,
    session: &str,
    stop: &watch::Receiver<bool>,
) -> watch::Receiver<Latest> {
    let (latest_tx, latest_rx) = watch::channel::<Latest>(None);
    let watcher = Watcher {
        id: options.actor_id.clone(),
        session: session.to_string(),
        security: options.security.clone(),
    };
    follow_checkpoints(
        options.learner.clone(),
        watcher,
        Follow::Only(Watched::Slot(Slot::Trained)),
        stop.clone(),
        move |version, c, _first| {
            let _ = latest_tx.send(Some((version, Arc::new(c.model))));
        },
    );
    latest_rx
}

/// How a connected session of rounds ended.
enum SessionEnd {
    /// The job finished, or the actor was told to stop.
    Done,
    /// A call failed: reconnect.
    Lost(ServiceError),
}

/// One connected session's rounds: everything a round needs.
struct Rounds<'a> {
    learner: &'a mut LearnerServiceClient<AuthChannel>,
    job: &'a ActorJob,
    options: &'a ActorOptions,
    session: &'a str,
    latest_rx: &'a mut watch::Receiver<Latest>,
    answerer: &'a mut Answerer,
    worker: &'a mut RolloutWorker,
    metrics: &'a crate::metrics::ActorMetrics,
    stop: &'a watch::Receiver<bool>,
    backoff: &'a mut Duration,
}

impl Rounds<'_> {
    /// Plays rounds and pushes them until a call fails or the job ends.
    async fn play(mut self) -> Result<SessionEnd, ServiceError> {
        let max_lag = self.job.max_policy_lag;
        let mut target_version = 0u64;
        // The version of the last round played, this session.
        let mut played = 0u64;
        loop {
            if *self.stop.borrow() {
                return Ok(SessionEnd::Done);
            }
            let Some((version, model)) = self.weights_for(target_version, played).await? else {
                // The learner's versions went back, or none came for long:
                // it runs another job (or an older store) now. Start over
                // from GetJob.
                return Ok(SessionEnd::Lost(unavailable(
                    "the learner's versions went back or stopped coming (another job?); fetching the job again",
                )));
            };
            played = version;
            let round = Round::start(self.worker, self.job, &model, version);
            let out = match self.answerer.play(round).await? {
                Ok(out) => out,
                Err(e) => return Ok(SessionEnd::Lost(e)),
            };
            let messages = round_messages(out, self.job, &self.options.actor_id, self.session);
            // Env steps: the trained policy's transitions (in tandem jobs
            // π_adv's fragments cover the same steps).
            let steps: usize = messages
                .iter()
                .filter(|m| matches!(slot_from_proto(m.slot), Ok(Slot::Trained)))
                .map(|m| m.rewards.len())
                .sum();
            let s = match self
                .learner
                .push_rollouts(tokio_stream::iter(messages))
                .await
            {
                Ok(summary) => summary.into_inner(),
                Err(e) if is_final(e.code()) => {
                    return Err(unavailable(format!(
                        "learner {}: {}",
                        self.options.learner,
                        e.message()
                    )));
                }
                Err(e) => {
                    return Ok(SessionEnd::Lost(unavailable(format!(
                        "PushRollouts: {}",
                        e.message()
                    ))));
                }
            };
            self.metrics.env_steps.inc_by(steps as u64);
            *self.backoff = Duration::from_millis(100);
            if s.finished {
                return Ok(SessionEnd::Done);
            }
            // While the learner still gathers for our version we may go
            // on; otherwise wait for the version it is making.
            target_version = if s.collecting {
                s.learner_version
            } else {
                s.learner_version + 1
            };
            // On-policy with other actors still to push for this version:
            // our round is in, theirs will most likely fill the batch, and
            // another round of ours with this version would arrive stale.
            // So wait a little for the next version; if it does not come
            // (an actor died), go on with this one, which the learner
            // still needs. With no other actor to wait for (fewer
            // connected than the job planned), go on at once.
            if max_lag == 0 && s.collecting && s.learner_version == version && s.others_pending {
                let waited = tokio::time::timeout(
                    SAME_VERSION_WAIT,
                    self.latest_rx
                        .wait_for(|l| l.as_ref().is_some_and(|(v, _)| *v > version)),
                )
                .await;
                if waited.is_err() {
                    self.metrics.idle_waits.inc();
                }
            }
        }
    }

    /// The newest weights, once they are within `max_policy_lag` of
    /// `target_version` (on-policy: the target itself); `None` when the
    /// learner's versions go back below `played` (the last round's) or
    /// below one seen meanwhile (a learner restarted on another job, or
    /// on an older store: the target will never come), or when none has
    /// come for [`WEIGHTS_WAIT`].
    async fn weights_for(
        &mut self,
        target_version: u64,
        played: u64,
    ) -> Result<Option<(u64, Arc<ActorCritic>)>, ServiceError> {
        let deadline = tokio::time::Instant::now() + WEIGHTS_WAIT;
        let mut newest = played;
        loop {
            if let Some((v, m)) = self.latest_rx.borrow().clone() {
                if within_policy_lag(target_version, v, self.job.max_policy_lag) {
                    return Ok(Some((v, m)));
                }
                if v < newest {
                    return Ok(None);
                }
                newest = v;
            }
            match tokio::time::timeout_at(deadline, self.latest_rx.changed()).await {
                Ok(Ok(())) => {}
                Ok(Err(_)) => return Err(unavailable("weight watcher stopped")),
                Err(_) => return Ok(None),
            }
        }
    }
}

/// Longest wait for weights a round can use before the actor asks the
/// learner for its job again.
const WEIGHTS_WAIT: Duration = Duration::from_secs(30);

/// Asks the learner for its job and this actor's seed (given, or the one
/// the learner assigns); `Ok(None)` when the call failed in passing and is
/// worth retrying, `Err` when the learner refused for good.
async fn fetch_job(
    learner: &mut LearnerServiceClient<AuthChannel>,
    options: &ActorOptions,
    session: &str,
) -> Result<Option<(ActorJob, u64)>, ServiceError> {
    let request = GetJobRequest {
        actor_id: options.actor_id.clone(),
        session: session.to_string(),
    };
    match learner.get_job(request).await {
        Ok(j) => {
            let seed = options.seed.unwrap_or(j.get_ref().actor_seed);
            Ok(Some((job_from_proto(j.get_ref())?, seed)))
        }
        Err(e) if is_final(e.code()) => Err(unavailable(format!(
            "learner {}: {}",
            options.learner,
            e.message()
        ))),
        Err(e) if e.code() == tonic::Code::AlreadyExists => {
            crate::warn_limited!(
                "{}; waiting until its lease runs out (the learner's --actor-lease)",
                e.message()
            );
            Ok(None)
        }
        Err(e) => {
            crate::warn_limited!("GetJob: {}; retrying", e.message());
            Ok(None)
        }
    }
}

/// The rollout worker for a job this actor has not played before.
fn new_worker(
    job: &ActorJob,
    options: &ActorOptions,
    seed: u64,
) -> Result<RolloutWorker, ServiceError> {
    tracing::info!(
        actor = %options.actor_id,
        job = %job.job_id,
        seed,
        "actor {}: job {}, seed {seed} ({})",
        options.actor_id,
        job.job_id,
        if options.seed.is_some() {
            "given"
        } else {
            "assigned by the learner"
        }
    );
    RolloutWorker::for_job(job, options.envs, seed).map_err(|e| invalid(e.to_string()))
}
