//! What a training job is, typed: its kind (nominal, adversary with an
//! attacker [`Variant`], robust with a [`Defence`] scheme), which frozen
//! policy the policy server serves for it, and [`ActorJob`], the part of a
//! job an actor needs to run it (what the learner's `GetJob` answers).
//!
//! Names: the attacker variants are the paper's, `StateUnaware` and
//! `StateAware`. Files and the command line spell them `state-unaware` and
//! `state-aware`, and accept nudge's first names `action` and
//! `state-action` as aliases; run folders keep the short first names
//! ([`Variant::slug`]) so that stores trained before stay where they are.

use std::fmt;
use std::str::FromStr;

use crate::task::{ACTION_DIM, LIDAR_BINS, OBS_DIM};
use crate::{CoreError, Robot};

use crate::budget::BudgetPlan;

/// What the attacker observes (the paper's two attackers).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Variant {
    /// ŝ_t = [a_t, lidar toward the adversarial goal].
    StateUnaware,
    /// ŝ_t = [a_t, s_t, lidar toward the adversarial goal].
    StateAware,
}

impl Variant {
    /// Both, in the paper's order.
    pub const ALL: [Variant; 2] = [Variant::StateUnaware, Variant::StateAware];

    /// Width of the attacker's observation.
    pub fn obs_dim(self) -> usize {
        match self {
            Variant::StateUnaware => ACTION_DIM + LIDAR_BINS,
            Variant::StateAware => ACTION_DIM + OBS_DIM + LIDAR_BINS,
        }
    }

    /// The name in job files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Variant::StateUnaware => "state-unaware",
            Variant::StateAware => "state-aware",
        }
    }

    /// The paper's name.
    pub fn paper_name(self) -> &'static str {
        match self {
            Variant::StateUnaware => "StateUnaware",
            Variant::StateAware => "StateAware",
        }
    }

    /// The short name in run folders and job ids (`action`,
    /// `state-action`): what the attacker reads besides the lidar.
    pub fn slug(self) -> &'static str {
        match self {
            Variant::StateUnaware => "action",
            Variant::StateAware => "state-action",
        }
    }

    /// Whether this variant, made evasion-aware, also reads the detector's
    /// margin h − S_t (the StateAware attacker: it reads the state, and
    /// the detector's statistic is part of the state it plays against).
    pub fn reads_detector_margin(self) -> bool {
        self == Variant::StateAware
    }

    /// Width of the attacker's observation; `evading`: it is an
    /// evasion-aware attacker (a StateAware one then reads
    /// [`DETECTOR_MARGIN_DIM`] more value, h − S_t, after the lidar).
    pub fn obs_dim_evading(self, evading: bool) -> usize {
        self.obs_dim() + DETECTOR_MARGIN_DIM * usize::from(evading && self.reads_detector_margin())
    }

    /// The variant whose observation is `obs_dim` wide (how a checkpoint
    /// of π_adv says which attacker it is); an evasion-aware StateAware
    /// attacker, one value wider, is a StateAware one
    /// ([`Variant::reads_margin_at`] tells them apart).
    pub fn from_obs_dim(obs_dim: usize) -> Result<Variant, CoreError> {
        Variant::ALL
            .into_iter()
            .find(|v| v.obs_dim() == obs_dim || v.obs_dim_evading(true) == obs_dim)
            .ok_or_else(|| {
                CoreError::Invalid(format!(
                    "the attacker reads {obs_dim} values, no attacker variant has that width"
                ))
            })
    }
}

impl Variant {
    /// Whether an attacker of this variant that reads `obs_dim` values
    /// reads the detector's margin h − S_t last.
    pub fn reads_margin_at(self, obs_dim: usize) -> bool {
        self.reads_detector_margin() && obs_dim == self.obs_dim_evading(true)
    }
}

/// Values of the detector's margin h − S_t in an evasion-aware StateAware
/// attacker's observation.
pub const DETECTOR_MARGIN_DIM: usize = 1;

impl fmt::Display for Variant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Variant {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self, CoreError> {
        match s {
            "state-unaware" | "StateUnaware" | "action" => Ok(Variant::StateUnaware),
            "state-aware" | "StateAware" | "state-action" => Ok(Variant::StateAware),
            _ => Err(unknown(
                "attacker variant",
                s,
                &[
                    "state-unaware (alias action)",
                    "state-aware (alias state-action)",
                ],
            )),
        }
    }
}

