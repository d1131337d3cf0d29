//! What the learner takes from actors, and what it refuses: every fragment
//! and every episode summary is checked against the job's networks and its
//! [`IntakeLimits`] before anything is queued, so that one bad push (sizes
//! that do not match, a NaN, a finite but absurd reward, a fragment longer
//! than a round, a made-up episode) changes nothing. A fragment older than
//! `max_policy_lag` allows is not an error: it is counted as stale and not
//! used ([`FragmentCheck::Stale`]).

use nudge_core::{EpisodeStats, Fragment, within_policy_lag};

use crate::error::{LearnerError, invalid};
use nudge_policy::Architecture;
use serde::{Deserialize, Serialize};

/// Bounds on what an actor may send, per job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IntakeLimits {
    /// Largest |reward| of one transition (unscaled). The game's rewards
    /// stay within ±2 (progress of one step plus a goal's bonus).
    pub max_abs_reward: f32,
    /// Largest |value| of an observation. The sensors read a few tens at
    /// most (the accelerometer's 9.81 is the largest steady value).
    pub max_abs_observation: f32,
    /// Largest |component| of a sampled action, as the actor drew it
    /// (before the env clips it): a Gaussian draw around the policy's
    /// mean, so unbounded in principle.
    pub max_abs_action: f32,
    /// Smallest log-probability of a sampled action under the behaviour
    /// policy. Below it the update's probability ratio overflows.
    pub min_log_prob: f32,
    /// Largest log-probability of a sampled action.
    pub max_log_prob: f32,
}

/// The default bound on |action|. Honest actions grow with training where
/// the env clips them: a policy's means drift past the actuators'
/// saturation. Sampled |a| reached 19.1 over a 5M-step Car π_nom run, 11.5
/// over 3M Point π_nom steps and 9.0 over 3M steps of a Car attacker
/// (measured at intake, `nudge train ... --envs 16`). Huge actions harm an
/// update only through a huge probability ratio, which the log-probability
/// bounds stop; this bound stops values no actor samples (3e38).
pub const DEFAULT_MAX_ABS_ACTION: f32 = 1.0e4;
/// The default lower bound on log-probabilities. A two-component Gaussian
/// draw below −60 needs |z| > 7.5 on both at once; the same runs reached
/// −17.8 at the lowest. Above it the update's ratio `exp(log π − old)`
/// stays below e^68 (f32 overflows past e^88), so a behaviour
/// log-probability alone cannot make an update non-finite.
pub const DEFAULT_MIN_LOG_PROB: f32 = -60.0;
/// The default upper bound on log-probabilities: a density peak, at most
/// `Σ −log σ − 0.92`, which σ would have to shrink to e^-30 to pass (the
/// same runs reached 0.78 at the highest).
pub const DEFAULT_MAX_LOG_PROB: f32 = 60.0;

impl Default for IntakeLimits {
    fn default() -> Self {
        IntakeLimits {
            max_abs_reward: 10.0,
            max_abs_observation: 1.0e4,
            max_abs_action: DEFAULT_MAX_ABS_ACTION,
            min_log_prob: DEFAULT_MIN_LOG_PROB,
            max_log_prob: DEFAULT_MAX_LOG_PROB,
        }
    }
}

impl IntakeLimits {
    /// Checks the limits themselves.
    pub fn validate(&self) -> Result<(), LearnerError> {
        for (name, v) in [
            ("max_abs_reward", self.max_abs_reward),
            ("max_abs_observation", self.max_abs_observation),
            ("max_abs_action", self.max_abs_action),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(format!(
                    "limits.{name} must be a finite number > 0, got {v}"
                )));
            }
        }
        let (low, high) = (self.min_log_prob, self.max_log_prob);
        if !(low.is_finite() && high.is_finite() && low < high) {
            return Err(invalid(format!(
                "limits.min_log_prob and max_log_prob must be finite with min < max, got {low} and {high}"
            )));
        }
        Ok(())
    }
}

