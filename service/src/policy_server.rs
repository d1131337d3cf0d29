//! The policy server: a frozen policy answering batched `Act` calls.
//!
//! The served policy sits behind an `RwLock<Arc<..>>`: a call clones the
//! `Arc` and computes without holding the lock, so swapping in a newer
//! version (from a newer file, or from a learner's checkpoint stream) never
//! drops or stalls a call. Inference workspaces are pooled, so a call
//! allocates only the response it sends.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, SystemTime};

use nudge_core::{FrozenPolicy, Role};
use nudge_learner::JobConfig;
use nudge_policy::{ActMode, ActWorkspace, ActorCritic, Checkpoint};
use nudge_proto::v1::policy_service_server::{PolicyService, PolicyServiceServer};
use nudge_proto::v1::{ActRequest, ActResponse, DescribeRequest, DescribeResponse};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use tokio::sync::Semaphore;
use tonic::{Request, Response, Status};

use super::client::Follow;
use super::convert::{MAX_MESSAGE_BYTES, error_status, robot_to_proto, role_to_proto};
use super::metrics::{PolicyMetrics, Telemetry};
use super::security::ClientSecurity;
use crate::error::{ServiceError, invalid, unavailable};

/// Largest batch one `Act` call may carry.
pub const MAX_ACT_BATCH: usize = 65_536;

/// A policy being served, with what `Describe` reports.
pub struct ServedPolicy {
    /// The networks.
    pub model: ActorCritic,
    /// Its version.
    pub version: u64,
    /// A π_nom or a π_adv.
    pub role: Role,
    /// The run it came from.
    pub run_id: String,
    /// The robot it drives, when the checkpoint names one.
    pub robot: Option<nudge_core::Robot>,
}

impl ServedPolicy {
    /// Loads a checkpoint file.
    pub fn load(path: &Path) -> Result<Self, ServiceError> {
        Ok(Self::from_checkpoint(Checkpoint::load(path)?))
    }

    /// Reads checkpoint bytes (`source` names them in errors).
    pub fn from_bytes(bytes: &[u8], source: &str) -> Result<Self, ServiceError> {
        Ok(Self::from_checkpoint(Checkpoint::from_bytes(
            bytes, source,
        )?))
    }

    /// What a checkpoint serves.
    pub fn from_checkpoint(c: Checkpoint) -> Self {
        ServedPolicy {
            model: c.model,
            version: c.meta.version,
            role: c.meta.role,
            run_id: c.meta.run_id,
            robot: c.meta.robot,
        }
    }
}

/// A job's frozen policy (its victim, or a fixed attacker), read once from
/// the file its job file names, as the learner streams it to policy
/// servers (`WatchCheckpoints` for the frozen slot) and the embedded path
/// serves it.
pub struct FrozenCheckpoint {
    /// The file's bytes, streamed as they are.
    pub bytes: Vec<u8>,
    /// What they serve.
    pub policy: ServedPolicy,
}

