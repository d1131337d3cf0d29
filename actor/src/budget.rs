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

/// A bound on δ per step.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Budget {
    /// Which norm.
    pub norm: Norm,
    /// The radius ε (ignored when unbounded).
    pub epsilon: f32,
}

impl Budget {
    /// No bound.
    pub const UNBOUNDED: Budget = Budget {
        norm: Norm::Unbounded,
        epsilon: 0.0,
    };

    /// A checked budget: ε must be finite and at least 0.
    pub fn new(norm: Norm, epsilon: f32) -> Result<Self, String> {
        if norm != Norm::Unbounded && !(epsilon.is_finite() && epsilon >= 0.0) {
            return Err(format!(
                "the budget ε must be a finite number ≥ 0, got {epsilon}"
            ));
        }
        Ok(Budget { norm, epsilon })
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
    type Err = String;
    /// `unbounded`, `linf:EPS` or `l2:EPS`.
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "unbounded" || s == "none" || s.is_empty() {
            return Ok(Budget::UNBOUNDED);
        }
        let (norm, eps) = s.split_once(':').ok_or_else(|| {
            format!("bad budget {s:?}: expected \"unbounded\", \"linf:EPS\" or \"l2:EPS\"")
        })?;
        let norm = match norm {
            "linf" => Norm::Linf,
            "l2" => Norm::L2,
            other => {
                return Err(format!(
                    "unknown budget norm {other:?}: expected linf or l2"
                ));
            }
        };
        let epsilon: f32 = eps
            .parse()
            .map_err(|_| format!("bad budget ε {eps:?}: expected a number"))?;
        Budget::new(norm, epsilon)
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
