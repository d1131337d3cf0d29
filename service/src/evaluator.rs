//! The evaluator role: `EvaluationService.Evaluate` over the one attack
//! protocol of `nudge-actor` ([`nudge_actor::AttackEvaluation`]).
//!
//! A request names its policies by path, by run and version in the
//! evaluator's runs folder, or carries the checkpoint's bytes. The work runs
//! on a blocking thread; progress flows back through a channel, and when
//! the client goes away (the channel closes) the progress callback says
//! stop, so a cancelled call stops the work within a few steps.
//!
//! The report is the protocol's own ([`nudge_actor::EvaluationReport`]),
//! sent as its wire form, so `nudge eval remote` prints what `nudge eval
//! attack` prints.

use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::Arc;

use nudge_actor::detection::{DetectionSummary, run_detected};
use nudge_actor::{ActorError, AttackEvaluation, Attacker, Baseline, PAPER_SEPARATIONS};
use nudge_core::{Budget, Protocol, Robot, StoreLayout, Variant};
use nudge_detect::Detector;
use nudge_policy::{ActMode, Checkpoint};
use nudge_proto::v1;
use nudge_proto::v1::evaluation_service_server::{EvaluationService, EvaluationServiceServer};
use tokio::sync::{Semaphore, mpsc};
use tokio_stream::Stream;
use tonic::{Request, Response, Status};

use super::convert::{
    MAX_MESSAGE_BYTES, baseline_from_proto, budget_from_proto, error_status, protocol_from_proto,
    report_to_proto, robot_from_proto,
};
use super::metrics::{EvaluatorMetrics, Telemetry};
use crate::ServiceError;

/// The largest checkpoint the evaluator reads, from a file or as bytes
/// (a checkpoint of the largest networks is about 200 kB).
pub const MAX_CHECKPOINT_BYTES: u64 = 16 << 20;
/// The most d_G one request may ask for.
pub const MAX_SEPARATIONS: usize = 16;
/// The most env steps one request may ask for (d_G × episodes × steps).
pub const MAX_REQUEST_STEPS: u64 = 100_000_000;

/// The `EvaluationService` implementation.
#[derive(Clone)]
pub struct EvaluatorServer {
    /// Where `StoreVersion.run` folders live.
    runs: PathBuf,
    /// Folders `path:` sources may name (resolved at each request: a runs
    /// folder may appear after the evaluator starts).
    allowed: Arc<Vec<PathBuf>>,
    /// One permit per evaluation allowed to run at once.
    running: Arc<Semaphore>,
    max_running: usize,
    metrics: EvaluatorMetrics,
}

impl EvaluatorServer {
    /// Resolves store references under `runs`; `path:` sources may name
    /// files under `allowed` (and under `runs`); at most `max_running`
    /// evaluations run at once; counts go to `telemetry`.
    pub fn new(
        runs: PathBuf,
        allowed: &[PathBuf],
        max_running: usize,
        telemetry: &Telemetry,
    ) -> Self {
        let allowed = std::iter::once(&runs).chain(allowed).cloned().collect();
        let max_running = max_running.max(1);
        let metrics = telemetry.evaluator();
        metrics
            .capacity
            .set(i64::try_from(max_running).unwrap_or(i64::MAX));
        EvaluatorServer {
            runs,
            allowed: Arc::new(allowed),
            running: Arc::new(Semaphore::new(max_running)),
            max_running,
            metrics,
        }
    }

    fn count(&self, outcome: &'static str) {
        count(&self.metrics, outcome);
    }

    /// The tonic service, with message sizes bounded.
    pub fn into_service(self) -> EvaluationServiceServer<EvaluatorServer> {
        EvaluationServiceServer::new(self)
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES)
    }
}

