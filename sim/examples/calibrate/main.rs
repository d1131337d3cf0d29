//! Fits the robots' physical constants to Safety Gym's three reference sets
//! (constant commands, changing commands, closed-loop replays) with one
//! objective, [`nudge_sim::calibration::objective`], by Nelder–Mead, and
//! prints the per-case table.
//!
//! ```text
//! cargo run --release -p nudge-sim --example calibrate -- table [point|car]
//! cargo run --release -p nudge-sim --example calibrate -- shapes point|car [dynamics=fitted]
//! cargo run --release -p nudge-sim --example calibrate -- fit point|car [rounds]
//! cargo run --release -p nudge-sim --example calibrate -- show point|car CASE
//! cargo run --release -p nudge-sim --example calibrate -- rollout point|car A0 A1
//! ```
//!
//! `table` prints, for the constants in `src/robot.rs`, the worst check of
//! every case (error against tolerance). `fit` starts from those constants,
//! prints the objective and the worst ratio of each set after every round,
//! and at the end the fitted constants, which are copied into
//! `src/robot.rs` by hand. `show` prints every check of the cases whose name
//! contains CASE. `rollout` prints every step of one command held for 300
//! steps (step, forward, left, yaw). `shapes` prints `table`'s lines for the
//! held-out command shapes (`Reference::load_shapes`). Each verb takes `NAME=VALUE` overrides
//! of the constants after its arguments (`dynamics=fitted` or `forces`
//! picks the Car's dynamics). `CALIBRATE_REFERENCE=DIR` reads the three
//! reference files from DIR; `CALIBRATE_SHAPES=FILE[,FILE]` adds shape
//! files' cases to them (`docs/studies/car-dynamics/export_reference.py
//! --part fitted` writes the fitted part of the recorded shapes, so that a
//! fit can use it and `shapes` judges the held-out part).
//!
//! The search: each round of `fit` is a Nelder–Mead restart from the best
//! point (steps cycling 0.3, 0.08, 0.02 in the encoded space), or with
//! `CALIBRATE_SEARCH=cma[,step]` 100 generations of separable CMA-ES;
//! `CALIBRATE_HOPS=n,sigma` adds n short searches per round from random
//! perturbations of the best point. `CALIBRATE_SETS`, `CALIBRATE_FIX` and
//! `CALIBRATE_WEIGHTS` (see `fit`) narrow what is fitted, and
//! `CALIBRATE_TAIL=k,from` adds k times the summed squared excess of every
//! ratio over `from` (and ten times the worst one's), to press on the worst
//! checks.

use std::path::Path;

use nudge_sim::calibration::{Check, Reference, Set, all_checks, score, split, table, worst};
use nudge_sim::{CarDynamics, CarParams, PointParams, Robot, RobotParams};

mod search;
use search::{Xorshift, nelder_mead, separable_cma};

fn reference(robot: Robot) -> Reference {
    // CALIBRATE_REFERENCE=DIR reads the three files from DIR instead.
    let dir = std::env::var_os("CALIBRATE_REFERENCE")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data"));
    let fail = |e: nudge_sim::SimError| -> ! {
        eprintln!("calibrate: {e}");
        std::process::exit(1)
    };
    let mut reference = Reference::load(&dir, robot).unwrap_or_else(|e| fail(e));
    // CALIBRATE_SHAPES=FILE[,FILE...] adds shape files' sequences and
    // replays (`export_reference.py --part fitted` writes the fitted part
    // of the recorded shapes: fit on it, judge on `shapes`).
    if let Ok(files) = std::env::var("CALIBRATE_SHAPES") {
        for file in files.split(',').filter(|f| !f.is_empty()) {
            let more =
                Reference::load_shapes_file(Path::new(file), robot).unwrap_or_else(|e| fail(e));
            reference.sequences.extend(more.sequences);
            reference.replays.extend(more.replays);
        }
    }
    reference
}

/// Parameter vector <-> constants. Positive constants are fitted in log
/// space; bounded ones are clamped where they are decoded.
trait Fit: Sized + Copy + std::fmt::Debug {
    fn encode(&self) -> Vec<f64>;
    fn decode(v: &[f64]) -> Self;
    fn wrap(self) -> RobotParams;
}