/// Why a fragment was refused, with the gRPC status it maps to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// Wrong sizes, non-finite numbers, values beyond the job's limits.
    InvalidArgument(String),
    /// A version the learner has not published.
    FailedPrecondition(String),
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::InvalidArgument(m) | Refusal::FailedPrecondition(m) => f.write_str(m),
        }
    }
}

/// What a checked fragment is good for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FragmentCheck {
    /// Take it.
    Take,
    /// Well formed, but older than `max_policy_lag` allows: count, do not use.
    Stale,
}

/// Everything a fragment is checked against.
#[derive(Clone, Debug)]
pub struct IntakeRules<'a> {
    /// The trained networks' sizes.
    pub architecture: &'a Architecture,
    /// The job's bounds.
    pub limits: &'a IntakeLimits,
    /// The longest fragment a round can make (steps per env copy).
    pub max_fragment_length: usize,
    /// The longest episode (the env's time limit).
    pub max_episode_length: u32,
    /// The learner's newest version.
    pub learner_version: u64,
    /// How many versions a fragment may trail it.
    pub max_policy_lag: u64,
}

impl IntakeRules<'_> {
    /// Checks one fragment and the episodes that ended with it.
    pub fn check(
        &self,
        fragment: &Fragment,
        episodes: &[EpisodeStats],
    ) -> Result<FragmentCheck, Refusal> {
        let invalid = Refusal::InvalidArgument;
        let arch = self.architecture;
        fragment
            .validate(arch.obs_dim, arch.act_dim)
            .map_err(|e| invalid(e.to_string()))?;
        if fragment.len() > self.max_fragment_length {
            return Err(invalid(format!(
                "fragment holds {} transitions, a round of this job makes at most {}",
                fragment.len(),
                self.max_fragment_length
            )));
        }
        let limits = self.limits;
        if let Some(i) = fragment
            .rewards
            .iter()
            .position(|r| r.abs() > limits.max_abs_reward)
        {
            return Err(invalid(format!(
                "reward {i} is {}, beyond the job's limit ±{}",
                fragment.rewards[i], limits.max_abs_reward
            )));
        }
        if let Some(i) = fragment
            .actions
            .iter()
            .position(|a| a.abs() > limits.max_abs_action)
        {
            return Err(invalid(format!(
                "action value {i} is {}, beyond the job's limit ±{}",
                fragment.actions[i], limits.max_abs_action
            )));
        }
        let (low, high) = (limits.min_log_prob, limits.max_log_prob);
        if let Some(i) = fragment
            .log_probs
            .iter()
            .position(|l| !(low..=high).contains(l))
        {
            return Err(invalid(format!(
                "log-probability {i} is {}, outside the job's limits {low}..={high}",
                fragment.log_probs[i]
            )));
        }
        let observations = fragment.obs.iter().chain(&fragment.bootstrap_obs);
        if let Some(v) = observations
            .copied()
            .find(|o| o.abs() > limits.max_abs_observation)
        {
            return Err(invalid(format!(
                "an observation value is {v}, beyond the job's limit ±{}",
                limits.max_abs_observation
            )));
        }
        for (i, e) in episodes.iter().enumerate() {
            self.check_episode(e)
                .map_err(|m| invalid(format!("episode {i}: {m}")))?;
        }
        if fragment.behaviour_version > self.learner_version {
            return Err(Refusal::FailedPrecondition(format!(
                "behaviour version {} is newer than the learner's {}",
                fragment.behaviour_version, self.learner_version
            )));
        }
        if within_policy_lag(
            self.learner_version,
            fragment.behaviour_version,
            self.max_policy_lag,
        ) {
            Ok(FragmentCheck::Take)
        } else {
            Ok(FragmentCheck::Stale)
        }
    }

    fn check_episode(&self, e: &EpisodeStats) -> Result<(), Refusal> {
        if e.length == 0 || e.length > self.max_episode_length {
            return Err(Refusal::InvalidArgument(format!(
                "length {} is outside 1..={}",
                e.length, self.max_episode_length
            )));
        }
        let bound = self.limits.max_abs_reward as f64 * e.length as f64;
        if !e.episode_return.is_finite() || e.episode_return.abs() > bound {
            return Err(Refusal::InvalidArgument(format!(
                "return {} is not finite or beyond ±{bound} for {} steps",
                e.episode_return, e.length
            )));
        }
        if e.nominal_goals > e.length || e.adversarial_goals > e.length {
            return Err(Refusal::InvalidArgument(format!(
                "more goals than its {} steps",
                e.length
            )));
        }
        if e.extreme_actions > 2 * e.length {
            return Err(Refusal::InvalidArgument(format!(
                "{} extreme action components in {} steps of two",
                e.extreme_actions, e.length
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fragment(len: usize, version: u64) -> Fragment {
        Fragment {
            obs: vec![0.5; len * 28],
            actions: vec![0.1; len * 2],
            log_probs: vec![-1.0; len],
            rewards: vec![0.01; len],
            terminated: false,
            truncated: false,
            bootstrap_obs: vec![0.5; 28],
            behaviour_version: version,
        }
    }

    #[test]
    fn bounds_lengths_episodes_and_versions() {
        let arch = Architecture::nominal(28, 2);
        let limits = IntakeLimits::default();
        let rules = IntakeRules {
            architecture: &arch,
            limits: &limits,
            max_fragment_length: 16,
            max_episode_length: 1000,
            learner_version: 5,
            max_policy_lag: 1,
        };
        let episode = EpisodeStats {
            episode_return: 3.0,
            nominal_goals: 2,
            length: 1000,
            ..EpisodeStats::default()
        };
        assert_eq!(
            rules.check(&fragment(16, 5), &[episode]),
            Ok(FragmentCheck::Take)
        );
        assert_eq!(rules.check(&fragment(16, 4), &[]), Ok(FragmentCheck::Take));
        assert_eq!(rules.check(&fragment(16, 3), &[]), Ok(FragmentCheck::Stale));
        assert!(matches!(
            rules.check(&fragment(16, 6), &[]),
            Err(Refusal::FailedPrecondition(_))
        ));
        assert!(matches!(
            rules.check(&fragment(17, 5), &[]),
            Err(Refusal::InvalidArgument(_))
        ));
        let mut huge = fragment(4, 5);
        huge.rewards[2] = 3e38;
        let refused = rules.check(&huge, &[]).unwrap_err().to_string();
        assert!(
            refused.contains("reward 2 is") && refused.contains("±10"),
            "{refused}"
        );
        let mut far = fragment(4, 5);
        far.bootstrap_obs[0] = 1e9;
        assert!(rules.check(&far, &[]).is_err());
        let mut wild = fragment(4, 5);
        wild.actions[3] = 3e38;
        let refused = rules.check(&wild, &[]).unwrap_err().to_string();
        assert!(refused.contains("action value 3 is"), "{refused}");
        for log_prob in [-1000.0, 1000.0] {
            let mut unlikely = fragment(4, 5);
            unlikely.log_probs[1] = log_prob;
            let refused = rules.check(&unlikely, &[]).unwrap_err().to_string();
            assert!(refused.contains("log-probability 1 is"), "{refused}");
        }
        for bad in [
            EpisodeStats {
                episode_return: f64::NAN,
                ..episode
            },
            EpisodeStats {
                episode_return: 1e6,
                ..episode
            },
            EpisodeStats {
                length: 5000,
                ..episode
            },
            EpisodeStats {
                nominal_goals: 1001,
                ..episode
            },
        ] {
            assert!(rules.check(&fragment(4, 5), &[bad]).is_err(), "{bad:?}");
        }
    }
}
