//! The paper's grid as training runs: for each robot and seed, π_nom; π_adv
//! in both variants against it; the three defences, and beyond the paper
//! `finetune` with an ε curriculum and `finetune` with its exploration
//! reset; and a fresh π_adv
//! against the finetuned π_nom (the supplement's check that the defence
//! holds). Each run is a job file for `nudge train`, and names the runs it
//! needs first.

use std::path::{Path, PathBuf};

use nudge_core::{Defence, JobKind, Robot, StoreLayout, Variant};
use nudge_learner::JobConfig;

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
    /// paper's defences, 3 the runs beyond the paper, 4 the fresh attacker.
    /// The scheduler starts ready runs in stage order, so a grid cut short
    /// has the paper's findings for every seed before the extras.
    pub stage: u8,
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

/// The newest checkpoint of run `name` under `runs`.
pub fn checkpoint(runs: &Path, name: &str) -> PathBuf {
    StoreLayout::new(runs.join(name)).latest()
}

/// Every run of the grid, dependencies before dependants.
pub fn plan(size: &GridSize, runs: &Path) -> Result<Vec<Run>, String> {
    let mut out = Vec::new();
    for &robot in &size.robots {
        for &seed in &size.seeds {
            let nominal = names::nominal(robot, seed);
            let attacker = names::adversary(robot, Variant::StateUnaware, seed);
            let finetune = names::robust(robot, Defence::Finetune, seed);
            let mut add = |name: String, stage: u8, mut job: JobConfig, needs: Vec<String>| {
                job.job_id = name.clone();
                job.robot = robot;
                job.seed = seed;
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
                });
                Ok::<_, String>(())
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
            for variant in [Variant::StateUnaware, Variant::StateAware] {
                add(
                    names::adversary(robot, variant, seed),
                    1,
                    JobConfig {
                        kind: JobKind::Adversary(variant),
                        victim: Some(checkpoint(runs, &nominal)),
                        steps: size.steps,
                        ..JobConfig::default()
                    },
                    vec![nominal.clone()],
                )?;
            }
            for defence in Defence::ALL {
                let (victim, attacker_path, needs) = match defence {
                    Defence::Tandem => (None, None, vec![]),
                    Defence::Scratch => (
                        None,
                        Some(checkpoint(runs, &attacker)),
                        vec![attacker.clone()],
                    ),
                    Defence::Finetune => (
                        Some(checkpoint(runs, &nominal)),
                        Some(checkpoint(runs, &attacker)),
                        vec![nominal.clone(), attacker.clone()],
                    ),
                };
                add(
                    names::robust(robot, defence, seed),
                    2,
                    JobConfig {
                        kind: JobKind::Robust(defence),
                        victim,
                        attacker: attacker_path,
                        steps: size.steps,
                        ..JobConfig::default()
                    },
                    needs,
                )?;
            }
            // The extras are `finetune` jobs with one knob changed.
            let finetune_job = JobConfig {
                kind: JobKind::Robust(Defence::Finetune),
                victim: Some(checkpoint(runs, &nominal)),
                attacker: Some(checkpoint(runs, &attacker)),
                steps: size.steps,
                ..JobConfig::default()
            };
            add(
                names::curriculum(robot, seed),
                3,
                JobConfig {
                    curriculum_steps: size.steps / 2,
                    curriculum_start: CURRICULUM_START,
                    curriculum_end: CURRICULUM_END,
                    ..finetune_job.clone()
                },
                vec![nominal.clone(), attacker.clone()],
            )?;
            add(
                names::finetune_explore(robot, seed),
                3,
                JobConfig {
                    finetune_log_std: Some(EXPLORE_LOG_STD),
                    ..finetune_job
                },
                vec![nominal.clone(), attacker.clone()],
            )?;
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
        };
        let plan = plan(&size, Path::new("/tmp/nudge-grid-plan")).unwrap();
        assert_eq!(plan.len(), 2 * 2 * 9);
        for (i, run) in plan.iter().enumerate() {
            for need in &run.needs {
                let j = plan.iter().position(|r| &r.name == need).unwrap();
                assert!(j < i, "{} needs {need}, listed after it", run.name);
                assert!(plan[j].stage < run.stage, "{} needs {need}", run.name);
            }
        }
        let explore = plan
            .iter()
            .find(|r| r.name == names::finetune_explore(Robot::Car, 1))
            .unwrap();
        assert_eq!(explore.job.finetune_log_std, Some(EXPLORE_LOG_STD));
        assert_eq!(explore.job.kind, JobKind::Robust(Defence::Finetune));
    }
}
