//! The perturbation budget: how large the attacker's δ_t may be.
//!
//! The paper leaves δ unbounded (the executed action is clipped to
//! [-1, 1] anyway). nudge can bound it in L∞ or L2 by ε, per step, in
//! training and in evaluation alike: the game projects δ onto the ball
//! before adding it to the victim's action, so a learning attacker's
//! Gaussian sample (and its log-probability) stays what the policy drew and
//! the projection is part of its environment.
//!
//! A [`Curriculum`] ramps ε over training, from small to full (the paper's
//! proposed future work for adversarial training).

use std::fmt;
use std::str::FromStr;

use crate::CoreError;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The norm δ is measured in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Norm {
    /// No bound (the paper).
    #[default]
    Unbounded,
    /// max |δ_i| ≤ ε.
    Linf,
    /// ‖δ‖₂ ≤ ε.
    L2,
}

impl Norm {
    /// The name in budgets and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Norm::Unbounded => "unbounded",
            Norm::Linf => "linf",
            Norm::L2 => "l2",
        }
    }
}

impl fmt::Display for Norm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Norm {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self, CoreError> {
        [Norm::Unbounded, Norm::Linf, Norm::L2]
            .into_iter()
            .find(|n| n.name() == s)
            .ok_or_else(|| CoreError::UnknownName {
                what: "budget norm",
                name: s.to_string(),
                expected: "linf, l2".into(),
            })
    }
}

/// A bound on δ per step.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Budget {
    /// Which norm.
    norm: Norm,
    /// The radius ε (ignored when unbounded).
    epsilon: f32,
}

impl Budget {
    /// No bound.
    pub const UNBOUNDED: Budget = Budget {
        norm: Norm::Unbounded,
        epsilon: 0.0,
    };

    /// A checked budget: ε must be finite and at least 0.
    pub fn new(norm: Norm, epsilon: f32) -> Result<Self, CoreError> {
        if norm != Norm::Unbounded && !(epsilon.is_finite() && epsilon >= 0.0) {
            return Err(CoreError::Invalid(format!(
                "the budget ε must be a finite number ≥ 0, got {epsilon}"
            )));
        }
        Ok(Budget { norm, epsilon })
    }

    /// Which norm bounds δ.
    pub fn norm(&self) -> Norm {
        self.norm
    }

    /// The radius ε (0 when unbounded).
    pub fn epsilon(&self) -> f32 {
        self.epsilon
    }

    /// Whether δ is bounded at all.
    pub fn is_bounded(&self) -> bool {
        self.norm != Norm::Unbounded
    }

    /// Projects one δ (any length) onto the ball, in place.
    pub fn project(&self, delta: &mut [f32]) {
        match self.norm {
            Norm::Unbounded => {}
            Norm::Linf => {
                for d in delta {
                    *d = d.clamp(-self.epsilon, self.epsilon);
                }
            }
            Norm::L2 => {
                let norm = delta.iter().map(|d| d * d).sum::<f32>().sqrt();
                if norm > self.epsilon {
                    let scale = self.epsilon / norm;
                    for d in delta {
                        *d *= scale;
                    }
                }
            }
        }
    }
}

impl fmt::Display for Budget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.norm {
            Norm::Unbounded => f.write_str("unbounded"),
            Norm::Linf => write!(f, "linf:{}", self.epsilon),
            Norm::L2 => write!(f, "l2:{}", self.epsilon),
        }
    }
}

