//! Between wire messages and core types, and the one place refusals become
//! gRPC statuses.

use nudge_learner::{EpisodeStats, Fragment, Refusal};
use nudge_proto::v1;
use sha2::{Digest, Sha256};
use tonic::Status;

/// Largest message a server accepts or sends (bytes): a checkpoint of the
/// largest networks plus room; anything bigger is refused by tonic.
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;

/// A refusal as the status the contract names.
pub fn refusal_status(r: Refusal) -> Status {
    match r {
        Refusal::InvalidArgument(m) => Status::invalid_argument(m),
        Refusal::NotFound(m) => Status::not_found(m),
        Refusal::FailedPrecondition(m) => Status::failed_precondition(m),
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
    let episodes = f
        .episodes
        .iter()
        .map(|e| EpisodeStats {
            episode_return: e.episode_return,
            nominal_goals: e.nominal_goals,
            adversarial_goals: e.adversarial_goals,
            extreme_actions: e.extreme_actions,
        })
        .collect();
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

/// The slot name of π_adv's fragments and versions in tandem defence jobs.
pub const ADVERSARY_SLOT: &str = "adversary";

/// A core fragment as a wire fragment of `slot` ("" for the job's trained
/// policy).
pub fn fragment_to_proto(
    f: Fragment,
    job_id: &str,
    actor_id: &str,
    obs_dim: usize,
    episodes: Vec<v1::EpisodeStats>,
    slot: &str,
) -> v1::RolloutFragment {
    v1::RolloutFragment {
        job_id: job_id.to_string(),
        actor_id: actor_id.to_string(),
        behaviour_version: f.behaviour_version,
        obs_dim: obs_dim as u32,
        act_dim: 2,
        observations: f.obs,
        actions: f.actions,
        log_probs: f.log_probs,
        rewards: f.rewards,
        terminated: f.terminated,
        truncated: f.truncated,
        bootstrap_observation: f.bootstrap_obs,
        episodes,
        slot: slot.to_string(),
    }
}

/// Lowercase hex SHA-256.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}