impl FrozenCheckpoint {
    /// The frozen policy of `job`, loaded and checked against the job's
    /// shape; `None` when the job needs none (or, in tandem, follows the
    /// learner's π_adv). A file missing, unreadable, larger than a
    /// checkpoint message may be, or of the wrong width is a one-line
    /// error naming it.
    pub fn of_job(job: &JobConfig) -> Result<Option<Self>, ServiceError> {
        let frozen = match job.kind.frozen_policy() {
            None | Some(FrozenPolicy::LearningAttacker) => return Ok(None),
            Some(f @ FrozenPolicy::Victim) => (job.victim.clone(), f),
            Some(f @ FrozenPolicy::Attacker) => (job.attacker.clone(), f),
        };
        let (Some(path), f) = frozen else {
            return Err(invalid(format!(
                "this job needs its {}",
                frozen.1.describe()
            )));
        };
        let shown = path.display();
        let mut bytes = Vec::new();
        std::fs::File::open(&path)
            .and_then(|file| {
                use std::io::Read;
                file.take(MAX_MESSAGE_BYTES as u64 + 1)
                    .read_to_end(&mut bytes)
            })
            .map_err(|e| invalid(format!("the {} {shown}: cannot read: {e}", f.describe())))?;
        if bytes.len() > MAX_MESSAGE_BYTES {
            return Err(invalid(format!(
                "the {} {shown}: more than {MAX_MESSAGE_BYTES} bytes, larger than a checkpoint may be",
                f.describe()
            )));
        }
        let policy = ServedPolicy::from_bytes(&bytes, &shown.to_string())?;
        if policy.model.obs_dim() != f.obs_dim() {
            return Err(invalid(format!(
                "the {} {shown} reads {} values, this job needs {}",
                f.describe(),
                policy.model.obs_dim(),
                f.obs_dim()
            )));
        }
        Ok(Some(FrozenCheckpoint { bytes, policy }))
    }
}

/// The `PolicyService` implementation.
#[derive(Clone)]
pub struct PolicyServer {
    current: Arc<RwLock<Arc<ServedPolicy>>>,
    /// Idle inference workspaces: a call takes one (or makes one when all
    /// are busy) and gives it back, so concurrent calls never share one
    /// and the steady state allocates no buffers.
    workspaces: Arc<Mutex<Vec<ActWorkspace>>>,
    /// Swaps refused for their shape.
    refused_swaps: Arc<std::sync::atomic::AtomicU64>,
    /// Largest batch a call may carry.
    max_batch: usize,
    /// Threads computing batches of more than [`SMALL_BATCH`] rows.
    large_lane: Arc<Semaphore>,
    metrics: PolicyMetrics,
}

/// Batches up to this many rows are computed on the async worker that
/// received them (an actor asks for one row per env copy); larger ones on
/// the blocking pool.
pub const SMALL_BATCH: usize = 1024;

/// Actions and log-probabilities for one checked call, with a pooled
/// workspace.
fn infer(
    policy: &ServedPolicy,
    req: &ActRequest,
    batch: usize,
    workspaces: &Mutex<Vec<ActWorkspace>>,
) -> (Vec<f32>, Vec<f32>) {
    let act_dim = policy.model.act_dim();
    let mut actions = vec![0.0f32; batch * act_dim];
    let mut log_probs = vec![0.0f32; batch];
    let mut ws = workspaces
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .pop()
        .unwrap_or_default();
    let mut rng = Pcg64Mcg::seed_from_u64(req.seed);
    policy.model.act(
        &req.observations,
        batch,
        ActMode::deterministic(req.deterministic),
        &mut rng,
        &mut actions,
        &mut log_probs,
        None,
        &mut ws,
    );
    workspaces
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(ws);
    (actions, log_probs)
}

impl PolicyServer {
    /// Serves `policy`, counting in `telemetry`'s policy-server metrics.
    pub fn new(policy: ServedPolicy, telemetry: &Telemetry) -> Self {
        // Large batches may take all cores but one, which stays with the
        // async workers and the small calls.
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        let metrics = telemetry.policy();
        metrics
            .version
            .set(i64::try_from(policy.version).unwrap_or(i64::MAX));
        PolicyServer {
            current: Arc::new(RwLock::new(Arc::new(policy))),
            workspaces: Arc::new(Mutex::new(Vec::new())),
            refused_swaps: Arc::new(std::sync::atomic::AtomicU64::new(0)),
            max_batch: MAX_ACT_BATCH,
            large_lane: Arc::new(Semaphore::new(cores.saturating_sub(1).max(1))),
            metrics,
        }
    }

    /// `policy` in place of the one served, counted.
    fn put(&self, guard: &mut Arc<ServedPolicy>, policy: ServedPolicy) {
        self.metrics
            .version
            .set(i64::try_from(policy.version).unwrap_or(i64::MAX));
        self.metrics.swaps.inc();
        *guard = Arc::new(policy);
    }

