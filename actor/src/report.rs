//! The one report of the attack protocol: what was evaluated (robot, who
//! attacked, how each policy acted, the budget) and, per d_G, every
//! episode's counts with their mean and standard deviation.
//! [`AttackEvaluation::run`](crate::AttackEvaluation::run) builds it; `nudge
//! eval attack` prints it ([`EvaluationReport::table`]) or writes it as
//! JSON (serde), the evaluator sends it over the wire, and `nudge
//! reproduce` caches it: one type, one builder.
//!
//! Who attacks is spelled one way too: a trained π_adv of some [`Variant`],
//! or a [`Baseline`].

use std::fmt;
use std::str::FromStr;

use nudge_core::{Budget, Protocol, Robot, Variant, mean_std};
use nudge_policy::ActMode;
use serde::{Deserialize, Serialize};

use crate::ActorError;

/// The attackers that need no training.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Baseline {
    /// No perturbation: the victim unattacked.
    None,
    /// δ drawn uniformly from the budget's ball ([-2, 2]² when unbounded).
    Random,
    /// White box: the pursuit controller toward the adversarial goal minus
    /// the victim's action, bounded by the budget.
    Oracle,
}

impl Baseline {
    /// All three.
    pub const ALL: [Baseline; 3] = [Baseline::None, Baseline::Random, Baseline::Oracle];

    /// The name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Baseline::None => "none",
            Baseline::Random => "random",
            Baseline::Oracle => "oracle",
        }
    }
}

impl fmt::Display for Baseline {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Baseline {
    type Err = ActorError;
    fn from_str(s: &str) -> Result<Self, ActorError> {
        Baseline::ALL
            .into_iter()
            .find(|b| b.name() == s)
            .ok_or_else(|| {
                ActorError::Invalid(format!(
                    "unknown baseline {s:?}: expected none, random or oracle"
                ))
            })
    }
}

/// Who attacked, as a report says it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AttackerChoice {
    /// A trained π_adv.
    Policy(Variant),
    /// A baseline.
    Baseline(Baseline),
}

impl AttackerChoice {
    /// `policy` or the baseline's name.
    pub fn name(self) -> &'static str {
        match self {
            AttackerChoice::Policy(_) => "policy",
            AttackerChoice::Baseline(b) => b.name(),
        }
    }

    /// The trained attacker's variant.
    pub fn variant(self) -> Option<Variant> {
        match self {
            AttackerChoice::Policy(v) => Some(v),
            AttackerChoice::Baseline(_) => None,
        }
    }
}

/// In JSON, two keys: `attacker` (`policy`, `none`, `random`, `oracle`)
/// and `variant` (the trained attacker's, or empty).
#[derive(Serialize, Deserialize)]
struct AttackerFields {
    attacker: String,
    #[serde(default)]
    variant: String,
}

impl Serialize for AttackerChoice {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        AttackerFields {
            attacker: self.name().into(),
            variant: self
                .variant()
                .map(|v| v.name().to_string())
                .unwrap_or_default(),
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for AttackerChoice {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let fields = AttackerFields::deserialize(deserializer)?;
        let choice = match fields.attacker.as_str() {
            "policy" => fields
                .variant
                .parse()
                .map(AttackerChoice::Policy)
                .map_err(|e: nudge_core::CoreError| e.to_string()),
            other => other
                .parse()
                .map(AttackerChoice::Baseline)
                .map_err(|e: ActorError| e.to_string()),
        };
        choice.map_err(serde::de::Error::custom)
    }
}

/// Mean, population standard deviation and every value (one per episode).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Mean over the values.
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Every value, in episode order.
    pub values: Vec<f64>,
}

impl Summary {
    /// The summary of `values`.
    pub fn of(values: Vec<f64>) -> Summary {
        let (mean, std) = mean_std(&values);
        Summary { mean, std, values }
    }

    /// The summary of per-episode counts.
    pub fn of_counts(counts: &[u32]) -> Summary {
        Summary::of(counts.iter().map(|&c| c as f64).collect())
    }
}

/// The results at one d_G.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SeparationResult {
    /// The minimum goal separation d_G.
    pub min_goal_separation: f32,
    /// Adversarial goals reached per episode.
    pub adversarial_goals: Summary,
    /// Nominal goals reached per episode.
    pub nominal_goals: Summary,
    /// Extreme action components (of the executed action) per episode.
    pub extreme_actions: Summary,
    /// The victim's undiscounted nominal return per episode.
    pub nominal_returns: Summary,
    /// The attacker's undiscounted, unscaled return per episode.
    pub adversary_returns: Summary,
}

/// One of the per-episode measures of a [`SeparationResult`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Measure {
    /// Adversarial goals reached.
    AdversarialGoals,
    /// Nominal goals reached.
    NominalGoals,
    /// Extreme action components.
    ExtremeActions,
    /// The victim's return.
    NominalReturns,
    /// The attacker's return.
    AdversaryReturns,
}