/// `path`, symlinks resolved, if it is a file inside one of `allowed`
/// (whose own symlinks are resolved too).
fn confined(path: &Path, allowed: &[PathBuf]) -> Option<PathBuf> {
    let real = std::fs::canonicalize(path).ok()?;
    let inside = allowed
        .iter()
        .filter_map(|dir| std::fs::canonicalize(dir).ok())
        .any(|dir| real.starts_with(dir));
    (real.is_file() && inside).then_some(real)
}

/// Reads a checkpoint file of at most [`MAX_CHECKPOINT_BYTES`].
fn read_checkpoint(path: &Path, what: &str) -> Result<Checkpoint, ServiceError> {
    let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    if size > MAX_CHECKPOINT_BYTES {
        return Err(ServiceError::Invalid(format!(
            "the {what} checkpoint is {size} bytes; the evaluator reads at most {MAX_CHECKPOINT_BYTES}"
        )));
    }
    Ok(Checkpoint::load(path)?)
}

/// A store run's name must be a plain folder name: no path, no dot first.
fn check_run_name(run: &str) -> Result<(), ServiceError> {
    let plain = !run.is_empty()
        && run
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        && !run.starts_with('.');
    if plain {
        Ok(())
    } else {
        Err(ServiceError::Invalid(format!(
            "run name {run:?} must be a plain folder name (letters, digits, - _ .)"
        )))
    }
}

/// Loads the checkpoint a source names. A `path:` outside the allowed
/// folders, a missing file and a missing run are one and the same
/// `NOT_FOUND` (the evaluator tells nothing about files it does not
/// serve); unreadable bytes and bad names are `INVALID_ARGUMENT`.
fn load_source(
    source: &v1::PolicySource,
    runs: &Path,
    allowed: &[PathBuf],
    what: &str,
) -> Result<Checkpoint, ServiceError> {
    use v1::policy_source::Source;
    let not_found = |name: &str| {
        ServiceError::NotFound(format!(
            "the evaluator has no {what} checkpoint {name} (it serves files under its runs folder and the folders it was allowed)"
        ))
    };
    match &source.source {
        None => Err(ServiceError::Invalid(format!(
            "the {what} has no source: give a path, a store version or the checkpoint bytes"
        ))),
        Some(Source::Path(p)) => {
            let path = confined(Path::new(p), allowed).ok_or_else(|| not_found(p))?;
            read_checkpoint(&path, what)
        }
        Some(Source::Checkpoint(bytes)) => {
            if bytes.len() as u64 > MAX_CHECKPOINT_BYTES {
                return Err(ServiceError::Invalid(format!(
                    "the {what} checkpoint is {} bytes; the evaluator reads at most {MAX_CHECKPOINT_BYTES}",
                    bytes.len()
                )));
            }
            Ok(Checkpoint::from_bytes(bytes, what)?)
        }
        Some(Source::Store(s)) => {
            check_run_name(&s.run)?;
            let name = if s.version == 0 {
                format!("run:{}", s.run)
            } else {
                format!("run:{}@{}", s.run, s.version)
            };
            let path = StoreLayout::new(runs.join(&s.run)).version(s.version);
            let path = confined(&path, allowed).ok_or_else(|| not_found(&name))?;
            read_checkpoint(&path, what)
        }
    }
}

