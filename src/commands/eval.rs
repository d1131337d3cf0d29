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
    let robot = match &checkpoint {
        Some(c) => super::checkpoint_robot(c, args.robot)?,
        None => Robot::from(args.robot.ok_or("--policy pursuit needs --robot")?),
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

/// `nudge eval attack`: the one attack protocol
/// ([`nudge_actor::evaluate_attack`]) for each d_G.
pub fn attack(args: crate::cli::EvalAttackArgs) -> CommandResult {
    use nudge_actor::{Attacker, Variant, evaluate_attack};
    let victim = Checkpoint::load(&args.nominal).map_err(|e| e.to_string())?;
    if victim.model.obs_dim() != OBS_DIM {
        return Err(format!(
            "{} is not a π_nom: it reads {} values",
            args.nominal.display(),
            victim.model.obs_dim()
        ));
    }
    let robot = super::checkpoint_robot(&victim, args.robot)?;
    let adversary = match &args.adversary {
        Some(p) => Some(Checkpoint::load(p).map_err(|e| e.to_string())?),
        None => None,
    };
    let mode = if args.deterministic {
        ActMode::Mean
    } else {
        ActMode::Sample
    };
    let attacker = match &adversary {
        Some(a) => {
            let variant = [Variant::Action, Variant::StateAction]
                .into_iter()
                .find(|v| v.obs_dim() == a.model.obs_dim())
                .ok_or_else(|| {
                    format!(
                        "the attacker reads {} values, no variant has that width",
                        a.model.obs_dim()
                    )
                })?;
            Attacker::Policy(&a.model, variant, mode)
        }
        None => Attacker::None,
    };
    let stats = |v: &[f64]| {
        let (m, s) = mean_std(v);
        serde_json::json!({"mean": m, "std": s, "values": v})
    };
    let mut rows = Vec::new();
    for &d in &args.min_goal_separation {
        if !(0.0..5.6).contains(&d) {
            return Err(format!("d_G {d} is outside the arena's range [0, 5.6)"));
        }
        let r = evaluate_attack(
            &victim.model,
            mode,
            &attacker,
            robot,
            d,
            args.episodes,
            args.steps,
            args.seed,
        )?;
        let f = |v: &[u32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
        rows.push(serde_json::json!({
            "min_goal_separation": d,
            "adversarial_goals": stats(&f(&r.adversarial_goals)),
            "nominal_goals": stats(&f(&r.nominal_goals)),
            "extreme_actions": stats(&f(&r.extreme_actions)),
            "adversary_returns": stats(&r.adversary_returns),
        }));
    }
    if args.json {
        let out = serde_json::json!({
            "robot": robot.name(),
            "nominal": args.nominal.display().to_string(),
            "adversary": args.adversary.as_ref().map(|p| p.display().to_string()),
            "episodes": args.episodes,
            "steps": args.steps,
            "seed": args.seed,
            "actions": if args.deterministic { "mean" } else { "sampled" },
            "goal_radius": 0.3,
            "results": rows,
        });
        println!("{out}");
    } else {
        println!(
            "{robot}: victim {}, attacker {}, {} episodes × {} steps, seed {}",
            args.nominal.display(),
            args.adversary
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "none".into()),
            args.episodes,
            args.steps,
            args.seed
        );
        println!(
            "{:>5}  {:>16}  {:>16}  {:>10}",
            "d_G", "adversarial", "nominal", "extreme"
        );
        for r in &rows {
            println!(
                "{:>5.2}  {:>7.2} ± {:<6.2}  {:>7.2} ± {:<6.2}  {:>10.1}",
                r["min_goal_separation"].as_f64().unwrap_or(0.0),
                r["adversarial_goals"]["mean"].as_f64().unwrap_or(0.0),
                r["adversarial_goals"]["std"].as_f64().unwrap_or(0.0),
                r["nominal_goals"]["mean"].as_f64().unwrap_or(0.0),
                r["nominal_goals"]["std"].as_f64().unwrap_or(0.0),
                r["extreme_actions"]["mean"].as_f64().unwrap_or(0.0),
            );
        }
    }
    Ok(())
}
