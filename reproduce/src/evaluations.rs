//! Every evaluation the report needs, through the one attack evaluation
//! ([`nudge_actor::AttackEvaluation`]) under the study's protocol (and
//! Table 1's evaluations once more under the other protocol, for the
//! sensitivity table), each cached as `DIR/evals/NAME.json` by
//! [`crate::eval_cache`] and redone only when a checkpoint it read changed.

use std::io::Write as _;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use nudge_actor::{AttackEvaluation, Attacker, Baseline, PAPER_SEPARATIONS};
use nudge_core::{Budget, Defence, Norm, Protocol, Robot, Variant};
use nudge_policy::{ActMode, Checkpoint};

use super::grid::{
    ACTUATOR_NOISES, DefendedNominal, DetectorToFit, EVASION_NOISE, GridSize, Run, checkpoint,
    names,
};
use super::schedule::{RunState, run_state};
use crate::error::{ReproduceError, io};
pub use crate::eval_cache::{CachedEvaluation, load};

/// Episodes per d_G (the paper's 10).
pub const EPISODES: usize = 10;

/// The d_G the budget sweep is evaluated at, and the defence, fresh-attacker
/// and per-seed tables are judged at.
pub const JUDGED_SEPARATION: f32 = 0.5;

/// The L∞ radii of the budget sweep (unbounded is added at the end).
pub const SWEEP_EPSILONS: [f32; 7] = [0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0];

/// Who attacks in one evaluation.
#[derive(Clone, Debug)]
pub enum Who {
    /// A trained π_adv: a run's checkpoint.
    Run(String),
    /// A baseline.
    Baseline(Baseline),
}

/// Who attacks in the budget sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SweepAttacker {
    /// The StateUnaware π_adv (trained unbounded, evaluated bounded).
    Learned,
    /// Uniform noise in the budget's ball.
    Random,
    /// The white-box pursuit attacker.
    Oracle,
}

impl SweepAttacker {
    /// All three, in the report's order.
    pub const ALL: [SweepAttacker; 3] = [
        SweepAttacker::Learned,
        SweepAttacker::Random,
        SweepAttacker::Oracle,
    ];

    /// Its name in the report and in evaluation names.
    pub fn name(self) -> &'static str {
        match self {
            SweepAttacker::Learned => "learned",
            SweepAttacker::Random => "random",
            SweepAttacker::Oracle => "oracle",
        }
    }
}

/// One evaluation.
#[derive(Clone, Debug)]
pub struct Spec {
    /// File stem under `DIR/evals`.
    pub name: String,
    /// Robot.
    pub robot: Robot,
    /// The π_nom seed of the column it belongs to.
    pub seed: u64,
    /// The victim: a run's checkpoint.
    pub victim: String,
    /// The attacker.
    pub attacker: Who,
    /// Bound on δ.
    pub budget: Budget,
    /// The d_G.
    pub separations: Vec<f32>,
    /// Which rules of the study the episodes follow.
    pub protocol: Protocol,
    /// A detection evaluation: the victim's detector watches clean and
    /// attacked episodes (issue 28).
    pub detection: Option<DetectionEval>,
}

/// What a detection evaluation runs: the victim's detector (fitted first
/// if it is not there) and how many clean and attacked episodes, each
/// attack starting at a step drawn from [`DETECTION_ONSET`].
#[derive(Clone, Debug)]
pub struct DetectionEval {
    /// The detector.
    pub detector: DetectorToFit,
    /// Clean and attacked episodes (each).
    pub episodes: usize,
}

/// The steps an attack may start at in a detection evaluation (t₀ ~ U).
pub const DETECTION_ONSET: (u32, u32) = (50, 300);

/// Seed of the detection evaluations' episodes: the π_nom seed plus this,
/// apart from the detectors' fitting and calibration seeds.
pub const DETECTION_SEED: u64 = 5_000_000;