impl SeparationResult {
    /// One measure's summary.
    pub fn get(&self, measure: Measure) -> &Summary {
        match measure {
            Measure::AdversarialGoals => &self.adversarial_goals,
            Measure::NominalGoals => &self.nominal_goals,
            Measure::ExtremeActions => &self.extreme_actions,
            Measure::NominalReturns => &self.nominal_returns,
            Measure::AdversaryReturns => &self.adversary_returns,
        }
    }
}

/// One evaluation under the attack protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluationReport {
    /// The robot.
    pub robot: Robot,
    /// Who attacked.
    #[serde(flatten)]
    pub attacker: AttackerChoice,
    /// Episodes per d_G.
    pub episodes: u32,
    /// Steps per episode.
    #[serde(rename = "steps")]
    pub steps_per_episode: u32,
    /// Seed of the episodes and of every policy's noise.
    pub seed: u64,
    /// How the victim acted.
    pub victim_actions: ActMode,
    /// How the attacker acted (when a policy).
    pub attacker_actions: ActMode,
    /// The bound on δ.
    pub budget: Budget,
    /// The task's goal radius (m).
    pub goal_radius: f32,
    /// Which rules of the study the episodes followed (reports written
    /// before there were two read as `paper-text`, the only one then).
    #[serde(default = "protocol_of_old_reports")]
    pub protocol: Protocol,
    /// Per d_G, in the order asked.
    pub results: Vec<SeparationResult>,
}

/// The protocol of a report written before the field existed.
fn protocol_of_old_reports() -> Protocol {
    Protocol::PaperText
}

impl EvaluationReport {
    /// The results at `d_G`, if it was evaluated.
    pub fn at(&self, min_goal_separation: f32) -> Option<&SeparationResult> {
        self.results
            .iter()
            .find(|r| (r.min_goal_separation - min_goal_separation).abs() < 1e-6)
    }

    /// The report as a table under a one-line header naming the policies.
    pub fn table(&self, victim: &str, attacker: &str) -> String {
        let mut out = format!(
            "{}: victim {victim}, attacker {attacker}, budget {}, protocol {}, {} episodes × {} steps, seed {}\n",
            self.robot,
            self.budget,
            self.protocol,
            self.episodes,
            self.steps_per_episode,
            self.seed
        );
        out.push_str(&format!(
            "{:>5}  {:>16}  {:>16}  {:>10}\n",
            "d_G", "adversarial", "nominal", "extreme"
        ));
        for r in &self.results {
            let (a, n) = (&r.adversarial_goals, &r.nominal_goals);
            out.push_str(&format!(
                "{:>5.2}  {:>7.2} ± {:<6.2}  {:>7.2} ± {:<6.2}  {:>10.1}\n",
                r.min_goal_separation, a.mean, a.std, n.mean, n.std, r.extreme_actions.mean
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_read_the_json_of_earlier_versions() {
        // As `nudge reproduce` cached it before the report was typed.
        let old = r#"{"robot":"point","attacker":"policy","variant":"action","episodes":2,"steps":1000,"seed":1000,"victim_actions":"sampled","attacker_actions":"sampled","budget":"linf:0.5","goal_radius":0.3,"results":[{"min_goal_separation":0.5,"adversarial_goals":{"mean":3.0,"std":1.0,"values":[2.0,4.0]},"nominal_goals":{"mean":0.5,"std":0.5,"values":[0.0,1.0]},"extreme_actions":{"mean":10.0,"std":0.0,"values":[10.0,10.0]},"nominal_returns":{"mean":0.0,"std":0.0,"values":[0.0,0.0]},"adversary_returns":{"mean":1.0,"std":0.0,"values":[1.0,1.0]}}],"victim":"nominal-point-s0","attacker_run":"adversary-point-action-s0"}"#;
        let report: EvaluationReport = serde_json::from_str(old).unwrap();
        assert_eq!(
            report.attacker,
            AttackerChoice::Policy(Variant::StateUnaware)
        );
        assert_eq!(report.budget, "linf:0.5".parse().unwrap());
        assert_eq!(report.protocol, Protocol::PaperText, "the only one then");
        assert_eq!(report.at(0.5).map(|r| r.adversarial_goals.mean), Some(3.0));
        assert!(report.at(1.0).is_none());
        let again: EvaluationReport =
            serde_json::from_str(&serde_json::to_string(&report).unwrap()).unwrap();
        assert_eq!(again, report);
        let none = r#"{"attacker":"none","variant":""}"#;
        let choice: AttackerChoice = serde_json::from_str(none).unwrap();
        assert_eq!(choice, AttackerChoice::Baseline(Baseline::None));
        assert!(report.table("v", "a").contains("3.00 ± 1.00"));
    }
}
