//! The learner service: gRPC in front of [`LearnerCore`].
//!
//! One OS thread owns the core and runs PPO; handlers validate what they
//! can on their own (job, sizes, finiteness, version) and queue fragments to
//! it in order. A push stream ends with a sync message, so its summary
//! tells the actor the learner's state *after* its fragments were taken.
//! New versions go out through a `watch` channel: every subscriber gets the
//! newest checkpoint, and a slow one skips straight to the latest.

use std::collections::HashMap;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nudge_learner::{
    EpisodeStats, Fragment, LearnerCore, LearnerStatus, Published, check_fragment,
};
use nudge_policy::Architecture;
use nudge_proto::v1::learner_service_server::{LearnerService, LearnerServiceServer};
use nudge_proto::v1::{
    CheckpointUpdate, GetJobRequest, Job, PushSummary, RolloutFragment, StatusRequest,
    StatusResponse, WatchRequest,
};
use tokio::sync::{oneshot, watch};
use tokio_stream::{Stream, StreamExt};
use tonic::{Request, Response, Status, Streaming};

use super::convert::{MAX_MESSAGE_BYTES, fragment_from_proto, refusal_status, sha256_hex};
use super::job::JobConfig;

/// What handlers queue to the learner thread.
enum Intake {
    Fragment(Fragment, Vec<EpisodeStats>),
    /// Answer once everything queued before has been taken.
    Sync(oneshot::Sender<(u64, bool, bool)>),
}

/// State the handlers share.
struct Shared {
    job: JobConfig,
    architecture: Architecture,
    version: AtomicU64,
    status: Mutex<LearnerStatus>,
    intake: std::sync::mpsc::Sender<Intake>,
    checkpoints: watch::Receiver<Arc<Published>>,
    actors: Mutex<HashMap<String, Instant>>,
}

/// The `LearnerService` implementation (cheap to clone).
#[derive(Clone)]
pub struct LearnerServer {
    shared: Arc<Shared>,
}

impl LearnerServer {
    /// Starts the learner thread around `core`.
    pub fn start(job: JobConfig, core: LearnerCore) -> Result<Self, String> {
        let architecture = job.architecture()?;
        let (intake_tx, intake_rx) = std::sync::mpsc::channel::<Intake>();
        let (ckpt_tx, ckpt_rx) = watch::channel(Arc::new(core.current().clone()));
        let shared = Arc::new(Shared {
            version: AtomicU64::new(core.current().version),
            status: Mutex::new(core.status().clone()),
            job,
            architecture,
            intake: intake_tx,
            checkpoints: ckpt_rx,
            actors: Mutex::new(HashMap::new()),
        });
        let thread_shared = shared.clone();
        std::thread::Builder::new()
            .name("learner".into())
            .spawn(move || learner_thread(core, intake_rx, ckpt_tx, thread_shared))
            .map_err(|e| format!("cannot start the learner thread: {e}"))?;
        Ok(LearnerServer { shared })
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

    fn seen(&self, actor_id: &str) {
        if let Ok(mut a) = self.shared.actors.lock() {
            a.insert(actor_id.to_string(), Instant::now());
        }
    }

    fn connected_actors(&self) -> u32 {
        self.shared
            .actors
            .lock()
            .map(|a| {
                a.values()
                    .filter(|t| t.elapsed() < Duration::from_secs(30))
                    .count() as u32
            })
            .unwrap_or(0)
    }
}

fn learner_thread(
    mut core: LearnerCore,
    intake: std::sync::mpsc::Receiver<Intake>,
    checkpoints: watch::Sender<Arc<Published>>,
    shared: Arc<Shared>,
) {
    while let Ok(message) = intake.recv() {
        match message {
            Intake::Fragment(fragment, episodes) => match core.accept(fragment, &episodes) {
                Ok(Some(published)) => {
                    shared.version.store(published.version, Ordering::SeqCst);
                    if let Ok(mut s) = shared.status.lock() {
                        *s = core.status().clone();
                    }
                    // The checkpoint is on disk before anyone hears of it.
                    let _ = checkpoints.send(Arc::new(published));
                }
                Ok(None) => {
                    if let Ok(mut s) = shared.status.lock() {
                        s.stale_fragments = core.status().stale_fragments;
                    }
                }
                Err(e) => tracing::error!("learner update failed: {e}"),
            },
            Intake::Sync(reply) => {
                let s = core.status();
                let _ = reply.send((s.version, core.collecting(), s.finished));
            }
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
        let (mut fragments, mut transitions) = (0u64, 0u64);
        let shared = &self.shared;
        let arch = &shared.architecture;
        // A stream cut mid-message (an actor killed) ends with an error here;
        // the fragments already taken stay taken, the partial one is lost.
        while let Some(message) = stream.message().await? {
            if message.job_id != shared.job.job_id {
                return Err(Status::not_found(format!(
                    "unknown job {:?}: this learner runs {:?}",
                    message.job_id, shared.job.job_id
                )));
            }
            self.seen(&message.actor_id);
            let (fragment, episodes) =
                fragment_from_proto(message, arch.obs_dim, arch.act_dim).map_err(refusal_status)?;
            check_fragment(arch, shared.version.load(Ordering::SeqCst), &fragment)
                .map_err(refusal_status)?;
            fragments += 1;
            transitions += fragment.len() as u64;
            shared
                .intake
                .send(Intake::Fragment(fragment, episodes))
                .map_err(|_| Status::unavailable("the learner is shutting down"))?;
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
            accepted_transitions: transitions,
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
        self.seen(&request.get_ref().actor_id);
        let stream =
            tokio_stream::wrappers::WatchStream::new(self.shared.checkpoints.clone()).map(|p| {
                Ok(CheckpointUpdate {
                    version: p.version,
                    sha256: sha256_hex(&p.bytes),
                    checkpoint: p.bytes.clone(),
                    slot: "trained".into(),
                })
            });
        Ok(Response::new(Box::pin(stream)))
    }

    async fn get_job(&self, request: Request<GetJobRequest>) -> Result<Response<Job>, Status> {
        self.seen(&request.get_ref().actor_id);
        Ok(Response::new(self.shared.job.to_proto()))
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
        }))
    }
}
