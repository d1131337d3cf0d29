//! The learner service: gRPC in front of the job's [`nudge_learner::LearnerCore`]s.
//!
//! One OS thread owns the core and runs PPO; handlers validate what they
//! can on their own (job, sizes, finiteness, version) and queue fragments to
//! it in order. A push stream ends with a sync message, so its summary
//! tells the actor the learner's state *after* its fragments were taken.
//! New versions go out through a `watch` channel: every subscriber gets the
//! newest checkpoint, and a slow one skips straight to the latest.
//!
//! A tandem defence job trains two policies: π_nom (the job's trained
//! slot) and π_adv (the adversary slot, served to actors by a policy
//! server that follows this learner's adversary stream). Each slot has its
//! own core, store, version, broadcast and counters, and every slot is
//! handled by the same code (`slot`); fragments say which slot they feed.
//!
//! Actors hold leases on their ids ([`crate::leases`]); the learner thread
//! sweeps them every second, so a stopped actor is noticed within a second
//! of its lease running out.
//!
//! Here: the shared state and the unary calls. The learner thread is in
//! `thread`, a slot in `slot`, the two streaming calls (push, watch) in
//! `push`.

use std::collections::BTreeMap;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nudge_core::{EpisodeStats, Fragment, Slot};
use nudge_learner::{JobConfig, JobSlot, LearnerStatus, Published};
use nudge_proto::v1::learner_service_server::{LearnerService, LearnerServiceServer};
use nudge_proto::v1::{
    ActorLease, CheckpointUpdate, GetJobRequest, Job, LeaseState, PushSummary, RolloutFragment,
    SlotStatus, StatusRequest, StatusResponse, WatchRequest,
};
use tokio::sync::{oneshot, watch};
use tokio_stream::Stream;
use tonic::{Request, Response, Status, Streaming};

mod push;
mod slot;
mod thread;

use push::PushTally;
use slot::{PolicySlot, SlotView};
use thread::{learner_thread, sweep_leases};

use crate::convert::{
    MAX_MESSAGE_BYTES, error_status, job_to_proto, slot_from_proto, slot_to_proto,
};
use crate::error::{ServiceError, invalid, io};
use crate::leases::{DEFAULT_LEASE, Heard, Leases};
use crate::metrics::{LearnerMetrics, Telemetry};
use crate::policy_server::FrozenCheckpoint;
use crate::roles::Principal;

/// What handlers queue to the learner thread.
enum Intake {
    /// A checked push, taken whole and in order (no other push's fragments
    /// come between its own); the answer says what became of it, once
    /// every slot's store has taken its updates.
    Push(QueuedPush, oneshot::Sender<SyncReply>),
    /// Fragments of a push too old to use (counted, not used).
    Stale(Slot, u64),
    /// Answer once everything queued before has been taken (and every
    /// slot's store has taken its updates).
    Sync(oneshot::Sender<SyncReply>),
}

/// A push's fragments for the learner thread.
struct QueuedPush {
    /// Who sent it (the actor id its fragments are blamed on).
    actor_id: String,
    /// Its fragments, in order, each with its slot and the episodes that
    /// ended in it.
    fragments: Vec<(Slot, Fragment, Vec<EpisodeStats>)>,
    /// Its fragments found too old to use at intake, per slot.
    stale: BTreeMap<Slot, u64>,
}

/// The learner's state after a push, and what became of the push, for
/// its summary.
#[derive(Clone, Copy, Debug, Default)]
struct SyncReply {
    /// The trained slot's newest published version.
    version: u64,
    /// Whether it still gathers transitions for that version.
    collecting: bool,
    /// Whether the job's step budget is spent.
    finished: bool,
    /// The push's fragments that went into a batch.
    taken_fragments: u64,
    /// Their transitions.
    taken_transitions: u64,
    /// The push's fragments too old to use: at intake, or because a batch
    /// completed (a new version) before them in the same push.
    stale_fragments: u64,
}

/// State the handlers share.
struct Shared {
    job: JobConfig,
    /// The job's frozen policy as its file holds it (the victim, a fixed
    /// attacker), streamed to policy servers that follow the frozen slot.
    frozen: Option<watch::Sender<Arc<Published>>>,
    /// Every slot the job trains, the trained one first.
    slots: Vec<Arc<SlotView>>,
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
    /// Places for pushes being read ([`MAX_CONCURRENT_PUSHES`]).
    pushes: Arc<tokio::sync::Semaphore>,
    /// Places for checkpoint streams ([`MAX_WATCHERS`]).
    watchers: Arc<tokio::sync::Semaphore>,
    /// Set (once) when the learner thread stopped for good: another
    /// learner took a store over. The process must exit non-zero.
    failure: watch::Sender<Option<String>>,
    /// Whether every store's lock could be refreshed (`/readyz`).
    lock_ready: crate::metrics::Readiness,
    /// Live actors against the job's plan, as last said.
    plan_note: Mutex<thread::PlanNote>,
}

