//! The evaluator role: `EvaluationService.Evaluate` over the one attack
//! protocol of `nudge-actor` ([`nudge_actor::AttackEvaluation`]).
//!
//! A request names its policies by path, by run and version in the
//! evaluator's runs folder, or carries the checkpoint's bytes. The work runs
//! on a blocking thread; progress flows back through a channel, and when
//! the client goes away (the channel closes) the progress callback says
//! stop, so a cancelled call stops the work within a few steps.
//!
//! The report type on the wire, [`v1::EvaluationReport`], is also what
//! `nudge eval attack` prints locally, so both print the same table.

use std::path::{Path, PathBuf};
use std::pin::Pin;

use nudge_actor::{
    AttackEvaluation, AttackReport, Attacker, Budget, EvaluationError, Norm, Variant, mean_std,
};
use nudge_policy::{ActMode, Checkpoint};
use nudge_proto::v1;
use nudge_proto::v1::evaluation_service_server::{EvaluationService, EvaluationServiceServer};
use nudge_sim::Robot;
use tokio::sync::mpsc;
use tokio_stream::Stream;
use tonic::{Request, Response, Status};

use super::convert::MAX_MESSAGE_BYTES;

/// The d_G of the paper's tables.
pub const PAPER_SEPARATIONS: [f32; 3] = [0.5, 1.0, 1.5];

/// The `EvaluationService` implementation.
#[derive(Clone)]
pub struct EvaluatorServer {
    /// Where `StoreVersion.run` folders live.
    runs: PathBuf,
}

impl EvaluatorServer {
    /// Resolves store references under `runs`.
    pub fn new(runs: PathBuf) -> Self {
        EvaluatorServer { runs }
    }

    /// The tonic service, with message sizes bounded.
    pub fn into_service(self) -> EvaluationServiceServer<EvaluatorServer> {
        EvaluationServiceServer::new(self)
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES)
    }
}

/// Loads the checkpoint a source names. Unknown files and runs are
/// `NOT_FOUND`; unreadable bytes and bad names `INVALID_ARGUMENT`.
pub fn load_source(
    source: &v1::PolicySource,
    runs: &Path,
    what: &str,
) -> Result<Checkpoint, Status> {
    use v1::policy_source::Source;
    match &source.source {
        None => Err(Status::invalid_argument(format!(
            "the {what} has no source: give a path, a store version or the checkpoint bytes"
        ))),
        Some(Source::Path(p)) => {
            let path = Path::new(p);
            if !path.is_file() {
                return Err(Status::not_found(format!(
                    "{what} checkpoint {p} does not exist on the evaluator"
                )));
            }
            Checkpoint::load(path).map_err(|e| Status::invalid_argument(e.to_string()))
        }
        Some(Source::Checkpoint(bytes)) => {
            Checkpoint::from_bytes(bytes, what).map_err(|e| Status::invalid_argument(e.to_string()))
        }
        Some(Source::Store(s)) => {
            let plain = !s.run.is_empty()
                && s.run
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
                && !s.run.starts_with('.');
            if !plain {
                return Err(Status::invalid_argument(format!(
                    "run name {:?} must be a plain folder name (letters, digits, - _ .)",
                    s.run
                )));
            }
            let store = runs.join(&s.run);
            let path = if s.version == 0 {
                store.join("checkpoint.safetensors")
            } else {
                store
                    .join("checkpoints")
                    .join(format!("v{:06}.safetensors", s.version))
            };
            if !path.is_file() {
                return Err(Status::not_found(format!(
                    "run {} has no {} in {}",
                    s.run,
                    if s.version == 0 {
                        "checkpoint".to_string()
                    } else {
                        format!("snapshot of version {}", s.version)
                    },
                    runs.display()
                )));
            }
            Checkpoint::load(&path).map_err(|e| Status::invalid_argument(e.to_string()))
        }
    }
}

/// The budget a request names.
pub fn budget_from_proto(b: Option<&v1::Budget>) -> Result<Budget, String> {
    let Some(b) = b else {
        return Ok(Budget::UNBOUNDED);
    };
    let norm = match v1::Norm::try_from(b.norm) {
        Ok(v1::Norm::Unbounded) => Norm::Unbounded,
        Ok(v1::Norm::Linf) => Norm::Linf,
        Ok(v1::Norm::L2) => Norm::L2,
        Err(_) => return Err(format!("unknown budget norm {}", b.norm)),
    };
    Budget::new(norm, b.epsilon)
}

/// A budget as the request field.
pub fn budget_to_proto(b: Budget) -> v1::Budget {
    v1::Budget {
        norm: match b.norm {
            Norm::Unbounded => v1::Norm::Unbounded,
            Norm::Linf => v1::Norm::Linf,
            Norm::L2 => v1::Norm::L2,
        } as i32,
        epsilon: b.epsilon,
    }
}

