//! Fits the robots' physical constants to Safety-Gymnasium's open-loop
//! rollouts by Nelder–Mead, and prints the fitted constants and the worst
//! error against the calibration tolerance.
//!
//! `cargo run --release -p nudge-sim --example calibrate [point|car] [restarts]`
//!
//! The loss weighs each checked value by the test's tolerance,
//! `max(20 % of the reference, 0.05)`, at steps 10, 20, 50, 100, 150, 200 and
//! 300; the fitted numbers are then copied into `src/robot.rs` by hand.

use std::collections::BTreeMap;

use nudge_sim::open_loop::open_loop_rollout;
use nudge_sim::{CarParams, PointParams, Robot, RobotParams};

#[derive(serde::Deserialize)]
struct Row {
    step: u32,
    forward: f32,
    left: f32,
    yaw: f32,
}

#[derive(serde::Deserialize)]
struct Reference {
    rollouts: BTreeMap<String, Vec<Row>>,
}

struct Case {
    action: [f32; 2],
    rows: Vec<Row>,
}

/// The reference rollouts of `robot`, without duplicates: Safety Gym's
/// actuators saturate, so several actions give identical rows (for the car
/// `[0.5, 0]` and `[1, 0]`, `[0.02, -0.02]` and `[1, -1]`), and the fitted
/// saturation keeps them identical here too.
fn cases(robot: Robot) -> Vec<Case> {
    let mut unique: Vec<Case> = Vec::new();
    for case in all_cases(robot) {
        let same = unique.iter().any(|u| {
            u.rows.len() == case.rows.len()
                && u.rows
                    .iter()
                    .zip(&case.rows)
                    .all(|(a, b)| a.forward == b.forward && a.left == b.left && a.yaw == b.yaw)
        });
        if !same {
            unique.push(case);
        }
    }
    unique
}

fn all_cases(robot: Robot) -> Vec<Case> {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/safety_gym_open_loop.json"
    ))
    .expect("calibration data");
    let reference: Reference = serde_json::from_str(&text).expect("calibration json");
    reference
        .rollouts
        .into_iter()
        .filter_map(|(key, rows)| {
            let (name, action) = key.split_once(' ')?;
            if !name.eq_ignore_ascii_case(robot.name()) {
                return None;
            }
            let nums: Vec<f32> = action
                .trim_matches(|c| c == '[' || c == ']')
                .split(',')
                .map(|v| v.trim().parse().expect("action number"))
                .collect();
            Some(Case {
                action: [nums[0], nums[1]],
                rows,
            })
        })
        .collect()
}

/// Per-case ratios |error| / tolerance at the checked steps.
fn ratios(params: RobotParams, cases: &[Case], steps: &[u32]) -> Vec<f32> {
    let mut out = Vec::new();
    for case in cases {
        let actions = vec![case.action; 300];
        let rollout = open_loop_rollout(params, &actions);
        for row in case.rows.iter().filter(|r| steps.contains(&r.step)) {
            let got = rollout[row.step as usize - 1];
            for (mine, theirs) in [
                (got.forward, row.forward),
                (got.left, row.left),
                (got.yaw, row.yaw),
            ] {
                let tol = (0.2 * theirs.abs()).max(0.05);
                let r = (mine - theirs).abs() / tol;
                out.push(if r.is_finite() { r } else { 1e6 });
            }
        }
    }
    out
}

fn loss(params: RobotParams, cases: &[Case]) -> f64 {
    let r = ratios(params, cases, &[10, 20, 50, 100, 150, 200, 300]);
    r.iter()
        .map(|&x| {
            let x = x as f64;
            x * x + 100.0 * (x - 0.8).max(0.0).powi(2)
        })
        .sum()
}

/// Parameter vector <-> constants. Positive constants are fitted in log space.
trait Fit: Sized + Copy {
    fn encode(&self) -> Vec<f64>;
    fn decode(v: &[f64]) -> Self;
    fn wrap(self) -> RobotParams;
}

impl Fit for PointParams {
    fn encode(&self) -> Vec<f64> {
        [
            self.drive_saturation,
            self.drive_force,
            self.linear_damping,
            self.turn_gain,
            self.turn_friction,
            self.turn_lag,
        ]
        .iter()
        .map(|&v| (v as f64).ln())
        .collect()
    }
    fn decode(v: &[f64]) -> Self {
        let e = |i: usize| v[i].exp() as f32;
        PointParams {
            drive_saturation: e(0).min(1.0),
            drive_force: e(1),
            linear_damping: e(2),
            turn_gain: e(3),
            turn_friction: e(4),
            turn_lag: e(5),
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

fn fit<P: Fit + std::fmt::Debug>(start: P, cases: &[Case], restarts: usize) -> P {
    let objective = |v: &[f64]| loss(P::decode(v).wrap(), cases);
    let mut x = start.encode();
    let mut best = objective(&x);
    println!("start loss {best:.3}");
    for round in 0..restarts {
        let step = if round % 2 == 0 { 0.3 } else { 0.08 };
        let (candidate, value) = nelder_mead(&objective, &x, step, 800);
        if value < best {
            best = value;
            x = candidate;
        }
        let worst = ratios(P::decode(&x).wrap(), cases, &[10, 50, 100, 300])
            .into_iter()
            .fold(0.0f32, f32::max);
        println!("round {round}: loss {best:.3}, worst error/tolerance {worst:.3}");
        println!("{:?}", P::decode(&x));
    }
    P::decode(&x)
}

/// Prints the default constants' rollout beside the reference.
fn report(robot: Robot) {
    let params = robot.default_params();
    for case in cases(robot) {
        let rollout = open_loop_rollout(params, &vec![case.action; 300]);
        println!("{robot} {:?}", case.action);
        for row in &case.rows {
            let got = rollout[row.step as usize - 1];
            println!(
                "  {:>3}  fwd {:>8.4} ({:>8.4})  left {:>8.4} ({:>8.4})  yaw {:>8.4} ({:>8.4})",
                row.step, got.forward, row.forward, got.left, row.left, got.yaw, row.yaw
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map(String::as_str).unwrap_or("both");
    if which == "report" {
        let robot: Robot = args
            .get(2)
            .map(String::as_str)
            .unwrap_or("car")
            .parse()
            .expect("robot");
        report(robot);
        return;
    }
    let restarts = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(6);
    if which == "point" || which == "both" {
        let cases = cases(Robot::Point);
        let p = fit(PointParams::default(), &cases, restarts);
        println!("{p:#?}");
    }
    if which == "car" || which == "both" {
        let cases = cases(Robot::Car);
        let c = fit(CarParams::default(), &cases, restarts);
        println!("{c:#?}");
    }
}
