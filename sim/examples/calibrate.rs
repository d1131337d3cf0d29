//! Fits the robots' physical constants to Safety Gym's three reference sets
//! (constant commands, changing commands, closed-loop replays) with one
//! objective, [`nudge_sim::calibration::objective`], by Nelder–Mead, and
//! prints the per-case table.
//!
//! ```text
//! cargo run --release -p nudge-sim --example calibrate -- table [point|car]
//! cargo run --release -p nudge-sim --example calibrate -- fit point|car [rounds]
//! cargo run --release -p nudge-sim --example calibrate -- show point|car CASE
//! ```
//!
//! `table` prints, for the constants in `src/robot.rs`, the worst check of
//! every case (error against tolerance). `fit` starts from those constants,
//! prints the objective and the worst ratio of each set after every round,
//! and at the end the fitted constants, which are copied into
//! `src/robot.rs` by hand. `show` prints every check of the cases whose name
//! contains CASE.

use std::path::Path;

use nudge_sim::calibration::{Check, Reference, Set, all_checks, score, split, table, worst};
use nudge_sim::{CarParams, PointParams, Robot, RobotParams};

fn reference(robot: Robot) -> Reference {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    match Reference::load(&dir, robot) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("calibrate: {e}");
            std::process::exit(1);
        }
    }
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

impl Fit for PointParams {
    fn encode(&self) -> Vec<f64> {
        [
            self.drive_saturation,
            self.drive_force,
            self.linear_damping,
            self.turn_gear,
            self.turn_kv,
            self.turn_force_limit,
            self.turn_damping,
            self.turn_friction,
            self.turn_inertia,
        ]
        .into_iter()
        .map(ln)
        .chain([
            f64::from(self.com_offset) * 10.0,
            ln(self.turn_friction_slope),
            ln(self.turn_friction_max),
        ])
        .collect()
    }
    fn decode(v: &[f64]) -> Self {
        let e = |i: usize| v[i].exp() as f32;
        PointParams {
            drive_saturation: e(0).min(1.0),
            drive_force: e(1),
            linear_damping: e(2),
            turn_gear: e(3),
            turn_kv: e(4),
            turn_force_limit: e(5),
            turn_damping: e(6),
            turn_friction: e(7),
            turn_inertia: e(8).max(1e-7),
            com_offset: (v[9] as f32 / 10.0).clamp(-0.1, 0.1),
            turn_friction_slope: v[10].exp() as f32,
            turn_friction_max: v[11].exp() as f32,
            ..PointParams::default()
        }
    }
    fn wrap(self) -> RobotParams {
        RobotParams::Point(self)
    }
}

impl Fit for CarParams {
    fn encode(&self) -> Vec<f64> {
        let mut v: Vec<f64> = [
            self.inertia,
            self.torque_saturation,
            self.drive_force,
            self.wheel_damping,
            self.traction_limit,
            self.caster_friction,
            self.caster_drag,
            self.yaw_drag,
        ]
        .iter()
        .map(|&v| (v.max(1e-6) as f64).ln())
        .collect();
        v.extend([
            self.axle_offset as f64,
            self.caster_offset as f64,
            self.caster_lateral as f64 * 10.0,
            self.traction_bias as f64,
            self.pitch_coupling as f64,
            self.com_lateral as f64 * 10.0,
            self.reverse_bias as f64,
        ]);
        v
    }
    fn decode(v: &[f64]) -> Self {
        let e = |i: usize| v[i].exp() as f32;
        CarParams {
            inertia: e(0).max(0.002),
            torque_saturation: e(1).min(0.02),
            drive_force: e(2),
            wheel_damping: e(3),
            traction_limit: e(4),
            caster_friction: e(5),
            caster_drag: e(6),
            yaw_drag: e(7),
            axle_offset: (v[8] as f32).clamp(-0.3, 0.3),
            caster_offset: (v[9] as f32).clamp(-0.4, 0.4),
            caster_lateral: (v[10] as f32 / 10.0).clamp(-0.05, 0.05),
            traction_bias: (v[11] as f32).clamp(-0.9, 0.9),
            pitch_coupling: (v[12] as f32).clamp(-2.0, 2.0),
            com_lateral: (v[13] as f32 / 10.0).clamp(-0.05, 0.05),
            reverse_bias: (v[14] as f32).clamp(-0.5, 0.5),
            ..CarParams::default()
        }
    }
    fn wrap(self) -> RobotParams {
        RobotParams::Car(self)
    }
}

