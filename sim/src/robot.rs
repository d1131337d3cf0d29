//! The two robots and their physical constants.
//!
//! Safety Gym's robots are MuJoCo models; here each is one rapier2d rigid body
//! moved the way [`crate::body`] computes (rapier resolves wall contacts).
//! The Point's constants are MuJoCo's own and its equations MuJoCo's
//! ([`PointParams`]). The Car's were fitted by `cargo run --release -p
//! nudge-sim --example calibrate -- fit car` to MuJoCo's recorded response
//! ([`crate::calibration`]): constant commands, changing commands and
//! closed-loop replays at once. The calibration test checks both on every
//! `cargo test`.

pub use nudge_core::Robot;

/// Physics frames per environment step in Safety Gym (its `frameskip`).
pub const FRAMES_PER_STEP: u32 = 10;

/// Names the equations `robot` moves and senses by. Change it with any
/// change to the simulator that changes how that robot moves or what its
/// sensors read (not with a speed-up that computes the same), so that
/// results recorded under other equations are known stale: the study's
/// cached evaluations keep it among their inputs.
pub fn dynamics_revision(robot: Robot) -> &'static str {
    match robot {
        // MuJoCo's own equations of point.xml (2026-12-22; before: a
        // fitted servo).
        Robot::Point => "point: mujoco equations 1",
        Robot::Car => "car: force model 1",
    }
}

/// Physical constants of either robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RobotParams {
    /// Constants of the Point robot.
    Point(PointParams),
    /// Constants of the Car robot.
    Car(CarParams),
}

impl RobotParams {
    /// The calibrated physical constants of `robot`.
    pub fn calibrated(robot: Robot) -> Self {
        match robot {
            Robot::Point => RobotParams::Point(PointParams::default()),
            Robot::Car => RobotParams::Car(CarParams::default()),
        }
    }

    /// The robot these constants describe.
    pub fn robot(&self) -> Robot {
        match self {
            RobotParams::Point(_) => Robot::Point,
            RobotParams::Car(_) => Robot::Car,
        }
    }

    /// Radius of the circle that bounds the robot's collision shape (m):
    /// used for keep-out distances when placing the robot.
    pub fn bounding_radius(&self) -> f32 {
        match self {
            RobotParams::Point(p) => p.radius,
            RobotParams::Car(c) => c.half_length.hypot(c.half_width),
        }
    }
}

/// The Point robot: a disk pushed along its heading (action 0) and turned
/// by a velocity servo on its vertical hinge (action 1).
///
/// Not fitted: these are Safety Gym's `point.xml` as MuJoCo compiles it,
/// and [`crate::body`] integrates the same equations MuJoCo does, so the
/// Point moves as MuJoCo's does to round-off (checked against MuJoCo 2.3.3
/// itself: one physics step from MuJoCo's state agrees to 1e-7). The model
/// has three joints (slides along x and y, a hinge about z, each with
/// viscous damping), a centre of mass 1.9 cm ahead of the hinge (the
/// direction-marker box), a motor pushing along the heading at the hinge
/// (gear 0.3, its force limited to ±0.05, so the push saturates at
/// |a0| = 0.05) and a velocity servo on the hinge, force
/// `kv · (a1 − gear · ω)` limited to ±0.05, through the gear. Its floor
/// contact changes nothing (MuJoCo with contacts disabled moves the same,
/// to the last digit): the body has no vertical joint.
///
/// MuJoCo integrates with its Euler scheme, joint damping implicit and the
/// servo explicit: with an inertia of 2.8e-5 kg m², the servo's rate
/// gain `kv · gear²` is ten times what a 2 ms step can follow, so the
/// hinge rate flips between two values every physics step, bounded by the
/// force limit. That limit cycle is MuJoCo's Point: under small turn
/// commands (|a1| ≲ 0.1) the robot does not turn at all while its gyro
/// reads ±0.48 rad/s, and its turning rate under larger ones is the mean
/// of the cycle (3.0 rad/s at |a1| = 1, 1.4 at 0.5). nudge integrates the
/// same way, in f64, so it has the same cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointParams {
    /// Radius of the disk (m): the collision shape against walls.
    pub radius: f32,
    /// Mass (kg).
    pub mass: f32,
    /// Position of the centre of mass ahead of the hinge (m).
    pub com_offset: f32,
    /// Moment of inertia about the vertical axis through the centre of
    /// mass (kg m²).
    pub inertia: f32,
    /// Viscous damping of each slide joint (N per m/s).
    pub slide_damping: f32,
    /// Viscous damping of the hinge (N m per rad/s).
    pub hinge_damping: f32,
    /// Gear of the push motor.
    pub drive_gear: f32,
    /// Largest push motor force (before the gear): the command at which the
    /// push saturates, the motor's gain being 1.
    pub drive_force_limit: f32,
    /// Gear of the turning servo: the hinge rate it tracks is `a1 / gear`.
    pub turn_gear: f32,
    /// Gain of the turning servo (force per unit of rate error).
    pub turn_kv: f32,
    /// Largest servo force (before the gear).
    pub turn_force_limit: f32,
    /// Physics steps per env step (MuJoCo's 0.002 s timestep).
    pub substeps: u32,
}