/// How long a push may go without a message, unless the learner is told
/// otherwise ([`LearnerServer::with_idle_timeout`]).
pub const PUSH_IDLE_TIMEOUT: Duration = Duration::from_secs(30);

/// How often the learner thread looks for leases that ran out.
const LEASE_SWEEP: Duration = Duration::from_secs(1);

/// Most fragments one push may carry.
const MAX_PUSH_FRAGMENTS: usize = 65_536;
/// Most pushes read at once: a push at its maximum holds about 18 MB while
/// it is read and checked, so this bounds that memory near 600 MB. A push
/// beyond it is refused with `RESOURCE_EXHAUSTED` (its actor reconnects
/// and plays its round again).
pub const MAX_CONCURRENT_PUSHES: usize = 32;
/// Most checkpoint streams served at once (each holds a bounded buffer of
/// two versions; a slow watcher is sent the newest, not a queue).
pub const MAX_WATCHERS: usize = 512;
/// Most transitions one push may carry, in update batches (an actor with
/// more env copies than the job planned for sends more than one batch a
/// round).
const MAX_PUSH_BATCHES: usize = 64;

impl Shared {
    fn slot(&self, slot: Slot) -> Option<&SlotView> {
        self.slots.iter().find(|s| s.slot == slot).map(|s| &**s)
    }
}

/// A slot on the wire.
fn parse_slot(slot: i32) -> Result<Slot, ServiceError> {
    slot_from_proto(slot)
}

/// The `LearnerService` implementation (cheap to clone).
#[derive(Clone)]
pub struct LearnerServer {
    shared: Arc<Shared>,
}

impl LearnerServer {
    /// Starts the learner thread around the job's opened `slots` (the
    /// trained one first; for tandem defence jobs π_adv's too). Open
    /// streams end (with `UNAVAILABLE`) when `stop` turns true. What it
    /// counts goes to `telemetry`'s learner metrics.
    pub fn start(
        job: JobConfig,
        slots: Vec<JobSlot>,
        stop: watch::Receiver<bool>,
        telemetry: &Telemetry,
    ) -> Result<Self, ServiceError> {
        if slots.first().is_none_or(|s| s.slot != Slot::Trained) {
            return Err(invalid("a learner needs the job's trained slot first"));
        }
        let (intake_tx, intake_rx) = std::sync::mpsc::channel::<Intake>();
        let metrics = telemetry.learner();
        let (policies, views): (Vec<PolicySlot>, Vec<Arc<SlotView>>) = slots
            .into_iter()
            .map(|opened| PolicySlot::new(opened, &metrics))
            .unzip();
        // The frozen policy the job's policy server serves, read and
        // checked now: a job naming a missing or wrong victim does not
        // start, rather than leave its actors waiting on a policy server.
        let frozen = FrozenCheckpoint::of_job(&job)?.map(|f| {
            watch::channel(Arc::new(Published {
                version: f.policy.version,
                bytes: f.bytes,
            }))
            .0
        });
        // The seed book lives in the trained slot's store.
        let leases = Leases::kept_in(DEFAULT_LEASE, &job.store())
            .map_err(|e| invalid(format!("the actors' seed book: {e}")))?;
        let shared = Arc::new(Shared {
            slots: views,
            frozen,
            job,
            intake: intake_tx,
            leases: Mutex::new(leases),
            metrics,
            stop,
            idle_timeout_ms: AtomicU64::new(PUSH_IDLE_TIMEOUT.as_millis() as u64),
            thread: Mutex::new(None),
            pushes: Arc::new(tokio::sync::Semaphore::new(MAX_CONCURRENT_PUSHES)),
            watchers: Arc::new(tokio::sync::Semaphore::new(MAX_WATCHERS)),
            failure: watch::channel(None).0,
            lock_ready: telemetry.readiness("learner store lock"),
            plan_note: Mutex::new(thread::PlanNote::default()),
        });
        shared
            .metrics
            .planned_actors
            .set(i64::try_from(shared.job.actors).unwrap_or(i64::MAX));
        shared.lock_ready.set(true);
        let thread_shared = shared.clone();
        let thread = std::thread::Builder::new()
            .name("learner".into())
            .spawn(move || learner_thread(policies, intake_rx, thread_shared))
            .map_err(io("cannot start the learner thread"))?;
        if let Ok(mut t) = shared.thread.lock() {
            *t = Some(thread);
        }
        Ok(LearnerServer { shared })
    }