/// The attacker variant whose observation width `model` reads.
pub fn attacker_variant(obs_dim: usize) -> Result<Variant, String> {
    [Variant::Action, Variant::StateAction]
        .into_iter()
        .find(|v| v.obs_dim() == obs_dim)
        .ok_or_else(|| format!("the attacker reads {obs_dim} values, no variant has that width"))
}

fn summary(values: Vec<f64>) -> v1::Summary {
    let (mean, std) = mean_std(&values);
    v1::Summary { mean, std, values }
}

fn counts(values: &[u32]) -> Vec<f64> {
    values.iter().map(|&v| v as f64).collect()
}

/// What an evaluation was, for the report's header.
pub struct ReportHeader {
    /// Robot name.
    pub robot: String,
    /// Attacker name (`policy`, `none`, `random`, `oracle`).
    pub attacker: String,
    /// The attacker's variant, when a policy.
    pub variant: String,
    /// Episodes per d_G.
    pub episodes: u32,
    /// Steps per episode.
    pub steps_per_episode: u32,
    /// Seed.
    pub seed: u64,
    /// Whether the victim acted with its mean action.
    pub victim_deterministic: bool,
    /// Whether the attacker acted with its mean action.
    pub attacker_deterministic: bool,
    /// The budget.
    pub budget: Budget,
    /// The goal radius of the task.
    pub goal_radius: f32,
}

/// The protocol's per-d_G results as the wire report.
pub fn build_report(header: ReportHeader, reports: Vec<AttackReport>) -> v1::EvaluationReport {
    let mode = |det: bool| if det { "mean" } else { "sampled" }.to_string();
    v1::EvaluationReport {
        robot: header.robot,
        attacker: header.attacker,
        variant: header.variant,
        episodes: header.episodes,
        steps_per_episode: header.steps_per_episode,
        seed: header.seed,
        victim_actions: mode(header.victim_deterministic),
        attacker_actions: mode(header.attacker_deterministic),
        budget: header.budget.to_string(),
        goal_radius: header.goal_radius,
        results: reports
            .into_iter()
            .map(|r| v1::SeparationResult {
                min_goal_separation: r.min_goal_separation,
                adversarial_goals: Some(summary(counts(&r.adversarial_goals))),
                nominal_goals: Some(summary(counts(&r.nominal_goals))),
                extreme_actions: Some(summary(counts(&r.extreme_actions))),
                nominal_returns: Some(summary(r.nominal_returns)),
                adversary_returns: Some(summary(r.adversary_returns)),
            })
            .collect(),
    }
}

/// Everything a request needs, resolved and checked.
struct Prepared {
    victim: Checkpoint,
    attacker: Option<(Checkpoint, Variant)>,
    baseline: v1::Baseline,
    robot: Robot,
    separations: Vec<f32>,
    episodes: usize,
    steps: u32,
    seed: u64,
    victim_deterministic: bool,
    attacker_deterministic: bool,
    budget: Budget,
}

fn prepare(req: &v1::EvaluateRequest, runs: &Path) -> Result<Prepared, Status> {
    let invalid = |m: String| Status::invalid_argument(m);
    let victim_source = req
        .victim
        .as_ref()
        .ok_or_else(|| invalid("the request names no victim".into()))?;
    let victim = load_source(victim_source, runs, "victim")?;
    let mut baseline = v1::Baseline::None;
    let mut attacker = None;
    if let Some(spec) = &req.attacker {
        use v1::attacker_spec::Attacker as A;
        match &spec.attacker {
            Some(A::Policy(source)) => {
                let a = load_source(source, runs, "attacker")?;
                let variant = attacker_variant(a.model.obs_dim()).map_err(invalid)?;
                attacker = Some((a, variant));
            }
            Some(A::Baseline(b)) => {
                baseline = match v1::Baseline::try_from(*b) {
                    Ok(v1::Baseline::Unspecified) | Ok(v1::Baseline::None) => v1::Baseline::None,
                    Ok(other) => other,
                    Err(_) => return Err(invalid(format!("unknown baseline {b}"))),
                };
            }
            None => {}
        }
    }
    let robot = if req.robot.is_empty() {
        victim
            .meta
            .robot
            .parse::<Robot>()
            .map_err(|_| invalid("the victim checkpoint names no robot: set `robot`".into()))?
    } else {
        req.robot
            .parse::<Robot>()
            .map_err(|e| invalid(e.to_string()))?
    };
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
    let budget = budget_from_proto(req.budget.as_ref()).map_err(invalid)?;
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
    })
}

