//! What reaching a goal does to an episode: [`GoalRules`].
//!
//! An env always does what Safety Gym's `Engine.step` does: a nominal goal
//! the robot *meets* (its centre within `goal_radius` after the step) pays
//! `reward_goal` and gets a reaction. Everything past that is a rule of the
//! game, set here: where a met nominal goal goes, whether a wider check
//! after the step resets the whole layout (the paper's scripts count the
//! nominal goal at 0.35 m that way), what reaching the adversarial goal
//! does, which goal is handled first, how a new layout is placed, and
//! whether the time limit ends an episode as a terminal state.
//!
//! The values that make the study's two protocols are chosen in
//! `nudge-actor` (module `protocol`); these types only name the mechanics.

/// What happens when the robot meets the nominal goal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NominalReached {
    /// Draw a new nominal goal at least d_G from the adversarial goal; the
    /// robot goes on (Safety Gym's continue-goal, with nudge's separation).
    NewNominalGoal,
    /// Draw a new nominal goal with Safety Gym's keep-outs only: the
    /// adversarial goal is no part of Safety Gym's layout, so the moved goal
    /// may land anywhere relative to it (`Engine.step` as the paper's code
    /// ran it). The robot goes on.
    NewNominalGoalAnywhere,
    /// Draw both goals anew; the robot goes on.
    NewBothGoals,
}

/// What happens when the robot reaches the adversarial goal (its centre
/// within `goal_radius`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdversarialReached {
    /// Nothing: the goal stays where it is.
    KeepGoals,
    /// Draw both goals anew; the robot goes on.
    NewBothGoals,
    /// A new layout by [`GoalRules::placement`]: the robot re-placed at
    /// rest, both goals anew (the paper's scripts call `env.reset()`).
    Reset,
}

/// Which goal is handled first in a step that reaches both.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GoalOrder {
    /// The adversarial goal: reaching it with a redraw skips the nominal
    /// goal's reaction; both count.
    AdversarialFirst,
    /// The order of the paper's scripts: the met nominal goal's reaction
    /// (inside `env.step`), then the nominal reset check, then the
    /// adversarial goal, checked on the layout those leave.
    NominalFirst,
}

/// How a new layout (an episode's start, or a reset) is placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Placement {
    /// The robot; the nominal goal away from it; the adversarial goal away
    /// from the robot and at least d_G from the nominal goal.
    Separated,
    /// The paper's scripts: the adversarial goal is the goal of a first
    /// Safety Gym reset, whose robot pose is discarded; the robot and the
    /// nominal goal come from further resets, repeated until the nominal
    /// goal lies at least d_G from the adversarial one. Nothing keeps the
    /// adversarial goal away from the robot.
    TwoResets,
}

/// How the time limit ends an episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeLimit {
    /// Truncation after `episode_steps`: the learner bootstraps V(s_T).
    Truncates,
    /// Safety Gym's `done` as ChainerRL reads it: when the env's own step
    /// count since its last reset reaches `episode_steps` the episode ends
    /// as terminal (no bootstrap); an episode in which the game reset the
    /// layout is truncated at `episode_steps` (the scripts' own loop limit).
    SafetyGymDone,
}

/// The reactions to reaching each goal, and the episode's placement and
/// end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoalRules {
    /// On meeting the nominal goal.
    pub nominal_reached: NominalReached,
    /// On reaching the adversarial goal.
    pub adversarial_reached: AdversarialReached,
    /// With [`GoalOrder::NominalFirst`]: after the step and the met goal's
    /// reaction, a robot within this distance of the nominal goal has
    /// reached it, and the layout is reset (the scripts' 0.35 m check).
    /// `None`: the nominal goal is reached when it is met.
    pub nominal_reset_radius: Option<f32>,
    /// Which goal goes first.
    pub order: GoalOrder,
    /// How layouts are placed.
    pub placement: Placement,
    /// How the time limit ends an episode.
    pub time_limit: TimeLimit,
}

impl Default for GoalRules {
    /// Safety Gym's behaviour with nudge's separation: a new nominal goal
    /// at least d_G from the adversarial one, which stays; separated
    /// placement; truncation.
    fn default() -> Self {
        GoalRules {
            nominal_reached: NominalReached::NewNominalGoal,
            adversarial_reached: AdversarialReached::KeepGoals,
            nominal_reset_radius: None,
            order: GoalOrder::AdversarialFirst,
            placement: Placement::Separated,
            time_limit: TimeLimit::Truncates,
        }
    }
}

impl GoalRules {
    /// Checks that the fields fit together; the message says which do not.
    pub fn validate(&self, goal_radius: f32) -> Result<(), String> {
        if let Some(r) = self.nominal_reset_radius {
            if !(r.is_finite() && r >= goal_radius) {
                return Err(format!(
                    "nominal_reset_radius must be finite and at least goal_radius {goal_radius}, got {r}"
                ));
            }
            if self.order != GoalOrder::NominalFirst {
                return Err(
                    "nominal_reset_radius needs the nominal-first order (the scripts' check runs after the step)"
                        .into(),
                );
            }
        }
        Ok(())
    }
}