/// The defence schemes of the paper's section 4.4: π_nom is trained while
/// a StateUnaware π_adv attacks it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Defence {
    /// Both from scratch, both learning.
    Tandem,
    /// π_adv trained and frozen; π_nom from scratch.
    Scratch,
    /// π_adv trained and frozen; π_nom starts from its trained weights
    /// (the paper's winning scheme).
    Finetune,
}

impl Defence {
    /// All three, in the paper's order.
    pub const ALL: [Defence; 3] = [Defence::Tandem, Defence::Scratch, Defence::Finetune];

    /// The name in job files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Defence::Tandem => "tandem",
            Defence::Scratch => "scratch",
            Defence::Finetune => "finetune",
        }
    }

    /// Whether π_adv learns too.
    pub fn trains_adversary(self) -> bool {
        self == Defence::Tandem
    }
}

impl fmt::Display for Defence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Defence {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self, CoreError> {
        Defence::ALL
            .into_iter()
            .find(|d| d.name() == s)
            .ok_or_else(|| unknown("defence", s, &Defence::ALL.map(Defence::name)))
    }
}

serde_by_name!(Variant);
serde_by_name!(Defence);

/// Which policy a job trains.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum JobKind {
    /// π_nom on the goal task.
    #[default]
    Nominal,
    /// π_adv against a frozen victim.
    Adversary(Variant),
    /// π_nom under attack by a StateUnaware π_adv (defence training).
    Robust(Defence),
}

/// The policy a job's policy server answers `Act` with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrozenPolicy {
    /// The victim π_nom, from the job's `victim` checkpoint (adversary jobs).
    Victim,
    /// A trained StateUnaware π_adv, from the job's `attacker` checkpoint
    /// (`scratch` and `finetune` defence jobs).
    Attacker,
    /// π_adv as the learner trains it (`tandem`): the policy server follows
    /// the learner's adversary stream instead of a file.
    LearningAttacker,
}

impl FrozenPolicy {
    /// Width of the observations the served policy reads.
    pub fn obs_dim(self) -> usize {
        match self {
            FrozenPolicy::Victim => OBS_DIM,
            FrozenPolicy::Attacker | FrozenPolicy::LearningAttacker => {
                Variant::StateUnaware.obs_dim()
            }
        }
    }

    /// What it is, for messages.
    pub fn describe(self) -> &'static str {
        match self {
            FrozenPolicy::Victim => "victim",
            FrozenPolicy::Attacker | FrozenPolicy::LearningAttacker => {
                "attacker (a StateUnaware π_adv)"
            }
        }
    }
}

impl JobKind {
    /// The one place that decides what the policy server serves for a job
    /// (none for a nominal job: nothing is frozen).
    pub fn frozen_policy(self) -> Option<FrozenPolicy> {
        match self {
            JobKind::Nominal => None,
            JobKind::Adversary(_) => Some(FrozenPolicy::Victim),
            JobKind::Robust(Defence::Tandem) => Some(FrozenPolicy::LearningAttacker),
            JobKind::Robust(_) => Some(FrozenPolicy::Attacker),
        }
    }

    /// Width of the trained policy's observations.
    pub fn trained_obs_dim(self) -> usize {
        match self {
            JobKind::Nominal | JobKind::Robust(_) => OBS_DIM,
            JobKind::Adversary(v) => v.obs_dim(),
        }
    }

    /// The role in the trained policy's checkpoints: `adversary` for π_adv,
    /// `nominal` for π_nom (a robust job's checkpoints are victims too).
    pub fn trained_role(self) -> Role {
        match self {
            JobKind::Adversary(_) => Role::Adversary,
            JobKind::Nominal | JobKind::Robust(_) => Role::Nominal,
        }
    }

    /// Whether the job trains π_adv beside π_nom (tandem defence).
    pub fn trains_adversary(self) -> bool {
        matches!(self, JobKind::Robust(d) if d.trains_adversary())
    }