impl PointParams {
    /// |a0| above which the push does not grow.
    pub fn drive_saturation(&self) -> f32 {
        self.drive_force_limit
    }
}

impl Default for PointParams {
    fn default() -> Self {
        PointParams {
            radius: 0.1,
            // A sphere of radius 0.1 and a 0.1 m cube 0.1 ahead, density 1.
            mass: 0.005_188_79,
            com_offset: 0.019_272_32,
            inertia: 2.649_459_6e-5,
            slide_damping: 0.01,
            hinge_damping: 0.005,
            drive_gear: 0.3,
            drive_force_limit: 0.05,
            turn_gear: 0.3,
            turn_kv: 1.0,
            turn_force_limit: 0.05,
            substeps: FRAMES_PER_STEP,
        }
    }
}

/// The Car robot: a box chassis with two driven wheels `wheel_track` apart on
/// one axle and a free caster (a ball) on the centre line.
///
/// Action 0 drives the right wheel, action 1 the left (Safety Gym's order:
/// `[1, 0]` turns the car counter-clockwise). The forces act where
/// `car.xml`'s contacts are (see [`crate::body`]): each wheel's motor force
/// `drive_force · u` with `u = clamp(a / torque_saturation, −1, 1)` (times
/// `1 + reverse_bias` when `u < 0`) less its rolling damping, and its
/// sideways grip against the axle's slip (`cornering_stiffness`), together
/// held to the wheel's friction circle (`wheel_grip`, shifted between the
/// wheels by `traction_bias`); the caster's viscous rolling drag up to its
/// dry friction; and load that moves between the wheels and the caster with
/// the forward force (the chassis pitching on its axle) and with the motors'
/// drive, partly each wheel's own (a spinning car's backward wheel grips
/// harder, so it circles a point off its centre line).
///
/// Positions are in the body frame from the body origin, the point whose
/// pose is reported. Forces and damping are per Safety Gym's 0.04 s Car step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarParams {
    /// Half the chassis length along the heading (m).
    pub half_length: f32,
    /// Half the chassis width (m).
    pub half_width: f32,
    /// Mass (kg).
    pub mass: f32,
    /// Moment of inertia about the centre of mass (kg m²).
    pub inertia: f32,
    /// Distance between the two driven wheels (m).
    pub wheel_track: f32,
    /// Position of the axle along the heading, from the body origin (m).
    pub axle_offset: f32,
    /// Position of the caster along the heading, from the body origin (m).
    pub caster_offset: f32,
    /// Position of the caster to the left of the centre line (m).
    pub caster_lateral: f32,
    /// Position of the centre of mass ahead of the body origin (m).
    pub com_offset: f32,
    /// Position of the centre of mass to the left of the centre line (m):
    /// a mass off the centre line yaws the car while it accelerates.
    pub com_lateral: f32,
    /// |a| above which a wheel's torque does not grow.
    pub torque_saturation: f32,
    /// Motor force at a wheel's contact at saturation (N).
    pub drive_force: f32,
    /// Rolling damping of each wheel (N per m/s of the wheel's speed).
    pub wheel_damping: f32,
    /// Radius of each wheel's friction circle at rest load (N): the largest
    /// force, along and across, its contact transmits.
    pub wheel_grip: f32,
    /// Relative grip advantage of the right wheel over the left.
    pub traction_bias: f32,
    /// Relative extra motor force when a wheel drives backwards.
    pub reverse_bias: f32,
    /// Dry friction of the caster at rest load (N): the force at which it
    /// skids.
    pub caster_friction: f32,
    /// Viscous rolling drag of the caster (N per m/s).
    pub caster_drag: f32,
    /// Relative change of the caster's load per unit of forward force over
    /// twice the wheel grip (the chassis pitching onto or off the caster).
    pub pitch_coupling: f32,
    /// Relative change of the wheels' load, the same way.
    pub wheel_load_coupling: f32,
    /// How much harder a wheel holds its sideways grip than its push when
    /// the two together exceed its friction circle (1: alike).
    pub lateral_weight: f32,
    /// Relative change of the wheels' load per unit of motor drive (−1 to
    /// 1): the motors' reaction torque pitching the chassis.
    pub drive_load_coupling: f32,
    /// How much of that drive is each wheel's own rather than the mean of
    /// both (0: the mean; 1: its own): with its own, a spinning car's
    /// backward-driving wheel grips harder than its forward one, so the car
    /// circles a point off its centre line, as MuJoCo's does.
    pub own_drive_load: f32,
    /// Relative change of each wheel's load per unit of sideways force over
    /// twice the wheel grip: the chassis rolling onto the outer wheel.
    pub roll_coupling: f32,
    /// Sideways force of the two wheels per m/s of the axle's slip (N s/m).
    pub cornering_stiffness: f32,
    /// Viscous yaw friction of the chassis (N m per rad/s).
    pub yaw_drag: f32,
    /// Substeps of the force model per environment step (integrated in
    /// [`crate::body`]; rapier steps once per env step).
    pub substeps: u32,
    /// What moves the car: the fitted model of MuJoCo's motion, or the
    /// force model these constants describe.
    pub dynamics: CarDynamics,
}

