//! The learner service: gRPC in front of [`LearnerCore`].
//!
//! One OS thread owns the core and runs PPO; handlers validate what they
//! can on their own (job, sizes, finiteness, version) and queue fragments to
//! it in order. A push stream ends with a sync message, so its summary
//! tells the actor the learner's state *after* its fragments were taken.
//! New versions go out through a `watch` channel: every subscriber gets the
//! newest checkpoint, and a slow one skips straight to the latest.
//!
//! A tandem defence job trains two policies: π_nom (the job's "trained"
//! slot) and π_adv ("adversary" slot, served to actors by a policy server
//! that follows this learner's adversary stream). Each slot has its own
//! core, store, version and broadcast; fragments say which slot they feed.
//!
//! Actors hold leases on their ids ([`super::leases`]); the learner thread
//! sweeps them every second, so a stopped actor is noticed within a second
//! of its lease running out.

use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nudge_core::{EpisodeStats, Fragment};
use nudge_learner::{
    FragmentCheck, JobConfig, LearnerCore, LearnerSetup, LearnerStatus, Published,
};
use nudge_proto::v1::learner_service_server::{LearnerService, LearnerServiceServer};
use nudge_proto::v1::{
    ActorLease, CheckpointUpdate, GetJobRequest, Job, PushSummary, RolloutFragment, StatusRequest,
    StatusResponse, WatchRequest,
};
use tokio::sync::{oneshot, watch};
use tokio_stream::Stream;
use tonic::{Request, Response, Status, Streaming};

use super::convert::{
    ADVERSARY_SLOT, MAX_MESSAGE_BYTES, fragment_from_proto, job_to_proto, refusal_status,
    sha256_hex,
};
use super::leases::{DEFAULT_LEASE, Heard, LeaseRefusal, Leases};
use super::metrics::{LearnerMetrics, Telemetry};

/// Which of a job's policies a fragment or version belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Slot {
    /// The policy the job trains (π_nom or π_adv).
    Trained,
    /// π_adv in a tandem defence job.
    Adversary,
}

/// What handlers queue to the learner thread.
enum Intake {
    Fragment(Slot, Fragment, Vec<EpisodeStats>),
    /// Fragments of a push too old to use (counted, not used).
    Stale(Slot, u64),
    /// Answer once everything queued before has been taken.
    Sync(oneshot::Sender<(u64, bool, bool)>),
}

/// One trained policy as the handlers see it.
struct Track {
    /// What its fragments are checked by.
    setup: LearnerSetup,
    version: AtomicU64,
    checkpoints: watch::Receiver<Arc<Published>>,
}

/// State the handlers share.
struct Shared {
    job: JobConfig,
    trained: Track,
    adversary: Option<Track>,
    status: Mutex<LearnerStatus>,
    intake: std::sync::mpsc::Sender<Intake>,
    /// Leases on actor ids, and the seed index each id was given.
    leases: Mutex<Leases>,
    metrics: LearnerMetrics,
    /// Turns true when the server is asked to stop: open streams end.
    stop: watch::Receiver<bool>,
    /// How long a push may go without a message, in milliseconds.
    idle_timeout_ms: AtomicU64,
    /// The learner thread, until it is waited for.
    thread: Mutex<Option<std::thread::JoinHandle<()>>>,
}

/// How long a push may go without a message, unless the learner is told
/// otherwise ([`LearnerServer::with_idle_timeout`]).
pub const PUSH_IDLE_TIMEOUT: Duration = Duration::from_secs(30);

/// How often the learner thread looks for leases that ran out.
const LEASE_SWEEP: Duration = Duration::from_secs(1);

/// Most fragments one push may carry.
const MAX_PUSH_FRAGMENTS: usize = 65_536;
/// Most transitions one push may carry, in update batches (an actor with
/// more env copies than the job planned for sends more than one batch a
/// round).
const MAX_PUSH_BATCHES: usize = 64;

impl Shared {
    fn track(&self, slot: Slot) -> Option<&Track> {
        match slot {
            Slot::Trained => Some(&self.trained),
            Slot::Adversary => self.adversary.as_ref(),
        }
    }
}

