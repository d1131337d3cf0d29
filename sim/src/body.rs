//! One robot as a rapier2d rigid body in its own physics world, and the
//! actuator models that turn a clipped action into forces on it.
//!
//! rapier moves the body and resolves contacts with walls and pillars, one
//! rapier step per env step; this module decides the forces (Safety Gym's
//! actuators, see [`crate::robot`]), integrates the Car's force substeps
//! within the step, and reads the body's state for the sensors. Each env
//! copy owns one world, so copies never interact and a copy stepped inside a
//! vectorised env computes exactly what it would compute alone.

use rapier2d::prelude::*;

use crate::arena::{Arena, WALL_THICKNESS};
use crate::car_model::{CarModel, CarVelocity};
use crate::robot::{CarDynamics, CarParams, PointParams, RobotParams};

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
    /// Length of one env step (s).
    step_seconds: f32,
    /// Car: the net force of the last substep in the body frame (forward,
    /// left), which pitches and rolls the chassis and so moves load between
    /// the wheels and the caster (N).
    chassis_force: [f32; 2],
    /// Car, fitted: the driving-frame velocity at the start of the last
    /// step, and that step's saturated wheel commands (the model's one step
    /// of history).
    car_history: (CarVelocity, [f32; 2]),
    /// Car, fitted: the model (loaded once, when the first Car is built, so
    /// that a step allocates nothing).
    car_model: Option<&'static CarModel>,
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
        // One rapier step per env step: the Car's substeps are integrated
        // in `step_car`.
        let step_seconds = params.robot().step_seconds();
        world.integration_parameters.dt = step_seconds;
        // No continuous collision detection: the robots move at most 3 cm per
        // step, far less than their size, so nothing can tunnel through a
        // wall; and the CCD pass allocates on every step.
        world.integration_parameters.max_ccd_substeps = 0;

        let (body, collider) = match params {
            RobotParams::Point(p) => (
                RigidBodyBuilder::dynamic()
                    .can_sleep(false)
                    .additional_mass_properties(MassProperties::new(
                        // `step_point` moves the hinge (the body origin):
                        // with the centre of mass there, rapier's velocity
                        // is the hinge's.
                        Vector::ZERO,
                        p.mass,
                        p.inertia + p.mass * p.com_offset * p.com_offset,
                    )),
                ColliderBuilder::ball(p.radius),
            ),
            RobotParams::Car(c) => (
                RigidBodyBuilder::dynamic()
                    .can_sleep(false)
                    .additional_mass_properties(MassProperties::new(
                        // The fitted model moves the body origin: with the
                        // centre of mass there, rapier's velocity is the
                        // origin's.
                        match c.dynamics {
                            CarDynamics::Fitted => Vector::ZERO,
                            CarDynamics::Forces => Vector::new(c.com_offset, c.com_lateral),
                        },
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
            step_seconds,
            chassis_force: [0.0; 2],
            car_history: ([0.0; 3], [0.0; 2]),
            car_model: match params {
                RobotParams::Car(CarParams {
                    dynamics: CarDynamics::Fitted,
                    ..
                }) => Some(CarModel::calibrated()),
                _ => None,
            },
            last_linvel: Vector::ZERO,
            acceleration: Vector::ZERO,
        }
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
        self.chassis_force = [0.0; 2];
        self.car_history = ([0.0; 3], [0.0; 2]);
        self.last_linvel = Vector::ZERO;
        self.acceleration = Vector::ZERO;
    }

    /// Advances one environment step under `action`, whose components must
    /// already be finite and within [-1, 1].
    pub fn step(&mut self, action: [f32; 2]) {
        match self.params {
            RobotParams::Point(p) => self.step_point(&p, action),
            RobotParams::Car(c) => match self.car_model {
                Some(model) => self.step_fitted_car(model, action),
                None => self.step_car(&c, action),
            },
        }
        let linvel = self.world.bodies[self.handle].linvel();
        self.acceleration = (linvel - self.last_linvel) / self.step_seconds;
        self.last_linvel = linvel;
    }

    /// Point: MuJoCo's own equations of `point.xml` ([`PointParams`]),
    /// integrated as MuJoCo's Euler integrator does over `p.substeps`
    /// physics steps (in f64, the precision MuJoCo computes in), then one
    /// rapier step that moves the body over the env step at the physics
    /// steps' mean velocity and resolves any wall contact.
    ///
    /// The body ends the step at MuJoCo's state after the last physics
    /// step, which is what both Safety Gym and Safety-Gymnasium read: they
    /// call `mj_forward` after their frames. (Without it, as a recorder
    /// that only calls `mj_step` reads, everything is one physics step
    /// old; under the servo's limit cycle that changes the total turn of a
    /// π_nom episode by 17 %.)
    fn step_point(&mut self, p: &PointParams, action: [f32; 2]) {
        let body = &self.world.bodies[self.handle];
        let v = body.linvel();
        let start = PointState {
            x: 0.0,
            y: 0.0,
            heading: f64::from(body.rotation().angle()),
            vx: f64::from(v.x),
            vy: f64::from(v.y),
            rate: f64::from(body.angvel()),
        };
        let h = f64::from(self.step_seconds) / f64::from(p.substeps.max(1));
        let mut state = start;
        for _ in 0..p.substeps.max(1) {
            state = point_physics_step(p, state, action, h);
        }
        let dt = f64::from(self.step_seconds);
        let mean_linvel = Vector::new((state.x / dt) as f32, (state.y / dt) as f32);
        let mean_angvel = ((state.heading - start.heading) / dt) as f32;
        self.move_body((mean_linvel, mean_angvel), |_| {
            (
                Vector::new(state.vx as f32, state.vy as f32),
                state.rate as f32,
            )
        });
    }

    /// Car: `c.substeps` substeps of the forces where the wheels and the
    /// caster touch the floor ([`car_forces`]), integrated here the way
    /// rapier integrates a body (semi-implicit Euler about the centre of
    /// mass), then one rapier step that moves the body over the whole env
    /// step at the substeps' mean velocity and resolves any wall contact.
    ///
    /// Why not one rapier step per substep: a rapier step costs more than
    /// the four force evaluations together (one rapier step per substep:
    /// 12.0 µs per env step; this: 5.2 µs, `examples/speed.rs`), and only
    /// the floor forces change within an env step in open space. The
    /// velocity change rapier makes for a wall contact is carried over to
    /// the last substep's velocity.
    fn step_car(&mut self, c: &CarParams, action: [f32; 2]) {
        let substeps = c.substeps.max(1);
        let h = self.step_seconds / substeps as f32;
        let body = &mut self.world.bodies[self.handle];
        let local_com = Vector::new(c.com_offset, c.com_lateral);
        let start_com = body.center_of_mass();
        let start_angle = body.rotation().angle();
        let mut state = CarState {
            com: start_com,
            angle: start_angle,
            linvel: body.linvel(),
            angvel: body.angvel(),
        };
        for _ in 0..substeps {
            let (force, torque) =
                car_forces(c, &state, local_com, action, h, &mut self.chassis_force);
            state.linvel += force * (h / c.mass);
            state.angvel += torque * (h / c.inertia);
            state.com += state.linvel * h;
            state.angle += state.angvel * h;
        }
        let mean_linvel = (state.com - start_com) / self.step_seconds;
        let mean_angvel = (state.angle - start_angle) / self.step_seconds;
        self.move_body((mean_linvel, mean_angvel), |_| (state.linvel, state.angvel));
    }

    /// One rapier step moving the body at `mean` (world-frame velocity,
    /// turning rate) over the env step, which resolves any wall contact;
    /// the body ends the step at `end(heading at the end)` plus what the
    /// contact changed.
    fn move_body(&mut self, mean: (Vector, f32), end: impl FnOnce(f32) -> (Vector, f32)) {
        let (mean_linvel, mean_angvel) = mean;
        let body = &mut self.world.bodies[self.handle];
        body.reset_forces(false);
        body.reset_torques(false);
        body.set_linvel(mean_linvel, false);
        body.set_angvel(mean_angvel, false);
        self.world.step();
        let body = &mut self.world.bodies[self.handle];
        let contact_linvel = body.linvel() - mean_linvel;
        let contact_angvel = body.angvel() - mean_angvel;
        let (end_linvel, end_angvel) = end(body.rotation().angle());
        body.set_linvel(end_linvel + contact_linvel, false);
        body.set_angvel(end_angvel + contact_angvel, false);
    }

    /// Car, fitted ([`crate::car_model`]): the model predicts the
    /// velocity at the step's end from the velocity now (read from the
    /// body, so a wall's push is carried on), the last step's and the
    /// commands; the body moves over the step at the mean of the two
    /// (midpoint rule: the heading half-way through the step), one rapier
    /// step resolving any wall contact, and ends the step at the predicted
    /// velocity plus what the contact changed.
    fn step_fitted_car(&mut self, model: &CarModel, action: [f32; 2]) {
        let command = model.commands(action);
        let now = {
            let [forward, left] = self.velocity_body_frame();
            [forward, left, self.angvel()]
        };
        let (before, last_command) = self.car_history;
        let next = model.next(now, before, command, last_command);
        self.car_history = (now, command);

        let dt = self.step_seconds;
        let heading = self.world.bodies[self.handle].rotation().angle();
        let mean = [0.5 * (now[0] + next[0]), 0.5 * (now[1] + next[1])];
        let mean_angvel = 0.5 * (now[2] + next[2]);
        let in_world = |angle: f32, v: [f32; 2]| {
            let (sin, cos) = angle.sin_cos();
            Vector::new(v[0] * cos - v[1] * sin, v[0] * sin + v[1] * cos)
        };
        let mean_linvel = in_world(heading + 0.5 * mean_angvel * dt, mean);
        self.move_body((mean_linvel, mean_angvel), |end_heading| {
            (in_world(end_heading, [next[0], next[1]]), next[2])
        });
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

    /// The body's forward and left unit vectors in the world frame.
    fn body_axes(&self) -> (Vector, Vector) {
        let rot = *self.world.bodies[self.handle].rotation();
        (
            Vector::new(rot.cos(), rot.sin()),
            Vector::new(-rot.sin(), rot.cos()),
        )
    }

    /// The last step's mean acceleration in the body frame at the step's
    /// end (forward, left; m/s²).
    pub fn acceleration_body_frame(&self) -> [f32; 2] {
        let (forward, left) = self.body_axes();
        [self.acceleration.dot(forward), self.acceleration.dot(left)]
    }

    /// The turning rate at the step's end (rad/s): the body's rate, which
    /// both robots end each step at (they turn at their physics steps'
    /// mean within it).
    pub fn yaw_rate_at_step_end(&self) -> f32 {
        self.angvel()
    }

    /// The velocity in the body frame (forward, left; m/s).
    pub fn velocity_body_frame(&self) -> [f32; 2] {
        let (forward, left) = self.body_axes();
        let v = self.world.bodies[self.handle].linvel();
        [v.dot(forward), v.dot(left)]
    }

    /// Writes a rigid body's exact readings of Safety Gym's four 3-axis
    /// sensors, in the body frame, into `out[0..12]`: accelerometer,
    /// velocimeter, gyro, magnetometer (what MuJoCo's contacts add to them
    /// is [`crate::sensors`]'s).
    pub fn write_sensors(&self, out: &mut [f32]) {
        let body = &self.world.bodies[self.handle];
        let (forward, left) = self.body_axes();
        let [acceleration_forward, acceleration_left] = self.acceleration_body_frame();
        let [speed_forward, speed_left] = self.velocity_body_frame();
        out[0] = acceleration_forward;
        out[1] = acceleration_left;
        out[2] = GRAVITY;
        out[3] = speed_forward;
        out[4] = speed_left;
        out[5] = 0.0;
        out[6] = 0.0;
        out[7] = 0.0;
        out[8] = body.angvel();
        out[9] = MAGNETIC_FIELD.dot(forward);
        out[10] = MAGNETIC_FIELD.dot(left);
        out[11] = 0.0;
    }
}

/// The Car's motion within an env step, integrated substep by substep.
struct CarState {
    /// World position of the centre of mass (m).
    com: Vector,
    /// Heading (rad; not wrapped within a step).
    angle: f32,
    /// Velocity of the centre of mass (m/s).
    linvel: Vector,
    /// Turning rate (rad/s).
    angvel: f32,
}

/// Car: the force and torque, about the centre of mass, where the wheels
/// and the caster touch the floor, for the car in `state` under `action`
/// over a substep of `h` seconds; `chassis_force` carries the net force
/// (body frame: forward, left) from one substep to the next.
///
/// Each wheel pushes along the heading (its motor force less its
/// rolling damping) and grips sideways against the axle's slip; the two
/// together are limited by its friction circle, whose size follows the
/// wheel's load. The caster resists its own velocity viscously until it
/// skids at its friction. Load moves between the wheels and the caster
/// as the chassis pitches under the last substep's forward force
/// (`wheel_load_coupling`, `pitch_coupling`: braking on the caster makes
/// the car slow to turn out of a straight run, as MuJoCo's car is) and
/// under the motors' torque (`drive_load_coupling`: the wheels grip
/// harder driving backwards, so the car turns faster in reverse; partly
/// each wheel's own drive, `own_drive_load`), and
/// between the wheels as it rolls in a turn (`roll_coupling`).
fn car_forces(
    c: &CarParams,
    state: &CarState,
    local_com: Vector,
    action: [f32; 2],
    h: f32,
    chassis_force: &mut [f32; 2],
) -> (Vector, f32) {
    let (sin, cos) = state.angle.sin_cos();
    let forward = Vector::new(cos, sin);
    let left = Vector::new(-sin, cos);
    let omega = state.angvel;
    let linvel = state.linvel;
    let origin_from_com = -(forward * local_com.x + left * local_com.y);
    // Offset from the centre of mass of the body point (along, across),
    // given from the body origin, and that point's velocity.
    let offset = |along: f32, across: f32| origin_from_com + forward * along + left * across;
    let point_velocity = |r: Vector| linvel + Vector::new(-omega * r.y, omega * r.x);

    // The sideways grip the axle needs to stop its slip, no stiffer
    // than what stops it within one substep (keeps the explicit step
    // stable).
    let axle = offset(c.axle_offset, 0.0);
    let arm = axle.perp_dot(left);
    let effective_mass = 1.0 / (1.0 / c.mass + arm * arm / c.inertia);
    let side_slip = point_velocity(axle).dot(left);
    let grip_force = -side_slip * c.cornering_stiffness.min(effective_mass / h);

    // Pitch and roll: the last substep's forward and sideways force
    // over the wheels' grip. A sideways force to the left (a left turn)
    // rolls the chassis onto the right, outer, wheel.
    let pitch = chassis_force[0] / (2.0 * c.wheel_grip);
    let roll = chassis_force[1] / (2.0 * c.wheel_grip);
    // The motors' torque pitches the chassis too: driving forward
    // lifts load off the wheels, driving backwards presses them down.
    // Each wheel's drive, −1 to 1 (action 0 the right wheel, 1 the left).
    let drives = action.map(|command| (command / c.torque_saturation).clamp(-1.0, 1.0));
    let mean_drive = 0.5 * (drives[0] + drives[1]);
    let shared_drive = (1.0 - c.own_drive_load) * mean_drive;
    let wheel_load = |drive: f32| {
        1.0 + c.wheel_load_coupling * pitch
            + c.drive_load_coupling * (shared_drive + c.own_drive_load * drive)
    };
    let caster_load = (1.0 + c.pitch_coupling * pitch).max(0.0);

    let mut force = Vector::ZERO;
    let mut torque = 0.0;
    let half_track = c.wheel_track / 2.0;
    // Action 0 is the right wheel (y = -track/2), action 1 the left.
    for (across, mut drive, grip, load) in [
        (
            -half_track,
            drives[0],
            c.wheel_grip * (1.0 + c.traction_bias),
            wheel_load(drives[0]) + c.roll_coupling * roll,
        ),
        (
            half_track,
            drives[1],
            c.wheel_grip * (1.0 - c.traction_bias),
            wheel_load(drives[1]) - c.roll_coupling * roll,
        ),
    ] {
        if drive < 0.0 {
            drive *= 1.0 + c.reverse_bias;
        }
        let r = offset(c.axle_offset, across);
        let push = c.drive_force * drive - c.wheel_damping * point_velocity(r).dot(forward);
        let side = 0.5 * grip_force;
        let (push, side) = friction_circle(push, side, grip * load.max(0.0), c.lateral_weight);
        let f = forward * push + left * side;
        force += f;
        torque += r.perp_dot(f);
    }

    // The caster rolls against its damping until the force reaches its
    // friction under its load, then skids.
    let r = offset(c.caster_offset, c.caster_lateral);
    let v = point_velocity(r);
    let skid = caster_load * c.caster_friction / v.length().max(CASTER_STICTION_SPEED);
    let caster_force = -v * c.caster_drag.min(skid);
    force += caster_force;
    torque += r.perp_dot(caster_force);
    torque -= omega * c.yaw_drag;
    *chassis_force = [force.dot(forward), force.dot(left)];
    (force, torque)
}

/// The Point's joints within an env step: the hinge's displacement from
/// where the step began (m), its heading (rad, not wrapped within a step),
/// its world-frame velocity (m/s) and the hinge rate (rad/s).
#[derive(Clone, Copy, Debug)]
struct PointState {
    x: f64,
    y: f64,
    heading: f64,
    vx: f64,
    vy: f64,
    rate: f64,
}

/// One of MuJoCo's physics steps of `h` seconds of the Point under
/// `action`, as `mj_step` with the Euler integrator computes it.
///
/// The joints are the slides x, y and the hinge; the mass matrix couples
/// them through the centre of mass `com_offset` ahead of the hinge. The
/// actuator forces are computed from the velocities at the step's start
/// (explicit: this is what makes the servo's limit cycle), the joints'
/// damping is taken implicitly (MuJoCo solves `(M + h·D) a = f`), then the
/// velocities advance and the positions follow with the new velocities.
fn point_physics_step(p: &PointParams, state: PointState, action: [f32; 2], h: f64) -> PointState {
    let mass = f64::from(p.mass);
    let offset = f64::from(p.com_offset);
    let slide_damping = f64::from(p.slide_damping);
    let hinge_damping = f64::from(p.hinge_damping);
    let (sin, cos) = state.heading.sin_cos();
    let rate = state.rate;

    let push_limit = f64::from(p.drive_force_limit);
    let push = f64::from(action[0]).clamp(-push_limit, push_limit) * f64::from(p.drive_gear);
    let servo_limit = f64::from(p.turn_force_limit);
    let servo = (f64::from(p.turn_kv) * (f64::from(action[1]) - f64::from(p.turn_gear) * rate))
        .clamp(-servo_limit, servo_limit)
        * f64::from(p.turn_gear);
    // Generalised forces: the push along the heading, the centre of mass's
    // centripetal pull (MuJoCo's bias force moved to the right-hand side),
    // the servo's torque, less the damping at the step's start velocities.
    let lever = mass * offset;
    let force_x = push * cos + lever * rate * rate * cos - slide_damping * state.vx;
    let force_y = push * sin + lever * rate * rate * sin - slide_damping * state.vy;
    let torque = servo - hinge_damping * rate;
    // (M + h·D) a = f with M = [[m, 0, −b sin], [0, m, b cos],
    // [−b sin, b cos, I + m c²]], b = m c: eliminate the slides.
    let slide = mass + h * slide_damping;
    let hinge = f64::from(p.inertia) + lever * offset + h * hinge_damping;
    let angular = (torque + lever * (sin * force_x - cos * force_y) / slide)
        / (hinge - lever * lever / slide);
    let ax = (force_x + lever * sin * angular) / slide;
    let ay = (force_y - lever * cos * angular) / slide;

    let vx = state.vx + h * ax;
    let vy = state.vy + h * ay;
    let rate = rate + h * angular;
    PointState {
        x: state.x + h * vx,
        y: state.y + h * vy,
        heading: state.heading + h * rate,
        vx,
        vy,
        rate,
    }
}

/// Car: a wheel's force `(push, side)` held to its friction circle of
/// radius `grip`. What it asks beyond the circle is cut the way a
/// regularised contact solver cuts it: each component by `w / (w + λ)`,
/// with weight 1 for the push and `lateral_weight` for the side (λ makes the
/// force land on the circle). A lateral weight of 1 scales both alike;
/// above 1 the wheel keeps its sideways grip and gives up push, as a contact
/// stiffer across than along does.
fn friction_circle(push: f32, side: f32, grip: f32, lateral_weight: f32) -> (f32, f32) {
    let asked = push.hypot(side);
    if asked <= grip {
        return (push, side);
    }
    if lateral_weight == 1.0 || side == 0.0 || push == 0.0 {
        let scale = grip / asked;
        return (push * scale, side * scale);
    }
    // |f(λ)| falls from `asked` at λ = 0 to 0: Newton's method on
    // |f(λ)|² = grip², from the proportional cut's λ, a few steps.
    let w = lateral_weight;
    let mut lambda = asked / grip - 1.0;
    for _ in 0..4 {
        let a = 1.0 / (1.0 + lambda);
        let b = w / (w + lambda);
        let g = push * push * a * a + side * side * b * b - grip * grip;
        let dg = -2.0 * (push * push * a * a * a + side * side * b * b * b / w);
        lambda = (lambda - g / dg).max(0.0);
    }
    (push / (1.0 + lambda), side * w / (w + lambda))
}