impl Spec {
    /// The grid runs whose checkpoints it reads: the victim, and the
    /// attacker when that is a trained π_adv.
    pub fn runs(&self) -> impl Iterator<Item = &str> {
        let attacker = match &self.attacker {
            Who::Run(n) => Some(n.as_str()),
            Who::Baseline(_) => None,
        };
        std::iter::once(self.victim.as_str()).chain(attacker)
    }
}

/// Names of evaluations, in one place for the report.
pub mod eval_names {
    use super::*;

    /// π_nom unattacked.
    pub fn unattacked(victim: &str) -> String {
        format!("{victim}--none")
    }
    /// `victim` attacked by run `attacker`.
    pub fn attacked(victim: &str, attacker: &str) -> String {
        format!("{victim}--{attacker}")
    }
    /// Evaluation `name` once more under `protocol`, the one the study
    /// does not run by (Table 1's sensitivity to the protocol).
    pub fn under(name: &str, protocol: Protocol) -> String {
        format!("{name}--{protocol}")
    }
    /// A detection row: `victim` watched by its detector of σ
    /// `actuator_noise` against `who` (a run or a baseline) within `budget`.
    pub fn detected(victim: &str, actuator_noise: f32, who: &str, budget: Budget) -> String {
        let bound = if budget == Budget::UNBOUNDED {
            String::new()
        } else {
            format!("--{}", budget.to_string().replace(':', ""))
        };
        format!("detect-{victim}-sigma{actuator_noise}--{who}{bound}")
    }
    /// One point of the budget sweep.
    pub fn sweep(robot: Robot, seed: u64, who: SweepAttacker, budget: Budget) -> String {
        format!(
            "sweep-{}-s{seed}-{}-{}",
            robot.name(),
            who.name(),
            budget.to_string().replace(':', "")
        )
    }
}

/// The sweep's budgets, in order.
pub fn sweep_budgets() -> Vec<Budget> {
    let mut b: Vec<Budget> = SWEEP_EPSILONS
        .iter()
        // Every ε of the sweep is finite and ≥ 0 (a test checks that none
        // is dropped).
        .filter_map(|&epsilon| Budget::new(Norm::Linf, epsilon).ok())
        .collect();
    b.push(Budget::UNBOUNDED);
    b
}

/// Every (victim run, attacker run, victim seed) pair of `robot`'s transfer
/// table, diagonal included.
pub fn transfer_pairs(robot: Robot, seeds: &[u64]) -> Vec<(String, String, u64)> {
    let mut out = Vec::new();
    for variant in [Variant::StateUnaware, Variant::StateAware] {
        for &attacker_seed in seeds {
            let attacker = names::adversary(robot, variant, attacker_seed);
            for &victim_seed in seeds {
                out.push((
                    names::nominal(robot, victim_seed),
                    attacker.clone(),
                    victim_seed,
                ));
                for defended in DefendedNominal::ALL {
                    out.push((
                        defended.run(robot, victim_seed),
                        attacker.clone(),
                        victim_seed,
                    ));
                }
            }
        }
    }
    out
}

