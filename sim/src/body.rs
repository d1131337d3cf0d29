//! One robot as a rapier2d rigid body in its own physics world, and the
//! actuator models that turn a clipped action into forces on it.
//!
//! rapier integrates the motion and resolves contacts with walls and pillars;
//! this module decides the forces (Safety Gym's actuators, see
//! [`crate::robot`]) and reads the body's state for the sensors. Each env
//! copy owns one world, so copies never interact and a copy stepped inside a
//! vectorised env computes exactly what it would compute alone.

use rapier2d::prelude::*;

use crate::arena::{Arena, WALL_THICKNESS};
use crate::robot::{CarParams, PointParams, RobotParams};

/// Position and heading of a robot in the world frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    /// x (m).
    pub x: f32,
    /// y (m).
    pub y: f32,
    /// Heading (rad, counter-clockwise from +x, in (-π, π]).
    pub heading: f32,
}

/// Below this speed (m/s) the caster's dry friction fades linearly to zero,
/// which keeps the explicit force model stable at rest (0.05 m/s when the
/// Car's constants were fitted at 0.02 s steps, halved with them).
const CASTER_STICTION_SPEED: f32 = 0.025;
/// Earth's gravity as MuJoCo's accelerometer reports it on the z axis (m/s²).
const GRAVITY: f32 = 9.81;
/// MuJoCo's default magnetic field in the world frame (x, y components).
const MAGNETIC_FIELD: Vector = Vector::new(0.0, -0.5);

/// A robot body, its physics world, and its actuator state.
pub struct RobotBody {
    params: RobotParams,
    world: PhysicsWorld,
    handle: RigidBodyHandle,
    substeps: u32,
    /// Length of one env step (s).
    step_seconds: f32,
    /// Point: the turning servo's hinge rate at the end of the last step
    /// (rad/s).
    turn_rate: f32,
    /// World-frame velocity at the end of the previous env step.
    last_linvel: Vector,
    /// World-frame acceleration over the last env step.
    acceleration: Vector,
}

impl RobotBody {
    /// Builds the robot at the origin facing +x, in an arena with the given
    /// obstacles.
    pub fn new(params: RobotParams, arena: &Arena) -> Self {
        let mut world = PhysicsWorld {
            gravity: Vector::ZERO,
            ..PhysicsWorld::default()
        };
        let substeps = match params {
            RobotParams::Point(_) => 1,
            RobotParams::Car(c) => c.substeps.max(1),
        };
        let step_seconds = params.robot().step_seconds();
        world.integration_parameters.dt = step_seconds / substeps as f32;
        // No continuous collision detection: the robots move at most 3 cm per
        // step, far less than their size, so nothing can tunnel through a
        // wall; and the CCD pass allocates on every step.
        world.integration_parameters.max_ccd_substeps = 0;

        let (body, collider) = match params {
            RobotParams::Point(p) => (
                RigidBodyBuilder::dynamic()
                    .can_sleep(false)
                    .additional_mass_properties(MassProperties::new(
                        Vector::new(p.com_offset, 0.0),
                        p.mass,
                        0.5 * p.mass * p.radius * p.radius,
                    )),
                ColliderBuilder::ball(p.radius),
            ),
            RobotParams::Car(c) => (
                RigidBodyBuilder::dynamic()
                    .can_sleep(false)
                    .additional_mass_properties(MassProperties::new(
                        Vector::new(0.0, c.com_lateral),
                        c.mass,
                        c.inertia,
                    )),
                ColliderBuilder::cuboid(c.half_length, c.half_width),
            ),
        };
        // The colliders carry no mass (the body's mass properties are set
        // explicitly) and no friction (floor friction is in the actuator
        // model; against walls the robot slides).
        let collider = collider.density(0.0).friction(0.0).restitution(0.0);
        let (handle, _) = world.insert(body, collider);

        if let Some(w) = arena.walls {
            let half = w + WALL_THICKNESS / 2.0;
            let long = w + WALL_THICKNESS;
            for (x, y, hx, hy) in [
                (half, 0.0, WALL_THICKNESS / 2.0, long),
                (-half, 0.0, WALL_THICKNESS / 2.0, long),
                (0.0, half, long, WALL_THICKNESS / 2.0),
                (0.0, -half, long, WALL_THICKNESS / 2.0),
            ] {
                world.insert_collider(
                    ColliderBuilder::cuboid(hx, hy).translation(Vector::new(x, y)),
                    None,
                );
            }
        }
        for p in &arena.pillars {
            world.insert_collider(
                ColliderBuilder::ball(p.radius).translation(Vector::new(p.x, p.y)),
                None,
            );
        }

        RobotBody {
            params,
            world,
            handle,
            substeps,
            step_seconds,
            turn_rate: 0.0,
            last_linvel: Vector::ZERO,
            acceleration: Vector::ZERO,
        }
    }

