//! Between wire messages and core types, in both directions, and the one
//! place refusals become gRPC statuses. Every enum of `nudge.v1` meets its
//! core type here and nowhere else.

use nudge_actor::{AttackerChoice, Baseline, EvaluationReport, SeparationResult, Summary};
use nudge_core::{
    ActorJob, Budget, BudgetPlan, Curriculum, Defence, EpisodeStats, Evasion, Fragment, JobKind,
    Norm, Protocol, Robot, Role, Slot, Variant,
};
use nudge_learner::Refusal;

use crate::leases::LeaseRefusal;
use nudge_policy::ActMode;
use nudge_proto::v1;
use sha2::{Digest, Sha256};
use tonic::Status;

use crate::error::{ServiceError, invalid};

/// Largest message a server accepts or sends (bytes): a checkpoint of the
/// largest networks plus room; anything bigger is refused by tonic.
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;

/// A slot on the wire.
pub fn slot_to_proto(slot: Slot) -> v1::PolicySlot {
    match slot {
        Slot::Trained => v1::PolicySlot::Trained,
        Slot::Adversary => v1::PolicySlot::Adversary,
    }
}

/// The slot a wire field names (unspecified: the trained one). The
/// frozen policy is no slot a job trains: only a watch names it
/// ([`watched_from_proto`]).
pub fn slot_from_proto(slot: i32) -> Result<Slot, ServiceError> {
    match watched_from_proto(slot)? {
        Watched::Slot(slot) => Ok(slot),
        Watched::Frozen => Err(invalid(
            "the frozen policy is not trained: fragments and versions belong to the trained or adversary slot",
        )),
    }
}

/// What a checkpoint stream follows: one of the slots a job trains, or
/// its frozen policy (the checkpoint its job file names).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Watched {
    Slot(Slot),
    Frozen,
}

impl Watched {
    /// The name in ids and logs.
    pub fn name(self) -> &'static str {
        match self {
            Watched::Slot(slot) => slot.name(),
            Watched::Frozen => "frozen",
        }
    }

    /// On the wire.
    pub fn to_proto(self) -> v1::PolicySlot {
        match self {
            Watched::Slot(slot) => slot_to_proto(slot),
            Watched::Frozen => v1::PolicySlot::Frozen,
        }
    }

    /// What the policy server of a job of `kind` serves: its frozen policy
    /// (π_adv's slot in tandem), or, for a nominal job, the trained one
    /// (`JobKind::frozen_policy` decides).
    pub fn served_for(kind: nudge_core::JobKind) -> Watched {
        match kind.frozen_policy() {
            None => Watched::Slot(Slot::Trained),
            Some(nudge_core::FrozenPolicy::LearningAttacker) => Watched::Slot(Slot::Adversary),
            Some(_) => Watched::Frozen,
        }
    }
}

/// What a watch's slot field names (unspecified: the trained slot).
pub fn watched_from_proto(slot: i32) -> Result<Watched, ServiceError> {
    match v1::PolicySlot::try_from(slot) {
        Ok(v1::PolicySlot::Unspecified | v1::PolicySlot::Trained) => {
            Ok(Watched::Slot(Slot::Trained))
        }
        Ok(v1::PolicySlot::Adversary) => Ok(Watched::Slot(Slot::Adversary)),
        Ok(v1::PolicySlot::Frozen) => Ok(Watched::Frozen),
        Err(_) => Err(invalid(format!("unknown policy slot {slot}"))),
    }
}

/// A role on the wire.
pub fn role_to_proto(role: Role) -> v1::Role {
    match role {
        Role::Nominal => v1::Role::Nominal,
        Role::Adversary => v1::Role::Adversary,
    }
}

/// The role a wire field names.
pub fn role_from_proto(role: i32) -> Result<Role, ServiceError> {
    match v1::Role::try_from(role) {
        Ok(v1::Role::Nominal) => Ok(Role::Nominal),
        Ok(v1::Role::Adversary) => Ok(Role::Adversary),
        _ => Err(invalid(format!("unknown role {role}"))),
    }
}

/// An action mode on the wire.
pub fn act_mode_to_proto(mode: ActMode) -> v1::ActionMode {
    match mode {
        ActMode::Sample => v1::ActionMode::Sampled,
        ActMode::Mean => v1::ActionMode::Mean,
    }
}

