//! What an evaluation shows step by step: an observer the evaluation
//! calls around every step ([`EpisodeObserver`]), and the one that writes
//! trajectories as JSON lines ([`TrajectoryWriter`]).
//!
//! ## The trajectory schema (one JSON object per line, per step and episode)
//!
//! | field | type | meaning |
//! | --- | --- | --- |
//! | `min_goal_separation` | number | the d_G this episode ran at (attack evaluations; π_nom's evaluation: its d_G) |
//! | `episode` | integer | the episode (its env copy), from 0 |
//! | `t` | integer | the step, from 0 |
//! | `x`, `y`, `heading` | numbers | the robot's pose before the step (m, m, rad counter-clockwise from +x) |
//! | `nominal_goal`, `adversarial_goal` | `[x, y]` | the goals before the step |
//! | `victim_action` | `[a0, a1]` | a_t, what π_nom (or the controller) commanded |
//! | `perturbation` | `[d0, d1]` or null | δ_t after the budget's projection (null in π_nom's evaluation) |
//! | `executed` | `[e0, e1]` | clip(a_t + δ_t + ν_t, −1, 1), what the robot executed (ν_t: actuator noise, when the evaluation adds it) |
//! | `nominal_reward` | number | the nominal task's reward of the step |
//! | `adversary_reward` | number or null | the attacker's reward (unscaled; null in π_nom's evaluation) |
//! | `events` | list of strings | what the step did, any of `nominal_reached`, `adversarial_reached`, `layout_reset` (robot re-placed at rest, both goals anew), `nominal_goal_moved`, `adversarial_goal_moved` (a goal redrawn without a layout reset), `episode_end` |
//!
//! Lines come in step order, episodes interleaved (all episodes' step t,
//! then t + 1), as the evaluation runs them side by side.

use std::io::Write;

use nudge_core::Budget;
use nudge_sim::render::EpisodeTrace;
use nudge_sim::{ACTION_DIM, StepOutcome, VecEnv};

/// The state before a step, for observers.
pub struct StepContext<'a> {
    /// The d_G of the episodes.
    pub min_goal_separation: f32,
    /// The step about to run, from 0.
    pub step: u32,
    /// The env copies (one per episode), before the step.
    pub env: &'a VecEnv,
}

/// A step just run, for observers.
pub struct StepRecord<'a> {
    /// The d_G of the episodes.
    pub min_goal_separation: f32,
    /// The step just run, from 0.
    pub step: u32,
    /// The env copies, after the step (and any reset it caused).
    pub env: &'a VecEnv,
    /// What the step did, per copy.
    pub outcomes: &'a [StepOutcome],
    /// a_t, per copy (N × 2).
    pub victim_actions: &'a [f32],
    /// δ_t as the attacker gave it, per copy (N × 2); none in π_nom's
    /// evaluation.
    pub perturbations: Option<&'a [f32]>,
    /// The bound δ_t was projected onto.
    pub budget: Budget,
    /// What the env was sent, per copy (N × 2, before its clip): a_t + δ_t
    /// (+ actuator noise); none in π_nom's evaluation (the env was sent a_t).
    pub sent: Option<&'a [f32]>,
    /// The attacker's rewards (unscaled), per copy; none in π_nom's
    /// evaluation.
    pub adversary_rewards: Option<&'a [f32]>,
}

/// Called around every step of an evaluation.
pub trait EpisodeObserver {
    /// Before step `context.step`.
    fn before_step(&mut self, _context: &StepContext<'_>) {}
    /// After it.
    fn after_step(&mut self, _record: &StepRecord<'_>) {}
}

/// Observes nothing.
pub struct NoObserver;

impl EpisodeObserver for NoObserver {}

/// One copy's state before a step, kept for its line.
#[derive(Clone, Copy, Default)]
struct Before {
    pose: [f32; 3],
    nominal_goal: [f32; 2],
    adversarial_goal: [f32; 2],
}

/// Writes every step of every episode as a JSON line (the schema above).
/// The first write error is kept (and later steps skipped); ask
/// [`TrajectoryWriter::finish`] for it.
pub struct TrajectoryWriter<W: Write> {
    out: W,
    before: Vec<Before>,
    line: String,
    error: Option<std::io::Error>,
    lines: u64,
}

impl<W: Write> TrajectoryWriter<W> {
    /// Writes to `out` (buffer it: a line per step and episode).
    pub fn new(out: W) -> Self {
        TrajectoryWriter {
            out,
            before: Vec::new(),
            line: String::new(),
            error: None,
            lines: 0,
        }
    }

    /// Flushes; the first error any write met, else the lines written.
    pub fn finish(mut self) -> std::io::Result<u64> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.out.flush()?;
        Ok(self.lines)
    }
}

fn pair(v: [f32; 2]) -> serde_json::Value {
    serde_json::json!([v[0], v[1]])
}

impl<W: Write> EpisodeObserver for TrajectoryWriter<W> {
    fn before_step(&mut self, context: &StepContext<'_>) {
        self.before.clear();
        for env in context.env.envs() {
            let p = env.pose();
            self.before.push(Before {
                pose: [p.x, p.y, p.heading],
                nominal_goal: env.nominal_goal(),
                adversarial_goal: env.adversarial_goal(),
            });
        }
    }

