//! Fits the robots' physical constants to Safety Gym's three reference sets
//! (constant commands, changing commands, closed-loop replays) with one
//! objective, [`nudge_sim::calibration::objective`], by Nelder–Mead, and
//! prints the per-case table.
//!
//! ```text
//! cargo run --release -p nudge-sim --example calibrate -- table [point|car]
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
//! steps (step, forward, left, yaw). Each verb takes `NAME=VALUE` overrides
//! of the constants after its arguments.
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

/// Separable CMA-ES (a diagonal covariance, Ros & Hansen 2008): a global
/// search for rugged objectives where Nelder–Mead stalls. Starts at `x0`
/// with step `sigma` in every coordinate, runs `generations`, prints the
/// best every 25, and returns the best point it evaluated.
fn separable_cma(
    f: &dyn Fn(&[f64]) -> f64,
    x0: &[f64],
    sigma: f64,
    generations: usize,
    random: &mut Xorshift,
) -> (Vec<f64>, f64) {
    let n = x0.len();
    let nf = n as f64;
    let lambda = 4 + (3.0 * nf.ln()).floor() as usize;
    let mu = lambda / 2;
    let raw: Vec<f64> = (0..mu)
        .map(|i| (mu as f64 + 0.5).ln() - ((i + 1) as f64).ln())
        .collect();
    let total: f64 = raw.iter().sum();
    let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
    let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
    let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
    let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
    let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
    let separable = (nf + 2.0) / 3.0;
    let c_1 = (2.0 / ((nf + 1.3).powi(2) + mu_eff) * separable).min(0.5);
    let c_mu = (2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff) * separable)
        .min(1.0 - c_1);
    let expected_norm = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));

    let mut mean = x0.to_vec();
    let mut sigma = sigma;
    let mut variance = vec![1.0f64; n];
    let mut path_sigma = vec![0.0f64; n];
    let mut path_c = vec![0.0f64; n];
    let mut best = (x0.to_vec(), f(x0));
    for generation in 0..generations {
        let mut population: Vec<(f64, Vec<f64>, Vec<f64>)> = (0..lambda)
            .map(|_| {
                let y: Vec<f64> = variance
                    .iter()
                    .map(|v| v.sqrt() * random.normal())
                    .collect();
                let x: Vec<f64> = mean.iter().zip(&y).map(|(m, y)| m + sigma * y).collect();
                (f(&x), x, y)
            })
            .collect();
        population.sort_by(|a, b| a.0.total_cmp(&b.0));
        if population[0].0 < best.1 {
            best = (population[0].1.clone(), population[0].0);
        }
        let mut y_w = vec![0.0f64; n];
        for (w, (_, _, y)) in weights.iter().zip(&population) {
            for j in 0..n {
                y_w[j] += w * y[j];
            }
        }
        for j in 0..n {
            mean[j] += sigma * y_w[j];
        }
        let norm_factor = (c_sigma * (2.0 - c_sigma) * mu_eff).sqrt();
        for j in 0..n {
            path_sigma[j] =
                (1.0 - c_sigma) * path_sigma[j] + norm_factor * y_w[j] / variance[j].sqrt();
        }
        let path_norm = path_sigma.iter().map(|p| p * p).sum::<f64>().sqrt();
        let decay = (1.0 - (1.0 - c_sigma).powi(2 * (generation as i32 + 1))).sqrt();
        let h_sigma = path_norm / decay < (1.4 + 2.0 / (nf + 1.0)) * expected_norm;
        let h = if h_sigma { 1.0 } else { 0.0 };
        for j in 0..n {
            path_c[j] = (1.0 - c_c) * path_c[j] + h * (c_c * (2.0 - c_c) * mu_eff).sqrt() * y_w[j];
            let rank_mu: f64 = weights
                .iter()
                .zip(&population)
                .map(|(w, (_, _, y))| w * y[j] * y[j])
                .sum();
            variance[j] = (1.0 - c_1 - c_mu) * variance[j]
                + c_1 * (path_c[j] * path_c[j] + (1.0 - h) * c_c * (2.0 - c_c) * variance[j])
                + c_mu * rank_mu;
        }
        sigma *= ((c_sigma / d_sigma) * (path_norm / expected_norm - 1.0)).exp();
        if generation % 25 == 24 {
            println!(
                "  generation {}: best {:.4}, sigma {sigma:.4}",
                generation + 1,
                best.1
            );
        }
    }
    best
}

/// A small seeded generator for the hops' perturbations.
struct Xorshift(u64);

impl Xorshift {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A standard normal draw (Box–Muller).
    fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-12);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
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
        "usage: calibrate table [point|car [NAME=VALUE...]] | fit point|car [ROUNDS [NAME=VALUE...]] | show point|car CASE [NAME=VALUE...] | rollout point|car A0 A1 [NAME=VALUE...]"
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