    /// Refuses calls of more than `max_batch` rows (at most [`MAX_ACT_BATCH`]).
    pub fn with_max_batch(mut self, max_batch: usize) -> Self {
        self.max_batch = max_batch.clamp(1, MAX_ACT_BATCH);
        self
    }

    /// The policy being served now.
    pub fn current(&self) -> Arc<ServedPolicy> {
        self.current
            .read()
            .map(|p| p.clone())
            .unwrap_or_else(|e| e.into_inner().clone())
    }

    /// Swaps in a newer policy; calls in flight finish with the old one. A
    /// policy of another shape (observation or action width, robot) is
    /// refused, counted and the old one kept: its clients were built for
    /// what it serves.
    pub fn swap(&self, policy: ServedPolicy) -> Result<(), ServiceError> {
        let mut guard = self.current.write().unwrap_or_else(|e| e.into_inner());
        let (old, new) = (&guard.model, &policy.model);
        if (old.obs_dim(), old.act_dim()) != (new.obs_dim(), new.act_dim())
            || (guard.robot.is_some() && policy.robot != guard.robot)
        {
            self.refused_swaps
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            self.metrics.refused_swaps.inc();
            return Err(invalid(format!(
                "version {} reads {} and writes {} values for {:?}; this server serves {} and {} for {:?}: kept the old version",
                policy.version,
                new.obs_dim(),
                new.act_dim(),
                policy.robot,
                old.obs_dim(),
                old.act_dim(),
                guard.robot
            )));
        }
        self.put(&mut guard, policy);
        Ok(())
    }

    /// Serves `policy` from now on, whatever its shape (said at INFO when
    /// it changes: the learner's job did).
    fn replace(&self, policy: ServedPolicy) {
        let mut guard = self.current.write().unwrap_or_else(|e| e.into_inner());
        let (old, new) = (&guard.model, &policy.model);
        if (old.obs_dim(), old.act_dim(), guard.role) != (new.obs_dim(), new.act_dim(), policy.role)
        {
            tracing::info!(
                "policy server: the learner's job needs a {} reading {} values (version {}); serving it",
                policy.role,
                new.obs_dim(),
                policy.version
            );
        }
        self.put(&mut guard, policy);
    }

    /// Swaps refused for their shape so far.
    pub fn refused_swaps(&self) -> u64 {
        self.refused_swaps
            .load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The tonic service, with message sizes bounded.
    pub fn into_service(self) -> PolicyServiceServer<PolicyServer> {
        PolicyServiceServer::new(self)
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES)
    }

    /// Reloads from `path` whenever its modification time changes (checked
    /// every `period`); a file that fails to load is reported and skipped,
    /// the old version keeps serving.
    pub fn watch_file(&self, path: PathBuf, period: Duration) -> tokio::task::JoinHandle<()> {
        let server = self.clone();
        tokio::spawn(async move {
            let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
            let mut seen: Option<SystemTime> = modified(&path);
            loop {
                tokio::time::sleep(period).await;
                let now = modified(&path);
                if now.is_some() && now != seen {
                    seen = now;
                    match ServedPolicy::load(&path) {
                        Ok(p) => {
                            tracing::info!(
                                version = p.version,
                                "policy server: reloaded {}",
                                path.display()
                            );
                            if let Err(e) = server.swap(p) {
                                tracing::warn!("policy server: refused {}: {e}", path.display());
                            }
                        }
                        Err(e) => tracing::warn!("policy server: keeping the old version: {e}"),
                    }
                }
            }
        })
    }