    /// rapier steps per environment step.
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// The physical constants in use.
    pub fn params(&self) -> &RobotParams {
        &self.params
    }

    /// Puts the robot at `pose`, at rest.
    pub fn reset_to(&mut self, pose: Pose) {
        let body = &mut self.world.bodies[self.handle];
        body.set_position(Pose2::new(Vector::new(pose.x, pose.y), pose.heading), true);
        body.set_linvel(Vector::ZERO, true);
        body.set_angvel(0.0, true);
        body.reset_forces(true);
        body.reset_torques(true);
        self.turn_rate = 0.0;
        self.last_linvel = Vector::ZERO;
        self.acceleration = Vector::ZERO;
    }

    /// Advances one environment step under `action`, whose components must
    /// already be finite and within [-1, 1].
    pub fn step(&mut self, action: [f32; 2]) {
        for _ in 0..self.substeps {
            match self.params {
                RobotParams::Point(p) => self.actuate_point(&p, action),
                RobotParams::Car(c) => self.actuate_car(&c, action),
            }
            self.world.step();
        }
        let linvel = self.world.bodies[self.handle].linvel();
        self.acceleration = (linvel - self.last_linvel) / self.step_seconds;
        self.last_linvel = linvel;
    }

    /// Point: push along the heading, servo the turning rate.
    fn actuate_point(&mut self, p: &PointParams, action: [f32; 2]) {
        let body = &mut self.world.bodies[self.handle];
        let rot = *body.rotation();
        let heading = Vector::new(rot.cos(), rot.sin());
        let push = action[0].clamp(-p.drive_saturation, p.drive_saturation) / p.drive_saturation;
        // The slides' damping acts on the hinge's velocity, not the centre
        // of mass's, and both forces act at the hinge: about the centre of
        // mass they make a torque the servo works against.
        let omega = body.angvel();
        let hinge_from_com = body.translation() - body.center_of_mass();
        let hinge_velocity =
            body.linvel() + Vector::new(-omega * hinge_from_com.y, omega * hinge_from_com.x);
        let force = heading * (p.drive_force * push) - hinge_velocity * (p.linear_damping * p.mass);
        body.reset_forces(false);
        body.add_force(force, false);
        let force_torque = hinge_from_com.perp_dot(force);

        // The hinge turns at the mean of the servo's substep rates, so the
        // heading rapier integrates over the step is the servo's.
        let substeps = p.turn_substeps.max(1);
        let h = self.step_seconds / substeps as f32;
        let mut rate = self.turn_rate;
        let mut sum = 0.0;
        for _ in 0..substeps {
            rate = servo_substep(p, action[1], rate, force_torque, h);
            sum += rate;
        }
        self.turn_rate = rate;
        body.set_angvel(sum / substeps as f32, false);
    }

    /// Car: remove the axle's sideways slip, then apply wheel, caster and yaw
    /// friction forces about the centre of mass.
    fn actuate_car(&mut self, c: &CarParams, action: [f32; 2]) {
        let body = &mut self.world.bodies[self.handle];
        let rot = *body.rotation();
        let forward = Vector::new(rot.cos(), rot.sin());
        let left = Vector::new(-rot.sin(), rot.cos());
        let omega = body.angvel();
        let origin_from_com = body.translation() - body.center_of_mass();
        // Offset from the centre of mass of the body point (along, across),
        // given from the body origin.
        let offset = |along: f32, across: f32| origin_from_com + forward * along + left * across;
        let point_velocity =
            |linvel: Vector, r: Vector| linvel + Vector::new(-omega * r.y, omega * r.x);

        // No sideways slip: the axle centre moves only along the heading.
        let mut linvel = body.linvel();
        let axle_lateral = point_velocity(linvel, offset(c.axle_offset, 0.0)).dot(left);
        linvel -= left * axle_lateral;
        body.set_linvel(linvel, false);

        let mut force = Vector::ZERO;
        let mut torque = 0.0;
        let mut wheel_force_sum = 0.0;
        let half_track = c.wheel_track / 2.0;
        // Action 0 is the right wheel (y = -track/2), action 1 the left.
        for (across, command, traction) in [
            (
                -half_track,
                action[0],
                c.traction_limit * (1.0 + c.traction_bias),
            ),
            (
                half_track,
                action[1],
                c.traction_limit * (1.0 - c.traction_bias),
            ),
        ] {
            let mut drive = (command / c.torque_saturation).clamp(-1.0, 1.0);
            if drive < 0.0 {
                drive *= 1.0 + c.reverse_bias;
            }
            let r = offset(c.axle_offset, across);
            let wheel_speed = point_velocity(linvel, r).dot(forward);
            let push =
                (c.drive_force * drive - c.wheel_damping * wheel_speed).clamp(-traction, traction);
            let f = forward * push;
            force += f;
            torque += r.perp_dot(f);
            wheel_force_sum += push;
        }

        // The caster's load rises with the wheels' forward push (the
        // chassis pitches back onto it) and its dry friction with the load.
        let load = (1.0 + c.pitch_coupling * wheel_force_sum / (2.0 * c.traction_limit)).max(0.0);
        let r = offset(c.caster_offset, c.caster_lateral);
        let caster_velocity = point_velocity(linvel, r);
        let caster_speed = caster_velocity.length();
        let caster_force = -caster_velocity
            * (c.caster_drag + load * c.caster_friction / caster_speed.max(CASTER_STICTION_SPEED));
        force += caster_force;
        torque += r.perp_dot(caster_force);
        torque -= omega * c.yaw_drag;

        body.reset_forces(false);
        body.reset_torques(false);
        body.add_force(force, false);
        body.add_torque(torque, false);
    }