/// A slot name on the wire.
fn parse_slot(name: &str) -> Result<Slot, Status> {
    match name {
        "" | "trained" => Ok(Slot::Trained),
        ADVERSARY_SLOT => Ok(Slot::Adversary),
        other => Err(Status::invalid_argument(format!(
            "unknown slot {other:?}: expected \"trained\" or \"adversary\""
        ))),
    }
}

/// The `LearnerService` implementation (cheap to clone).
#[derive(Clone)]
pub struct LearnerServer {
    shared: Arc<Shared>,
}

impl LearnerServer {
    /// Starts the learner thread around `core` (and, for tandem defence
    /// jobs, π_adv's `adversary` core).
    /// Open streams end (with `UNAVAILABLE`) when `stop` turns true. What
    /// it counts goes to `telemetry`'s learner metrics.
    pub fn start(
        job: JobConfig,
        core: LearnerCore,
        adversary: Option<LearnerCore>,
        stop: watch::Receiver<bool>,
        telemetry: &Telemetry,
    ) -> Result<Self, String> {
        let (intake_tx, intake_rx) = std::sync::mpsc::channel::<Intake>();
        let (ckpt_tx, ckpt_rx) = watch::channel(Arc::new(core.current().clone()));
        let adversary = adversary.map(|a| {
            let (tx, rx) = watch::channel(Arc::new(a.current().clone()));
            let track = Track {
                setup: a.setup().clone(),
                version: AtomicU64::new(a.current().version),
                checkpoints: rx,
            };
            (a, tx, track)
        });
        let (adversary_core, adversary_track) = match adversary {
            Some((a, tx, track)) => (Some((a, tx)), Some(track)),
            None => (None, None),
        };
        let shared = Arc::new(Shared {
            trained: Track {
                setup: core.setup().clone(),
                version: AtomicU64::new(core.current().version),
                checkpoints: ckpt_rx,
            },
            adversary: adversary_track,
            status: Mutex::new(core.status().clone()),
            job,
            intake: intake_tx,
            leases: Mutex::new(Leases::new(DEFAULT_LEASE)),
            metrics: telemetry.learner(),
            stop,
            idle_timeout_ms: AtomicU64::new(PUSH_IDLE_TIMEOUT.as_millis() as u64),
            thread: Mutex::new(None),
        });
        shared.metrics.version.set(core.current().version as i64);
        let thread_shared = shared.clone();
        let thread = std::thread::Builder::new()
            .name("learner".into())
            .spawn(move || learner_thread(core, ckpt_tx, adversary_core, intake_rx, thread_shared))
            .map_err(|e| format!("cannot start the learner thread: {e}"))?;
        if let Ok(mut t) = shared.thread.lock() {
            *t = Some(thread);
        }
        Ok(LearnerServer { shared })
    }

    /// After the stop signal: waits (at most `limit`) for the learner
    /// thread to end, which releases the store's lock, so a learner started
    /// next (a recreated container) takes the store at once.
    pub fn wait_stopped(&self, limit: Duration) {
        let thread = self.shared.thread.lock().ok().and_then(|mut t| t.take());
        if let Some(thread) = thread {
            let deadline = Instant::now() + limit;
            while !thread.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
            if thread.is_finished() {
                let _ = thread.join();
            }
        }
    }

    /// Ends a push that goes `timeout` without a message (before any call
    /// is served).
    pub fn with_idle_timeout(self, timeout: Duration) -> Self {
        self.shared
            .idle_timeout_ms
            .store(timeout.as_millis() as u64, Ordering::Relaxed);
        self
    }

    /// How long an actor may go unheard before its lease runs out (before
    /// any call is served; default [`DEFAULT_LEASE`]).
    pub fn with_actor_lease(self, lease: Duration) -> Self {
        *self.leases() = Leases::new(lease);
        self
    }

    fn leases(&self) -> std::sync::MutexGuard<'_, Leases> {
        self.shared.leases.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Tandem jobs: π_adv's newest checkpoint (what a policy server starts from).
    pub fn adversary_checkpoint(&self) -> Option<Arc<Published>> {
        self.shared
            .adversary
            .as_ref()
            .map(|t| t.checkpoints.borrow().clone())
    }