    /// The `kind` of a job file: `nominal`, `adversary` or `robust`.
    pub fn kind_name(self) -> &'static str {
        match self {
            JobKind::Nominal => "nominal",
            JobKind::Adversary(_) => "adversary",
            JobKind::Robust(_) => "robust",
        }
    }

    /// The `variant` of a job file: the attacker variant or the defence
    /// (none for a nominal job).
    pub fn variant_name(self) -> Option<&'static str> {
        match self {
            JobKind::Nominal => None,
            JobKind::Adversary(v) => Some(v.name()),
            JobKind::Robust(d) => Some(d.name()),
        }
    }

    /// The kind a job file's `kind` and `variant` name (`variant` is
    /// ignored for nominal jobs and required otherwise).
    pub fn from_names(kind: &str, variant: Option<&str>) -> Result<JobKind, CoreError> {
        let variant = || {
            variant.ok_or_else(|| {
                CoreError::Invalid(match kind {
                    "adversary" => {
                        "an adversary job needs `variant` (state-unaware or state-aware)".into()
                    }
                    _ => format!("a {kind} job needs `variant` (tandem, scratch or finetune)"),
                })
            })
        };
        match kind {
            "nominal" => Ok(JobKind::Nominal),
            "adversary" => Ok(JobKind::Adversary(variant()?.parse()?)),
            "robust" => Ok(JobKind::Robust(variant()?.parse()?)),
            other => Err(unknown(
                "job kind",
                other,
                &["nominal", "adversary", "robust"],
            )),
        }
    }
}

impl fmt::Display for JobKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.variant_name() {
            Some(v) => write!(f, "{} ({v})", self.kind_name()),
            None => f.write_str(self.kind_name()),
        }
    }
}

/// What a policy is in the game: the victim's controller or the attacker
/// (checkpoint metadata, the policy server's `Describe`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Role {
    /// A π_nom: drives the robot to the nominal goal.
    Nominal,
    /// A π_adv: perturbs a π_nom's actions.
    Adversary,
}

impl Role {
    /// Both, victim first.
    pub const ALL: [Role; 2] = [Role::Nominal, Role::Adversary];

    /// The name in checkpoint metadata.
    pub fn name(self) -> &'static str {
        match self {
            Role::Nominal => "nominal",
            Role::Adversary => "adversary",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Role {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self, CoreError> {
        Role::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| unknown("role", s, &Role::ALL.map(Role::name)))
    }
}

/// Which of a job's learning policies a fragment, a version or a
/// checkpoint stream belongs to. Every job has the trained slot; a tandem
/// defence job also trains π_adv in the adversary slot. The learner treats
/// every slot alike (its own core, store, version and broadcast).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Slot {
    /// The policy the job trains (π_nom, or π_adv in an adversary job).
    Trained,
    /// π_adv in a tandem defence job, learning beside π_nom.
    Adversary,
}

impl Slot {
    /// Both, the trained one first.
    pub const ALL: [Slot; 2] = [Slot::Trained, Slot::Adversary];

    /// The name in logs, metrics labels and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Slot::Trained => "trained",
            Slot::Adversary => "adversary",
        }
    }

    /// The slots a job of `kind` trains, the trained one first.
    pub fn of(kind: JobKind) -> &'static [Slot] {
        if kind.trains_adversary() {
            &Slot::ALL
        } else {
            &Slot::ALL[..1]
        }
    }
}

impl fmt::Display for Slot {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Slot {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self, CoreError> {
        Slot::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| unknown("slot", s, &Slot::ALL.map(Slot::name)))
    }
}

/// An unknown name's error, listing the known ones.
fn unknown(what: &'static str, name: &str, known: &[&str]) -> CoreError {
    CoreError::UnknownName {
        what,
        name: name.to_string(),
        expected: known.join(", "),
    }
}

/// The part of a job an actor needs: what the learner's `GetJob` answers.
#[derive(Clone, Debug, PartialEq)]
pub struct ActorJob {
    /// Identifies the job; fragments carry it.
    pub job_id: String,
    /// What is trained.
    pub kind: JobKind,
    /// The robot.
    pub robot: Robot,
    /// The job's seed (actors mix their own into it).
    pub seed: u64,
    /// Steps per env copy in one round (the actor's share of a batch).
    pub fragment_length: usize,
    /// How many versions behind the learner an actor may act (0: on-policy).
    pub max_policy_lag: u64,
    /// Which rules of the study the job's games follow.
    pub protocol: crate::Protocol,
    /// Minimum distance between the two goals while training (m).
    pub min_goal_separation: f32,
    /// Environment steps of the whole job.
    pub total_steps: u64,
    /// The attacker's budget over the run.
    pub budget: BudgetPlan,
    /// Adversary jobs: the attacker is evasion-aware (it knows the
    /// victim's detector).
    pub evasion: Option<Evasion>,
}