    /// Where the robot is.
    pub fn pose(&self) -> Pose {
        let body = &self.world.bodies[self.handle];
        let t = body.translation();
        Pose {
            x: t.x,
            y: t.y,
            heading: body.rotation().angle(),
        }
    }

    /// World-frame velocity (m/s).
    pub fn linvel(&self) -> [f32; 2] {
        let v = self.world.bodies[self.handle].linvel();
        [v.x, v.y]
    }

    /// Turning rate (rad/s, counter-clockwise positive).
    pub fn angvel(&self) -> f32 {
        self.world.bodies[self.handle].angvel()
    }

    /// Writes Safety Gym's four 3-axis sensors, in the body frame, into
    /// `out[0..12]`: accelerometer, velocimeter, gyro, magnetometer.
    pub fn write_sensors(&self, out: &mut [f32]) {
        let body = &self.world.bodies[self.handle];
        let rot = *body.rotation();
        let forward = Vector::new(rot.cos(), rot.sin());
        let left = Vector::new(-rot.sin(), rot.cos());
        let v = body.linvel();
        let a = self.acceleration;
        out[0] = a.dot(forward);
        out[1] = a.dot(left);
        out[2] = GRAVITY;
        out[3] = v.dot(forward);
        out[4] = v.dot(left);
        out[5] = 0.0;
        out[6] = 0.0;
        out[7] = 0.0;
        out[8] = body.angvel();
        out[9] = MAGNETIC_FIELD.dot(forward);
        out[10] = MAGNETIC_FIELD.dot(left);
        out[11] = 0.0;
    }
}

/// One implicit Euler substep of `h` seconds of the Point's turning servo:
/// the hinge rate after the substep, from `rate` under `command`, with
/// `external` torque about the centre of mass from the other forces.
///
/// Implicit because the servo is stiff (its time constant, inertia over
/// `kv · gear²`, is under half a millisecond with the fitted constants, a
/// fifth of a substep): an explicit step would oscillate.
/// The servo force `kv · (command − gear · ω)` is first taken as
/// unlimited; if the result asks more than the force limit, the substep is
/// solved again with the force held at the limit.
fn servo_substep(p: &PointParams, command: f32, rate: f32, external: f32, h: f32) -> f32 {
    let inertia_rate = p.turn_inertia / h;
    let momentum = inertia_rate * rate + external;
    let next = with_floor_friction(
        p,
        momentum + p.turn_gear * p.turn_kv * command,
        inertia_rate + p.turn_gear * p.turn_gear * p.turn_kv + p.turn_damping,
    );
    let servo_force = p.turn_kv * (command - p.turn_gear * next);
    if servo_force.abs() <= p.turn_force_limit {
        return next;
    }
    let limited = p.turn_force_limit.copysign(servo_force);
    with_floor_friction(
        p,
        momentum + p.turn_gear * limited,
        inertia_rate + p.turn_damping,
    )
}

/// Solves `stiffness · ω = drive − friction(ω)` for the floor's friction
/// on the hinge: it holds the hinge still up to `turn_friction`, then
/// grows with the rate (`turn_friction_slope`, MuJoCo's soft friction)
/// until it saturates at `turn_friction_max`.
fn with_floor_friction(p: &PointParams, drive: f32, stiffness: f32) -> f32 {
    let slipping_from =
        (p.turn_friction_max - p.turn_friction).max(0.0) / p.turn_friction_slope.max(1e-9);
    let creeping = with_dry_friction(drive, stiffness + p.turn_friction_slope, p.turn_friction);
    if creeping.abs() <= slipping_from {
        return creeping;
    }
    let slipping = with_dry_friction(drive, stiffness, p.turn_friction_max);
    if slipping.abs() >= slipping_from {
        slipping
    } else {
        slipping_from.copysign(drive)
    }
}

/// Solves `stiffness · ω = drive − friction · sign(ω)` with Coulomb
/// friction: the hinge sticks (`ω = 0`) while `|drive| ≤ friction`.
fn with_dry_friction(drive: f32, stiffness: f32, friction: f32) -> f32 {
    let free = drive.abs() - friction;
    if free <= 0.0 {
        0.0
    } else {
        free.copysign(drive) / stiffness
    }
}