    /// Follows the learner at `url` (see [`Follow`]) and serves each
    /// version it sends: the first of every stream (the learner's current
    /// policy, perhaps of another job after a reconnection) and every
    /// newer one after it. Following the job ([`Follow::Job`]), the first
    /// of a stream is served whatever its shape: the learner's job decides
    /// what this server serves, and a learner restarted on another job
    /// (an adversary job after a nominal one) needs another policy.
    /// Following one stream, a policy of another shape is refused and
    /// kept out.
    pub fn follow_learner(
        &self,
        url: String,
        follow: Follow,
        security: ClientSecurity,
        stop: tokio::sync::watch::Receiver<bool>,
    ) -> tokio::task::JoinHandle<()> {
        let server = self.clone();
        // No session: a policy server follows, it holds no actor lease (and
        // several may follow one learner under this id).
        let watcher = crate::client::Watcher {
            id: format!("policy-server-{}", follow.name()),
            session: String::new(),
            security,
        };
        crate::client::follow_checkpoints(url, watcher, follow, stop, move |version, c, first| {
            let policy = ServedPolicy::from_checkpoint(c);
            if first && follow == Follow::Job {
                server.replace(policy);
            } else if (first || version > server.current().version || version == 0)
                && let Err(e) = server.swap(policy)
            {
                tracing::warn!("policy server: refused a broadcast version: {e}");
            }
        })
    }
}

#[tonic::async_trait]
impl PolicyService for PolicyServer {
    async fn act(&self, request: Request<ActRequest>) -> Result<Response<ActResponse>, Status> {
        let began = std::time::Instant::now();
        let req = request.into_inner();
        let policy = self.current();
        let obs_dim = policy.model.obs_dim();
        let batch = req.batch as usize;
        if batch == 0 || batch > self.max_batch {
            return Err(error_status(invalid(format!(
                "batch must be in 1..={}, got {batch}",
                self.max_batch
            ))));
        }
        if req.observations.len() != batch * obs_dim {
            return Err(error_status(invalid(format!(
                "{} observation values for a batch of {batch}: this policy reads {obs_dim} per row",
                req.observations.len()
            ))));
        }
        if let Some(i) = req.observations.iter().position(|v| !v.is_finite()) {
            return Err(error_status(invalid(format!(
                "observation value {i} (row {}, column {}) is not finite",
                i / obs_dim,
                i % obs_dim
            ))));
        }
        // Small batches (an actor's one row per env copy) are computed
        // right here: a few microseconds, cheaper than a thread handoff.
        // Large ones run on the blocking pool, at most `large_lane` at once,
        // so a flood of maximum batches cannot take the async workers that
        // carry every other call, nor more cores than the lane allows.
        let version = policy.version;
        let (actions, log_probs) =
            if batch <= SMALL_BATCH {
                infer(&policy, &req, batch, &self.workspaces)
            } else {
                let permit =
                    self.large_lane.clone().acquire_owned().await.map_err(|_| {
                        error_status(unavailable("the policy server is shutting down"))
                    })?;
                let workspaces = self.workspaces.clone();
                tokio::task::spawn_blocking(move || {
                    let _permit = permit;
                    infer(&policy, &req, batch, &workspaces)
                })
                .await
                .map_err(|e| error_status(ServiceError::Task(format!("inference task: {e}"))))?
            };
        self.metrics.act_rows.inc_by(batch as u64);
        self.metrics
            .act_seconds
            .observe(began.elapsed().as_secs_f64());
        Ok(Response::new(ActResponse {
            actions,
            policy_version: version,
            log_probs,
        }))
    }

    async fn describe(
        &self,
        _request: Request<DescribeRequest>,
    ) -> Result<Response<DescribeResponse>, Status> {
        let p = self.current();
        Ok(Response::new(DescribeResponse {
            role: role_to_proto(p.role) as i32,
            obs_dim: p.model.obs_dim() as u32,
            act_dim: p.model.act_dim() as u32,
            version: p.version,
            run_id: p.run_id.clone(),
            robot: p.robot.map_or(0, |r| robot_to_proto(r) as i32),
        }))
    }
}