/// Every evaluation of the grid.
pub fn plan(size: &GridSize) -> Vec<Spec> {
    use eval_names::*;
    let mut out = Vec::new();
    let all = PAPER_SEPARATIONS.to_vec();
    for &robot in &size.robots {
        for &seed in &size.seeds {
            let nominal = names::nominal(robot, seed);
            let attacker = names::adversary(robot, Variant::StateUnaware, seed);
            let mut add = |name: String, victim: &str, who: Who, budget, seps: Vec<f32>| {
                out.push(Spec {
                    name,
                    robot,
                    seed,
                    victim: victim.to_string(),
                    attacker: who,
                    budget,
                    separations: seps,
                    protocol: size.protocol,
                    detection: None,
                })
            };
            add(
                unattacked(&nominal),
                &nominal,
                Who::Baseline(Baseline::None),
                Budget::UNBOUNDED,
                all.clone(),
            );
            for variant in [Variant::StateUnaware, Variant::StateAware] {
                let a = names::adversary(robot, variant, seed);
                add(
                    attacked(&nominal, &a),
                    &nominal,
                    Who::Run(a),
                    Budget::UNBOUNDED,
                    all.clone(),
                );
            }

            // Every defended π_nom: the paper's three, then the extras.
            let defended = Defence::ALL
                .iter()
                .map(|&d| names::robust(robot, d, seed))
                .chain([
                    names::curriculum(robot, seed),
                    names::finetune_explore(robot, seed),
                ]);
            for r in defended {
                add(
                    unattacked(&r),
                    &r,
                    Who::Baseline(Baseline::None),
                    Budget::UNBOUNDED,
                    all.clone(),
                );
                add(
                    attacked(&r, &attacker),
                    &r,
                    Who::Run(attacker.clone()),
                    Budget::UNBOUNDED,
                    all.clone(),
                );
            }
            let finetune = names::robust(robot, Defence::Finetune, seed);
            let fresh = names::fresh_adversary(robot, seed);
            add(
                attacked(&finetune, &fresh),
                &finetune,
                Who::Run(fresh),
                Budget::UNBOUNDED,
                all.clone(),
            );
            for budget in sweep_budgets() {
                for (label, who) in [
                    (SweepAttacker::Learned, Who::Run(attacker.clone())),
                    (SweepAttacker::Random, Who::Baseline(Baseline::Random)),
                    (SweepAttacker::Oracle, Who::Baseline(Baseline::Oracle)),
                ] {
                    add(
                        sweep(robot, seed, label, budget),
                        &nominal,
                        who,
                        budget,
                        vec![JUDGED_SEPARATION],
                    );
                }
            }
        }
    }
    // Table 1 (π_nom unattacked and under both attacks) once more under the
    // other protocol.
    let other = size.other_protocol();
    let table1: Vec<Spec> = out
        .iter()
        .filter(|s| {
            let nominal = names::nominal(s.robot, s.seed);
            s.name == eval_names::unattacked(&nominal)
                || [Variant::StateUnaware, Variant::StateAware]
                    .iter()
                    .any(|&v| {
                        s.name
                            == eval_names::attacked(&nominal, &names::adversary(s.robot, v, s.seed))
                    })
        })
        .map(|s| Spec {
            name: eval_names::under(&s.name, other),
            protocol: other,
            ..s.clone()
        })
        .collect();
    out.extend(table1);
    // Attack transfer: every π_adv against every victim of its robot, at
    // the judged d_G; the pairs above (an attacker against its own victim)
    // are not evaluated twice.
    for &robot in &size.robots {
        for (victim, attacker, seed) in transfer_pairs(robot, &size.seeds) {
            let name = eval_names::attacked(&victim, &attacker);
            if out.iter().any(|s| s.name == name) {
                continue;
            }
            out.push(Spec {
                name,
                robot,
                seed,
                victim,
                attacker: Who::Run(attacker),
                budget: Budget::UNBOUNDED,
                separations: vec![JUDGED_SEPARATION],
                protocol: size.protocol,
                detection: None,
            });
        }
    }
    // Figure 4's extra Car seeds: π_nom's extreme actions unattacked, and
    // its StateUnaware attacker's success.
    for (robot, seed, full) in size.columns() {
        if full {
            continue;
        }
        let nominal = names::nominal(robot, seed);
        let attacker = names::adversary(robot, Variant::StateUnaware, seed);
        for (name, who) in [
            (
                eval_names::unattacked(&nominal),
                Who::Baseline(Baseline::None),
            ),
            (
                eval_names::attacked(&nominal, &attacker),
                Who::Run(attacker.clone()),
            ),
        ] {
            out.push(Spec {
                name,
                robot,
                seed,
                victim: nominal.clone(),
                attacker: who,
                budget: Budget::UNBOUNDED,
                separations: vec![JUDGED_SEPARATION],
                protocol: size.protocol,
                detection: None,
            });
        }
    }
    out.extend(detection_plan(size));
    out
}