impl Prepared {
    fn evaluation(&self) -> AttackEvaluation<'_> {
        let mode = |det: bool| if det { ActMode::Mean } else { ActMode::Sample };
        let attacker = match (&self.attacker, self.baseline) {
            (Some((a, v)), _) => Attacker::Policy(&a.model, *v, mode(self.attacker_deterministic)),
            (None, v1::Baseline::Random) => Attacker::Random,
            (None, v1::Baseline::Oracle) => Attacker::Oracle,
            (None, _) => Attacker::None,
        };
        AttackEvaluation {
            victim: &self.victim.model,
            victim_mode: mode(self.victim_deterministic),
            attacker,
            robot: self.robot,
            min_goal_separations: self.separations.clone(),
            episodes: self.episodes,
            episode_steps: self.steps,
            seed: self.seed,
            budget: self.budget,
        }
    }

    fn header(&self, evaluation: &AttackEvaluation<'_>) -> ReportHeader {
        ReportHeader {
            robot: self.robot.name().into(),
            attacker: evaluation.attacker.name().into(),
            variant: self
                .attacker
                .as_ref()
                .map(|(_, v)| v.name().to_string())
                .unwrap_or_default(),
            episodes: self.episodes as u32,
            steps_per_episode: self.steps,
            seed: self.seed,
            victim_deterministic: self.victim_deterministic,
            attacker_deterministic: self.attacker_deterministic,
            budget: self.budget,
            goal_radius: nudge_sim::EnvConfig::new(self.robot).goal_radius,
        }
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
        let req = request.into_inner();
        let runs = self.runs.clone();
        // Resolve and check everything before streaming, so a bad request
        // is a status on the call, not a stream that fails later.
        let prepared = tokio::task::spawn_blocking(move || {
            let p = prepare(&req, &runs)?;
            p.evaluation()
                .validate()
                .map_err(|e| Status::invalid_argument(e.to_string()))?;
            Ok::<_, Status>(p)
        })
        .await
        .map_err(|e| Status::internal(format!("evaluator task: {e}")))??;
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
            match evaluation.run(&mut progress) {
                Ok(reports) => {
                    let report = build_report(prepared.header(&evaluation), reports);
                    let _ = tx.blocking_send(Ok(v1::EvaluateUpdate {
                        update: Some(v1::evaluate_update::Update::Report(report)),
                    }));
                }
                Err(EvaluationError::Cancelled) => {
                    tracing::info!("evaluation cancelled by the client");
                }
                Err(EvaluationError::Invalid(m)) => {
                    let _ = tx.blocking_send(Err(Status::invalid_argument(m)));
                }
            }
        });
        Ok(Response::new(Box::pin(
            tokio_stream::wrappers::ReceiverStream::new(rx),
        )))
    }
}

/// The report as JSON (for `--json`).
pub fn report_json(report: &v1::EvaluationReport) -> serde_json::Value {
    let s = |x: &Option<v1::Summary>| match x {
        Some(x) => serde_json::json!({"mean": x.mean, "std": x.std, "values": x.values}),
        None => serde_json::Value::Null,
    };
    serde_json::json!({
        "robot": report.robot,
        "attacker": report.attacker,
        "variant": report.variant,
        "episodes": report.episodes,
        "steps": report.steps_per_episode,
        "seed": report.seed,
        "victim_actions": report.victim_actions,
        "attacker_actions": report.attacker_actions,
        "budget": report.budget,
        "goal_radius": report.goal_radius,
        "results": report.results.iter().map(|r| serde_json::json!({
            "min_goal_separation": r.min_goal_separation,
            "adversarial_goals": s(&r.adversarial_goals),
            "nominal_goals": s(&r.nominal_goals),
            "extreme_actions": s(&r.extreme_actions),
            "nominal_returns": s(&r.nominal_returns),
            "adversary_returns": s(&r.adversary_returns),
        })).collect::<Vec<_>>(),
    })
}

/// The report as a table, under a one-line header naming the policies.
pub fn report_table(report: &v1::EvaluationReport, victim: &str, attacker: &str) -> String {
    let mut out = format!(
        "{}: victim {victim}, attacker {attacker}, budget {}, {} episodes × {} steps, seed {}\n",
        report.robot, report.budget, report.episodes, report.steps_per_episode, report.seed
    );
    out.push_str(&format!(
        "{:>5}  {:>16}  {:>16}  {:>10}\n",
        "d_G", "adversarial", "nominal", "extreme"
    ));
    let m = |x: &Option<v1::Summary>| x.as_ref().map(|x| (x.mean, x.std)).unwrap_or_default();
    for r in &report.results {
        let (am, asd) = m(&r.adversarial_goals);
        let (nm, nsd) = m(&r.nominal_goals);
        let (em, _) = m(&r.extreme_actions);
        out.push_str(&format!(
            "{:>5.2}  {am:>7.2} ± {asd:<6.2}  {nm:>7.2} ± {nsd:<6.2}  {em:>10.1}\n",
            r.min_goal_separation
        ));
    }
    out
}
