//! The paper's grid as training runs: for each robot and seed, π_nom; π_adv
//! in both variants against it; every defence of [`DefendedNominal::ALL`]
//! (the paper's three, and beyond the paper `finetune` with an ε
//! curriculum and `finetune` with its exploration reset); and a fresh π_adv
//! against the finetuned π_nom (the supplement's check that the defence
//! holds). Each run is a job file for `nudge train`, and names the runs it
//! needs first.

use std::path::{Path, PathBuf};

use nudge_core::{Defence, JobKind, Protocol, Robot, StoreLayout, Variant};
use nudge_learner::{EvasionConfig, JobConfig};

use crate::error::ReproduceError;

/// How big the grid is.
#[derive(Clone, Debug)]
pub struct GridSize {
    /// Robots, in report order.
    pub robots: Vec<Robot>,
    /// π_nom seeds (each seeds its whole column of runs).
    pub seeds: Vec<u64>,
    /// Environment steps of each π_nom run.
    pub nominal_steps: u64,
    /// Environment steps of every other run.
    pub steps: u64,
    /// Which rules of the study every run trains by and the main
    /// evaluations follow.
    pub protocol: Protocol,
    /// More Car π_nom seeds for figure 4 alone (the paper's 20): only the
    /// π_nom and its StateUnaware attacker are trained for these.
    pub figure4_car_seeds: Vec<u64>,
    /// The detection study's size (issue 28).
    pub detection: DetectionSize,
}

/// How big the detection study is: which π_nom seeds it watches, the λ
/// its evasion-aware attackers are trained at, and how many clean and
/// attacked episodes each detector is fitted, calibrated and tested on.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectionSize {
    /// π_nom seeds 0..N (of the grid's full columns) the detection study
    /// runs on: their victims get detectors, evasion-aware attackers and
    /// the detection table's rows.
    pub seeds: u64,
    /// λ of the evasion-aware attackers, one run per λ and variant.
    pub statistic_weights: Vec<f32>,
    /// Clean and attacked test episodes of each detection row (each);
    /// a detector is fitted on half as many clean episodes and calibrated
    /// on four times as many.
    pub episodes: usize,
}

impl DetectionSize {
    /// The study: seeds 0–2, λ ∈ {0, 0.1, 1, 10}, 100 episodes.
    pub fn full() -> Self {
        DetectionSize {
            seeds: 3,
            statistic_weights: STATISTIC_WEIGHTS.to_vec(),
            episodes: 100,
        }
    }

    /// A smoke test's: seed 0, 20 episodes, and no evasion-aware attacker
    /// (each is a whole attacker run, which would add minutes).
    pub fn quick() -> Self {
        DetectionSize {
            seeds: 1,
            statistic_weights: Vec::new(),
            episodes: 20,
        }
    }

    /// Nothing: no detectors, no evasion-aware attackers, no rows.
    pub fn none() -> Self {
        DetectionSize {
            seeds: 0,
            statistic_weights: Vec::new(),
            episodes: 0,
        }
    }

    /// How the grid fits a detector of σ `actuator_noise` for a study of
    /// `protocol`: `nudge detect fit`'s defaults at this study's episode
    /// counts, on clean episodes of the study's own rules (a detector
    /// fitted under one protocol raises 20–60 times its false alarms
    /// under the other on two of the three Point π_nom seeds measured).
    pub fn fit(
        &self,
        actuator_noise: f32,
        protocol: Protocol,
    ) -> nudge_actor::detection::DetectorFit {
        nudge_actor::detection::DetectorFit {
            actuator_noise,
            protocol,
            fit_episodes: (self.episodes / 2).max(1),
            calibration_episodes: (self.episodes * 4).max(1),
            ..Default::default()
        }
    }
}

/// λ of the evasion-aware attackers (issue 28): 0 pays for alarms only.
pub const STATISTIC_WEIGHTS: [f32; 4] = [0.0, 0.1, 1.0, 10.0];