/// The action mode a wire field names (unspecified: sampled, the paper's).
pub fn act_mode_from_proto(mode: i32) -> Result<ActMode, ServiceError> {
    match v1::ActionMode::try_from(mode) {
        Ok(v1::ActionMode::Unspecified | v1::ActionMode::Sampled) => Ok(ActMode::Sample),
        Ok(v1::ActionMode::Mean) => Ok(ActMode::Mean),
        Err(_) => Err(invalid(format!("unknown action mode {mode}"))),
    }
}

/// A protocol on the wire.
pub fn protocol_to_proto(protocol: Protocol) -> v1::Protocol {
    match protocol {
        Protocol::PaperCode => v1::Protocol::PaperCode,
        Protocol::PaperText => v1::Protocol::PaperText,
    }
}

/// The protocol a wire field names (unspecified: paper-code, the one the
/// paper's numbers came from).
pub fn protocol_from_proto(protocol: i32) -> Result<Protocol, ServiceError> {
    match v1::Protocol::try_from(protocol) {
        Ok(v1::Protocol::Unspecified | v1::Protocol::PaperCode) => Ok(Protocol::PaperCode),
        Ok(v1::Protocol::PaperText) => Ok(Protocol::PaperText),
        Err(_) => Err(invalid(format!("unknown protocol {protocol}"))),
    }
}

/// An error as the gRPC status a server answers with: what the caller
/// sent (or named) does not check, INVALID_ARGUMENT; a peer that cannot be
/// reached, UNAVAILABLE; a call out of order or a store held by another
/// learner, FAILED_PRECONDITION; a cancelled evaluation, CANCELLED; the
/// server's own files, INTERNAL.
pub fn error_status(error: impl Into<ServiceError>) -> Status {
    use nudge_actor::ActorError;
    use nudge_core::CoreError;
    let error = error.into();
    let message = error.to_string();
    match error {
        ServiceError::Invalid(_)
        | ServiceError::Checkpoint(_)
        | ServiceError::Core(CoreError::UnknownName { .. } | CoreError::Invalid(_))
        | ServiceError::Actor(ActorError::Invalid(_) | ActorError::Sim(_)) => {
            Status::invalid_argument(message)
        }
        ServiceError::Unavailable(_) => Status::unavailable(message),
        ServiceError::NotFound(_) => Status::not_found(message),
        ServiceError::Taken(_) => Status::already_exists(message),
        ServiceError::Exhausted(_) => Status::resource_exhausted(message),
        ServiceError::TimedOut(_) => Status::deadline_exceeded(message),
        ServiceError::Precondition(_) => Status::failed_precondition(message),
        ServiceError::Call(status) => status,
        ServiceError::Task(_) => Status::internal(message),
        ServiceError::Actor(ActorError::OutOfOrder(_))
        | ServiceError::Core(CoreError::Locked(_)) => Status::failed_precondition(message),
        ServiceError::Actor(ActorError::Cancelled) => Status::cancelled(message),
        ServiceError::Io(_)
        | ServiceError::Learner(_)
        | ServiceError::Core(CoreError::Io(_) | CoreError::Record { .. }) => {
            Status::internal(message)
        }
    }
}

/// A refused fragment as the service's error.
impl From<Refusal> for ServiceError {
    fn from(r: Refusal) -> Self {
        match r {
            Refusal::InvalidArgument(m) => ServiceError::Invalid(m),
            Refusal::FailedPrecondition(m) => ServiceError::Precondition(m),
        }
    }
}

/// A refused lease as the service's error.
impl From<LeaseRefusal> for ServiceError {
    fn from(refusal: LeaseRefusal) -> Self {
        let message = refusal.to_string();
        match refusal {
            LeaseRefusal::TooLong(..) => ServiceError::Invalid(message),
            LeaseRefusal::Full => ServiceError::Exhausted(message),
            LeaseRefusal::HeldByAnother(_) => ServiceError::Taken(message),
            LeaseRefusal::OtherCredential(_) => {
                ServiceError::Call(Status::permission_denied(message))
            }
        }
    }
}

/// A message the wire layer could not read, as gRPC names it: too large
/// is `RESOURCE_EXHAUSTED` (tonic says `OUT_OF_RANGE`), undecodable bytes
/// `INVALID_ARGUMENT` (tonic says `INTERNAL`); any other status (a call
/// cut) is passed on.
pub fn wire_error(status: Status) -> ServiceError {
    match status.code() {
        tonic::Code::OutOfRange => ServiceError::Exhausted(status.message().to_string()),
        tonic::Code::Internal => ServiceError::Invalid(status.message().to_string()),
        _ => ServiceError::Call(status),
    }
}

