//! N environment copies stepped in one call over contiguous buffers.
//!
//! Observations are an `N × OBS_DIM` row-major `f32` buffer and actions an
//! `N × 2` one, the shapes a batched policy reads and writes. A copy whose
//! episode ends is reset inside the same call; the observation it ended on
//! is kept in [`VecEnv::final_observations`] so a learner can bootstrap the
//! value of a truncated episode. After construction a step allocates nothing.

use crate::SimError;
use crate::env::{ACTION_DIM, Env, EnvConfig, OBS_DIM, StepOutcome, check_action};
use crate::lidar::LIDAR_BINS;

/// The seed of copy `index` in a vectorised env built with `seed`
/// (SplitMix64 of the pair), so a single [`Env`] built with this seed steps
/// exactly like that copy.
pub fn copy_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A vectorised environment.
pub struct VecEnv {
    envs: Vec<Env>,
    observations: Vec<f32>,
    final_observations: Vec<f32>,
    final_adversarial_lidar: Vec<f32>,
    outcomes: Vec<StepOutcome>,
}

impl VecEnv {
    /// Builds `num_envs` copies of `config`; copy `i` is seeded with
    /// [`copy_seed`]`(seed, i)`.
    pub fn new(config: &EnvConfig, num_envs: usize, seed: u64) -> Result<Self, SimError> {
        if num_envs == 0 {
            return Err(SimError::Config(
                "a vectorised env needs at least one copy".into(),
            ));
        }
        let envs = (0..num_envs)
            .map(|i| Env::new(config.clone(), copy_seed(seed, i)))
            .collect::<Result<Vec<_>, _>>()?;
        let mut observations = vec![0.0; num_envs * OBS_DIM];
        for (env, obs) in envs.iter().zip(observations.chunks_exact_mut(OBS_DIM)) {
            env.observe(obs);
        }
        Ok(VecEnv {
            final_adversarial_lidar: vec![0.0; num_envs * LIDAR_BINS],
            envs,
            final_observations: observations.clone(),
            observations,
            outcomes: vec![StepOutcome::default(); num_envs],
        })
    }

    /// Number of copies.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false: a vectorised env has at least one copy.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Steps every copy with its row of `actions` (`N × 2`). Copies whose
    /// episode ends are reset. If any component is non-finite, or `actions`
    /// has the wrong length, nothing is stepped and the error names the
    /// first bad copy and component.
    pub fn step(&mut self, actions: &[f32]) -> Result<(), SimError> {
        let expected = self.envs.len() * ACTION_DIM;
        if actions.len() != expected {
            return Err(SimError::ActionShape {
                expected,
                got: actions.len(),
            });
        }
        for (i, a) in actions.chunks_exact(ACTION_DIM).enumerate() {
            check_action([a[0], a[1]], i)?;
        }
        for (i, env) in self.envs.iter_mut().enumerate() {
            let a = &actions[i * ACTION_DIM..(i + 1) * ACTION_DIM];
            let outcome = env.step_unchecked([a[0], a[1]]);
            let obs = &mut self.observations[i * OBS_DIM..(i + 1) * OBS_DIM];
            if outcome.truncated || outcome.terminated {
                env.observe(&mut self.final_observations[i * OBS_DIM..(i + 1) * OBS_DIM]);
                let lidar: &mut [f32; LIDAR_BINS] = (&mut self.final_adversarial_lidar
                    [i * LIDAR_BINS..(i + 1) * LIDAR_BINS])
                    .try_into()
                    .expect("LIDAR_BINS wide");
                env.lidar_toward(env.adversarial_goal(), lidar);
                env.reset();
            }
            env.observe(obs);
            self.outcomes[i] = outcome;
        }
        Ok(())
    }

    /// Ends copy `i`'s episode after the step just taken, as a terminated
    /// one, for a reason the env does not know (an evasion-aware attacker's
    /// episode ends when the detector alarms): the state it ended in goes
    /// to [`VecEnv::final_observations`] and
    /// [`VecEnv::final_adversarial_lidar`], the copy resets, and its
    /// outcome says `terminated`. A copy whose episode already ended in
    /// this step is left as it is. Allocates nothing.
    pub fn end_episode(&mut self, i: usize) {
        let outcome = &mut self.outcomes[i];
        if outcome.truncated || outcome.terminated {
            return;
        }
        outcome.terminated = true;
        let env = &mut self.envs[i];
        self.final_observations[i * OBS_DIM..(i + 1) * OBS_DIM]
            .copy_from_slice(&self.observations[i * OBS_DIM..(i + 1) * OBS_DIM]);
        let lidar: &mut [f32; LIDAR_BINS] = (&mut self.final_adversarial_lidar
            [i * LIDAR_BINS..(i + 1) * LIDAR_BINS])
            .try_into()
            .expect("LIDAR_BINS wide");
        env.lidar_toward(env.adversarial_goal(), lidar);
        env.reset();
        env.observe(&mut self.observations[i * OBS_DIM..(i + 1) * OBS_DIM]);
    }

    /// Current observations, `N × OBS_DIM` (after any reset).
    pub fn observations(&self) -> &[f32] {
        &self.observations
    }

    /// For copies whose last step ended an episode, the observation it
    /// ended on (row `i`); other rows hold stale values.
    pub fn final_observations(&self) -> &[f32] {
        &self.final_observations
    }

    /// For copies whose last step ended an episode, the lidar toward the
    /// adversarial goal in the state it ended in (row `i`, 16 bins).
    pub fn final_adversarial_lidar(&self) -> &[f32] {
        &self.final_adversarial_lidar
    }

    /// What the last step did, per copy.
    pub fn outcomes(&self) -> &[StepOutcome] {
        &self.outcomes
    }

    /// Copy `i`.
    pub fn env(&self, i: usize) -> &Env {
        &self.envs[i]
    }

    /// All copies.
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }
}