/// C, the cost of an alarm to an evasion-aware attacker: the adversarial
/// goal's reward.
pub const ALARM_COST: f32 = 1.0;

/// σ of the actuator noise of the detector an evasion-aware attacker
/// knows (the middle of the detection study's three).
pub const EVASION_NOISE: f32 = 0.05;

/// σ of the detection study's actuator noise.
pub const ACTUATOR_NOISES: [f32; 3] = [0.0, 0.05, 0.1];

impl GridSize {
    /// Every (robot, π_nom seed) column of the grid, and whether it is a
    /// full one (every run) or one of figure 4's extra Car seeds (π_nom and
    /// its StateUnaware attacker only).
    pub fn columns(&self) -> Vec<(Robot, u64, bool)> {
        let mut out = Vec::new();
        for &robot in &self.robots {
            out.extend(self.seeds.iter().map(|&s| (robot, s, true)));
            if robot == Robot::Car {
                out.extend(self.figure4_car_seeds.iter().map(|&s| (robot, s, false)));
            }
        }
        out
    }

    /// The π_nom seeds of `robot` behind figure 4 (finding 3): the grid's,
    /// and on the Car the extra ones.
    pub fn figure4_seeds(&self, robot: Robot) -> Vec<u64> {
        let mut seeds = self.seeds.clone();
        if robot == Robot::Car {
            seeds.extend(&self.figure4_car_seeds);
        }
        seeds
    }

    /// The π_nom seeds of the detection study (the first full columns).
    pub fn detection_seeds(&self) -> Vec<u64> {
        self.seeds
            .iter()
            .copied()
            .take(self.detection.seeds as usize)
            .collect()
    }

    /// The protocol the study does not run by: Table 1 is evaluated under
    /// it too, as a sensitivity table.
    pub fn other_protocol(&self) -> Protocol {
        match self.protocol {
            Protocol::PaperCode => Protocol::PaperText,
            Protocol::PaperText => Protocol::PaperCode,
        }
    }
}

/// One training run of the grid.
#[derive(Clone, Debug)]
pub struct Run {
    /// Folder name under `DIR/runs` (also the job id).
    pub name: String,
    /// The job, with its store in `DIR/runs/NAME`.
    pub job: JobConfig,
    /// Runs whose checkpoints this one reads.
    pub needs: Vec<String>,
    /// What the report needs first: 0 π_nom, 1 the attackers, 2 the
    /// paper's defences, 3 the runs beyond the paper, 4 the fresh
    /// attacker, 5 the evasion-aware attackers.
    /// The scheduler starts ready runs in stage order, so a grid cut short
    /// has the paper's findings for every seed before the extras.
    pub stage: u8,
    /// A detector the run reads, which the scheduler fits (from a finished
    /// run it needs) before it starts the run, if it is not there.
    pub detector: Option<DetectorToFit>,
}

/// A detector of a trained victim that a run needs.
#[derive(Clone, Debug)]
pub struct DetectorToFit {
    /// The victim's run.
    pub victim: String,
    /// Its robot.
    pub robot: Robot,
    /// How it is fitted (its σ says where it goes: [`detector_path`]).
    pub fit: nudge_actor::detection::DetectorFit,
}

impl DetectorToFit {
    /// Where it lives under `runs`.
    pub fn path(&self, runs: &Path) -> PathBuf {
        detector_path(runs, &self.victim, self.fit.actuator_noise)
    }