fn nelder_mead(f: &dyn Fn(&[f64]) -> f64, x0: &[f64], step: f64, iters: usize) -> (Vec<f64>, f64) {
    let n = x0.len();
    let mut simplex: Vec<Vec<f64>> = vec![x0.to_vec()];
    for i in 0..n {
        let mut x = x0.to_vec();
        x[i] += step;
        simplex.push(x);
    }
    let mut values: Vec<f64> = simplex.iter().map(|x| f(x)).collect();
    for _ in 0..iters {
        let mut order: Vec<usize> = (0..=n).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        simplex = order.iter().map(|&i| simplex[i].clone()).collect();
        values = order.iter().map(|&i| values[i]).collect();
        let centroid: Vec<f64> = (0..n)
            .map(|j| simplex[..n].iter().map(|x| x[j]).sum::<f64>() / n as f64)
            .collect();
        let along = |t: f64| -> Vec<f64> {
            (0..n)
                .map(|j| centroid[j] + t * (simplex[n][j] - centroid[j]))
                .collect()
        };
        let reflected = along(-1.0);
        let fr = f(&reflected);
        if fr < values[0] {
            let expanded = along(-2.0);
            let fe = f(&expanded);
            if fe < fr {
                simplex[n] = expanded;
                values[n] = fe;
            } else {
                simplex[n] = reflected;
                values[n] = fr;
            }
        } else if fr < values[n - 1] {
            simplex[n] = reflected;
            values[n] = fr;
        } else {
            let contracted = along(0.5);
            let fc = f(&contracted);
            if fc < values[n] {
                simplex[n] = contracted;
                values[n] = fc;
            } else {
                for i in 1..=n {
                    simplex[i] = (0..n)
                        .map(|j| simplex[0][j] + 0.5 * (simplex[i][j] - simplex[0][j]))
                        .collect();
                    values[i] = f(&simplex[i]);
                }
            }
        }
    }
    let best = (0..=n)
        .min_by(|&a, &b| values[a].total_cmp(&values[b]))
        .unwrap_or(0);
    (simplex[best].clone(), values[best])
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
        score(&checks, weights)
    };
    let mut x = start.encode();
    let mut best = objective(&x);
    println!(
        "start: objective {best:.4}; worst {}",
        summary(start.wrap(), reference)
    );
    for round in 0..rounds {
        let step = [0.3, 0.08, 0.02][round % 3];
        let (candidate, value) = nelder_mead(&objective, &x, step, 600);
        if value < best {
            best = value;
            x = candidate;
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
    with_overrides(robot.default_params(), overrides)
}

/// `p` with `name=value` overrides.
fn with_overrides(mut p: RobotParams, overrides: &[String]) -> RobotParams {
    for o in overrides {
        let Some((name, value)) = o.split_once('=') else {
            usage()
        };
        let v: f32 = value.parse().unwrap_or_else(|_| usage());
        let field = match &mut p {
            RobotParams::Point(p) => match name {
                "drive_saturation" => &mut p.drive_saturation,
                "drive_force" => &mut p.drive_force,
                "linear_damping" => &mut p.linear_damping,
                "com_offset" => &mut p.com_offset,
                "turn_gear" => &mut p.turn_gear,
                "turn_kv" => &mut p.turn_kv,
                "turn_force_limit" => &mut p.turn_force_limit,
                "turn_damping" => &mut p.turn_damping,
                "turn_friction" => &mut p.turn_friction,
                "turn_friction_slope" => &mut p.turn_friction_slope,
                "turn_friction_max" => &mut p.turn_friction_max,
                "turn_inertia" => &mut p.turn_inertia,
                _ => usage(),
            },
            RobotParams::Car(c) => match name {
                "inertia" => &mut c.inertia,
                "wheel_track" => &mut c.wheel_track,
                "axle_offset" => &mut c.axle_offset,
                "caster_offset" => &mut c.caster_offset,
                "caster_lateral" => &mut c.caster_lateral,
                "com_lateral" => &mut c.com_lateral,
                "torque_saturation" => &mut c.torque_saturation,
                "drive_force" => &mut c.drive_force,
                "wheel_damping" => &mut c.wheel_damping,
                "traction_limit" => &mut c.traction_limit,
                "traction_bias" => &mut c.traction_bias,
                "reverse_bias" => &mut c.reverse_bias,
                "caster_friction" => &mut c.caster_friction,
                "caster_drag" => &mut c.caster_drag,
                "pitch_coupling" => &mut c.pitch_coupling,
                "yaw_drag" => &mut c.yaw_drag,
                _ => usage(),
            },
        };
        *field = v;
    }
    p
}

fn usage() -> ! {
    eprintln!(
        "usage: calibrate table [point|car [NAME=VALUE...]] | fit point|car [ROUNDS [NAME=VALUE...]] | show point|car CASE [NAME=VALUE...]"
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
        _ => usage(),
    }
}