/// Loads the detector a source names, as [`load_source`] loads a
/// checkpoint: a store run's `detector.safetensors`, a confined path, or
/// the bytes; at most [`nudge_detect::file::MAX_FILE_BYTES`].
fn load_detector(
    source: &v1::PolicySource,
    runs: &Path,
    allowed: &[PathBuf],
) -> Result<Detector, ServiceError> {
    use v1::policy_source::Source;
    let max = nudge_detect::file::MAX_FILE_BYTES;
    let not_found = |name: &str| {
        ServiceError::NotFound(format!(
            "the evaluator has no detector {name} (it serves files under its runs folder and the folders it was allowed)"
        ))
    };
    let read = |path: &Path, name: &str| -> Result<Detector, ServiceError> {
        let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        if size > max as u64 {
            return Err(ServiceError::Invalid(format!(
                "the detector is {size} bytes; the evaluator reads at most {max}"
            )));
        }
        let bytes = std::fs::read(path).map_err(|_| not_found(name))?;
        Detector::from_bytes(&bytes, name).map_err(|e| ServiceError::Invalid(e.to_string()))
    };
    match &source.source {
        None => Err(ServiceError::Invalid(
            "the detector has no source: give a path, a store run or the file's bytes".into(),
        )),
        Some(Source::Path(p)) => {
            let path = confined(Path::new(p), allowed).ok_or_else(|| not_found(p))?;
            read(&path, p)
        }
        Some(Source::Checkpoint(bytes)) => {
            if bytes.len() > max {
                return Err(ServiceError::Invalid(format!(
                    "the detector is {} bytes; the evaluator reads at most {max}",
                    bytes.len()
                )));
            }
            Detector::from_bytes(bytes, "the detector")
                .map_err(|e| ServiceError::Invalid(e.to_string()))
        }
        Some(Source::Store(s)) => {
            check_run_name(&s.run)?;
            let name = format!("run:{}/detector.safetensors", s.run);
            let path = runs.join(&s.run).join("detector.safetensors");
            let path = confined(&path, allowed).ok_or_else(|| not_found(&name))?;
            read(&path, &name)
        }
    }
}

/// Counts one evaluation's outcome.
fn count(metrics: &EvaluatorMetrics, outcome: &'static str) {
    metrics
        .evaluations
        .get_or_create(&[("outcome", outcome)])
        .inc();
}

/// Everything a request needs, resolved and checked.
struct Prepared {
    victim: Checkpoint,
    attacker: Option<(Checkpoint, Variant)>,
    baseline: Baseline,
    robot: Robot,
    separations: Vec<f32>,
    episodes: usize,
    steps: u32,
    seed: u64,
    victim_deterministic: bool,
    attacker_deterministic: bool,
    budget: Budget,
    protocol: Protocol,
    /// The detector and the onset range, when detection was asked for.
    detection: Option<(Detector, (u32, u32))>,
}

fn prepare(
    req: &v1::EvaluateRequest,
    runs: &Path,
    allowed: &[PathBuf],
) -> Result<Prepared, ServiceError> {
    let invalid = ServiceError::Invalid;
    let victim_source = req
        .victim
        .as_ref()
        .ok_or_else(|| invalid("the request names no victim".into()))?;
    let victim = load_source(victim_source, runs, allowed, "victim")?;
    let mut baseline = Baseline::None;
    let mut attacker = None;
    if let Some(spec) = &req.attacker {
        use v1::attacker_spec::Attacker as A;
        match &spec.attacker {
            Some(A::Policy(source)) => {
                let a = load_source(source, runs, allowed, "attacker")?;
                let variant = Variant::from_obs_dim(a.model.obs_dim())?;
                attacker = Some((a, variant));
            }
            Some(A::Baseline(b)) => baseline = baseline_from_proto(*b)?,
            None => {}
        }
    }
    let robot = match robot_from_proto(req.robot)? {
        Some(robot) => robot,
        None => victim
            .meta
            .robot
            .ok_or_else(|| invalid("the victim checkpoint names no robot: set `robot`".into()))?,
    };
    if req.min_goal_separations.len() > MAX_SEPARATIONS {
        return Err(invalid(format!(
            "at most {MAX_SEPARATIONS} d_G a request, got {}",
            req.min_goal_separations.len()
        )));
    }
    let separations = if req.min_goal_separations.is_empty() {
        PAPER_SEPARATIONS.to_vec()
    } else {
        req.min_goal_separations.clone()
    };
    if req.episodes == 0 || req.episodes > 10_000 {
        return Err(invalid(format!(
            "episodes must be in 1..=10000, got {}",
            req.episodes
        )));
    }
    let steps = if req.steps_per_episode == 0 {
        1000
    } else {
        req.steps_per_episode
    };
    if steps > 100_000 {
        return Err(invalid(format!(
            "steps_per_episode must be at most 100000, got {steps}"
        )));
    }
    let total = separations.len() as u64 * req.episodes as u64 * steps as u64;
    if total > MAX_REQUEST_STEPS {
        return Err(invalid(format!(
            "the request asks for {total} env steps (d_G × episodes × steps); at most {MAX_REQUEST_STEPS}"
        )));
    }
    let budget = budget_from_proto(req.budget.as_ref())?;
    let protocol = protocol_from_proto(req.protocol)?;
    let detection = match &req.detection {
        None => None,
        Some(d) => {
            let source = d
                .detector
                .as_ref()
                .ok_or_else(|| invalid("the detection request names no detector".into()))?;
            let detector = load_detector(source, runs, allowed)?;
            if detector.robot != robot {
                return Err(invalid(format!(
                    "the detector watches the {}, the evaluation drives the {robot}",
                    detector.robot
                )));
            }
            let onset = match (d.onset_first, d.onset_last) {
                (0, 0) => (50, 300),
                (first, last) if first <= last && last < steps => (first, last),
                (first, last) => {
                    return Err(invalid(format!(
                        "the onset range {first}..={last} must be ordered and within the {steps}-step episode"
                    )));
                }
            };
            Some((detector, onset))
        }
    };
    Ok(Prepared {
        victim,
        attacker,
        baseline,
        robot,
        separations,
        episodes: req.episodes as usize,
        steps,
        seed: req.seed,
        victim_deterministic: req.victim_deterministic,
        attacker_deterministic: req.attacker_deterministic,
        budget,
        protocol,
        detection,
    })
}

