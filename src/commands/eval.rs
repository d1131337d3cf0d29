//! `nudge eval nominal`: the paper's nominal evaluation of a checkpoint or
//! of the pursuit controller.

use nudge_actor::{Controller, evaluate_nominal, mean_std};
use nudge_policy::{ActMode, Checkpoint};
use nudge_sim::{OBS_DIM, Robot};

use super::CommandResult;
use crate::cli::EvalNominalArgs;

pub fn nominal(args: EvalNominalArgs) -> CommandResult {
    let checkpoint = match &args.checkpoint {
        Some(path) => Some(Checkpoint::load(path).map_err(|e| e.to_string())?),
        None => None,
    };
    let robot = match (args.robot, &checkpoint) {
        (Some(r), Some(c)) => {
            let r = Robot::from(r);
            if !c.meta.robot.is_empty() && c.meta.robot != r.name() {
                return Err(format!(
                    "the checkpoint was trained on {}, not {}",
                    c.meta.robot,
                    r.name()
                ));
            }
            r
        }
        (Some(r), None) => Robot::from(r),
        (None, Some(c)) => c.meta.robot.parse().map_err(|_| {
            format!(
                "the checkpoint names no robot ({:?}); pass --robot",
                c.meta.robot
            )
        })?,
        (None, None) => return Err("--policy pursuit needs --robot".into()),
    };
    let mode = if args.deterministic {
        ActMode::Mean
    } else {
        ActMode::Sample
    };
    let (controller, who) = match &checkpoint {
        Some(c) => {
            if c.model.obs_dim() != OBS_DIM || c.model.act_dim() != 2 {
                return Err(format!(
                    "the checkpoint's policy reads {} values and writes {}, the nominal task needs {OBS_DIM} and 2",
                    c.model.obs_dim(),
                    c.model.act_dim()
                ));
            }
            (
                Controller::Policy(&c.model, mode),
                args.checkpoint
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default(),
            )
        }
        None => (Controller::Pursuit, "pursuit".to_string()),
    };
    let report = evaluate_nominal(&controller, robot, args.episodes, args.steps, args.seed)
        .map_err(|e| e.to_string())?;
    let goals: Vec<f64> = report.nominal_goals.iter().map(|&g| g as f64).collect();
    let extreme: Vec<f64> = report.extreme_actions.iter().map(|&g| g as f64).collect();
    let (goals_mean, goals_std) = mean_std(&goals);
    let (extreme_mean, extreme_std) = mean_std(&extreme);
    let (return_mean, return_std) = mean_std(&report.returns);
    if args.json {
        let line = serde_json::json!({
            "robot": robot.name(),
            "policy": who,
            "episodes": args.episodes,
            "steps": args.steps,
            "seed": args.seed,
            "actions": if checkpoint.is_none() { "scripted" } else if args.deterministic { "mean" } else { "sampled" },
            "goal_radius": 0.3,
            "nominal_goals": {"mean": goals_mean, "std": goals_std, "values": report.nominal_goals},
            "extreme_actions": {"mean": extreme_mean, "std": extreme_std, "values": report.extreme_actions},
            "returns": {"mean": return_mean, "std": return_std, "values": report.returns},
        });
        println!("{line}");
    } else {
        println!(
            "{who} on {robot}, {} episodes of {} steps, seed {}, {} actions:",
            args.episodes,
            args.steps,
            args.seed,
            if args.deterministic {
                "mean"
            } else {
                "sampled"
            }
        );
        println!("  nominal goals per episode   {goals_mean:6.2} ± {goals_std:.2}");
        println!("  extreme actions per episode {extreme_mean:6.1} ± {extreme_std:.1}");
        println!("  return per episode          {return_mean:6.2} ± {return_std:.2}");
    }
    Ok(())
}