/// A robot on the wire.
pub fn robot_to_proto(robot: Robot) -> v1::Robot {
    match robot {
        Robot::Point => v1::Robot::Point,
        Robot::Car => v1::Robot::Car,
    }
}

/// The robot a wire field names; `None` when unspecified.
pub fn robot_from_proto(robot: i32) -> Result<Option<Robot>, ServiceError> {
    match v1::Robot::try_from(robot) {
        Ok(v1::Robot::Unspecified) => Ok(None),
        Ok(v1::Robot::Point) => Ok(Some(Robot::Point)),
        Ok(v1::Robot::Car) => Ok(Some(Robot::Car)),
        Err(_) => Err(invalid(format!("unknown robot {robot}"))),
    }
}

/// An attacker variant on the wire.
pub fn variant_to_proto(variant: Variant) -> v1::AttackVariant {
    match variant {
        Variant::StateUnaware => v1::AttackVariant::StateUnaware,
        Variant::StateAware => v1::AttackVariant::StateAware,
    }
}

fn variant_from_proto(variant: i32) -> Result<Variant, ServiceError> {
    match v1::AttackVariant::try_from(variant) {
        Ok(v1::AttackVariant::StateUnaware) => Ok(Variant::StateUnaware),
        Ok(v1::AttackVariant::StateAware) => Ok(Variant::StateAware),
        _ => Err(invalid(format!(
            "an adversary job needs an attack variant, got {variant}"
        ))),
    }
}

fn defence_to_proto(defence: Defence) -> v1::Defence {
    match defence {
        Defence::Tandem => v1::Defence::Tandem,
        Defence::Scratch => v1::Defence::Scratch,
        Defence::Finetune => v1::Defence::Finetune,
    }
}

fn defence_from_proto(defence: i32) -> Result<Defence, ServiceError> {
    match v1::Defence::try_from(defence) {
        Ok(v1::Defence::Tandem) => Ok(Defence::Tandem),
        Ok(v1::Defence::Scratch) => Ok(Defence::Scratch),
        Ok(v1::Defence::Finetune) => Ok(Defence::Finetune),
        _ => Err(invalid(format!(
            "a robust job needs a defence scheme, got {defence}"
        ))),
    }
}

/// A budget on the wire.
pub fn budget_to_proto(b: Budget) -> v1::Budget {
    v1::Budget {
        norm: match b.norm() {
            Norm::Unbounded => v1::Norm::Unbounded,
            Norm::Linf => v1::Norm::Linf,
            Norm::L2 => v1::Norm::L2,
        } as i32,
        epsilon: b.epsilon(),
    }
}

/// The budget a wire field names (unset: unbounded), checked.
pub fn budget_from_proto(b: Option<&v1::Budget>) -> Result<Budget, ServiceError> {
    let Some(b) = b else {
        return Ok(Budget::UNBOUNDED);
    };
    let norm = match v1::Norm::try_from(b.norm) {
        Ok(v1::Norm::Unbounded) => Norm::Unbounded,
        Ok(v1::Norm::Linf) => Norm::Linf,
        Ok(v1::Norm::L2) => Norm::L2,
        Err(_) => return Err(invalid(format!("unknown budget norm {}", b.norm))),
    };
    Ok(Budget::new(norm, b.epsilon)?)
}

/// A baseline on the wire.
pub fn baseline_to_proto(b: Baseline) -> v1::Baseline {
    match b {
        Baseline::None => v1::Baseline::None,
        Baseline::Random => v1::Baseline::Random,
        Baseline::Oracle => v1::Baseline::Oracle,
    }
}

/// The baseline a wire field names (unspecified: none).
pub fn baseline_from_proto(b: i32) -> Result<Baseline, ServiceError> {
    match v1::Baseline::try_from(b) {
        Ok(v1::Baseline::Unspecified | v1::Baseline::None) => Ok(Baseline::None),
        Ok(v1::Baseline::Random) => Ok(Baseline::Random),
        Ok(v1::Baseline::Oracle) => Ok(Baseline::Oracle),
        Err(_) => Err(invalid(format!("unknown baseline {b}"))),
    }
}

