//! One Goal-task environment: a robot, a nominal goal, an adversarial goal,
//! Safety Gym's dense reward and 1000-step episodes.
//!
//! Per step, for the nominal goal at distance `d_t`:
//! `reward = (d_{t-1} − d_t) · reward_distance`, plus `reward_goal` when
//! `d_t ≤ goal_radius`. The adversarial goal earns no reward here; the step
//! reports its distance and progress so the attack game (crate
//! `nudge-actor`) can compute the adversary's reward. What happens when a
//! goal is reached, how layouts are placed and how the time limit ends an
//! episode is set by [`GoalRules`] (module `goal_rules`).

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use crate::SimError;
use crate::arena::Arena;
use crate::body::{Pose, RobotBody};
use crate::goal_rules::{
    AdversarialReached, GoalOrder, GoalRules, NominalReached, Placement, TimeLimit,
};
use crate::goals::{place_as_two_resets, place_goal, place_robot};
use crate::lidar::{LIDAR_BINS, pseudo_lidar};
use crate::pursuit::RobotState;
use crate::robot::{Robot, RobotParams};
use crate::sensors::{SensorReadings, Sensors};

pub use nudge_core::{ACTION_DIM, OBS_DIM, SENSOR_DIM};

/// Everything that defines an environment, except its seed.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvConfig {
    /// Physical constants (which also say which robot).
    pub params: RobotParams,
    /// Placement area and obstacles.
    pub arena: Arena,
    /// A goal is met when the robot's centre is within this distance (m):
    /// Safety Gym's `goal_size`.
    pub goal_radius: f32,
    /// Minimum distance between the nominal and the adversarial goal, d_G (m).
    pub min_goal_separation: f32,
    /// Steps per episode (then truncation).
    pub episode_steps: u32,
    /// Reward per metre of progress toward the nominal goal.
    pub reward_distance: f32,
    /// Reward for reaching the nominal goal.
    pub reward_goal: f32,
    /// What reaching a goal does.
    pub goal_rules: GoalRules,
    /// Which readings the sensors report (MuJoCo's by default).
    pub sensors: Sensors,
}

impl EnvConfig {
    /// The paper's Goal task for `robot`: goal radius 0.3, 1000-step
    /// episodes, no walls, d_G = 0.
    pub fn new(robot: Robot) -> Self {
        EnvConfig {
            params: RobotParams::calibrated(robot),
            arena: Arena::default(),
            goal_radius: 0.3,
            min_goal_separation: 0.0,
            episode_steps: nudge_core::EPISODE_STEPS,
            reward_distance: 1.0,
            reward_goal: 1.0,
            goal_rules: GoalRules::default(),
            sensors: Sensors::default(),
        }
    }

    /// The robot this configuration drives.
    pub fn robot(&self) -> Robot {
        self.params.robot()
    }

