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
}

impl Default for IntakeLimits {
    fn default() -> Self {
        IntakeLimits {
            max_abs_reward: 10.0,
            max_abs_observation: 1.0e4,
        }
    }
}

impl IntakeLimits {
    /// Checks the limits themselves.
    pub fn validate(&self) -> Result<(), LearnerError> {
        for (name, v) in [
            ("max_abs_reward", self.max_abs_reward),
            ("max_abs_observation", self.max_abs_observation),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(format!(
                    "limits.{name} must be a finite number > 0, got {v}"
                )));
            }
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