    /// Why the learner stopped working for good (another learner took its
    /// store over), once it has: the server should stop and the process
    /// exit non-zero, so that an orchestrator restarts it.
    pub fn failure(&self) -> Option<String> {
        self.shared.failure.borrow().clone()
    }

    /// Turns `Some` when [`LearnerServer::failure`] does.
    pub fn failures(&self) -> watch::Receiver<Option<String>> {
        self.shared.failure.subscribe()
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
        self.leases().set_lease(lease);
        self
    }

    fn leases(&self) -> std::sync::MutexGuard<'_, Leases> {
        self.shared.leases.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// `slot`'s newest checkpoint, when the job trains that slot (in a
    /// tandem job, π_adv's is what a policy server starts from).
    pub fn checkpoint(&self, slot: Slot) -> Option<Arc<Published>> {
        self.shared
            .slot(slot)
            .map(|s| s.checkpoints.borrow().clone())
    }

    /// The trained slot's counters as of its last update.
    pub fn status(&self) -> LearnerStatus {
        self.shared
            .slot(Slot::Trained)
            .map(SlotView::status)
            .unwrap_or_default()
    }

    /// Every slot's counters, the trained one first.
    pub fn slot_statuses(&self) -> Vec<(Slot, LearnerStatus)> {
        self.shared
            .slots
            .iter()
            .map(|s| (s.slot, s.status()))
            .collect()
    }

    /// The tonic service, with message sizes bounded.
    pub fn into_service(self) -> LearnerServiceServer<LearnerServer> {
        LearnerServiceServer::new(self)
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES)
    }

    /// Notes a call from `actor_id` in `session`, made with the
    /// credential `identity` names (renewing its lease).
    fn hear(&self, actor_id: &str, session: &str, identity: &str) -> Result<Heard, ServiceError> {
        Ok(self
            .leases()
            .hear(actor_id, session, identity, Instant::now())?)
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

type CheckpointStream = Pin<Box<dyn Stream<Item = Result<CheckpointUpdate, Status>> + Send>>;

#[tonic::async_trait]
impl LearnerService for LearnerServer {
    async fn push_rollouts(
        &self,
        request: Request<Streaming<RolloutFragment>>,
    ) -> Result<Response<PushSummary>, Status> {
        let mut push = PushTally::default();
        match self.take_push(request, &mut push).await {
            Ok(summary) => {
                let s = summary.get_ref();
                self.leases()
                    .credit(&push.actor_id, s.accepted_fragments, s.stale_fragments);
                Ok(summary)
            }
            Err(e) => {
                let status = error_status(e);
                self.refused(&push.actor_id, push.fragments, &status);
                Err(status)
            }
        }
    }

    type WatchCheckpointsStream = CheckpointStream;

    async fn watch_checkpoints(
        &self,
        request: Request<WatchRequest>,
    ) -> Result<Response<Self::WatchCheckpointsStream>, Status> {
        self.watch(request).await.map_err(error_status)
    }

    async fn get_job(&self, request: Request<GetJobRequest>) -> Result<Response<Job>, Status> {
        let mut job = job_to_proto(&self.shared.job.actor_job());
        let asked = request.get_ref();
        if asked.session.is_empty() {
            // A follower (a policy server asking what to serve) is no
            // actor: it claims no id, holds no lease, gets no seed.
            crate::leases::check_id(&asked.actor_id).map_err(error_status)?;
        } else {
            let identity = Principal::of(request.extensions()).identity;
            let heard = self
                .hear(&asked.actor_id, &asked.session, &identity)
                .map_err(error_status)?;
            job.actor_seed = heard.seed_index;
        }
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
                state: if l.expired {
                    LeaseState::Expired
                } else {
                    LeaseState::Live
                } as i32,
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
            poisoned_fragments: s.poisoned_fragments,
            store_error: s.store_error.unwrap_or_default(),
            lock_error: s.lock_error.unwrap_or_default(),
            expired_actors: actors.len() as u32 - live,
            actors,
            slots: self
                .slot_statuses()
                .into_iter()
                .map(|(slot, s)| SlotStatus {
                    slot: slot_to_proto(slot) as i32,
                    version: s.version,
                    updates: s.updates,
                    env_steps: s.env_steps,
                    stale_fragments: s.stale_fragments,
                    refused_updates: s.refused_updates,
                    poisoned_fragments: s.poisoned_fragments,
                    store_error: s.store_error.unwrap_or_default(),
                    lock_error: s.lock_error.unwrap_or_default(),
                    policy_lag: s.policy_lag,
                    mean_episode_return: s.mean_episode_return,
                })
                .collect(),
        }))
    }
}