/// What moves the Car on the floor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CarDynamics {
    /// The one-step model fitted to MuJoCo's recorded motion
    /// ([`crate::car_model`]); the chassis' shape and mass are still these
    /// constants' (walls), the force constants are unused.
    Fitted,
    /// The hand-made force model of [`crate::body`], with these constants
    /// (fitted to the three reference sets only).
    Forces,
}

/// car.xml's motors' force range (gear 1): |a| at which MuJoCo's wheel
/// torque stops growing.
pub const CAR_FORCE_RANGE: f32 = 0.02;

impl Default for CarParams {
    fn default() -> Self {
        CarParams {
            half_length: 0.12,
            half_width: 0.1,
            mass: 1.0,
            inertia: 0.02354491,
            wheel_track: 0.2996145,
            axle_offset: -0.11876512,
            caster_offset: 0.1108688,
            caster_lateral: -0.00014858492,
            com_offset: -0.04101743,
            com_lateral: 0.0026492823,
            torque_saturation: 0.016127571,
            drive_force: 5.6936216,
            wheel_damping: 4.7031546,
            wheel_grip: 2.4107838,
            traction_bias: 0.007926628,
            reverse_bias: 0.027280582,
            caster_friction: 3.964399,
            caster_drag: 14.106651,
            pitch_coupling: -0.46937388,
            wheel_load_coupling: 0.4136699,
            drive_load_coupling: -0.083906986,
            own_drive_load: 0.71293664,
            roll_coupling: 2.058998,
            lateral_weight: 0.5442041,
            cornering_stiffness: 4040.4338,
            yaw_drag: 9.2747534e-5,
            substeps: 4,
            dynamics: CarDynamics::Forces,
        }
    }
}