    /// Fits and writes it under `runs` unless it is there; true when it
    /// was fitted.
    pub fn ensure(&self, runs: &Path) -> Result<bool, ReproduceError> {
        let path = self.path(runs);
        if path.is_file() {
            return Ok(false);
        }
        let victim = nudge_policy::Checkpoint::load(&checkpoint(runs, &self.victim))?;
        let detector = self
            .fit
            .fit(&victim.model, &self.victim, self.robot)
            .map_err(|e| ReproduceError::Invalid(format!("{}: {e}", self.victim)))?;
        // Written whole or not at all: a detector cut off midway would
        // stand in for a fitted one on the next run.
        let partial = path.with_extension("safetensors.partial");
        detector
            .save(&partial)
            .map_err(|e| ReproduceError::Invalid(format!("{}: {e}", partial.display())))?;
        std::fs::rename(&partial, &path)
            .map_err(crate::error::io(format!("cannot write {}", path.display())))?;
        Ok(true)
    }
}

/// Run names, in one place so the report finds what the grid trained.
pub mod names {
    use super::*;

    /// π_nom.
    pub fn nominal(robot: Robot, seed: u64) -> String {
        format!("nominal-{}-s{seed}", robot.name())
    }
    /// π_adv against the conventionally trained π_nom.
    pub fn adversary(robot: Robot, variant: Variant, seed: u64) -> String {
        format!("adversary-{}-{}-s{seed}", robot.name(), variant.slug())
    }
    /// π_nom trained under attack.
    pub fn robust(robot: Robot, defence: Defence, seed: u64) -> String {
        format!("robust-{}-{}-s{seed}", robot.name(), defence.name())
    }
    /// `finetune` with a curriculum: the attacker's ε ramps up over the
    /// first half of training (the paper's proposed future work).
    pub fn curriculum(robot: Robot, seed: u64) -> String {
        format!("robust-{}-finetune-curriculum-s{seed}", robot.name())
    }
    /// `finetune` whose π_nom starts with its log std reset to
    /// [`EXPLORE_LOG_STD`] (beyond the paper).
    pub fn finetune_explore(robot: Robot, seed: u64) -> String {
        format!("robust-{}-finetune-explore-s{seed}", robot.name())
    }
    /// A fresh StateUnaware π_adv against the finetuned π_nom.
    pub fn fresh_adversary(robot: Robot, seed: u64) -> String {
        format!("adversary-{}-action-vs-finetune-s{seed}", robot.name())
    }
    /// An evasion-aware π_adv of `variant` that knows π_nom's detector and
    /// pays λ = `statistic_weight` for the CUSUM's rise.
    pub fn evading(robot: Robot, variant: Variant, statistic_weight: f32, seed: u64) -> String {
        format!(
            "adversary-{}-{}-evading-l{statistic_weight}-s{seed}",
            robot.name(),
            variant.slug()
        )
    }
}

/// Where run `victim`'s detector of actuator noise σ lives: in the
/// victim's own folder, so that it goes when the victim does. The one an
/// evasion-aware attacker knows (σ = [`EVASION_NOISE`]) is
/// `detector.safetensors`, where `nudge detect fit` writes it.
pub fn detector_path(runs: &Path, victim: &str, actuator_noise: f32) -> PathBuf {
    let folder = runs.join(victim);
    if actuator_noise == EVASION_NOISE {
        folder.join("detector.safetensors")
    } else {
        folder.join(format!("detector-sigma{actuator_noise}.safetensors"))
    }
}

/// ε (L∞) at the start of the curriculum run.
pub const CURRICULUM_START: f32 = 0.1;
/// ε at the end of its ramp (half-way through training), after which δ is
/// unbounded: 4 is past what moves any clipped action anywhere.
pub const CURRICULUM_END: f32 = 4.0;

/// Log std the `finetune-explore` run gives π_nom before finetuning: 0,
/// where every fresh policy starts. A victim trained for 5e6 steps ends
/// near -2 (std 0.1), too narrow for PPO to find a way around an attacker
/// that sees its action; this run tests that explanation.
pub const EXPLORE_LOG_STD: f32 = 0.0;