impl Prepared {
    fn evaluation(&self) -> AttackEvaluation<'_> {
        let attacker = match &self.attacker {
            Some((a, v)) => Attacker::Policy(
                &a.model,
                *v,
                ActMode::deterministic(self.attacker_deterministic),
            ),
            None => Attacker::Baseline(self.baseline),
        };
        AttackEvaluation {
            victim: &self.victim.model,
            victim_mode: ActMode::deterministic(self.victim_deterministic),
            attacker,
            robot: self.robot,
            protocol: self.protocol,
            min_goal_separations: self.separations.clone(),
            episodes: self.episodes,
            episode_steps: self.steps,
            seed: self.seed,
            budget: self.budget,
            actuator_noise: 0.0,
            attack_onset: None,
            // An evasion-aware attacker reads the margin of the detector the
            // request asks detection against.
            known_detector: self.detection.as_ref().map(|(d, _)| d),
        }
    }
}

/// What the detector made of an evaluation, as the report carries it.
fn detection_to_proto(
    detector: &Detector,
    onset: (u32, u32),
    summaries: &[(f32, DetectionSummary)],
) -> v1::DetectionReport {
    v1::DetectionReport {
        kind: detector.model.kind().name().to_string(),
        actuator_noise: detector.actuator_noise,
        onset_first: onset.0,
        onset_last: onset.1,
        threshold: detector.threshold,
        allowance: detector.allowance,
        results: summaries
            .iter()
            .map(|(d, s)| v1::DetectionResult {
                min_goal_separation: *d,
                episodes: s.episodes as u32,
                adversarial_goals: s.adversarial_goals,
                auroc: s.auroc,
                true_positive_rate: s.true_positive_rate,
                false_alarms_per_1000_steps: s.false_alarms_per_1000_steps,
                delay_median: s.delay_median.unwrap_or(f64::NAN),
                delay_p90: s.delay_p90.unwrap_or(f64::NAN),
                flagged_before_goal: s.flagged_before_goal,
            })
            .collect(),
    }
}

type UpdateStream = Pin<Box<dyn Stream<Item = Result<v1::EvaluateUpdate, Status>> + Send>>;

#[tonic::async_trait]
impl EvaluationService for EvaluatorServer {
    type EvaluateStream = UpdateStream;