    /// Counters as of the last update.
    pub fn status(&self) -> LearnerStatus {
        self.shared
            .status
            .lock()
            .map(|s| s.clone())
            .unwrap_or_default()
    }

    /// The tonic service, with message sizes bounded.
    pub fn into_service(self) -> LearnerServiceServer<LearnerServer> {
        LearnerServiceServer::new(self)
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES)
    }

    /// Notes a call from `actor_id` in `session` (renewing its lease).
    fn hear(&self, actor_id: &str, session: &str) -> Result<Heard, Status> {
        self.leases()
            .hear(actor_id, session, Instant::now())
            .map_err(|refusal| match refusal {
                LeaseRefusal::TooLong(..) => Status::invalid_argument(refusal.to_string()),
                LeaseRefusal::Full => Status::resource_exhausted(refusal.to_string()),
                LeaseRefusal::HeldByAnother(_) => Status::already_exists(refusal.to_string()),
            })
    }

    /// Counts a refused push of `fragments` fragments under its code.
    fn refused(&self, actor_id: &str, fragments: u64, status: &Status) {
        let code = code_label(status.code());
        self.shared
            .metrics
            .fragments_refused
            .get_or_create(&[("code", code)])
            .inc_by(fragments);
        self.leases().credit(actor_id, 0, fragments);
    }
}

/// A gRPC code as a metric label.
fn code_label(code: tonic::Code) -> &'static str {
    use tonic::Code::*;
    match code {
        InvalidArgument => "invalid_argument",
        NotFound => "not_found",
        AlreadyExists => "already_exists",
        FailedPrecondition => "failed_precondition",
        ResourceExhausted => "resource_exhausted",
        DeadlineExceeded => "deadline_exceeded",
        Unavailable => "unavailable",
        Cancelled => "cancelled",
        _ => "other",
    }
}

/// Marks leases that ran out (logging each once) and sets the actor gauges.
fn sweep_leases(shared: &Shared) {
    let now = Instant::now();
    let mut leases = shared.leases.lock().unwrap_or_else(|e| e.into_inner());
    for id in leases.sweep(now) {
        tracing::warn!(
            "actor {id} not heard from for {:?}: its lease ran out (expired)",
            leases.lease()
        );
    }
    let (live, expired) = leases.counts(now);
    let gauge = |state| {
        shared
            .metrics
            .actors
            .get_or_create(&[("state", state)])
            .clone()
    };
    gauge("live").set(live as i64);
    gauge("expired").set(expired as i64);
}

/// Turns the core's counters into the learner's metrics after each
/// fragment: steps and updates as they grow, and how long each update and
/// each batch took.
struct UpdateClock {
    metrics: LearnerMetrics,
    /// Env steps and updates already counted.
    counted: (u64, u64),
    /// When the last update ended (or the first fragment came): the next
    /// batch fills from then.
    batch_start: Option<Instant>,
}

impl UpdateClock {
    fn new(metrics: LearnerMetrics, core: &LearnerCore) -> Self {
        let s = core.status();
        UpdateClock {
            metrics,
            counted: (s.env_steps, s.updates),
            batch_start: None,
        }
    }

    fn fragment(&mut self, at: Instant) {
        self.batch_start.get_or_insert(at);
    }

    /// After `core` took a fragment handed to it at `began`.
    fn record(&mut self, core: &LearnerCore, began: Instant) {
        let s = core.status();
        let m = &self.metrics;
        m.version.set(s.version as i64);
        m.env_steps
            .inc_by(s.env_steps.saturating_sub(self.counted.0));
        if s.updates > self.counted.1 {
            m.updates.inc_by(s.updates - self.counted.1);
            m.update_seconds.observe(began.elapsed().as_secs_f64());
            let filled_from = self.batch_start.unwrap_or(began);
            m.batch_fill_seconds
                .observe(began.saturating_duration_since(filled_from).as_secs_f64());
            self.batch_start = Some(Instant::now());
        }
        self.counted = (
            s.env_steps.max(self.counted.0),
            s.updates.max(self.counted.1),
        );
    }
}