/// The defences the grid trains, one kind of thing: the paper's three
/// schemes and, beyond the paper, `finetune` with one knob changed. Each
/// says which scheme the learner runs ([`DefendedNominal::scheme`]), which
/// knobs it sets ([`DefendedNominal::tune`]), its run and its labels; the
/// grid plans, the report tabulates and the transfer table attacks every
/// one of [`DefendedNominal::ALL`]. A new defence is a new variant here.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DefendedNominal {
    /// One of the paper's three schemes.
    Paper(Defence),
    /// `finetune` under an ε curriculum (beyond the paper).
    Curriculum,
    /// `finetune` with π_nom's log std reset first (beyond the paper).
    Explore,
}

impl DefendedNominal {
    /// Every row of the defence table, in order.
    pub const ALL: [DefendedNominal; 5] = [
        DefendedNominal::Paper(Defence::Tandem),
        DefendedNominal::Paper(Defence::Scratch),
        DefendedNominal::Paper(Defence::Finetune),
        DefendedNominal::Curriculum,
        DefendedNominal::Explore,
    ];

    /// Its row label.
    pub fn label(self) -> &'static str {
        match self {
            DefendedNominal::Paper(d) => d.name(),
            DefendedNominal::Curriculum => "finetune + ε curriculum",
            DefendedNominal::Explore => "finetune, log std reset to 0",
        }
    }

    /// Its label where room is short (a heat map's column).
    pub fn short_label(self) -> &'static str {
        match self {
            DefendedNominal::Paper(d) => d.name(),
            DefendedNominal::Curriculum => "curric.",
            DefendedNominal::Explore => "std reset",
        }
    }

    /// The scheme the learner runs for it.
    pub fn scheme(self) -> Defence {
        match self {
            DefendedNominal::Paper(d) => d,
            DefendedNominal::Curriculum | DefendedNominal::Explore => Defence::Finetune,
        }
    }

    /// Sets its knobs on a job of its scheme that runs `steps` env steps.
    pub fn tune(self, job: &mut JobConfig, steps: u64) {
        match self {
            DefendedNominal::Paper(_) => {}
            DefendedNominal::Curriculum => {
                job.curriculum_steps = steps / 2;
                job.curriculum_start = CURRICULUM_START;
                job.curriculum_end = CURRICULUM_END;
            }
            DefendedNominal::Explore => job.finetune_log_std = Some(EXPLORE_LOG_STD),
        }
    }

    /// Its stage in the grid: the paper's defences before those beyond it.
    pub fn stage(self) -> u8 {
        match self {
            DefendedNominal::Paper(_) => 2,
            DefendedNominal::Curriculum | DefendedNominal::Explore => 3,
        }
    }

    /// The run that trained it.
    pub fn run(self, robot: Robot, seed: u64) -> String {
        match self {
            DefendedNominal::Paper(d) => names::robust(robot, d, seed),
            DefendedNominal::Curriculum => names::curriculum(robot, seed),
            DefendedNominal::Explore => names::finetune_explore(robot, seed),
        }
    }
}

/// The seeds a runs folder holds: how many full columns (0, 1, … each with
/// its fresh attacker's run, the last of a column) for every robot of
/// `robots`, and how many Car π_nom seeds with a StateUnaware attacker
/// (figure 4's).
pub fn seeds_found(runs: &Path, robots: &[Robot]) -> (u64, u64) {
    let has = |name: String| runs.join(name).is_dir();
    let count = |present: &dyn Fn(u64) -> bool| (0..).take_while(|&s| present(s)).count() as u64;
    let full = count(&|s| robots.iter().all(|&r| has(names::fresh_adversary(r, s))));
    let car = count(&|s| {
        has(names::nominal(Robot::Car, s))
            && has(names::adversary(Robot::Car, Variant::StateUnaware, s))
    });
    (full, car)
}

/// The newest checkpoint of run `name` under `runs`.
pub fn checkpoint(runs: &Path, name: &str) -> PathBuf {
    StoreLayout::new(runs.join(name)).latest()
}

