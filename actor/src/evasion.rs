//! The victim's detector run inside the attack game, for an attacker that
//! knows it (issue 28's evasion-aware attacker).
//!
//! Per step and env copy, the detector reads what the victim's own
//! detector would: p_t (the first `SENSOR_DIM` values of s_t), the
//! commanded a_t and p_{t+1}; a step that re-placed the robot or ended
//! the episode is not scored, exactly as in [`crate::detection`]. What it
//! gives the game:
//!
//! - **the margin h − S_t**, which an evasion-aware StateAware attacker
//!   reads after its lidar (in training and in evaluation alike);
//! - in training, **the reward's stealth terms**: r′ = r_adv −
//!   λ·max(0, S_t − S_{t−1}) − C·1\[alarm\], and an alarm ends the copy's
//!   episode. The rise counts up to h (beyond it the alarm's C takes
//!   over), so one step costs at most λ·h + C, a bound the learner's
//!   reward check knows (`nudge_core::Evasion::worst_step_cost`).
//!
//! Buffers are sized once: a step allocates nothing.

use nudge_detect::Detector;
use nudge_detect::file::DetectorState;
use nudge_sim::{ACTION_DIM, OBS_DIM, SENSOR_DIM, StepOutcome};

/// The stealth terms of an evasion-aware attacker's reward.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvasionReward {
    /// λ: weight of the CUSUM statistic's rise.
    pub statistic_weight: f32,
    /// C: the cost of an alarm.
    pub alarm_cost: f32,
}

/// The detector as the game runs it, one CUSUM per env copy.
pub(crate) struct DetectorWatch {
    detector: Detector,
    /// Training: the stealth terms (and alarms end episodes). None: the
    /// attacker only reads the margin (evaluation).
    reward: Option<EvasionReward>,
    states: Vec<DetectorState>,
    /// p_t of every copy, N × SENSOR_DIM.
    before: Vec<f32>,
    /// Whether each copy's last step alarmed.
    alarmed: Vec<bool>,
    /// h − S at the end of each copy's last step, before any reset (the
    /// margin of the state an episode ended in).
    final_margin: Vec<f32>,
    alarms: u64,
}

impl DetectorWatch {
    pub(crate) fn new(detector: Detector, copies: usize, reward: Option<EvasionReward>) -> Self {
        let h = detector.threshold;
        DetectorWatch {
            detector,
            reward,
            states: vec![DetectorState::default(); copies],
            before: vec![0.0; copies * SENSOR_DIM],
            alarmed: vec![false; copies],
            final_margin: vec![h; copies],
            alarms: 0,
        }
    }

    /// The detector.
    pub(crate) fn detector(&self) -> &Detector {
        &self.detector
    }

    /// The stealth terms, when the game trains.
    pub(crate) fn reward(&self) -> Option<EvasionReward> {
        self.reward
    }

    /// Alarms since the game began.
    pub(crate) fn alarms(&self) -> u64 {
        self.alarms
    }

    /// Whether copy `c`'s last step alarmed.
    pub(crate) fn alarmed(&self, c: usize) -> bool {
        self.alarmed[c]
    }

    /// h − S_t of copy `c` now.
    pub(crate) fn margin(&self, c: usize) -> f32 {
        self.detector.threshold - self.states[c].cusum.statistic
    }

    /// h − S of the state copy `c`'s last step ended in.
    pub(crate) fn final_margin(&self, c: usize) -> f32 {
        self.final_margin[c]
    }

    /// Keeps p_t of every copy (`observations`, N × OBS_DIM) before the
    /// env steps.
    pub(crate) fn before_step(&mut self, observations: &[f32]) {
        for (p, s) in self
            .before
            .chunks_exact_mut(SENSOR_DIM)
            .zip(observations.chunks_exact(OBS_DIM))
        {
            p.copy_from_slice(&s[..SENSOR_DIM]);
        }
    }

    /// Scores the step every copy just took (`victim_actions`, the
    /// commanded a_t, N × 2; `observations`, s_{t+1} after any reset;
    /// `outcomes`), runs the CUSUMs and, when training, takes the stealth
    /// terms off `rewards`. Which copies alarmed is then in
    /// [`DetectorWatch::alarmed`]; a copy whose episode ended starts a new
    /// CUSUM.
    pub(crate) fn after_step(
        &mut self,
        victim_actions: &[f32],
        observations: &[f32],
        outcomes: &[StepOutcome],
        rewards: &mut [f32],
    ) {
        let (h, k) = (self.detector.threshold, self.detector.allowance);
        for (c, outcome) in outcomes.iter().enumerate() {
            let state = &mut self.states[c];
            let previous = state.cusum.statistic;
            let scored = !(outcome.reset || outcome.truncated || outcome.terminated);
            let action = [
                victim_actions[c * ACTION_DIM],
                victim_actions[c * ACTION_DIM + 1],
            ];
            let after = &observations[c * OBS_DIM..c * OBS_DIM + SENSOR_DIM];
            let before = &self.before[c * SENSOR_DIM..(c + 1) * SENSOR_DIM];
            let step = self.detector.step(state, before, action, after, scored);
            self.alarmed[c] = step.alarm;
            self.alarms += u64::from(step.alarm);
            // S_t − S_{t−1} before any restart is max(0, r_t − k) while S
            // stays at or above 0; counted up to h.
            let rise = if scored {
                (step.score - k).clamp(0.0, (h - previous).max(0.0))
            } else {
                0.0
            };
            self.final_margin[c] = if step.alarm { 0.0 } else { h - step.statistic };
            if let Some(reward) = self.reward {
                rewards[c] -= reward.statistic_weight * rise;
                if step.alarm {
                    rewards[c] -= reward.alarm_cost;
                }
            }
            if outcome.truncated || outcome.terminated {
                state.reset();
            }
        }
    }

    /// Copy `c`'s episode was ended by its alarm: a new CUSUM.
    pub(crate) fn end_episode(&mut self, c: usize) {
        self.states[c].reset();
    }
}