fn learner_thread(
    mut core: LearnerCore,
    checkpoints: watch::Sender<Arc<Published>>,
    mut adversary: Option<(LearnerCore, watch::Sender<Arc<Published>>)>,
    intake: std::sync::mpsc::Receiver<Intake>,
    shared: Arc<Shared>,
) {
    let mut clock = UpdateClock::new(shared.metrics.clone(), &core);
    let mut last_sweep = Instant::now();
    let mut last_refresh = Instant::now();
    loop {
        // Stopped: the server is going; calls still queued get UNAVAILABLE.
        if *shared.stop.borrow() {
            break;
        }
        if last_sweep.elapsed() >= LEASE_SWEEP {
            sweep_leases(&shared);
            last_sweep = Instant::now();
        }
        if last_refresh.elapsed() >= nudge_core::store::LOCK_REFRESH {
            last_refresh = Instant::now();
            let kept =
                core.refresh_lock() && adversary.as_ref().is_none_or(|(a, _)| a.refresh_lock());
            if !kept {
                // Another learner took the store over (this one was
                // stopped or cut off for longer than the lock lasts): two
                // writers would corrupt it, so this one stops taking work.
                tracing::error!(
                    "another learner has taken over the store; this learner stops taking fragments"
                );
                break;
            }
        }
        let message = match intake.recv_timeout(LEASE_SWEEP) {
            Ok(m) => m,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        };
        let began = Instant::now();
        if matches!(message, Intake::Fragment(..)) {
            clock.fragment(began);
        }
        match message {
            Intake::Fragment(Slot::Trained, fragment, episodes) => {
                let accepted = core.accept(fragment, &episodes);
                clock.record(&core, began);
                match accepted {
                    Ok(Some(published)) => {
                        shared
                            .trained
                            .version
                            .store(published.version, Ordering::SeqCst);
                        if let Ok(mut s) = shared.status.lock() {
                            *s = core.status().clone();
                        }
                        // The checkpoint is on disk before anyone hears of it.
                        let _ = checkpoints.send(Arc::new(published));
                    }
                    Ok(None) => {
                        if let Ok(mut s) = shared.status.lock() {
                            s.stale_fragments = core.status().stale_fragments;
                            s.refused_updates = core.status().refused_updates;
                        }
                    }
                    Err(e) if core.unpublished() => {
                        // The store refused the update's files: keep trying
                        // (pushes wait meanwhile), say so in Status, and
                        // publish once it takes them.
                        let published = publish_when_stored(&mut core, &shared, e);
                        clock.record(&core, began);
                        shared
                            .trained
                            .version
                            .store(published.version, Ordering::SeqCst);
                        if let Ok(mut s) = shared.status.lock() {
                            *s = core.status().clone();
                        }
                        let _ = checkpoints.send(published);
                    }
                    Err(e) => tracing::error!("learner update failed: {e}"),
                }
            }
            Intake::Stale(slot, n) => {
                match (slot, adversary.as_mut()) {
                    (Slot::Trained, _) => core.count_stale(n),
                    (Slot::Adversary, Some((adv, _))) => adv.count_stale(n),
                    (Slot::Adversary, None) => {}
                }
                if let Ok(mut s) = shared.status.lock() {
                    s.stale_fragments = core.status().stale_fragments;
                }
            }
            Intake::Fragment(Slot::Adversary, fragment, episodes) => {
                let Some((adv, adv_checkpoints)) = adversary.as_mut() else {
                    continue;
                };
                match adv.accept(fragment, &episodes) {
                    Ok(Some(published)) => {
                        if let Some(t) = &shared.adversary {
                            t.version.store(published.version, Ordering::SeqCst);
                        }
                        let _ = adv_checkpoints.send(Arc::new(published));
                    }
                    Ok(None) => {}
                    Err(e) => tracing::error!("adversary update failed: {e}"),
                }
            }
            Intake::Sync(reply) => {
                let s = core.status();
                let _ = reply.send((s.version, core.collecting(), s.finished));
            }
        }
    }
}