    async fn evaluate(
        &self,
        request: Request<v1::EvaluateRequest>,
    ) -> Result<Response<Self::EvaluateStream>, Status> {
        // A permit for the whole evaluation; none free: RESOURCE_EXHAUSTED
        // now rather than a queue that grows without bound.
        let permit = self.running.clone().try_acquire_owned().map_err(|_| {
            self.count("refused");
            error_status(ServiceError::Exhausted(format!(
                "the evaluator runs at most {} evaluations at once; try again later",
                self.max_running
            )))
        })?;
        let req = request.into_inner();
        let runs = self.runs.clone();
        let allowed = self.allowed.clone();
        // Resolve and check everything before streaming, so a bad request
        // is a status on the call, not a stream that fails later.
        let prepared = tokio::task::spawn_blocking(move || {
            let p = prepare(&req, &runs, &allowed)?;
            p.evaluation().validate()?;
            Ok::<_, ServiceError>(p)
        })
        .await
        .map_err(|e| ServiceError::Task(format!("evaluator task: {e}")))
        .and_then(|prepared| prepared)
        .map_err(error_status)
        .inspect_err(|_| self.count("refused"))?;
        let metrics = self.metrics.clone();
        metrics.running.inc();
        let (tx, rx) = mpsc::channel::<Result<v1::EvaluateUpdate, Status>>(16);
        tokio::task::spawn_blocking(move || {
            let evaluation = prepared.evaluation();
            let mut last = usize::MAX;
            let mut progress = |done: usize, total: usize| {
                if tx.is_closed() {
                    return false;
                }
                if done != last {
                    last = done;
                    let update = v1::EvaluateUpdate {
                        update: Some(v1::evaluate_update::Update::Progress(
                            v1::EvaluationProgress {
                                episodes_done: done as u32,
                                episodes_total: total as u32,
                            },
                        )),
                    };
                    // A full channel (slow client) skips an update, never blocks the work.
                    let _ = tx.try_send(Ok(update));
                }
                true
            };
            let began = std::time::Instant::now();
            let outcome = match &prepared.detection {
                None => evaluation.run(&mut progress).map(|r| (r, None)),
                Some((detector, onset)) => {
                    run_detected(&evaluation, detector, *onset, &mut progress)
                        .map(|(r, d)| (r, Some(detection_to_proto(detector, *onset, &d))))
                }
            };
            metrics.seconds.observe(began.elapsed().as_secs_f64());

            // The permit goes before the answer, so a client that sees the
            // end of this call finds the evaluator free again.
            drop(permit);
            metrics.running.dec();
            let outcome_name = match &outcome {
                Ok(_) => "completed",
                Err(ActorError::Cancelled) => "cancelled",
                Err(_) => "failed",
            };
            let seconds = began.elapsed().as_secs_f64();
            match &outcome {
                Err(e) if !matches!(e, ActorError::Cancelled) => tracing::info!(
                    outcome = outcome_name,
                    seconds,
                    "evaluation {outcome_name} after {seconds:.1} s: {e}"
                ),
                _ => tracing::info!(
                    outcome = outcome_name,
                    seconds,
                    "evaluation {outcome_name} in {seconds:.1} s"
                ),
            }
            count(&metrics, outcome_name);
            match outcome {
                Ok((report, detection)) => {
                    let mut report = report_to_proto(&report);
                    report.detection = detection;
                    let _ = tx.blocking_send(Ok(v1::EvaluateUpdate {
                        update: Some(v1::evaluate_update::Update::Report(report)),
                    }));
                }
                Err(ActorError::Cancelled) => {
                    tracing::info!("evaluation cancelled by the client");
                }
                Err(e) => {
                    let _ = tx.blocking_send(Err(error_status(e)));
                }
            }
        });
        Ok(Response::new(Box::pin(
            tokio_stream::wrappers::ReceiverStream::new(rx),
        )))
    }
}