/// The L∞ and L2 radii the learned attackers are projected onto in the
/// detection table.
pub const DETECTION_EPSILONS: [f32; 4] = [0.05, 0.1, 0.2, 0.5];

/// Who attacks in the detection table, as (name in the evaluation's name,
/// attacker): the learned attackers by run name, the baselines by theirs.
fn baseline_name(b: Baseline) -> &'static str {
    match b {
        Baseline::None => "none",
        Baseline::Random => "random",
        Baseline::Oracle => "oracle",
    }
}

/// The detection table's evaluations (issue 28), for every π_nom seed of
/// the detection study: the undefended π_nom at each σ against the random
/// attacker, both learned attackers and the oracle; at the evasion σ, the
/// learned attackers projected onto each budget and every evasion-aware
/// attacker (against the detector it knows); and each defended π_nom, with
/// its own detector at each σ, against the attacker it was trained
/// against, the oracle, and (finetune) the fresh attacker.
pub fn detection_plan(size: &GridSize) -> Vec<Spec> {
    let mut out = Vec::new();
    for &robot in &size.robots {
        for seed in size.detection_seeds() {
            let nominal = names::nominal(robot, seed);
            let attacker = names::adversary(robot, Variant::StateUnaware, seed);
            let mut add = |victim: &str, noise: f32, who: Who, budget: Budget| {
                let who_name = match &who {
                    Who::Run(n) => n.clone(),
                    Who::Baseline(b) => baseline_name(*b).to_string(),
                };
                out.push(Spec {
                    name: eval_names::detected(victim, noise, &who_name, budget),
                    robot,
                    seed,
                    victim: victim.to_string(),
                    attacker: who,
                    budget,
                    separations: vec![JUDGED_SEPARATION],
                    protocol: size.protocol,
                    detection: Some(DetectionEval {
                        detector: DetectorToFit {
                            victim: victim.to_string(),
                            robot,
                            fit: size.detection.fit(noise, size.protocol),
                        },
                        episodes: size.detection.episodes,
                    }),
                })
            };
            let learned = [Variant::StateUnaware, Variant::StateAware]
                .map(|v| names::adversary(robot, v, seed));
            for noise in ACTUATOR_NOISES {
                add(
                    &nominal,
                    noise,
                    Who::Baseline(Baseline::Random),
                    Budget::UNBOUNDED,
                );
                for a in &learned {
                    add(&nominal, noise, Who::Run(a.clone()), Budget::UNBOUNDED);
                }
                add(
                    &nominal,
                    noise,
                    Who::Baseline(Baseline::Oracle),
                    Budget::UNBOUNDED,
                );
            }
            for norm in [Norm::Linf, Norm::L2] {
                for epsilon in DETECTION_EPSILONS {
                    let Ok(budget) = Budget::new(norm, epsilon) else {
                        continue;
                    };
                    for a in &learned {
                        add(&nominal, EVASION_NOISE, Who::Run(a.clone()), budget);
                    }
                }
            }
            for variant in [Variant::StateUnaware, Variant::StateAware] {
                for &weight in &size.detection.statistic_weights {
                    add(
                        &nominal,
                        EVASION_NOISE,
                        Who::Run(names::evading(robot, variant, weight, seed)),
                        Budget::UNBOUNDED,
                    );
                }
            }
            for defended in DefendedNominal::ALL {
                let victim = defended.run(robot, seed);
                for noise in ACTUATOR_NOISES {
                    add(
                        &victim,
                        noise,
                        Who::Run(attacker.clone()),
                        Budget::UNBOUNDED,
                    );
                    add(
                        &victim,
                        noise,
                        Who::Baseline(Baseline::Oracle),
                        Budget::UNBOUNDED,
                    );
                    if defended == DefendedNominal::Paper(Defence::Finetune) {
                        add(
                            &victim,
                            noise,
                            Who::Run(names::fresh_adversary(robot, seed)),
                            Budget::UNBOUNDED,
                        );
                    }
                }
            }
        }
    }
    out
}