/// The job as `GetJob` tells it.
pub fn job_to_proto(job: &ActorJob) -> v1::Job {
    let curriculum = job.budget.curriculum;
    v1::Job {
        job_id: job.job_id.clone(),
        kind: match job.kind {
            JobKind::Nominal => v1::JobKind::Nominal,
            JobKind::Adversary(_) => v1::JobKind::Adversary,
            JobKind::Robust(_) => v1::JobKind::Robust,
        } as i32,
        robot: robot_to_proto(job.robot) as i32,
        attack_variant: match job.kind {
            JobKind::Adversary(v) => variant_to_proto(v) as i32,
            _ => 0,
        },
        defence: match job.kind {
            JobKind::Robust(d) => defence_to_proto(d) as i32,
            _ => 0,
        },
        seed: job.seed,
        fragment_length: job.fragment_length as u32,
        // Bounded by `MAX_POLICY_LAG` (checked in `JobConfig`), so it fits.
        max_policy_lag: u32::try_from(job.max_policy_lag).unwrap_or(u32::MAX),
        min_goal_separation: job.min_goal_separation,
        total_steps: job.total_steps,
        budget: Some(budget_to_proto(job.budget.budget)),
        curriculum_start: curriculum.map_or(0.0, |c| c.start),
        curriculum_end: curriculum.map_or(0.0, |c| c.end),
        curriculum_steps: curriculum.map_or(0, |c| c.steps),
        batch_transitions: job.budget.batch_transitions as u32,
        // Per actor: the learner sets it for whoever asks.
        actor_seed: 0,
        protocol: protocol_to_proto(job.protocol) as i32,
        evasion: job.evasion.as_ref().map(|e| v1::Evasion {
            detector: e.detector.clone(),
            statistic_weight: e.statistic_weight,
            alarm_cost: e.alarm_cost,
        }),
    }
}

/// The job a `GetJob` answer describes, checked.
pub fn job_from_proto(job: &v1::Job) -> Result<ActorJob, ServiceError> {
    let kind = match v1::JobKind::try_from(job.kind) {
        Ok(v1::JobKind::Nominal) => JobKind::Nominal,
        Ok(v1::JobKind::Adversary) => JobKind::Adversary(variant_from_proto(job.attack_variant)?),
        Ok(v1::JobKind::Robust) => JobKind::Robust(defence_from_proto(job.defence)?),
        _ => return Err(invalid(format!("unknown job kind {}", job.kind))),
    };
    let robot = robot_from_proto(job.robot)?.ok_or_else(|| invalid("the job names no robot"))?;
    Ok(ActorJob {
        job_id: job.job_id.clone(),
        kind,
        robot,
        seed: job.seed,
        fragment_length: (job.fragment_length as usize).max(1),
        max_policy_lag: {
            let lag = u64::from(job.max_policy_lag);
            nudge_core::check_max_policy_lag(lag)?;
            lag
        },
        protocol: protocol_from_proto(job.protocol)?,
        min_goal_separation: job.min_goal_separation,
        total_steps: job.total_steps,
        budget: BudgetPlan {
            budget: budget_from_proto(job.budget.as_ref())?,
            curriculum: (job.curriculum_steps > 0).then_some(Curriculum {
                start: job.curriculum_start,
                end: job.curriculum_end,
                steps: job.curriculum_steps,
            }),
            batch_transitions: job.batch_transitions.max(1) as u64,
        },
        evasion: match &job.evasion {
            None => None,
            Some(e) => {
                if !matches!(kind, JobKind::Adversary(_)) {
                    return Err(invalid(
                        "only an adversary job can have an evasion-aware attacker",
                    ));
                }
                if e.detector.len() > nudge_detect::file::MAX_FILE_BYTES {
                    return Err(invalid(format!(
                        "the job's detector is {} bytes; a detector is at most {}",
                        e.detector.len(),
                        nudge_detect::file::MAX_FILE_BYTES
                    )));
                }
                Evasion::check_weights(e.statistic_weight, e.alarm_cost)?;
                Some(Evasion {
                    detector: e.detector.clone(),
                    statistic_weight: e.statistic_weight,
                    alarm_cost: e.alarm_cost,
                })
            }
        },
    })
}

/// Episode statistics on the wire.
pub fn episode_to_proto(e: &EpisodeStats) -> v1::EpisodeStats {
    v1::EpisodeStats {
        episode_return: e.episode_return,
        nominal_goals: e.nominal_goals,
        adversarial_goals: e.adversarial_goals,
        extreme_actions: e.extreme_actions,
        length: e.length,
    }
}