fn ln(v: f32) -> f64 {
    f64::from(v.max(1e-7)).ln()
}

/// The Point's constants are MuJoCo's own (`PointParams`): fitting them
/// only checks that the data agree with point.xml.
impl Fit for PointParams {
    fn encode(&self) -> Vec<f64> {
        [
            self.mass,
            self.inertia,
            self.slide_damping,
            self.hinge_damping,
            self.drive_gear,
            self.drive_force_limit,
            self.turn_gear,
            self.turn_kv,
            self.turn_force_limit,
        ]
        .into_iter()
        .map(ln)
        .chain([f64::from(self.com_offset) * 10.0])
        .collect()
    }
    fn decode(v: &[f64]) -> Self {
        let e = |i: usize| v[i].exp() as f32;
        PointParams {
            mass: e(0),
            inertia: e(1).max(1e-9),
            slide_damping: e(2),
            hinge_damping: e(3),
            drive_gear: e(4),
            drive_force_limit: e(5).min(1.0),
            turn_gear: e(6),
            turn_kv: e(7),
            turn_force_limit: e(8),
            com_offset: (v[9] as f32 / 10.0).clamp(-0.1, 0.1),
            ..PointParams::default()
        }
    }
    fn wrap(self) -> RobotParams {
        RobotParams::Point(self)
    }
}

/// The Car's fitted constants: positive ones in log space, then the signed
/// ones (lateral offsets ×10 so that all steps are of one size).
impl Fit for CarParams {
    fn encode(&self) -> Vec<f64> {
        let mut v: Vec<f64> = [
            self.inertia,
            self.torque_saturation,
            self.drive_force,
            self.wheel_damping,
            self.wheel_grip,
            self.caster_friction,
            self.caster_drag,
            self.yaw_drag,
            self.wheel_track,
            self.cornering_stiffness,
            self.lateral_weight,
        ]
        .into_iter()
        .map(ln)
        .collect();
        v.extend([
            f64::from(self.axle_offset),
            f64::from(self.caster_offset),
            f64::from(self.caster_lateral) * 10.0,
            f64::from(self.traction_bias),
            f64::from(self.pitch_coupling),
            f64::from(self.com_lateral) * 10.0,
            f64::from(self.reverse_bias),
            f64::from(self.com_offset),
            f64::from(self.wheel_load_coupling),
            f64::from(self.roll_coupling),
            f64::from(self.drive_load_coupling),
            f64::from(self.own_drive_load),
        ]);
        v
    }
    fn decode(v: &[f64]) -> Self {
        let e = |i: usize| v[i].exp() as f32;
        CarParams {
            inertia: e(0).max(0.002),
            torque_saturation: e(1).min(0.05),
            drive_force: e(2),
            wheel_damping: e(3),
            wheel_grip: e(4).max(1e-3),
            caster_friction: e(5),
            caster_drag: e(6),
            yaw_drag: e(7),
            wheel_track: e(8).clamp(0.05, 0.6),
            cornering_stiffness: e(9),
            lateral_weight: e(10).clamp(0.01, 100.0),
            axle_offset: (v[11] as f32).clamp(-0.3, 0.3),
            caster_offset: (v[12] as f32).clamp(-0.4, 0.4),
            caster_lateral: (v[13] as f32 / 10.0).clamp(-0.05, 0.05),
            traction_bias: (v[14] as f32).clamp(-0.9, 0.9),
            pitch_coupling: (v[15] as f32).clamp(-3.0, 3.0),
            com_lateral: (v[16] as f32 / 10.0).clamp(-0.05, 0.05),
            reverse_bias: (v[17] as f32).clamp(-0.5, 0.5),
            com_offset: (v[18] as f32).clamp(-0.2, 0.2),
            wheel_load_coupling: (v[19] as f32).clamp(-3.0, 3.0),
            roll_coupling: (v[20] as f32).clamp(-3.0, 3.0),
            drive_load_coupling: (v[21] as f32).clamp(-0.9, 0.9),
            own_drive_load: (v[22] as f32).clamp(-1.0, 2.0),
            dynamics: CarDynamics::Forces,
            ..CarParams::default()
        }
    }
    fn wrap(self) -> RobotParams {
        RobotParams::Car(self)
    }
}

