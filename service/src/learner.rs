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

use std::collections::HashMap;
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
    CheckpointUpdate, GetJobRequest, Job, PushSummary, RolloutFragment, StatusRequest,
    StatusResponse, WatchRequest,
};
use tokio::sync::{oneshot, watch};
use tokio_stream::Stream;
use tonic::{Request, Response, Status, Streaming};

use super::convert::{
    ADVERSARY_SLOT, MAX_MESSAGE_BYTES, fragment_from_proto, job_to_proto, refusal_status,
    sha256_hex,
};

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
    /// Actors heard from: when last, and the seed index each was given.
    actors: Mutex<HashMap<String, (Instant, u64)>>,
    /// The next actor's seed index.
    next_actor: AtomicU64,
    /// Turns true when the server is asked to stop: open streams end.
    stop: watch::Receiver<bool>,
    /// How long a push may go without a message, in milliseconds.
    idle_timeout_ms: AtomicU64,
}

/// How long a push may go without a message, unless the learner is told
/// otherwise ([`LearnerServer::with_idle_timeout`]).
pub const PUSH_IDLE_TIMEOUT: Duration = Duration::from_secs(30);

/// Longest actor id the learner keeps.
const MAX_ACTOR_ID_BYTES: usize = 128;
/// Most actors the learner keeps track of at once.
const MAX_TRACKED_ACTORS: usize = 1024;
/// An actor not heard from for this long is forgotten (it counts as
/// connected for 30 s).
const ACTOR_EXPIRY: Duration = Duration::from_secs(300);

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
    /// Open streams end (with `UNAVAILABLE`) when `stop` turns true.
    pub fn start(
        job: JobConfig,
        core: LearnerCore,
        adversary: Option<LearnerCore>,
        stop: watch::Receiver<bool>,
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
            actors: Mutex::new(HashMap::new()),
            next_actor: AtomicU64::new(0),
            stop,
            idle_timeout_ms: AtomicU64::new(PUSH_IDLE_TIMEOUT.as_millis() as u64),
        });
        let thread_shared = shared.clone();
        std::thread::Builder::new()
            .name("learner".into())
            .spawn(move || learner_thread(core, ckpt_tx, adversary_core, intake_rx, thread_shared))
            .map_err(|e| format!("cannot start the learner thread: {e}"))?;
        Ok(LearnerServer { shared })
    }

    /// Ends a push that goes `timeout` without a message (before any call
    /// is served).
    pub fn with_idle_timeout(self, timeout: Duration) -> Self {
        self.shared
            .idle_timeout_ms
            .store(timeout.as_millis() as u64, Ordering::Relaxed);
        self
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

    /// Notes that `actor_id` was heard from. Ids are bounded in length,
    /// entries expire, and the table holds at most [`MAX_TRACKED_ACTORS`]:
    /// a client inventing ids costs the learner nothing lasting.
    fn seen(&self, actor_id: &str) -> Result<u64, Status> {
        if actor_id.len() > MAX_ACTOR_ID_BYTES {
            return Err(Status::invalid_argument(format!(
                "an actor id has at most {MAX_ACTOR_ID_BYTES} bytes, got {}",
                actor_id.len()
            )));
        }
        let mut actors = self.shared.actors.lock().unwrap_or_else(|e| e.into_inner());
        if !actors.contains_key(actor_id) && actors.len() >= MAX_TRACKED_ACTORS {
            actors.retain(|_, (last, _)| last.elapsed() < ACTOR_EXPIRY);
            if actors.len() >= MAX_TRACKED_ACTORS {
                return Err(Status::resource_exhausted(format!(
                    "the learner tracks at most {MAX_TRACKED_ACTORS} actors; try again later"
                )));
            }
        }
        let next = &self.shared.next_actor;
        let entry = actors
            .entry(actor_id.to_string())
            .or_insert_with(|| (Instant::now(), next.fetch_add(1, Ordering::Relaxed)));
        entry.0 = Instant::now();
        Ok(entry.1)
    }

    fn connected_actors(&self) -> u32 {
        self.shared
            .actors
            .lock()
            .map(|a| {
                a.values()
                    .filter(|(t, _)| t.elapsed() < Duration::from_secs(30))
                    .count() as u32
            })
            .unwrap_or(0)
    }
}

fn learner_thread(
    mut core: LearnerCore,
    checkpoints: watch::Sender<Arc<Published>>,
    mut adversary: Option<(LearnerCore, watch::Sender<Arc<Published>>)>,
    intake: std::sync::mpsc::Receiver<Intake>,
    shared: Arc<Shared>,
) {
    while let Ok(message) = intake.recv() {
        match message {
            Intake::Fragment(Slot::Trained, fragment, episodes) => {
                match core.accept(fragment, &episodes) {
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
        let mut stream = request.into_inner();
        let shared = &self.shared;
        // All or nothing: every fragment is checked as it arrives and held;
        // only when the whole stream is in and good are they queued. A
        // refused fragment (or a stream cut mid-message: an actor killed)
        // fails the call and nothing of it is used.
        let mut taken: Vec<(Slot, Fragment, Vec<EpisodeStats>)> = Vec::new();
        let (mut transitions, mut stale) = (0usize, [0u64; 2]);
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
            self.seen(&message.actor_id)?;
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

    type WatchCheckpointsStream = CheckpointStream;

    async fn watch_checkpoints(
        &self,
        request: Request<WatchRequest>,
    ) -> Result<Response<Self::WatchCheckpointsStream>, Status> {
        self.seen(&request.get_ref().actor_id)?;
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

    async fn get_job(&self, request: Request<GetJobRequest>) -> Result<Response<Job>, Status> {
        let index = self.seen(&request.get_ref().actor_id)?;
        let mut job = job_to_proto(&self.shared.job.actor_job());
        job.actor_seed = index;
        Ok(Response::new(job))
    }

    async fn status(
        &self,
        _request: Request<StatusRequest>,
    ) -> Result<Response<StatusResponse>, Status> {
        let s = self.status();
        Ok(Response::new(StatusResponse {
            job_id: self.shared.job.job_id.clone(),
            env_steps: s.env_steps,
            version: s.version,
            updates: s.updates,
            connected_actors: self.connected_actors(),
            steps_per_second: s.steps_per_second,
            policy_lag: s.policy_lag,
            mean_episode_return: s.mean_episode_return,
            finished: s.finished,
            stale_fragments: s.stale_fragments,
            refused_updates: s.refused_updates,
            store_error: s.store_error.unwrap_or_default(),
        }))
    }
}
