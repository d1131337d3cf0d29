//! `nudge sim rollout` and `nudge sim render`.

use crate::output::outln;

use std::io::Write;
use std::path::Path;

use nudge_sim::open_loop::open_loop_rollout;
use nudge_sim::render::EpisodeTrace;
use nudge_sim::{Env, EnvConfig, RobotParams, pursuit_action};

use super::CommandResult;
use crate::cli::{RenderArgs, RolloutArgs};

/// Steps in a rollout of a constant action when `--steps` is not given (the
/// reference rollouts' length).
const DEFAULT_ROLLOUT_STEPS: u32 = 300;

pub fn rollout(args: RolloutArgs) -> CommandResult {
    let robot = args.robot;
    let actions = match (&args.action, &args.actions) {
        (Some(text), _) => {
            let action = parse_action(text)
                .map_err(|e| anyhow::Error::msg(format!("--action {text:?}: {e}")))?;
            let steps = args.steps.unwrap_or(DEFAULT_ROLLOUT_STEPS);
            vec![action; steps as usize]
        }
        (None, Some(path)) => {
            let mut rows = read_actions_csv(path)?;
            if let Some(steps) = args.steps {
                if steps as usize > rows.len() {
                    return Err(anyhow::Error::msg(format!(
                        "--steps {steps} asks for more steps than {} holds ({} rows)",
                        path.display(),
                        rows.len()
                    )));
                }
                rows.truncate(steps as usize);
            }
            rows
        }
        (None, None) => {
            return Err(anyhow::Error::msg(
                "give --action A,B or --actions FILE.csv",
            ));
        }
    };

    let rows = open_loop_rollout(RobotParams::calibrated(robot), &actions);
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let result = (|| -> std::io::Result<()> {
        if !args.json {
            writeln!(
                out,
                "{:>5} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8}",
                "step", "forward", "left", "yaw", "x", "y", "heading"
            )?;
        }
        for (row, action) in rows.iter().zip(&actions) {
            if args.json {
                let line = serde_json::json!({
                    "step": row.step,
                    "a0": action[0],
                    "a1": action[1],
                    "forward": row.forward,
                    "left": row.left,
                    "yaw": row.yaw,
                    "x": row.x,
                    "y": row.y,
                    "heading": row.heading,
                });
                writeln!(out, "{line}")?;
            } else {
                writeln!(
                    out,
                    "{:>5} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>8.4}",
                    row.step, row.forward, row.left, row.yaw, row.x, row.y, row.heading
                )?;
            }
        }
        out.flush()
    })();
    match result {
        Ok(()) => Ok(()),
        // A closed pipe (`| head`) is the reader's choice, not a failure.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => crate::output::closed_stdout(),
        Err(e) => Err(anyhow::Error::msg(format!("writing the rollout: {e}"))),
    }
}

/// Parses "A,B" into a finite action.
fn parse_action(text: &str) -> anyhow::Result<[f32; 2]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 2 {
        return Err(anyhow::Error::msg(format!(
            "expected two numbers \"a0,a1\", got {} fields",
            parts.len()
        )));
    }
    let mut action = [0.0; 2];
    for (i, p) in parts.iter().enumerate() {
        let v: f32 = p
            .parse()
            .map_err(|_| anyhow::Error::msg(format!("component {i} ({p:?}) is not a number")))?;
        if !v.is_finite() {
            return Err(anyhow::Error::msg(format!(
                "component {i} is not finite ({v})"
            )));
        }
        action[i] = v;
    }
    Ok(action)
}

/// Reads one "a0,a1" action per line; blank lines and '#' comments are
/// skipped, and a first line that is not numeric is taken as a header.
fn read_actions_csv(path: &Path) -> anyhow::Result<Vec<[f32; 2]>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::Error::msg(format!("cannot read {}: {e}", path.display())))?;
    let mut rows = Vec::new();
    for (number, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        match parse_action(line) {
            Ok(a) => rows.push(a),
            // A header such as "a0,a1": no field is a number.
            Err(_)
                if rows.is_empty() && line.split(',').all(|f| f.trim().parse::<f32>().is_err()) => {
            }
            Err(e) => {
                return Err(anyhow::Error::msg(format!(
                    "{} line {}: {e}",
                    path.display(),
                    number + 1
                )));
            }
        }
    }
    if rows.is_empty() {
        return Err(anyhow::Error::msg(format!(
            "{} holds no actions",
            path.display()
        )));
    }
    Ok(rows)
}

pub fn render(args: RenderArgs) -> CommandResult {
    let robot = args.robot;
    let mut config = EnvConfig::new(robot);
    config.min_goal_separation = args.min_goal_separation;
    config.episode_steps = args.steps;
    let mut env = Env::new(config, args.seed).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let caption = format!(
        "{robot}, seed {}, {} steps, pursuit controller toward the nominal goal",
        args.seed, args.steps
    );
    let mut trace = EpisodeTrace::start(&env, caption);
    let params = env.config().params;
    for step in 1..=args.steps {
        let action = pursuit_action(&params, env.state(), env.nominal_goal());
        let outcome = env
            .step(action)
            .map_err(|e| anyhow::Error::msg(e.to_string()))?;
        trace.record(
            &env,
            step,
            outcome.nominal_reached,
            outcome.adversarial_reached,
        );
    }
    std::fs::write(&args.out, trace.to_svg())
        .map_err(|e| anyhow::Error::msg(format!("cannot write {}: {e}", args.out.display())))?;
    outln!(
        "wrote {}: {} nominal goals reached in {} steps ({robot}, seed {})",
        args.out.display(),
        trace.nominal_reached(),
        args.steps,
        args.seed
    );
    Ok(())
}