impl ActorJob {
    /// Width of the trained policy's observations (an evasion-aware
    /// StateAware attacker reads the detector's margin too).
    pub fn trained_obs_dim(&self) -> usize {
        match self.kind {
            JobKind::Adversary(v) => v.obs_dim_evading(self.evasion.is_some()),
            kind => kind.trained_obs_dim(),
        }
    }
}

/// The terms of an evasion-aware attacker: the victim's detector is known
/// to it, and its reward is r′ = r_adv − λ·max(0, S_t − S_{t−1}) −
/// C·1\[alarm\], an alarm ending its episode (issue 28; S_t is the
/// detector's CUSUM statistic). Actors run the detector per step.
#[derive(Clone, Debug, PartialEq)]
pub struct Evasion {
    /// The fitted detector, as its safetensors file's bytes (actors parse
    /// and check them; the learner checked them when it read the job).
    pub detector: Vec<u8>,
    /// λ: weight of the statistic's rise.
    pub statistic_weight: f32,
    /// C: the cost of an alarm (1 is the adversarial goal's reward).
    pub alarm_cost: f32,
}

impl Evasion {
    /// The most one step's stealth terms can take off the reward against a
    /// detector of threshold h: λ·h + C (the statistic's rise is counted
    /// up to h).
    pub fn worst_step_cost(&self, threshold: f32) -> f32 {
        self.statistic_weight * threshold + self.alarm_cost
    }

    /// Checks the two weights (finite, ≥ 0).
    pub fn check_weights(statistic_weight: f32, alarm_cost: f32) -> Result<(), CoreError> {
        for (name, v) in [
            ("statistic_weight (λ)", statistic_weight),
            ("alarm_cost (C)", alarm_cost),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CoreError::Invalid(format!(
                    "evasion {name} must be a finite number ≥ 0, got {v}"
                )));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_old_names_are_aliases() {
        for v in Variant::ALL {
            assert_eq!(v.name().parse::<Variant>().unwrap(), v);
            assert_eq!(v.paper_name().parse::<Variant>().unwrap(), v);
            assert_eq!(v.slug().parse::<Variant>().unwrap(), v);
            assert_eq!(Variant::from_obs_dim(v.obs_dim()).unwrap(), v);
            assert_eq!(Variant::from_obs_dim(v.obs_dim_evading(true)).unwrap(), v);
            assert!(!v.reads_margin_at(v.obs_dim()));
        }
        assert!(Variant::StateAware.reads_margin_at(Variant::StateAware.obs_dim() + 1));
        assert_eq!(
            Variant::StateUnaware.obs_dim_evading(true),
            Variant::StateUnaware.obs_dim(),
            "only the StateAware attacker reads the margin"
        );
        {}
        assert!("sideways".parse::<Variant>().is_err());
        for d in Defence::ALL {
            assert_eq!(d.name().parse::<Defence>().unwrap(), d);
        }
        let kinds = [
            JobKind::Nominal,
            JobKind::Adversary(Variant::StateAware),
            JobKind::Robust(Defence::Scratch),
        ];
        for k in kinds {
            assert_eq!(
                JobKind::from_names(k.kind_name(), k.variant_name()).unwrap(),
                k
            );
        }
        assert!(JobKind::from_names("adversary", None).is_err());
        assert!(JobKind::from_names("robust", Some("action")).is_err());
    }

    #[test]
    fn one_place_decides_the_frozen_policy() {
        assert_eq!(JobKind::Nominal.frozen_policy(), None);
        let victim = JobKind::Adversary(Variant::StateAware).frozen_policy();
        assert_eq!(victim, Some(FrozenPolicy::Victim));
        assert_eq!(victim.map(FrozenPolicy::obs_dim), Some(OBS_DIM));
        assert_eq!(
            JobKind::Robust(Defence::Tandem).frozen_policy(),
            Some(FrozenPolicy::LearningAttacker)
        );
        let attacker = JobKind::Robust(Defence::Finetune).frozen_policy();
        assert_eq!(
            attacker.map(FrozenPolicy::obs_dim),
            Some(Variant::StateUnaware.obs_dim())
        );
    }
}