fn summary(params: RobotParams, reference: &Reference) -> String {
    let checks = all_checks(params, reference);
    Set::ALL
        .iter()
        .filter_map(|&set| worst(&checks, set).map(|c| format!("{} {:.2}", set.name(), c.ratio())))
        .collect::<Vec<_>>()
        .join(", ")
}

fn fit<P: Fit>(start: P, reference: &Reference, rounds: usize) -> RobotParams {
    // CALIBRATE_FIX=name=value,... holds those constants fixed.
    let fixed: Vec<String> = std::env::var("CALIBRATE_FIX")
        .map(|f| f.split(',').map(str::to_string).collect())
        .unwrap_or_default();
    // CALIBRATE_WEIGHTS=c,s,r weighs the constant, sequence and replay sets.
    let weights: [f64; 3] = std::env::var("CALIBRATE_WEIGHTS")
        .ok()
        .and_then(|w| {
            let v: Vec<f64> = w.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            <[f64; 3]>::try_from(v).ok()
        })
        .unwrap_or([1.0; 3]);
    // CALIBRATE_TAIL=k,from: the penalty on ratios above `from` (default
    // 0.8) weighs k times the objective's (default 1), so that a fit
    // presses on its worst checks rather than on the mean.
    let tail: Option<(f64, f64)> = std::env::var("CALIBRATE_TAIL").ok().map(|t| {
        let mut parts = t.split(',').map(|x| x.trim().parse().ok());
        let k = parts.next().flatten().unwrap_or(1.0);
        let from = parts.next().flatten().unwrap_or(0.8);
        (k, from)
    });
    // The checks of each part of the reference on its own thread.
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let parts = split(reference, threads);
    let objective = |v: &[f64]| {
        let params = with_overrides(P::decode(v).wrap(), &fixed);
        let checks: Vec<Check> = std::thread::scope(|scope| {
            let handles: Vec<_> = parts
                .iter()
                .map(|part| scope.spawn(move || all_checks(params, part)))
                .collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().unwrap_or_default())
                .collect()
        });
        let tail_penalty = tail.map_or(0.0, |(k, from)| {
            let worst = checks
                .iter()
                .map(|c| f64::from(c.ratio().min(1e3)))
                .fold(0.0, f64::max);
            let over: f64 = checks
                .iter()
                .map(|c| (f64::from(c.ratio().min(1e3)) - from).max(0.0).powi(2))
                .sum();
            k * (over + 10.0 * (worst - from).max(0.0).powi(2))
        });
        score(&checks, weights) + tail_penalty
    };
    let mut x = start.encode();
    let mut best = objective(&x);
    println!(
        "start: objective {best:.4}; worst {}",
        summary(start.wrap(), reference)
    );
    // CALIBRATE_HOPS=n: after each round, n searches from random
    // perturbations of the best point (basin hopping), since Nelder–Mead
    // alone stops on the first plateau it finds.
    // CALIBRATE_HOPS=n,sigma: sigma is the perturbation's size in the
    // encoded space (log for positive constants; default 0.04).
    let (hops, sigma) = std::env::var("CALIBRATE_HOPS")
        .ok()
        .map(|h| {
            let mut parts = h.split(',');
            let n = parts
                .next()
                .and_then(|n| n.trim().parse().ok())
                .unwrap_or(0);
            let sigma = parts
                .next()
                .and_then(|s| s.trim().parse().ok())
                .unwrap_or(0.04);
            (n, sigma)
        })
        .unwrap_or((0usize, 0.04f64));
    let mut random = Xorshift(0x9e37_79b9_7f4a_7c15);
    // CALIBRATE_SEARCH=cma[,step]: each round is 100 generations of
    // separable CMA-ES from the best point, starting with `step` in the
    // encoded space (default 0.02), instead of a Nelder–Mead restart.
    let cma_step: Option<f64> = std::env::var("CALIBRATE_SEARCH").ok().and_then(|s| {
        let mut parts = s.split(',');
        (parts.next()?.trim() == "cma").then(|| {
            parts
                .next()
                .and_then(|step| step.trim().parse().ok())
                .unwrap_or(0.02)
        })
    });
    for round in 0..rounds {
        let step = [0.3, 0.08, 0.02][round % 3];
        let (candidate, value) = if let Some(cma_step) = cma_step {
            separable_cma(&objective, &x, cma_step, 100, &mut random)
        } else {
            nelder_mead(&objective, &x, step, 600)
        };
        if value < best {
            best = value;
            x = candidate;
        }
        for hop in 0..hops {
            let start: Vec<f64> = x.iter().map(|v| v + sigma * random.normal()).collect();
            let (candidate, value) = nelder_mead(&objective, &start, 0.05, 300);
            println!("  hop {hop}: {value:.4} (best {best:.4})");
            if value < best {
                best = value;
                x = candidate;
            }
        }
        let p = with_overrides(P::decode(&x).wrap(), &fixed);
        println!(
            "round {round}: objective {best:.4}; worst {}\n{p:?}",
            summary(p, reference)
        );
    }
    with_overrides(P::decode(&x).wrap(), &fixed)
}