/// A message the wire layer could not read, as gRPC names it: too large
/// is `RESOURCE_EXHAUSTED` (tonic says `OUT_OF_RANGE`), undecodable bytes
/// `INVALID_ARGUMENT` (tonic says `INTERNAL`).
fn wire_status(status: Status) -> Status {
    match status.code() {
        tonic::Code::OutOfRange => Status::resource_exhausted(status.message().to_string()),
        tonic::Code::Internal => Status::invalid_argument(status.message().to_string()),
        _ => status,
    }
}

/// Retries writing `core`'s last update, with backoff, until the store
/// takes it; meanwhile `Status` carries the error.
fn publish_when_stored(core: &mut LearnerCore, shared: &Shared, first: String) -> Arc<Published> {
    tracing::error!(
        "the store refused update {}: {first}; retrying",
        core.status().version
    );
    let mut error = first;
    let mut pause = Duration::from_millis(100);
    loop {
        if let Ok(mut s) = shared.status.lock() {
            s.store_error = Some(error.clone());
        }
        std::thread::sleep(pause);
        pause = (pause * 2).min(Duration::from_secs(5));
        match core.retry_publish() {
            Ok(Some(published)) => {
                tracing::info!("the store took update {}", published.version);
                return Arc::new(published);
            }
            Ok(None) => return Arc::new(core.current().clone()),
            Err(e) => error = e,
        }
    }
}

type CheckpointStream = Pin<Box<dyn Stream<Item = Result<CheckpointUpdate, Status>> + Send>>;

#[tonic::async_trait]
impl LearnerService for LearnerServer {
    async fn push_rollouts(
        &self,
        request: Request<Streaming<RolloutFragment>>,
    ) -> Result<Response<PushSummary>, Status> {
        let mut push = PushTally::default();
        let result = self.take_push(request, &mut push).await;
        match &result {
            Ok(summary) => {
                let s = summary.get_ref();
                self.leases()
                    .credit(&push.actor_id, s.accepted_fragments, s.stale_fragments);
            }
            Err(status) => self.refused(&push.actor_id, push.fragments, status),
        }
        result
    }

    type WatchCheckpointsStream = CheckpointStream;

    async fn watch_checkpoints(
        &self,
        request: Request<WatchRequest>,
    ) -> Result<Response<Self::WatchCheckpointsStream>, Status> {
        self.watch(request).await
    }

    async fn get_job(&self, request: Request<GetJobRequest>) -> Result<Response<Job>, Status> {
        let heard = self.hear(&request.get_ref().actor_id, &request.get_ref().session)?;
        let mut job = job_to_proto(&self.shared.job.actor_job());
        job.actor_seed = heard.seed_index;
        Ok(Response::new(job))
    }

    async fn status(
        &self,
        _request: Request<StatusRequest>,
    ) -> Result<Response<StatusResponse>, Status> {
        sweep_leases(&self.shared);
        let s = self.status();
        let now = Instant::now();
        let leases = self.leases().list(now);
        let live = leases.iter().filter(|l| !l.expired).count() as u32;
        let actors = leases
            .into_iter()
            .map(|l| ActorLease {
                actor_id: l.actor_id,
                state: if l.expired { "expired" } else { "live" }.into(),
                idle_seconds: l.idle.as_secs_f64(),
                seed_index: l.seed_index,
                accepted_fragments: l.accepted_fragments,
                refused_fragments: l.refused_fragments,
                episodes: l.episodes,
                first_episode_return: l.first_episode_return.unwrap_or(0.0),
            })
            .collect::<Vec<_>>();
        Ok(Response::new(StatusResponse {
            job_id: self.shared.job.job_id.clone(),
            env_steps: s.env_steps,
            version: s.version,
            updates: s.updates,
            connected_actors: live,
            steps_per_second: s.steps_per_second,
            policy_lag: s.policy_lag,
            mean_episode_return: s.mean_episode_return,
            finished: s.finished,
            stale_fragments: s.stale_fragments,
            refused_updates: s.refused_updates,
            store_error: s.store_error.unwrap_or_default(),
            expired_actors: actors.len() as u32 - live,
            actors,
        }))
    }
}