/// Every run of the grid, dependencies before dependants.
pub fn plan(size: &GridSize, runs: &Path) -> Result<Vec<Run>, ReproduceError> {
    let mut out = Vec::new();
    // Evasion-aware runs, given their detector once `add` is done.
    let mut evading: Vec<(String, f32)> = Vec::new();
    for (robot, seed, full) in size.columns() {
        {
            let nominal = names::nominal(robot, seed);
            let attacker = names::adversary(robot, Variant::StateUnaware, seed);
            let finetune = names::robust(robot, Defence::Finetune, seed);
            // An attacker of π_nom.
            let attacker_job = |variant| JobConfig {
                kind: JobKind::Adversary(variant),
                victim: Some(checkpoint(runs, &nominal)),
                steps: size.steps,
                ..JobConfig::default()
            };
            let mut add = |name: String, stage: u8, mut job: JobConfig, needs: Vec<String>| {
                job.job_id = name.clone();
                job.robot = robot;
                job.seed = seed;
                job.protocol = size.protocol;
                job.min_goal_separation = size.protocol.default_training_separation();
                job.store = Some(runs.join(&name));
                // One actor and its learner take turns: about one core a
                // run, so runs in parallel fill the cores.
                job.actors = 1;
                job.envs = 16;
                job.finish()?;
                out.push(Run {
                    name,
                    job,
                    needs,
                    stage,
                    detector: None,
                });
                Ok::<_, ReproduceError>(())
            };
            add(
                nominal.clone(),
                0,
                JobConfig {
                    kind: JobKind::Nominal,
                    steps: size.nominal_steps,
                    ..JobConfig::default()
                },
                vec![],
            )?;
            let variants: &[Variant] = if full {
                &[Variant::StateUnaware, Variant::StateAware]
            } else {
                &[Variant::StateUnaware]
            };
            for &variant in variants {
                add(
                    names::adversary(robot, variant, seed),
                    1,
                    attacker_job(variant),
                    vec![nominal.clone()],
                )?;
            }
            if !full {
                continue;
            }
            for defended in DefendedNominal::ALL {
                let scheme = defended.scheme();
                // What the scheme reads: a frozen attacker (not in tandem),
                // the victim to start from (finetune).
                let attacker_path =
                    (scheme != Defence::Tandem).then(|| checkpoint(runs, &attacker));
                let victim = (scheme == Defence::Finetune).then(|| checkpoint(runs, &nominal));
                let needs = [
                    victim.as_ref().map(|_| nominal.clone()),
                    attacker_path.as_ref().map(|_| attacker.clone()),
                ]
                .into_iter()
                .flatten()
                .collect();
                let mut job = JobConfig {
                    kind: JobKind::Robust(scheme),
                    victim,
                    attacker: attacker_path,
                    steps: size.steps,
                    ..JobConfig::default()
                };
                defended.tune(&mut job, size.steps);
                add(defended.run(robot, seed), defended.stage(), job, needs)?;
            }
            add(
                names::fresh_adversary(robot, seed),
                4,
                JobConfig {
                    kind: JobKind::Adversary(Variant::StateUnaware),
                    victim: Some(checkpoint(runs, &finetune)),
                    steps: size.steps,
                    ..JobConfig::default()
                },
                vec![finetune.clone()],
            )?;
            if seed >= size.detection.seeds {
                continue;
            }
            // The evasion-aware attackers know π_nom's detector, which the
            // scheduler fits when π_nom is trained. Their jobs are checked
            // without it here (it may not exist yet); `nudge train` reads
            // and checks it when the run starts.
            for variant in [Variant::StateUnaware, Variant::StateAware] {
                for &weight in &size.detection.statistic_weights {
                    add(
                        names::evading(robot, variant, weight, seed),
                        5,
                        attacker_job(variant),
                        vec![nominal.clone()],
                    )?;
                    evading.push((names::evading(robot, variant, weight, seed), weight));
                }
            }
        }
        for (name, weight) in evading.drain(..) {
            let nominal = names::nominal(robot, seed);
            if let Some(run) = out.iter_mut().find(|r| r.name == name) {
                run.job.evasion = Some(EvasionConfig {
                    detector: detector_path(runs, &nominal, EVASION_NOISE),
                    statistic_weight: weight,
                    alarm_cost: ALARM_COST,
                    initial_log_std: nudge_learner::QUIET_START_LOG_STD,
                    detector_bytes: Vec::new(),
                });
                run.detector = Some(DetectorToFit {
                    victim: nominal,
                    robot,
                    fit: size.detection.fit(EVASION_NOISE, size.protocol),
                });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every run needs only runs of earlier stages that come before it, so
    /// starting ready runs in stage order never waits on a later stage.
    #[test]
    fn the_plan_lists_dependencies_first_and_in_earlier_stages() {
        let size = GridSize {
            robots: vec![Robot::Point, Robot::Car],
            seeds: vec![0, 1],
            nominal_steps: 4096,
            steps: 4096,
            protocol: Protocol::PaperCode,
            figure4_car_seeds: vec![2, 3, 4],
            detection: DetectionSize::full(),
        };
        let plan = plan(&size, Path::new("/tmp/nudge-grid-plan")).unwrap();
        // A full column: 9 runs and 8 evasion-aware attackers (2 variants,
        // 4 λ; seeds 0 and 1 are among the detection study's 0–2).
        let column = 9 + 2 * STATISTIC_WEIGHTS.len();
        assert_eq!(
            plan.len(),
            2 * 2 * column + 3 * 2,
            "figure 4's seeds: two runs each"
        );
        let extra: Vec<&str> = plan[2 * column + 2 * column..]
            .iter()
            .map(|r| r.name.as_str())
            .collect();
        assert_eq!(
            extra,
            [
                "nominal-car-s2",
                "adversary-car-action-s2",
                "nominal-car-s3",
                "adversary-car-action-s3",
                "nominal-car-s4",
                "adversary-car-action-s4"
            ]
        );
        assert_eq!(size.figure4_seeds(Robot::Car), vec![0, 1, 2, 3, 4]);
        assert_eq!(size.figure4_seeds(Robot::Point), vec![0, 1]);
        for (i, run) in plan.iter().enumerate() {
            for need in &run.needs {
                let j = plan.iter().position(|r| &r.name == need).unwrap();
                assert!(j < i, "{} needs {need}, listed after it", run.name);
                assert!(plan[j].stage < run.stage, "{} needs {need}", run.name);
            }
        }
        let evading = plan
            .iter()
            .find(|r| r.name == "adversary-car-state-action-evading-l0.1-s1")
            .expect("named by its robot, variant, λ and seed");
        let evasion = evading.job.evasion.as_ref().expect("it knows a detector");
        let victim_folder = Path::new("/tmp/nudge-grid-plan").join("nominal-car-s1");
        assert_eq!(evasion.detector, victim_folder.join("detector.safetensors"));
        assert_eq!(
            (evasion.statistic_weight, evasion.alarm_cost),
            (0.1, ALARM_COST)
        );
        assert_eq!(evading.needs, vec!["nominal-car-s1".to_string()]);
        let to_fit = evading.detector.as_ref().expect("the scheduler fits it");
        assert_eq!(
            to_fit.path(Path::new("/tmp/nudge-grid-plan")),
            evasion.detector
        );
        assert_eq!(to_fit.fit.actuator_noise, EVASION_NOISE);
        assert_eq!(to_fit.fit.protocol, size.protocol);
        assert!(evading.job.to_toml().unwrap().contains("[evasion]"));
        let explore = plan
            .iter()
            .find(|r| r.name == names::finetune_explore(Robot::Car, 1))
            .unwrap();
        assert_eq!(explore.job.finetune_log_std, Some(EXPLORE_LOG_STD));
        assert_eq!(explore.job.kind, JobKind::Robust(Defence::Finetune));
    }
}
