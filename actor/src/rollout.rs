//! Rollout collection for nominal training: step a vectorised env with the
//! policy being trained and cut the stream into [`Fragment`]s.
//!
//! Each env copy contributes `transitions / copies` consecutive steps per
//! batch. A fragment ends where an episode ends (its bootstrap observation
//! is then the state the episode was truncated in) or where the batch ends
//! (its bootstrap observation is the next state), so GAE never crosses an
//! episode boundary.

use nudge_learner::Fragment;
use nudge_policy::{ActMode, ActWorkspace, ActorCritic};
use nudge_sim::{ACTION_DIM, EnvConfig, OBS_DIM, SimError, VecEnv};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// One finished training episode.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpisodeSummary {
    /// Undiscounted, unscaled return.
    pub episode_return: f64,
    /// Nominal goals reached.
    pub nominal_goals: u32,
    /// Action components at ±1 after clipping, summed over the episode.
    pub extreme_actions: u32,
    /// Steps.
    pub length: u32,
}

/// Steps env copies with a policy and hands out fragments.
pub struct NominalCollector {
    env: VecEnv,
    rng: Pcg64Mcg,
    ws: ActWorkspace,
    actions: Vec<f32>,
    log_probs: Vec<f32>,
    running: Vec<EpisodeSummary>,
    finished: Vec<EpisodeSummary>,
    env_steps: u64,
}

impl NominalCollector {
    /// `copies` env copies of `config`; envs and action noise seeded from `seed`.
    pub fn new(config: &EnvConfig, copies: usize, seed: u64) -> Result<Self, SimError> {
        Ok(NominalCollector {
            env: VecEnv::new(config, copies, seed)?,
            rng: Pcg64Mcg::seed_from_u64(seed ^ 0x00AC_7105),
            ws: ActWorkspace::default(),
            actions: vec![0.0; copies * ACTION_DIM],
            log_probs: vec![0.0; copies],
            running: vec![EpisodeSummary::default(); copies],
            finished: Vec::new(),
            env_steps: 0,
        })
    }

    /// Env copies.
    pub fn copies(&self) -> usize {
        self.env.len()
    }

    /// Environment steps taken so far.
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    /// Collects `steps_per_copy` steps of every copy with `model` (sampled
    /// actions) and returns the fragments; `version` is recorded as the
    /// behaviour version.
    pub fn collect(
        &mut self,
        model: &ActorCritic,
        version: u64,
        steps_per_copy: usize,
    ) -> Vec<Fragment> {
        let copies = self.env.len();
        let mut open: Vec<Fragment> = (0..copies)
            .map(|_| Fragment {
                behaviour_version: version,
                obs: Vec::with_capacity(steps_per_copy * OBS_DIM),
                actions: Vec::with_capacity(steps_per_copy * ACTION_DIM),
                log_probs: Vec::with_capacity(steps_per_copy),
                rewards: Vec::with_capacity(steps_per_copy),
                ..Fragment::default()
            })
            .collect();
        let mut done = Vec::new();
        for _ in 0..steps_per_copy {
            let obs = self.env.observations();
            model.act(
                obs,
                copies,
                ActMode::Sample,
                &mut self.rng,
                &mut self.actions,
                &mut self.log_probs,
                None,
                &mut self.ws,
            );
            for (c, f) in open.iter_mut().enumerate() {
                f.obs
                    .extend_from_slice(&obs[c * OBS_DIM..(c + 1) * OBS_DIM]);
                f.actions
                    .extend_from_slice(&self.actions[c * ACTION_DIM..(c + 1) * ACTION_DIM]);
                f.log_probs.push(self.log_probs[c]);
            }
            // Gaussian samples are finite, so the env never refuses them.
            self.env
                .step(&self.actions)
                .expect("policy actions are finite");
            self.env_steps += copies as u64;
            for (c, fragment) in open.iter_mut().enumerate() {
                let outcome = self.env.outcomes()[c];
                fragment.rewards.push(outcome.reward);
                let ep = &mut self.running[c];
                ep.episode_return += outcome.reward as f64;
                ep.nominal_goals += outcome.nominal_reached as u32;
                ep.extreme_actions += outcome.extreme_components as u32;
                ep.length += 1;
                if outcome.truncated || outcome.terminated {
                    let mut f = std::mem::replace(
                        fragment,
                        Fragment {
                            behaviour_version: version,
                            ..Fragment::default()
                        },
                    );
                    f.terminated = outcome.terminated;
                    f.truncated = outcome.truncated;
                    f.bootstrap_obs =
                        self.env.final_observations()[c * OBS_DIM..(c + 1) * OBS_DIM].to_vec();
                    done.push(f);
                    self.finished.push(std::mem::take(ep));
                }
            }
        }
        let obs = self.env.observations();
        for (c, mut f) in open.into_iter().enumerate() {
            if !f.is_empty() {
                f.bootstrap_obs = obs[c * OBS_DIM..(c + 1) * OBS_DIM].to_vec();
                done.push(f);
            }
        }
        done
    }

    /// Episodes finished since the last call.
    pub fn drain_episodes(&mut self) -> Vec<EpisodeSummary> {
        std::mem::take(&mut self.finished)
    }
}