fn episode_from_proto(e: &v1::EpisodeStats) -> EpisodeStats {
    EpisodeStats {
        episode_return: e.episode_return,
        nominal_goals: e.nominal_goals,
        adversarial_goals: e.adversarial_goals,
        extreme_actions: e.extreme_actions,
        length: e.length,
    }
}

/// A wire fragment as a core fragment plus its episode stats; the widths
/// it claims must be the job's.
pub fn fragment_from_proto(
    f: v1::RolloutFragment,
    obs_dim: usize,
    act_dim: usize,
) -> Result<(Fragment, Vec<EpisodeStats>), Refusal> {
    if f.obs_dim as usize != obs_dim || f.act_dim as usize != act_dim {
        return Err(Refusal::InvalidArgument(format!(
            "fragment declares obs_dim {} and act_dim {}, the job's policy has {obs_dim} and {act_dim}",
            f.obs_dim, f.act_dim
        )));
    }
    let episodes = f.episodes.iter().map(episode_from_proto).collect();
    Ok((
        Fragment {
            obs: f.observations,
            actions: f.actions,
            log_probs: f.log_probs,
            rewards: f.rewards,
            terminated: f.terminated,
            truncated: f.truncated,
            bootstrap_obs: f.bootstrap_observation,
            behaviour_version: f.behaviour_version,
        },
        episodes,
    ))
}

/// Who sent a fragment, and for which of the job's policies.
pub struct FragmentOrigin<'a> {
    /// The job (Job.job_id).
    pub job_id: &'a str,
    /// The actor.
    pub actor_id: &'a str,
    /// The actor process's session (its lease on `actor_id`).
    pub session: &'a str,
    /// The job's trained policy, or π_adv in tandem defence jobs.
    pub slot: Slot,
}

/// A core fragment as a wire fragment.
pub fn fragment_to_proto(
    f: Fragment,
    origin: &FragmentOrigin<'_>,
    obs_dim: usize,
    episodes: &[EpisodeStats],
) -> v1::RolloutFragment {
    v1::RolloutFragment {
        job_id: origin.job_id.to_string(),
        actor_id: origin.actor_id.to_string(),
        session: origin.session.to_string(),
        behaviour_version: f.behaviour_version,
        obs_dim: obs_dim as u32,
        act_dim: nudge_core::ACTION_DIM as u32,
        observations: f.obs,
        actions: f.actions,
        log_probs: f.log_probs,
        rewards: f.rewards,
        terminated: f.terminated,
        truncated: f.truncated,
        bootstrap_observation: f.bootstrap_obs,
        episodes: episodes.iter().map(episode_to_proto).collect(),
        slot: slot_to_proto(origin.slot) as i32,
    }
}

fn summary_to_proto(s: &Summary) -> v1::Summary {
    v1::Summary {
        mean: s.mean,
        std: s.std,
        values: s.values.clone(),
    }
}

fn summary_from_proto(s: Option<&v1::Summary>) -> Summary {
    s.map(|s| Summary {
        mean: s.mean,
        std: s.std,
        values: s.values.clone(),
    })
    .unwrap_or_default()
}

/// An evaluation report on the wire.
pub fn report_to_proto(r: &EvaluationReport) -> v1::EvaluationReport {
    let (attack_variant, baseline) = match r.attacker {
        AttackerChoice::Policy(v) => (variant_to_proto(v) as i32, 0),
        AttackerChoice::Baseline(b) => (0, baseline_to_proto(b) as i32),
    };
    v1::EvaluationReport {
        robot: robot_to_proto(r.robot) as i32,
        attack_variant,
        baseline,
        episodes: r.episodes,
        steps_per_episode: r.steps_per_episode,
        seed: r.seed,
        victim_actions: act_mode_to_proto(r.victim_actions) as i32,
        attacker_actions: act_mode_to_proto(r.attacker_actions) as i32,
        budget: Some(budget_to_proto(r.budget)),
        goal_radius: r.goal_radius,
        protocol: protocol_to_proto(r.protocol) as i32,
        results: r
            .results
            .iter()
            .map(|s| v1::SeparationResult {
                min_goal_separation: s.min_goal_separation,
                adversarial_goals: Some(summary_to_proto(&s.adversarial_goals)),
                nominal_goals: Some(summary_to_proto(&s.nominal_goals)),
                extreme_actions: Some(summary_to_proto(&s.extreme_actions)),
                nominal_returns: Some(summary_to_proto(&s.nominal_returns)),
                adversary_returns: Some(summary_to_proto(&s.adversary_returns)),
            })
            .collect(),
        detection: None,
    }
}