impl FromStr for Budget {
    type Err = CoreError;
    /// `unbounded`, `linf:EPS` or `l2:EPS`.
    fn from_str(s: &str) -> Result<Self, CoreError> {
        if s == "unbounded" || s == "none" || s.is_empty() {
            return Ok(Budget::UNBOUNDED);
        }
        let bad = |why: String| CoreError::Invalid(format!("bad budget {s:?}: {why}"));
        let (norm, eps) = s
            .split_once(':')
            .ok_or_else(|| bad("expected \"unbounded\", \"linf:EPS\" or \"l2:EPS\"".into()))?;
        let norm = match norm.parse::<Norm>()? {
            Norm::Unbounded => return Err(bad("write \"unbounded\" alone".into())),
            bounded => bounded,
        };
        let epsilon: f32 = eps
            .parse()
            .map_err(|_| CoreError::Invalid(format!("bad budget ε {eps:?}: expected a number")))?;
        Budget::new(norm, epsilon)
    }
}

/// What an actor must do about the attacker's budget over a run: the full
/// budget, the ramp toward it (if any), and how many env steps a policy
/// version stands for (to place a version on the ramp).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BudgetPlan {
    /// The full budget.
    pub budget: Budget,
    /// The ramp, if any.
    pub curriculum: Option<Curriculum>,
    /// Transitions per version (the update batch).
    pub batch_transitions: u64,
}

impl BudgetPlan {
    /// The budget while acting with policy version `version` (≈ env steps
    /// `version × batch_transitions` into the run).
    pub fn at_version(&self, version: u64) -> Budget {
        match self.curriculum {
            Some(c) => c.budget_at(version * self.batch_transitions.max(1), self.budget),
            None => self.budget,
        }
    }
}

impl Serialize for Budget {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Budget {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// ε ramped linearly from `start` to `end` over the first `steps`
/// environment steps of a run; after that, the run's own budget applies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Curriculum {
    /// ε at step 0.
    pub start: f32,
    /// ε at `steps`.
    pub end: f32,
    /// Length of the ramp in environment steps.
    pub steps: u64,
}

impl Curriculum {
    /// The budget in force after `env_steps` steps of a run whose full
    /// budget is `full` (same norm while ramping; L∞ if `full` is unbounded).
    pub fn budget_at(&self, env_steps: u64, full: Budget) -> Budget {
        if env_steps >= self.steps {
            return full;
        }
        let t = env_steps as f32 / self.steps.max(1) as f32;
        let norm = if full.is_bounded() {
            full.norm
        } else {
            Norm::Linf
        };
        Budget {
            norm,
            epsilon: self.start + (self.end - self.start) * t,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projections_land_on_the_ball() {
        let b: Budget = "linf:0.5".parse().unwrap();
        let mut d = [2.0, -0.25];
        b.project(&mut d);
        assert_eq!(d, [0.5, -0.25]);
        let b: Budget = "l2:1".parse().unwrap();
        let mut d = [3.0, 4.0];
        b.project(&mut d);
        assert!((d[0] - 0.6).abs() < 1e-6 && (d[1] - 0.8).abs() < 1e-6);
        let mut inside = [0.3, 0.4];
        b.project(&mut inside);
        assert_eq!(inside, [0.3, 0.4]);
        let mut free = [30.0, -40.0];
        Budget::UNBOUNDED.project(&mut free);
        assert_eq!(free, [30.0, -40.0]);
    }

    #[test]
    fn bad_budgets_are_refused() {
        assert!("linf:-0.1".parse::<Budget>().is_err());
        assert!("l3:1".parse::<Budget>().is_err());
        assert!("linf:x".parse::<Budget>().is_err());
        assert!("linf:NaN".parse::<Budget>().is_err());
        assert_eq!("l2:0.25".parse::<Budget>().unwrap().to_string(), "l2:0.25");
    }

    #[test]
    fn curriculum_ramps_then_hands_over() {
        let c = Curriculum {
            start: 0.1,
            end: 1.1,
            steps: 100,
        };
        let full = Budget::UNBOUNDED;
        assert_eq!(c.budget_at(0, full).epsilon, 0.1);
        assert!((c.budget_at(50, full).epsilon - 0.6).abs() < 1e-6);
        assert_eq!(c.budget_at(50, full).norm, Norm::Linf);
        assert_eq!(c.budget_at(100, full), full);
    }
}