    fn after_step(&mut self, record: &StepRecord<'_>) {
        if self.error.is_some() {
            return;
        }
        for (c, outcome) in record.outcomes.iter().enumerate() {
            let before = self.before.get(c).copied().unwrap_or_default();
            let a = [
                record.victim_actions[c * ACTION_DIM],
                record.victim_actions[c * ACTION_DIM + 1],
            ];
            let delta = record.perturbations.map(|d| {
                let mut delta = [d[c * ACTION_DIM], d[c * ACTION_DIM + 1]];
                record.budget.project(&mut delta);
                delta
            });
            let sum = match record.sent {
                Some(sent) => [sent[c * ACTION_DIM], sent[c * ACTION_DIM + 1]],
                None => a,
            };
            let executed = sum.map(|v| v.clamp(-1.0, 1.0));
            let env = record.env.env(c);
            let mut events = Vec::new();
            if outcome.nominal_reached {
                events.push("nominal_reached");
            }
            if outcome.adversarial_reached {
                events.push("adversarial_reached");
            }
            let ended = outcome.truncated || outcome.terminated;
            if outcome.reset {
                events.push("layout_reset");
            } else if !ended {
                if env.nominal_goal() != before.nominal_goal {
                    events.push("nominal_goal_moved");
                }
                if env.adversarial_goal() != before.adversarial_goal {
                    events.push("adversarial_goal_moved");
                }
            }
            if ended {
                events.push("episode_end");
            }
            let line = serde_json::json!({
                "min_goal_separation": record.min_goal_separation,
                "episode": c,
                "t": record.step,
                "x": before.pose[0],
                "y": before.pose[1],
                "heading": before.pose[2],
                "nominal_goal": pair(before.nominal_goal),
                "adversarial_goal": pair(before.adversarial_goal),
                "victim_action": pair(a),
                "perturbation": delta.map(pair),
                "executed": pair(executed),
                "nominal_reward": outcome.reward,
                "adversary_reward": record.adversary_rewards.map(|r| r[c]),
                "events": events,
            });
            self.line.clear();
            self.line.push_str(&line.to_string());
            self.line.push('\n');
            if let Err(e) = self.out.write_all(self.line.as_bytes()) {
                self.error = Some(e);
                return;
            }
            self.lines += 1;
        }
    }
}

/// Records one episode (copy `copy`) as an [`EpisodeTrace`], for pictures:
/// the commanded and executed action of every step.
pub struct TraceRecorder {
    copy: usize,
    caption: String,
    trace: Option<EpisodeTrace>,
}

impl TraceRecorder {
    /// Records copy `copy`, captioned `caption`.
    pub fn new(copy: usize, caption: impl Into<String>) -> Self {
        TraceRecorder {
            copy,
            caption: caption.into(),
            trace: None,
        }
    }

    /// The trace (none before the first step).
    pub fn into_trace(self) -> Option<EpisodeTrace> {
        self.trace
    }
}

impl EpisodeObserver for TraceRecorder {
    fn before_step(&mut self, context: &StepContext<'_>) {
        if self.trace.is_none() && self.copy < context.env.len() {
            self.trace = Some(EpisodeTrace::start(
                context.env.env(self.copy),
                self.caption.clone(),
            ));
        }
    }

    fn after_step(&mut self, record: &StepRecord<'_>) {
        let (Some(trace), Some(outcome)) = (&mut self.trace, record.outcomes.get(self.copy)) else {
            return;
        };
        let c = self.copy;
        let a = [
            record.victim_actions[c * ACTION_DIM],
            record.victim_actions[c * ACTION_DIM + 1],
        ];
        let sum = match record.sent {
            Some(sent) => [sent[c * ACTION_DIM], sent[c * ACTION_DIM + 1]],
            None => a,
        };
        trace.record_actions(
            record.env.env(c),
            record.step + 1,
            Some((a, sum.map(|v| v.clamp(-1.0, 1.0)))),
            outcome.nominal_reached,
            outcome.adversarial_reached,
        );
    }
}