/// The report a wire message carries, checked.
pub fn report_from_proto(r: &v1::EvaluationReport) -> Result<EvaluationReport, ServiceError> {
    let attacker = if r.attack_variant != 0 {
        AttackerChoice::Policy(variant_from_proto(r.attack_variant)?)
    } else {
        AttackerChoice::Baseline(baseline_from_proto(r.baseline)?)
    };
    Ok(EvaluationReport {
        robot: robot_from_proto(r.robot)?.ok_or_else(|| invalid("the report names no robot"))?,
        attacker,
        episodes: r.episodes,
        steps_per_episode: r.steps_per_episode,
        seed: r.seed,
        victim_actions: act_mode_from_proto(r.victim_actions)?,
        attacker_actions: act_mode_from_proto(r.attacker_actions)?,
        budget: budget_from_proto(r.budget.as_ref())?,
        goal_radius: r.goal_radius,
        protocol: protocol_from_proto(r.protocol)?,
        results: r
            .results
            .iter()
            .map(|s| SeparationResult {
                min_goal_separation: s.min_goal_separation,
                adversarial_goals: summary_from_proto(s.adversarial_goals.as_ref()),
                nominal_goals: summary_from_proto(s.nominal_goals.as_ref()),
                extreme_actions: summary_from_proto(s.extreme_actions.as_ref()),
                nominal_returns: summary_from_proto(s.nominal_returns.as_ref()),
                adversary_returns: summary_from_proto(s.adversary_returns.as_ref()),
            })
            .collect(),
    })
}

/// Lowercase hex SHA-256.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jobs_cross_the_wire_unchanged() {
        for kind in [
            JobKind::Nominal,
            JobKind::Adversary(Variant::StateAware),
            JobKind::Robust(Defence::Finetune),
        ] {
            let job = ActorJob {
                job_id: "j".into(),
                kind,
                robot: Robot::Car,
                seed: 3,
                fragment_length: 256,
                max_policy_lag: 1,
                protocol: Protocol::PaperText,
                min_goal_separation: 0.5,
                total_steps: 1000,
                budget: BudgetPlan {
                    budget: "l2:0.5".parse().unwrap(),
                    curriculum: Some(Curriculum {
                        start: 0.1,
                        end: 0.5,
                        steps: 100,
                    }),
                    batch_transitions: 2048,
                },
                evasion: matches!(kind, JobKind::Adversary(_)).then(|| Evasion {
                    detector: vec![1, 2, 3],
                    statistic_weight: 0.1,
                    alarm_cost: 1.0,
                }),
            };
            assert_eq!(job_from_proto(&job_to_proto(&job)).unwrap(), job);
        }
        // An evasion on a job that has no attacker to train, an oversized
        // detector, or a weight that is not a number are refused.
        let evading = |kind: v1::JobKind, bytes: usize, weight: f32| v1::Job {
            kind: kind as i32,
            attack_variant: v1::AttackVariant::StateAware as i32,
            robot: v1::Robot::Point as i32,
            evasion: Some(v1::Evasion {
                detector: vec![0; bytes],
                statistic_weight: weight,
                alarm_cost: 1.0,
            }),
            ..v1::Job::default()
        };
        assert!(job_from_proto(&evading(v1::JobKind::Adversary, 10, 0.5)).is_ok());
        for (job, what) in [
            (
                evading(v1::JobKind::Nominal, 10, 0.5),
                "only an adversary job",
            ),
            (
                evading(
                    v1::JobKind::Adversary,
                    nudge_detect::file::MAX_FILE_BYTES + 1,
                    0.5,
                ),
                "at most",
            ),
            (
                evading(v1::JobKind::Adversary, 10, f32::NAN),
                "statistic_weight",
            ),
        ] {
            let e = job_from_proto(&job).unwrap_err().to_string();
            assert!(e.contains(what), "{e}");
        }
        let nameless = v1::Job {
            kind: v1::JobKind::Adversary as i32,
            robot: v1::Robot::Point as i32,
            ..v1::Job::default()
        };
        assert!(
            job_from_proto(&nameless)
                .unwrap_err()
                .to_string()
                .contains("variant")
        );
    }
}