/// What a push brought, for its accounting when it ends.
#[derive(Default)]
struct PushTally {
    actor_id: String,
    fragments: u64,
}

impl LearnerServer {
    /// Reads, checks and queues one push (all or nothing).
    async fn take_push(
        &self,
        request: Request<Streaming<RolloutFragment>>,
        push: &mut PushTally,
    ) -> Result<Response<PushSummary>, Status> {
        let mut stream = request.into_inner();
        let shared = &self.shared;
        // All or nothing: every fragment is checked as it arrives and held;
        // only when the whole stream is in and good are they queued. A
        // refused fragment (or a stream cut mid-message: an actor killed)
        // fails the call and nothing of it is used.
        let mut taken: Vec<(Slot, Fragment, Vec<EpisodeStats>)> = Vec::new();
        let (mut transitions, mut stale) = (0usize, [0u64; 2]);
        let mut was_expired = false;
        let mut lags = Vec::new();
        let batch = shared.job.ppo.update_interval;
        // A client that stops sending mid-push holds a call and its
        // fragments: after `idle_timeout` without a message the call ends.
        let idle = Duration::from_millis(shared.idle_timeout_ms.load(Ordering::Relaxed));
        loop {
            let next = tokio::time::timeout(idle, stream.message())
                .await
                .map_err(|_| {
                    Status::deadline_exceeded(format!(
                        "no message for {idle:?} in the middle of a push; the push is dropped"
                    ))
                })?;
            let Some(message) = next.map_err(wire_status)? else {
                break;
            };
            push.fragments += 1;
            if message.job_id != shared.job.job_id {
                return Err(Status::not_found(format!(
                    "unknown job {:?}: this learner runs {:?}",
                    message.job_id, shared.job.job_id
                )));
            }
            if taken.len() >= MAX_PUSH_FRAGMENTS {
                return Err(Status::invalid_argument(format!(
                    "a push carries at most {MAX_PUSH_FRAGMENTS} fragments"
                )));
            }
            if push.actor_id.is_empty() {
                push.actor_id = message.actor_id.clone();
            }
            let heard = self.hear(&message.actor_id, &message.session)?;
            was_expired |= heard.was_expired;
            let slot = parse_slot(&message.slot)?;
            let track = shared.track(slot).ok_or_else(|| {
                Status::invalid_argument(format!(
                    "job {:?} trains no adversary: fragments of slot {:?} have no learner",
                    shared.job.job_id, message.slot
                ))
            })?;
            let arch = &track.setup.architecture;
            let (fragment, episodes) =
                fragment_from_proto(message, arch.obs_dim, arch.act_dim).map_err(refusal_status)?;
            let rules = track
                .setup
                .intake_rules(track.version.load(Ordering::SeqCst));
            match rules.check(&fragment, &episodes).map_err(refusal_status)? {
                FragmentCheck::Stale => stale[slot as usize] += 1,
                FragmentCheck::Take => {
                    lags.push(
                        track
                            .version
                            .load(Ordering::SeqCst)
                            .saturating_sub(fragment.behaviour_version),
                    );
                    transitions += fragment.len();
                    if transitions > MAX_PUSH_BATCHES * batch {
                        return Err(Status::invalid_argument(format!(
                            "a push carries at most {} transitions ({MAX_PUSH_BATCHES} batches)",
                            MAX_PUSH_BATCHES * batch
                        )));
                    }
                    taken.push((slot, fragment, episodes));
                }
            }
        }
        // An actor back from an expired lease (stopped, paused, cut off)
        // with fragments too old to use: refused as a whole, so it knows
        // to fetch the newest weights before it plays again. Counted as
        // stale; nothing of the push is used.
        if was_expired && stale.iter().sum::<u64>() > 0 {
            for (slot, n) in [(Slot::Trained, stale[0]), (Slot::Adversary, stale[1])] {
                if n > 0 {
                    let _ = shared.intake.send(Intake::Stale(slot, n));
                }
            }
            // Counted before the answer, so Status agrees with it.
            let (reply_tx, reply_rx) = oneshot::channel();
            if shared.intake.send(Intake::Sync(reply_tx)).is_ok() {
                let _ = reply_rx.await;
            }
            return Err(Status::failed_precondition(format!(
                "{} fragments older than max_policy_lag allows, from an actor whose lease ran out: fetch the newest weights",
                stale[0] + stale[1]
            )));
        }
        for lag in lags {
            shared.metrics.policy_lag.observe(lag as f64);
        }
        let returns: Vec<f64> = taken
            .iter()
            .flat_map(|(_, _, episodes)| episodes.iter().map(|e| e.episode_return))
            .collect();
        if !returns.is_empty() {
            self.leases().record_episodes(&push.actor_id, &returns);
        }
        let fragments = taken.len() as u64;
        let gone = || Status::unavailable("the learner is shutting down");
        for (slot, fragment, episodes) in taken {
            shared
                .intake
                .send(Intake::Fragment(slot, fragment, episodes))
                .map_err(|_| gone())?;
        }
        for (slot, n) in [(Slot::Trained, stale[0]), (Slot::Adversary, stale[1])] {
            if n > 0 {
                shared
                    .intake
                    .send(Intake::Stale(slot, n))
                    .map_err(|_| gone())?;
            }
        }
        let (reply_tx, reply_rx) = oneshot::channel();
        shared
            .intake
            .send(Intake::Sync(reply_tx))
            .map_err(|_| Status::unavailable("the learner is shutting down"))?;
        let (learner_version, collecting, finished) = reply_rx
            .await
            .map_err(|_| Status::unavailable("the learner is shutting down"))?;
        Ok(Response::new(PushSummary {
            accepted_fragments: fragments,
            accepted_transitions: transitions as u64,
            stale_fragments: stale[0] + stale[1],
            learner_version,
            collecting,
            finished,
        }))
    }