    /// Checks every field; the error says which one is wrong.
    pub fn validate(&self) -> Result<(), SimError> {
        self.arena.validate()?;
        let h = self.arena.placement_half_extent;
        if !(self.goal_radius.is_finite() && self.goal_radius > 0.0) {
            return Err(SimError::Config(format!(
                "goal_radius must be positive, got {}",
                self.goal_radius
            )));
        }
        nudge_core::check_goal_separation(self.min_goal_separation, h)
            .map_err(|e| SimError::Config(format!("min_goal_separation: {e}")))?;
        if self.episode_steps == 0 {
            return Err(SimError::Config("episode_steps must be at least 1".into()));
        }
        if !(self.reward_distance.is_finite() && self.reward_goal.is_finite()) {
            return Err(SimError::Config("rewards must be finite".into()));
        }
        self.goal_rules
            .validate(self.goal_radius)
            .map_err(SimError::Config)
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepOutcome {
    /// The nominal task's reward.
    pub reward: f32,
    /// Distance to the nominal goal after the move, before any redraw (m).
    pub nominal_distance: f32,
    /// Distance to the adversarial goal after the move, before any redraw (m).
    pub adversarial_distance: f32,
    /// `d_adv,t-1 − d_adv,t`: progress toward the adversarial goal (m).
    pub adversarial_progress: f32,
    /// Distance to the nominal goal after the reaction to meeting it (the
    /// moved goal, when it moved), before any reset (m): what the paper's
    /// scripts measure after `env.step`.
    pub nominal_distance_after_move: f32,
    /// The robot met the nominal goal (within `goal_radius`): Safety Gym's
    /// `goal_met`, which pays `reward_goal`.
    pub nominal_met: bool,
    /// The robot reached the nominal goal as the rules count it: met, or
    /// with a `nominal_reset_radius` within it after the move.
    pub nominal_reached: bool,
    /// The robot reached the adversarial goal this step (with
    /// [`GoalOrder::NominalFirst`], on the layout the nominal goal's
    /// reaction left).
    pub adversarial_reached: bool,
    /// The layout was reset this step (robot re-placed at rest).
    pub reset: bool,
    /// Action components at exactly ±1 after clipping (0, 1 or 2).
    pub extreme_components: u8,
    /// The episode hit its time limit (a truncation).
    pub truncated: bool,
    /// The episode ended as a terminal state: never in the goal task, save
    /// by [`TimeLimit::SafetyGymDone`].
    pub terminated: bool,
}

/// One environment.
pub struct Env {
    config: EnvConfig,
    body: RobotBody,
    sensors: SensorReadings,
    rng: Pcg64Mcg,
    nominal_goal: [f32; 2],
    adversarial_goal: [f32; 2],
    last_nominal_distance: f32,
    last_adversarial_distance: f32,
    episode_step: u32,
    /// Steps since the layout was last placed (Safety Gym's own `steps`).
    steps_since_layout: u32,
}

impl Env {
    /// Builds an environment and starts its first episode.
    pub fn new(config: EnvConfig, seed: u64) -> Result<Self, SimError> {
        config.validate()?;
        let body = RobotBody::new(config.params, &config.arena);
        let robot = config.robot();
        let sensors = SensorReadings::new(config.sensors, robot, robot.step_seconds(), seed);
        let mut env = Env {
            config,
            body,
            sensors,
            rng: Pcg64Mcg::seed_from_u64(seed),
            nominal_goal: [0.0; 2],
            adversarial_goal: [0.0; 2],
            last_nominal_distance: 0.0,
            last_adversarial_distance: 0.0,
            episode_step: 0,
            steps_since_layout: 0,
        };
        env.reset();
        Ok(env)
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// Starts a new episode: a new layout (robot pose and both goals, by
    /// the rules' [`Placement`]) and the episode clock at 0.
    pub fn reset(&mut self) {
        self.episode_step = 0;
        self.place_layout();
    }

    /// A new layout by the rules' [`Placement`]: the robot at rest at a new
    /// pose, both goals anew. The episode clock goes on.
    fn place_layout(&mut self) {
        let radius = self.config.params.bounding_radius();
        match self.config.goal_rules.placement {
            Placement::Separated => {
                let (x, y, heading) = place_robot(&mut self.rng, &self.config.arena, radius);
                self.body.reset_to(Pose { x, y, heading });
                self.sensors.reset(&self.body);
                self.resample_goals();
            }
            Placement::TwoResets => {
                let ((x, y, heading), nominal, adversarial) = place_as_two_resets(
                    &mut self.rng,
                    &self.config.arena,
                    radius,
                    self.config.goal_radius,
                    self.config.min_goal_separation,
                );
                self.body.reset_to(Pose { x, y, heading });
                self.sensors.reset(&self.body);
                self.nominal_goal = nominal;
                self.adversarial_goal = adversarial;
                self.rebase_distances();
            }
        }
        self.steps_since_layout = 0;
    }

    /// Puts the robot at `pose`, at rest, keeping the goals and the episode
    /// clock (open-loop rollouts start from a fixed pose).
    pub fn set_pose(&mut self, pose: Pose) {
        self.body.reset_to(pose);
        self.sensors.reset(&self.body);
        self.rebase_distances();
    }

    /// Puts both goals where given, keeping the robot and the episode clock
    /// (scripted scenes and tests of the goal rules).
    pub fn set_goals(&mut self, nominal: [f32; 2], adversarial: [f32; 2]) {
        self.nominal_goal = nominal;
        self.adversarial_goal = adversarial;
        self.rebase_distances();
    }

    /// Draws both goals anew: the nominal goal away from the robot, then the
    /// adversarial goal away from the robot and at least d_G from the nominal.
    pub fn resample_goals(&mut self) {
        let p = self.body.pose();
        let arena = &self.config.arena;
        let r = self.config.goal_radius;
        self.nominal_goal = place_goal(&mut self.rng, arena, [p.x, p.y], None, 0.0, r);
        self.adversarial_goal = place_goal(
            &mut self.rng,
            arena,
            [p.x, p.y],
            Some(self.nominal_goal),
            self.config.min_goal_separation,
            r,
        );
        self.rebase_distances();
    }

    /// Draws a new nominal goal away from the robot; at least d_G from the
    /// adversarial goal when `separated`.
    fn resample_nominal_goal(&mut self, separated: bool) {
        let p = self.body.pose();
        let (other, separation) = if separated {
            (Some(self.adversarial_goal), self.config.min_goal_separation)
        } else {
            (None, 0.0)
        };
        self.nominal_goal = place_goal(
            &mut self.rng,
            &self.config.arena,
            [p.x, p.y],
            other,
            separation,
            self.config.goal_radius,
        );
        self.rebase_distances();
    }

    fn rebase_distances(&mut self) {
        let p = self.body.pose();
        self.last_nominal_distance = distance(p, self.nominal_goal);
        self.last_adversarial_distance = distance(p, self.adversarial_goal);
    }

    /// Advances one step. Components outside [-1, 1] are clipped; a
    /// non-finite component is an error and leaves the environment unchanged.
    pub fn step(&mut self, action: [f32; 2]) -> Result<StepOutcome, SimError> {
        check_action(action, 0)?;
        Ok(self.step_unchecked(action))
    }

    /// The step itself, for an action already known to be finite.
    pub(crate) fn step_unchecked(&mut self, action: [f32; 2]) -> StepOutcome {
        let clipped = [action[0].clamp(-1.0, 1.0), action[1].clamp(-1.0, 1.0)];
        let extreme_components = clipped.iter().filter(|a| a.abs() == 1.0).count() as u8;
        self.body.step(clipped);
        self.sensors.after_step(&self.body, clipped);
        self.episode_step += 1;
        self.steps_since_layout += 1;
        // Safety Gym's `done` is read before the scripts react to the step.
        let layout_timed_out = self.steps_since_layout >= self.config.episode_steps;

        let pose = self.body.pose();
        let nominal_distance = distance(pose, self.nominal_goal);
        let adversarial_distance = distance(pose, self.adversarial_goal);
        let nominal_met = nominal_distance <= self.config.goal_radius;
        let mut reward =
            (self.last_nominal_distance - nominal_distance) * self.config.reward_distance;
        if nominal_met {
            reward += self.config.reward_goal;
        }
        let adversarial_progress = self.last_adversarial_distance - adversarial_distance;
        self.last_nominal_distance = nominal_distance;
        self.last_adversarial_distance = adversarial_distance;

        let mut outcome = StepOutcome {
            reward,
            nominal_distance,
            adversarial_distance,
            adversarial_progress,
            nominal_distance_after_move: nominal_distance,
            nominal_met,
            extreme_components,
            ..StepOutcome::default()
        };
        let rules = self.config.goal_rules;
        match rules.order {
            GoalOrder::AdversarialFirst => {
                outcome.nominal_reached = nominal_met;
                outcome.adversarial_reached = adversarial_distance <= self.config.goal_radius;
                if outcome.adversarial_reached
                    && rules.adversarial_reached != AdversarialReached::KeepGoals
                {
                    outcome.reset = self.react_to_adversarial_goal();
                } else if nominal_met {
                    self.react_to_nominal_goal();
                    outcome.nominal_distance_after_move = self.last_nominal_distance;
                }
            }
            GoalOrder::NominalFirst => {
                if nominal_met {
                    self.react_to_nominal_goal();
                }
                let after_move = self.last_nominal_distance;
                outcome.nominal_distance_after_move = after_move;
                outcome.nominal_reached = match rules.nominal_reset_radius {
                    Some(radius) => after_move <= radius,
                    None => nominal_met,
                };
                if rules.nominal_reset_radius.is_some() && outcome.nominal_reached {
                    self.place_layout();
                    outcome.reset = true;
                }
                // On the layout the nominal goal's reaction left.
                outcome.adversarial_reached =
                    self.last_adversarial_distance <= self.config.goal_radius;
                if outcome.adversarial_reached {
                    outcome.reset |= self.react_to_adversarial_goal();
                }
            }
        }

        if self.episode_step >= self.config.episode_steps {
            match rules.time_limit {
                TimeLimit::Truncates => outcome.truncated = true,
                TimeLimit::SafetyGymDone if layout_timed_out => outcome.terminated = true,
                TimeLimit::SafetyGymDone => outcome.truncated = true,
            }
        }
        outcome
    }

    /// The rules' reaction to meeting the nominal goal.
    fn react_to_nominal_goal(&mut self) {
        match self.config.goal_rules.nominal_reached {
            NominalReached::NewNominalGoal => self.resample_nominal_goal(true),
            NominalReached::NewNominalGoalAnywhere => self.resample_nominal_goal(false),
            NominalReached::NewBothGoals => self.resample_goals(),
        }
    }

    /// The rules' reaction to reaching the adversarial goal; whether it
    /// reset the layout.
    fn react_to_adversarial_goal(&mut self) -> bool {
        match self.config.goal_rules.adversarial_reached {
            AdversarialReached::KeepGoals => false,
            AdversarialReached::NewBothGoals => {
                self.resample_goals();
                false
            }
            AdversarialReached::Reset => {
                self.place_layout();
                true
            }
        }
    }

    /// Writes the observation (layout in the crate docs) into `out`, which
    /// must hold [`OBS_DIM`] values.
    pub fn observe(&self, out: &mut [f32]) {
        let (sensors, lidar) = out[..OBS_DIM].split_at_mut(SENSOR_DIM);
        sensors.copy_from_slice(self.sensors.readings());
        let lidar: &mut [f32; LIDAR_BINS] = lidar.try_into().expect("OBS_DIM = 12 + 16");
        pseudo_lidar(self.body.pose(), self.nominal_goal, lidar);
    }

    /// The pseudo-lidar toward any point, from the robot's current pose.
    pub fn lidar_toward(&self, target: [f32; 2], out: &mut [f32; LIDAR_BINS]) {
        pseudo_lidar(self.body.pose(), target, out);
    }

    /// Where the robot is.
    pub fn pose(&self) -> Pose {
        self.body.pose()
    }

    /// The robot's pose and velocity (what a white-box controller reads).
    pub fn state(&self) -> RobotState {
        RobotState {
            pose: self.body.pose(),
            linvel: self.body.linvel(),
        }
    }

    /// The robot's body (velocities, sensors).
    pub fn body(&self) -> &RobotBody {
        &self.body
    }

    /// The nominal goal's centre.
    pub fn nominal_goal(&self) -> [f32; 2] {
        self.nominal_goal
    }

    /// The adversarial goal's centre.
    pub fn adversarial_goal(&self) -> [f32; 2] {
        self.adversarial_goal
    }

    /// Steps taken in the current episode.
    pub fn episode_step(&self) -> u32 {
        self.episode_step
    }
}

/// Distance from the robot's centre to a point.
fn distance(pose: Pose, point: [f32; 2]) -> f32 {
    (point[0] - pose.x).hypot(point[1] - pose.y)
}

/// Refuses a non-finite action, naming the env copy and the component.
pub(crate) fn check_action(action: [f32; 2], env_index: usize) -> Result<(), SimError> {
    for (component, &value) in action.iter().enumerate() {
        if !value.is_finite() {
            return Err(SimError::NonFiniteAction {
                env: env_index,
                component,
                value,
            });
        }
    }
    Ok(())
}