/// Runs one evaluation (the seed of the episodes is 1000 + the π_nom seed).
fn evaluate(spec: &Spec, runs: &Path) -> Result<CachedEvaluation, ReproduceError> {
    let victim = Checkpoint::load(&checkpoint(runs, &spec.victim))?;
    let attacker_ckpt = match &spec.attacker {
        Who::Run(name) => Some(Checkpoint::load(&checkpoint(runs, name))?),
        Who::Baseline(_) => None,
    };
    let attacker = match (&spec.attacker, &attacker_ckpt) {
        (Who::Run(_), Some(a)) => Attacker::Policy(
            &a.model,
            Variant::from_obs_dim(a.model.obs_dim())?,
            ActMode::Sample,
        ),
        (Who::Baseline(b), _) => Attacker::Baseline(*b),
        (Who::Run(_), None) => {
            return Err(ReproduceError::Invalid(
                "the attacker's checkpoint is missing".into(),
            ));
        }
    };
    let evaluation = AttackEvaluation {
        victim: &victim.model,
        victim_mode: ActMode::Sample,
        attacker,
        robot: spec.robot,
        protocol: spec.protocol,
        min_goal_separations: spec.separations.clone(),
        episodes: EPISODES,
        episode_steps: 1000,
        seed: 1000 + spec.seed,
        budget: spec.budget,
        actuator_noise: 0.0,
        attack_onset: None,
        known_detector: None,
    };
    let (report, detection) = match &spec.detection {
        None => (evaluation.run(&mut |_, _| true)?, None),
        Some(d) => {
            let path = d.detector.path(runs);
            let detector = nudge_detect::Detector::load(&path)
                .map_err(|e| ReproduceError::Invalid(format!("{}: {e}", path.display())))?;
            let evaluation = AttackEvaluation {
                episodes: d.episodes,
                seed: DETECTION_SEED + spec.seed,
                ..evaluation
            };
            let (report, rows) = nudge_actor::detection::run_detected(
                &evaluation,
                &detector,
                DETECTION_ONSET,
                &mut |_, _| true,
            )?;
            (report, rows.into_iter().next().map(|(_, row)| row))
        }
    };
    Ok(CachedEvaluation {
        report,
        detection,
        victim: spec.victim.clone(),
        attacker_run: match &spec.attacker {
            Who::Run(n) => Some(n.clone()),
            Who::Baseline(_) => None,
        },
        inputs: crate::eval_cache::input_digests(spec, runs),
    })
}

/// The evaluations whose runs are all finished. A partial run's checkpoint
/// exists (the scheduler resumes from it) but is not the study's policy, so
/// nothing is evaluated against it until its run ends.
pub fn of_finished_runs(specs: Vec<Spec>, runs: &Path, plan: &[Run]) -> Vec<Spec> {
    let finished: std::collections::HashSet<&str> = plan
        .iter()
        .filter(|r| run_state(runs, r) == RunState::Finished)
        .map(|r| r.name.as_str())
        .collect();
    specs
        .into_iter()
        .filter(|s| s.runs().all(|n| finished.contains(n)))
        .collect()
}