/// The constants in `src/robot.rs`, with `name=value` overrides from the
/// arguments after the case (for trying a change by hand before fitting).
fn params(robot: Robot, overrides: &[String]) -> RobotParams {
    with_overrides(RobotParams::calibrated(robot), overrides)
}

/// `p` with `name=value` overrides.
fn with_overrides(mut p: RobotParams, overrides: &[String]) -> RobotParams {
    for o in overrides {
        let Some((name, value)) = o.split_once('=') else {
            usage()
        };
        if let (RobotParams::Car(c), "dynamics") = (&mut p, name) {
            c.dynamics = match value {
                "fitted" => CarDynamics::Fitted,
                "forces" => CarDynamics::Forces,
                _ => usage(),
            };
            continue;
        }
        let v: f32 = value.parse().unwrap_or_else(|_| usage());
        let field = match &mut p {
            RobotParams::Point(p) => match name {
                "mass" => &mut p.mass,
                "com_offset" => &mut p.com_offset,
                "inertia" => &mut p.inertia,
                "slide_damping" => &mut p.slide_damping,
                "hinge_damping" => &mut p.hinge_damping,
                "drive_gear" => &mut p.drive_gear,
                "drive_force_limit" => &mut p.drive_force_limit,
                "turn_gear" => &mut p.turn_gear,
                "turn_kv" => &mut p.turn_kv,
                "turn_force_limit" => &mut p.turn_force_limit,
                _ => usage(),
            },
            RobotParams::Car(c) => match name {
                "inertia" => &mut c.inertia,
                "wheel_track" => &mut c.wheel_track,
                "axle_offset" => &mut c.axle_offset,
                "caster_offset" => &mut c.caster_offset,
                "caster_lateral" => &mut c.caster_lateral,
                "com_offset" => &mut c.com_offset,
                "com_lateral" => &mut c.com_lateral,
                "torque_saturation" => &mut c.torque_saturation,
                "drive_force" => &mut c.drive_force,
                "wheel_damping" => &mut c.wheel_damping,
                "wheel_grip" => &mut c.wheel_grip,
                "cornering_stiffness" => &mut c.cornering_stiffness,
                "lateral_weight" => &mut c.lateral_weight,
                "roll_coupling" => &mut c.roll_coupling,
                "drive_load_coupling" => &mut c.drive_load_coupling,
                "wheel_load_coupling" => &mut c.wheel_load_coupling,
                "traction_bias" => &mut c.traction_bias,
                "reverse_bias" => &mut c.reverse_bias,
                "caster_friction" => &mut c.caster_friction,
                "caster_drag" => &mut c.caster_drag,
                "pitch_coupling" => &mut c.pitch_coupling,
                "yaw_drag" => &mut c.yaw_drag,
                "own_drive_load" => &mut c.own_drive_load,
                _ => usage(),
            },
        };
        *field = v;
    }
    p
}