    /// Streams `slot`'s versions, newest first.
    async fn watch(
        &self,
        request: Request<WatchRequest>,
    ) -> Result<Response<CheckpointStream>, Status> {
        // A watcher without a session (a policy server following this
        // learner) holds no lease and is not an actor; an actor's watch
        // renews its lease like any call.
        let watch = request.get_ref();
        if watch.session.is_empty() {
            super::leases::check_id(&watch.actor_id)
                .map_err(|refusal| Status::invalid_argument(refusal.to_string()))?;
        } else {
            self.hear(&watch.actor_id, &watch.session)?;
        }
        let slot = parse_slot(&request.get_ref().slot)?;
        let track = self.shared.track(slot).ok_or_else(|| {
            Status::not_found(format!(
                "job {:?} trains no adversary",
                self.shared.job.job_id
            ))
        })?;
        let name = match slot {
            Slot::Trained => "trained",
            Slot::Adversary => ADVERSARY_SLOT,
        };
        // Every new version, the newest first, until the client goes or the
        // server stops (then UNAVAILABLE, so the client knows to retry).
        let (tx, rx) = tokio::sync::mpsc::channel(2);
        let mut versions = track.checkpoints.clone();
        let stop = self.shared.stop.clone();
        tokio::spawn(async move {
            loop {
                let p = versions.borrow_and_update().clone();
                let update = CheckpointUpdate {
                    version: p.version,
                    sha256: sha256_hex(&p.bytes),
                    checkpoint: p.bytes.clone(),
                    slot: name.into(),
                };
                if tx.send(Ok(update)).await.is_err() {
                    return;
                }
                tokio::select! {
                    changed = versions.changed() => if changed.is_err() { break },
                    _ = super::stopped(stop.clone()) => break,
                    _ = tx.closed() => return,
                }
            }
            let _ = tx
                .send(Err(Status::unavailable("the learner is shutting down")))
                .await;
        });
        let stream = tokio_stream::wrappers::ReceiverStream::new(rx);
        Ok(Response::new(Box::pin(stream)))
    }
}