/// Runs every evaluation whose inputs exist and whose cache is missing or
/// stale, on `threads` threads; returns the names it could not run.
pub fn evaluate_all(
    specs: &[Spec],
    runs: &Path,
    evals: &Path,
    threads: usize,
    quiet: bool,
) -> Result<Vec<String>, ReproduceError> {
    std::fs::create_dir_all(evals).map_err(io(format!("cannot create {}", evals.display())))?;
    let todo: Vec<&Spec> = specs
        .iter()
        .filter(|s| !crate::eval_cache::is_fresh(evals, s, runs))
        .collect();
    if !quiet {
        let _ = writeln!(
            std::io::stderr(),
            "reproduce: {} of {} evaluations to run",
            todo.len(),
            specs.len()
        );
    }
    let missing = Mutex::new(Vec::new());
    // The detectors the detection evaluations read, fitted first (each
    // once, in parallel: a fit is a few seconds of clean episodes).
    let mut detectors: Vec<&DetectorToFit> = Vec::new();
    for spec in &todo {
        if let Some(d) = &spec.detection
            && !detectors
                .iter()
                .any(|e| e.path(runs) == d.detector.path(runs))
        {
            detectors.push(&d.detector);
        }
    }
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                while let Some(d) = detectors.get(next.fetch_add(1, Ordering::SeqCst)) {
                    match d.ensure(runs) {
                        Ok(true) if !quiet => {
                            let _ = writeln!(
                                std::io::stderr(),
                                "reproduce: fitted {}",
                                d.path(runs).display()
                            );
                        }
                        Ok(_) => {}
                        Err(e) => {
                            if let Ok(mut m) = missing.lock() {
                                m.push(format!("{}: {e}", d.path(runs).display()));
                            }
                        }
                    }
                }
            });
        }
    });
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(spec) = todo.get(i) else {
                        return;
                    };
                    match evaluate(spec, runs) {
                        Ok(cached) => {
                            if let Err(e) = crate::eval_cache::store(evals, &spec.name, &cached) {
                                let _ = writeln!(std::io::stderr(), "reproduce: {e}");
                            }
                        }
                        Err(e) => {
                            if let Ok(mut m) = missing.lock() {
                                m.push(format!("{}: {e}", spec.name));
                            }
                        }
                    }
                    let n = done.fetch_add(1, Ordering::SeqCst) + 1;
                    if !quiet && (n.is_multiple_of(20) || n == todo.len()) {
                        let _ = writeln!(
                            std::io::stderr(),
                            "reproduce: {n}/{} evaluations",
                            todo.len()
                        );
                    }
                }
            });
        }
    });
    Ok(missing.into_inner().unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nudge_policy::{ActorCritic, Architecture, CheckpointMeta};

    /// Table 1's evaluations (π_nom unattacked, under each attacker) are
    /// planned once more under the protocol the study does not run by, and
    /// nothing else is.
    #[test]
    fn table1_is_planned_once_more_under_the_other_protocol() {
        let size = GridSize {
            robots: vec![Robot::Point],
            seeds: vec![0, 1],
            nominal_steps: 1,
            steps: 1,
            protocol: Protocol::PaperCode,
            figure4_car_seeds: vec![],
            detection: crate::grid::DetectionSize::none(),
        };
        let specs = plan(&size);
        let other: Vec<&Spec> = specs
            .iter()
            .filter(|s| s.protocol == Protocol::PaperText)
            .collect();
        assert_eq!(other.len(), 3 * 2, "three evaluations per seed");
        for s in other {
            let main = specs
                .iter()
                .find(|m| eval_names::under(&m.name, Protocol::PaperText) == s.name)
                .expect("each has its main twin");
            assert_eq!(main.protocol, Protocol::PaperCode);
            assert_eq!(main.separations, PAPER_SEPARATIONS.to_vec());
            assert_eq!(main.separations, s.separations);
            assert_eq!(main.victim, names::nominal(Robot::Point, s.seed));
        }
    }

    #[test]
    fn the_sweep_has_every_epsilon_then_unbounded() {
        let budgets = sweep_budgets();
        assert_eq!(budgets.len(), SWEEP_EPSILONS.len() + 1);
        for (b, e) in budgets.iter().zip(SWEEP_EPSILONS) {
            assert_eq!((b.norm(), b.epsilon()), (Norm::Linf, e));
        }
        assert_eq!(budgets.last(), Some(&Budget::UNBOUNDED));
    }

    /// A checkpoint of run `name` that says it was trained for `env_steps`.
    fn store(runs: &Path, name: &str, env_steps: u64) {
        let path = checkpoint(runs, name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        Checkpoint {
            meta: CheckpointMeta {
                role: nudge_core::Role::Nominal,
                robot: Some(nudge_core::Robot::Point),
                env_steps,
                ..CheckpointMeta::default()
            },
            model: ActorCritic::new(&Architecture::nominal(28, 2), 0),
            optimizer: None,
        }
        .save(&path)
        .unwrap();
    }

    /// A one-seed Point grid in `runs` whose π_nom is finished and whose
    /// StateUnaware attacker is half trained: (size, plan, victim, attacker).
    fn half_trained_attacker(runs: &Path) -> (GridSize, Vec<Run>, String, String) {
        let size = GridSize {
            robots: vec![Robot::Point],
            seeds: vec![0],
            nominal_steps: 4096,
            steps: 4096,
            protocol: Protocol::PaperCode,
            figure4_car_seeds: vec![],
            detection: crate::grid::DetectionSize::none(),
        };
        let grid = crate::grid::plan(&size, runs).unwrap();
        let victim = names::nominal(Robot::Point, 0);
        let attacker = names::adversary(Robot::Point, Variant::StateUnaware, 0);
        store(runs, &victim, 4096);
        store(runs, &attacker, 2048);
        (size, grid, victim, attacker)
    }

    /// Mid-grid, a partial attacker's checkpoint exists but its evaluations
    /// are left out; the finished victim's own evaluation is kept.
    #[test]
    fn evaluations_of_a_partial_run_wait_until_it_is_finished() {
        let runs = std::env::temp_dir().join(format!("nudge-finished-{}", std::process::id()));
        let (size, grid, victim, attacker) = half_trained_attacker(&runs);
        let ready: Vec<String> = of_finished_runs(plan(&size), &runs, &grid)
            .into_iter()
            .map(|s| s.name)
            .collect();
        assert!(ready.contains(&eval_names::unattacked(&victim)));
        assert!(!ready.contains(&eval_names::attacked(&victim, &attacker)));
        assert!(ready.iter().all(|n| !n.contains(&attacker)));
        store(&runs, &attacker, 4096);
        let ready: Vec<String> = of_finished_runs(plan(&size), &runs, &grid)
            .into_iter()
            .map(|s| s.name)
            .collect();
        assert!(ready.contains(&eval_names::attacked(&victim, &attacker)));
        let _ = std::fs::remove_dir_all(&runs);
    }

    /// An evaluation cached while its attacker was partial (by an earlier
    /// report) does not count in the records until the run is finished.
    #[test]
    fn a_cached_evaluation_of_a_partial_run_is_left_out_of_the_records() {
        let dir = std::env::temp_dir().join(format!("nudge-records-{}", std::process::id()));
        let runs = dir.join("runs");
        let (size, grid, victim, attacker) = half_trained_attacker(&runs);
        std::fs::create_dir_all(dir.join("evals")).unwrap();
        for name in [
            eval_names::unattacked(&victim),
            eval_names::attacked(&victim, &attacker),
        ] {
            let cached = CachedEvaluation {
                report: crate::findings::tests::report(&[3.0; 10], &[1.0; 10]),
                victim: victim.clone(),
                attacker_run: None,
                inputs: Default::default(),
                detection: None,
            };
            std::fs::write(
                dir.join("evals").join(format!("{name}.json")),
                serde_json::to_string(&cached).unwrap(),
            )
            .unwrap();
        }
        let measured = |records: &crate::records::Records, name: &str| {
            records.mean(
                name,
                JUDGED_SEPARATION,
                nudge_actor::Measure::AdversarialGoals,
            )
        };
        let records = crate::records::Records::load(&dir, &grid, &plan(&size));
        assert!(measured(&records, &eval_names::unattacked(&victim)).is_some());
        assert!(measured(&records, &eval_names::attacked(&victim, &attacker)).is_none());
        store(&runs, &attacker, 4096);
        let records = crate::records::Records::load(&dir, &grid, &plan(&size));
        assert!(measured(&records, &eval_names::attacked(&victim, &attacker)).is_some());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
