//! The staleness rule, written once: how far a behaviour policy may trail
//! the newest version and still be learnt from. The learner's intake, its
//! core and the actor's wait for weights all ask [`within_policy_lag`].

use crate::CoreError;

/// The largest `max_policy_lag` a job may set. An off-policy actor that
/// trails by more than this many versions learns nothing PPO can use, and
/// the bound keeps the value within the wire's `uint32`.
pub const MAX_POLICY_LAG: u64 = 1_000;

/// Whether data made by `behaviour_version` may be used while the newest
/// version is `newest_version`: it trails by at most `max_policy_lag`
/// versions (data from a version newer than the newest trails by none).
pub fn within_policy_lag(newest_version: u64, behaviour_version: u64, max_policy_lag: u64) -> bool {
    newest_version.saturating_sub(behaviour_version) <= max_policy_lag
}

/// Checks a job's `max_policy_lag` against [`MAX_POLICY_LAG`].
pub fn check_max_policy_lag(max_policy_lag: u64) -> Result<(), CoreError> {
    if max_policy_lag <= MAX_POLICY_LAG {
        Ok(())
    } else {
        Err(CoreError::Invalid(format!(
            "max_policy_lag {max_policy_lag} is above {MAX_POLICY_LAG}"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn data_trailing_by_up_to_the_lag_is_fresh() {
        assert!(within_policy_lag(5, 5, 0));
        assert!(!within_policy_lag(5, 4, 0));
        assert!(within_policy_lag(5, 3, 2));
        assert!(!within_policy_lag(5, 2, 2));
        assert!(
            within_policy_lag(5, 9, 0),
            "ahead of the newest trails by none"
        );
        assert!(check_max_policy_lag(MAX_POLICY_LAG).is_ok());
        assert!(check_max_policy_lag(MAX_POLICY_LAG + 1).is_err());
        assert!(check_max_policy_lag(u64::MAX).is_err());
    }
}
