//! Generalised advantage estimation over one fragment.
//!
//! With `V` the value estimates of the fragment's states and `v_boot` the
//! value of its bootstrap observation:
//!
//! - the next-state value of the last transition is `0` if the episode
//!   terminated, and `v_boot` otherwise: a time-limit truncation bootstraps
//!   from V(s_T), and so does a fragment that stops mid-episode;
//! - `δ_t = r_t + γ V(s_{t+1}) − V(s_t)`, `A_t = δ_t + γ λ A_{t+1}`;
//! - the value target is `A_t + V(s_t)`.

/// Writes advantages and value targets for one fragment. `rewards` are
/// already scaled.
#[allow(clippy::too_many_arguments)]
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    bootstrap_value: f32,
    terminated: bool,
    gamma: f32,
    lambda: f32,
    advantages: &mut [f32],
    returns: &mut [f32],
) {
    let n = rewards.len();
    let mut next_advantage = 0.0f32;
    for t in (0..n).rev() {
        let next_value = if t + 1 == n {
            if terminated { 0.0 } else { bootstrap_value }
        } else {
            values[t + 1]
        };
        let delta = rewards[t] + gamma * next_value - values[t];
        next_advantage = delta + gamma * lambda * next_advantage;
        advantages[t] = next_advantage;
        returns[t] = next_advantage + values[t];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand-computed: γ = 0.9, λ = 0.5.
    #[test]
    fn truncation_bootstraps_and_termination_does_not() {
        let rewards = [1.0, 0.0, 2.0];
        let values = [0.5, 1.0, 1.5];
        let (g, l) = (0.9f32, 0.5f32);
        let mut adv = [0.0; 3];
        let mut ret = [0.0; 3];

        // Truncated (or cut mid-episode): bootstrap from V(s_T) = 4.
        gae(&rewards, &values, 4.0, false, g, l, &mut adv, &mut ret);
        let d2 = 2.0 + 0.9 * 4.0 - 1.5; // 4.1
        let d1 = 0.0 + 0.9 * 1.5 - 1.0; // 0.35
        let d0 = 1.0 + 0.9 * 1.0 - 0.5; // 1.4
        let a2 = d2;
        let a1 = d1 + 0.45 * a2;
        let a0 = d0 + 0.45 * a1;
        for (got, want) in adv.iter().zip([a0, a1, a2]) {
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
        assert!((ret[0] - (a0 + 0.5)).abs() < 1e-6);

        // Terminated: no bootstrap.
        gae(&rewards, &values, 4.0, true, g, l, &mut adv, &mut ret);
        let a2 = 2.0 - 1.5;
        let a1 = d1 + 0.45 * a2;
        let a0 = d0 + 0.45 * a1;
        for (got, want) in adv.iter().zip([a0, a1, a2]) {
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
    }
}