fn usage() -> ! {
    eprintln!(
        "usage: calibrate table [point|car [NAME=VALUE...]] | shapes point|car [NAME=VALUE...] | fit point|car [ROUNDS [NAME=VALUE...]] | show point|car CASE [NAME=VALUE...] | rollout point|car A0 A1 [NAME=VALUE...]"
    );
    std::process::exit(2)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let robot =
        |i: usize| -> Option<Robot> { args.get(i).map(|s| s.parse().unwrap_or_else(|_| usage())) };
    match args.first().map(String::as_str) {
        Some("table") => {
            let robots = robot(1).map(|r| vec![r]).unwrap_or(Robot::ALL.to_vec());
            for robot in robots {
                let reference = reference(robot);
                println!("{robot}");
                let p = params(robot, args.get(2..).unwrap_or_default());
                print!("{}", table(&all_checks(p, &reference)));
            }
        }
        Some("shapes") => {
            // The held-out command shapes: how the constants do beyond
            // the data they were fitted to.
            let robot = robot(1).unwrap_or_else(|| usage());
            let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
            let shapes = Reference::load_shapes(&dir, robot).unwrap_or_else(|e| {
                eprintln!("calibrate: {e}");
                std::process::exit(1)
            });
            let p = params(robot, args.get(2..).unwrap_or_default());
            print!("{}", table(&all_checks(p, &shapes)));
        }
        Some("fit") => {
            let robot = robot(1).unwrap_or_else(|| usage());
            let rounds = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(6);
            let mut reference = reference(robot);
            // CALIBRATE_SETS=constant,sequences fits to those sets only (to
            // see which sets pull the constants apart).
            if let Ok(sets) = std::env::var("CALIBRATE_SETS") {
                let keep = |name: &str| sets.split(',').any(|s| s.trim() == name);
                if !keep("constant") {
                    reference.constant.clear();
                }
                if !keep("sequences") {
                    reference.sequences.clear();
                }
                if !keep("replays") {
                    reference.replays.clear();
                }
            }
            let fitted = match params(robot, args.get(3..).unwrap_or_default()) {
                RobotParams::Point(p) => fit(p, &reference, rounds),
                RobotParams::Car(c) => fit(c, &reference, rounds),
            };
            print!("{}", table(&all_checks(fitted, &reference)));
            println!("{fitted:#?}");
        }
        Some("show") => {
            // Every check of the cases whose name contains the pattern.
            let robot = robot(1).unwrap_or_else(|| usage());
            let pattern = args.get(2).cloned().unwrap_or_default();
            let reference = reference(robot);
            for c in all_checks(params(robot, args.get(3..).unwrap_or_default()), &reference)
                .iter()
                .filter(|c| c.case.contains(&pattern))
            {
                println!(
                    "{:>6.2}  {:<24} {:<18} nudge {:>8.3}  Safety Gym {:>8.3}  tolerance {:.3}",
                    c.ratio(),
                    c.case,
                    c.quantity,
                    c.nudge,
                    c.safety_gym,
                    c.tolerance
                );
            }
        }
        Some("rollout") => {
            // One constant command for 300 steps, every row (to look at how
            // the robot moves, e.g. where it turns about).
            let robot = robot(1).unwrap_or_else(|| usage());
            let command: Vec<f32> = args
                .get(2..4)
                .unwrap_or_else(|| usage())
                .iter()
                .map(|a| a.parse().unwrap_or_else(|_| usage()))
                .collect();
            let p = params(robot, args.get(4..).unwrap_or_default());
            let actions = vec![[command[0], command[1]]; 300];
            for row in nudge_sim::open_loop::open_loop_rollout(p, &actions) {
                println!(
                    "{} {:.5} {:.5} {:.5}",
                    row.step, row.forward, row.left, row.yaw
                );
            }
        }
        _ => usage(),
    }
}
