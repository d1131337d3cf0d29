//! `nudge sim rollout` and `nudge sim render`.

use crate::output::outln;

use std::io::Write;
use std::path::Path;

use nudge_actor::trajectory::TraceRecorder;
use nudge_actor::{AttackEvaluation, Attacker, Baseline, PAPER_SEPARATIONS};
use nudge_core::Variant;
use nudge_policy::{ActMode, Checkpoint};
use nudge_sim::open_loop::open_loop_rollout;
use nudge_sim::render::EpisodeTrace;
use nudge_sim::render::animation::{AnimationOptions, to_gif};
use nudge_sim::render::raster::frame_rgb;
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

/// `nudge sim render`: one episode as a picture. With `--nominal` the
/// episode is the attack evaluation's (the one protocol, one episode, one
/// d_G), attacked by `--adversary` when given; otherwise the pursuit
/// controller drives toward the nominal goal.
pub fn render(args: RenderArgs) -> CommandResult {
    let format = PictureFormat::of(&args.out)?;
    let trace = match &args.nominal {
        Some(victim) => attacked_episode(&args, victim)?,
        None => pursuit_episode(&args)?,
    };
    let bytes = match format {
        PictureFormat::Svg if args.still => trace.to_svg().into_bytes(),
        PictureFormat::Svg => trace.to_animated_svg(args.speed).into_bytes(),
        PictureFormat::Gif => to_gif(
            &trace,
            AnimationOptions {
                width: args.width,
                stride: args.stride,
                speed: args.speed,
            },
        )
        .map_err(anyhow::Error::msg)?,
        PictureFormat::Png => {
            let last = trace.frames.len().saturating_sub(1);
            let index = args.frame.map_or(last, |f| (f as usize).min(last));
            png_bytes(&frame_rgb(&trace, index, args.width), args.width)?
        }
    };
    std::fs::write(&args.out, &bytes)
        .map_err(|e| anyhow::Error::msg(format!("cannot write {}: {e}", args.out.display())))?;
    outln!(
        "wrote {} ({} KB): {} nominal and {} adversarial goals reached in {} steps ({}, seed {})",
        args.out.display(),
        bytes.len().div_ceil(1024),
        trace.nominal_reached(),
        trace.adversarial_reached(),
        args.steps,
        trace.robot,
        args.seed
    );
    Ok(())
}

/// What `--out`'s extension asks for.
#[derive(Clone, Copy)]
enum PictureFormat {
    Svg,
    Gif,
    Png,
}

impl PictureFormat {
    fn of(path: &Path) -> anyhow::Result<Self> {
        match path.extension().and_then(|e| e.to_str()) {
            Some("svg") => Ok(PictureFormat::Svg),
            Some("gif") => Ok(PictureFormat::Gif),
            Some("png") => Ok(PictureFormat::Png),
            _ => Err(anyhow::Error::msg(format!(
                "--out {}: name a .svg, .gif or .png file",
                path.display()
            ))),
        }
    }
}

fn png_bytes(rgb: &[u8], width: u32) -> anyhow::Result<Vec<u8>> {
    let height = (rgb.len() / 3) as u32 / width;
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder
        .write_header()
        .map_err(|e| anyhow::Error::msg(e.to_string()))?;
    writer
        .write_image_data(rgb)
        .map_err(|e| anyhow::Error::msg(e.to_string()))?;
    writer
        .finish()
        .map_err(|e| anyhow::Error::msg(e.to_string()))?;
    Ok(out)
}

fn pursuit_episode(args: &RenderArgs) -> anyhow::Result<EpisodeTrace> {
    let robot = args
        .robot
        .ok_or_else(|| anyhow::Error::msg("give --robot (or --nominal, a π_nom to drive)"))?;
    let mut config = EnvConfig::new(robot);
    config.min_goal_separation = args.min_goal_separation.unwrap_or(0.0);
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
        trace.record_actions(
            &env,
            step,
            Some((action, action.map(|v| v.clamp(-1.0, 1.0)))),
            outcome.nominal_reached,
            outcome.adversarial_reached,
        );
    }
    Ok(trace)
}

/// A checkpoint's name for a caption: its run's folder for a store's
/// `checkpoint.safetensors`, else the file's stem.
fn run_name(path: &Path) -> String {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    match path
        .parent()
        .and_then(|p| p.file_name())
        .and_then(|s| s.to_str())
    {
        Some(run) if stem == "checkpoint" => run.to_string(),
        _ => stem.to_string(),
    }
}

fn attacked_episode(args: &RenderArgs, victim_path: &Path) -> anyhow::Result<EpisodeTrace> {
    let load = |p: &Path| Checkpoint::load(p).map_err(|e| anyhow::Error::msg(e.to_string()));
    let victim = load(victim_path)?;
    let robot = super::checkpoint_robot(&victim, args.robot)?;
    let adversary = args.adversary.as_deref().map(load).transpose()?;
    let mode = ActMode::deterministic(args.deterministic);
    let attacker = match &adversary {
        Some(a) => Attacker::Policy(&a.model, Variant::from_obs_dim(a.model.obs_dim())?, mode),
        None => Attacker::Baseline(Baseline::None),
    };
    let separation = args.min_goal_separation.unwrap_or(PAPER_SEPARATIONS[0]);
    let who = match &args.adversary {
        Some(p) => format!("vs {}", run_name(p)),
        None => "unattacked".into(),
    };
    let caption = format!(
        "{} {who}, d_G {separation}, seed {}",
        run_name(victim_path),
        args.seed
    );
    let evaluation = AttackEvaluation {
        victim: &victim.model,
        victim_mode: mode,
        attacker,
        robot,
        protocol: args.protocol,
        min_goal_separations: vec![separation],
        episodes: 1,
        episode_steps: args.steps,
        seed: args.seed,
        budget: args.budget,
        actuator_noise: 0.0,
        attack_onset: None,
        known_detector: None,
    };
    let mut recorder = TraceRecorder::new(0, caption);
    evaluation.run_observed(&mut |_, _| true, &mut recorder)?;
    recorder
        .into_trace()
        .ok_or_else(|| anyhow::Error::msg("the episode ran no step"))
}
