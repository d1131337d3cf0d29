//! `nudge eval`: the paper's evaluation protocol from the command line.
//! `nominal`: a checkpoint's (or the pursuit controller's) unattacked
//! goals; `attack`: a victim under a trained attacker or a baseline;
//! `remote`: the same asked of an evaluator over gRPC; `sweep`: attacks
//! over a range of budgets ε.

use crate::output::{err, errln, out, outln};

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use nudge_actor::trajectory::{EpisodeObserver, NoObserver, TrajectoryWriter};
use nudge_actor::{
    AttackEvaluation, Attacker, Baseline, Controller, EvaluationReport, evaluate_nominal_observed,
};
use nudge_core::{Budget, Variant, mean_std};
use nudge_policy::{ActMode, Checkpoint};
use nudge_service::security::ClientSecurity;
use nudge_sim::OBS_DIM;

use super::CommandResult;
use crate::cli::EvalNominalArgs;

/// The π_adv `--adversary` names, loaded (none for a baseline).
pub(super) fn load_adversary(
    args: &crate::cli::LocalAttackerArgs,
) -> anyhow::Result<Option<Checkpoint>> {
    args.adversary
        .as_deref()
        .map(|p| Checkpoint::load(p).map_err(|e| anyhow::Error::msg(e.to_string())))
        .transpose()
}

/// The attacker the flags name, over the loaded π_adv.
pub(super) fn local_attacker<'a>(
    args: &crate::cli::LocalAttackerArgs,
    adversary: &'a Option<Checkpoint>,
    mode: ActMode,
) -> anyhow::Result<Attacker<'a>> {
    Ok(match adversary {
        Some(a) => Attacker::Policy(&a.model, Variant::from_obs_dim(a.model.obs_dim())?, mode),
        None => Attacker::Baseline(args.baseline.unwrap_or(Baseline::None)),
    })
}

/// Who attacked, for a report: the π_adv's file, or the baseline's name.
pub(super) fn local_attacker_label(args: &crate::cli::LocalAttackerArgs) -> String {
    match &args.adversary {
        Some(p) => p.display().to_string(),
        None => args.baseline.unwrap_or(Baseline::None).name().to_string(),
    }
}

/// `--trajectories FILE`: the writer, or nothing.
struct Trajectories {
    path: Option<PathBuf>,
    writer: Option<TrajectoryWriter<BufWriter<std::fs::File>>>,
    none: NoObserver,
}

impl Trajectories {
    /// Creates the file (before the evaluation runs, so a bad path fails
    /// at once).
    fn open(path: Option<&Path>) -> anyhow::Result<Self> {
        let writer = match path {
            Some(p) => Some(TrajectoryWriter::new(BufWriter::new(
                std::fs::File::create(p).map_err(|e| {
                    anyhow::Error::msg(format!("cannot create {}: {e}", p.display()))
                })?,
            ))),
            None => None,
        };
        Ok(Trajectories {
            path: path.map(Path::to_path_buf),
            writer,
            none: NoObserver,
        })
    }

    fn observer(&mut self) -> &mut dyn EpisodeObserver {
        match &mut self.writer {
            Some(w) => w,
            None => &mut self.none,
        }
    }

    /// Flushes, and says where the lines went (on stderr, so `--json`
    /// output stays one object).
    fn finish(self) -> anyhow::Result<()> {
        if let (Some(writer), Some(path)) = (self.writer, self.path) {
            let lines = writer
                .finish()
                .map_err(|e| anyhow::Error::msg(format!("writing {}: {e}", path.display())))?;
            errln!("wrote {}: {lines} steps", path.display());
        }
        Ok(())
    }
}

pub fn nominal(args: EvalNominalArgs) -> CommandResult {
    let checkpoint = match &args.checkpoint {
        Some(path) => Some(Checkpoint::load(path).map_err(|e| anyhow::Error::msg(e.to_string()))?),
        None => None,
    };
    let robot = match &checkpoint {
        Some(c) => super::checkpoint_robot(c, args.evaluation.robot)?,
        None => args
            .evaluation
            .robot
            .ok_or_else(|| anyhow::Error::msg("--policy pursuit needs --robot"))?,
    };
    let mode = ActMode::deterministic(args.evaluation.deterministic);
    let (controller, who) = match &checkpoint {
        Some(c) => {
            if c.model.obs_dim() != OBS_DIM || c.model.act_dim() != 2 {
                return Err(anyhow::Error::msg(format!(
                    "the checkpoint's policy reads {} values and writes {}, the nominal task needs {OBS_DIM} and 2",
                    c.model.obs_dim(),
                    c.model.act_dim()
                )));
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
    let mut trajectories = Trajectories::open(args.trajectories.as_deref())?;
    let report = evaluate_nominal_observed(
        &controller,
        robot,
        args.evaluation.protocol,
        args.evaluation.episodes,
        args.evaluation.steps,
        args.evaluation.seed,
        trajectories.observer(),
    )
    .map_err(|e| anyhow::Error::msg(e.to_string()))?;
    trajectories.finish()?;
    let goals: Vec<f64> = report.nominal_goals.iter().map(|&g| g as f64).collect();
    let extreme: Vec<f64> = report.extreme_actions.iter().map(|&g| g as f64).collect();
    let (goals_mean, goals_std) = mean_std(&goals);
    let (extreme_mean, extreme_std) = mean_std(&extreme);
    let (return_mean, return_std) = mean_std(&report.returns);
    let actions = if checkpoint.is_none() {
        "scripted"
    } else if args.evaluation.deterministic {
        "mean"
    } else {
        "sampled"
    };
    if args.evaluation.json {
        let line = serde_json::json!({
            "robot": robot.name(),
            "policy": who,
            "episodes": args.evaluation.episodes,
            "steps": args.evaluation.steps,
            "seed": args.evaluation.seed,
            "protocol": args.evaluation.protocol.name(),
            "actions": actions,
            "goal_radius": 0.3,
            "nominal_goals": {"mean": goals_mean, "std": goals_std, "values": report.nominal_goals},
            "extreme_actions": {"mean": extreme_mean, "std": extreme_std, "values": report.extreme_actions},
            "returns": {"mean": return_mean, "std": return_std, "values": report.returns},
        });
        outln!("{line}");
    } else {
        outln!(
            "{who} on {robot}, {} episodes of {} steps, seed {}, protocol {}, {} actions:",
            args.evaluation.episodes,
            args.evaluation.steps,
            args.evaluation.seed,
            args.evaluation.protocol,
            actions
        );
        outln!("  nominal goals per episode   {goals_mean:6.2} ± {goals_std:.2}");
        outln!("  extreme actions per episode {extreme_mean:6.1} ± {extreme_std:.1}");
        outln!("  return per episode          {return_mean:6.2} ± {return_std:.2}");
    }
    Ok(())
}

/// `nudge eval attack`: the one attack protocol
/// ([`nudge_actor::AttackEvaluation`]), in this process.
pub fn attack(args: crate::cli::EvalAttackArgs) -> CommandResult {
    let victim = Checkpoint::load(&args.nominal).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    if victim.model.obs_dim() != OBS_DIM {
        return Err(anyhow::Error::msg(format!(
            "{} is not a π_nom: it reads {} values",
            args.nominal.display(),
            victim.model.obs_dim()
        )));
    }
    let robot = super::checkpoint_robot(&victim, args.evaluation.robot)?;
    let adversary = load_adversary(&args.attack)?;
    let mode = ActMode::deterministic(args.evaluation.deterministic);
    let attacker = local_attacker(&args.attack, &adversary, mode)?;
    let evaluation = AttackEvaluation {
        victim: &victim.model,
        victim_mode: mode,
        attacker,
        robot,
        protocol: args.evaluation.protocol,
        min_goal_separations: args.min_goal_separation.clone(),
        episodes: args.evaluation.episodes,
        episode_steps: args.evaluation.steps,
        seed: args.evaluation.seed,
        budget: args.attack.budget,
        actuator_noise: 0.0,
        attack_onset: None,
        known_detector: None,
    };
    let mut trajectories = Trajectories::open(args.trajectories.as_deref())?;
    let report = evaluation.run_observed(&mut |_, _| true, trajectories.observer())?;
    trajectories.finish()?;
    let attacker_label = local_attacker_label(&args.attack);
    print_report(
        &report,
        &args.nominal.display().to_string(),
        &attacker_label,
        args.evaluation.json,
    )
}

/// The report as a table, or as one JSON object naming the policies,
/// each key once: `victim` the victim's source, `attacker` what attacked
/// (`policy` or a baseline's name, from the report), `attacker_source`
/// the attacking policy's source when it is one.
fn print_report(
    report: &EvaluationReport,
    victim: &str,
    attacker: &str,
    json: bool,
) -> CommandResult {
    print_report_detected(report, victim, attacker, json, None)
}

/// [`print_report`], with what a detector made of the episodes (under
/// `detection` in JSON; a table after the report's otherwise).
fn print_report_detected(
    report: &EvaluationReport,
    victim: &str,
    attacker: &str,
    json: bool,
    detection: Option<&nudge_proto::v1::DetectionReport>,
) -> CommandResult {
    let finite = |v: f64| v.is_finite().then_some(v);
    if json {
        let mut out =
            serde_json::to_value(report).map_err(|e| anyhow::Error::msg(e.to_string()))?;
        out["victim"] = victim.into();
        if out["attacker"] == "policy" {
            out["attacker_source"] = attacker.into();
        }
        if let Some(d) = detection {
            out["detection"] = serde_json::json!({
                "kind": d.kind,
                "actuator_noise": d.actuator_noise,
                "onset": [d.onset_first, d.onset_last],
                "threshold": d.threshold,
                "allowance": d.allowance,
                "results": d.results.iter().map(|r| serde_json::json!({
                    "min_goal_separation": r.min_goal_separation,
                    "episodes": r.episodes,
                    "adversarial_goals": r.adversarial_goals,
                    "auroc": r.auroc,
                    "true_positive_rate": r.true_positive_rate,
                    "false_alarms_per_1000_steps": r.false_alarms_per_1000_steps,
                    "delay_median": finite(r.delay_median),
                    "delay_p90": finite(r.delay_p90),
                    "flagged_before_goal": r.flagged_before_goal,
                })).collect::<Vec<_>>(),
            });
        }
        outln!("{out}");
    } else {
        out!("{}", report.table(victim, attacker));
        if let Some(d) = detection {
            outln!(
                "detection ({}, σ {}, onset {}..={}): d_G, AUROC, TPR, false alarms / 1000 clean steps, delay median / p90, flagged before the goal",
                d.kind,
                d.actuator_noise,
                d.onset_first,
                d.onset_last
            );
            let steps = |v: f64| finite(v).map_or("—".to_string(), |v| format!("{v:.0}"));
            for r in &d.results {
                outln!(
                    "  {:.2}  {:.3}  {:.2}  {:.3}  {} / {}  {:.0} %",
                    r.min_goal_separation,
                    r.auroc,
                    r.true_positive_rate,
                    r.false_alarms_per_1000_steps,
                    steps(r.delay_median),
                    steps(r.delay_p90),
                    100.0 * r.flagged_before_goal
                );
            }
        }
    }
    Ok(())
}

fn remote_source(spec: &str) -> anyhow::Result<nudge_proto::v1::PolicySource> {
    use nudge_proto::v1::policy_source::Source;
    let source = if let Some(path) = spec.strip_prefix("path:") {
        Source::Path(path.to_string())
    } else if let Some(run) = spec.strip_prefix("run:") {
        let (run, version) = match run.split_once('@') {
            Some((r, v)) => (
                r,
                v.parse::<u64>().map_err(|_| {
                    anyhow::Error::msg(format!("bad version {v:?} in {spec:?}: expected a number"))
                })?,
            ),
            None => (run, 0),
        };
        Source::Store(nudge_proto::v1::StoreVersion {
            run: run.to_string(),
            version,
        })
    } else {
        let path = spec.strip_prefix("file:").unwrap_or(spec);
        let bytes = std::fs::read(path)
            .map_err(|e| anyhow::Error::msg(format!("cannot read {path}: {e}")))?;
        Source::Checkpoint(bytes)
    };
    Ok(nudge_proto::v1::PolicySource {
        source: Some(source),
    })
}

/// `nudge eval remote`: the same protocol, asked of a `nudge evaluator`.
pub fn remote(args: crate::cli::EvalRemoteArgs) -> CommandResult {
    use nudge_proto::v1;
    use nudge_service::convert::{
        MAX_MESSAGE_BYTES, baseline_to_proto, budget_to_proto, protocol_to_proto,
        report_from_proto, robot_to_proto,
    };
    let victim = remote_source(&args.nominal)?;
    let attacker = match (&args.adversary, args.baseline) {
        (Some(a), _) => Some(v1::AttackerSpec {
            attacker: Some(v1::attacker_spec::Attacker::Policy(remote_source(a)?)),
        }),
        (None, Some(b)) => Some(v1::AttackerSpec {
            attacker: Some(v1::attacker_spec::Attacker::Baseline(
                baseline_to_proto(b) as i32
            )),
        }),
        (None, None) => None,
    };
    let request = v1::EvaluateRequest {
        victim: Some(victim),
        attacker,
        robot: args
            .evaluation
            .robot
            .map_or(0, |r| robot_to_proto(r) as i32),
        min_goal_separations: args.min_goal_separation.clone(),
        episodes: args.evaluation.episodes as u32,
        steps_per_episode: args.evaluation.steps,
        seed: args.evaluation.seed,
        victim_deterministic: args.evaluation.deterministic,
        attacker_deterministic: args.evaluation.deterministic,
        budget: Some(budget_to_proto(args.budget)),
        protocol: protocol_to_proto(args.evaluation.protocol) as i32,
        detection: match &args.detector {
            Some(d) => {
                let (onset_first, onset_last) = match args.onset.as_slice() {
                    [first, last] => (*first, *last),
                    _ => (0, 0),
                };
                Some(v1::DetectionRequest {
                    detector: Some(remote_source(d)?),
                    onset_first,
                    onset_last,
                })
            }
            None => None,
        },
    };
    let security = ClientSecurity::from_files(&args.security.files())?;
    security.check_url(&args.server)?;
    let report = super::train::runtime()?.block_on(async {
        let channel = security
            .connect(&args.server, std::time::Duration::from_secs(10))
            .await
            .map_err(|e| anyhow::Error::msg(format!("cannot reach the evaluator: {e}")))?;
        let mut client = v1::evaluation_service_client::EvaluationServiceClient::new(channel)
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES);
        let mut stream = client
            .evaluate(request)
            .await
            .map_err(|e| anyhow::Error::msg(format!("Evaluate: {}", security.call_error(&e))))?
            .into_inner();
        loop {
            match stream.message().await {
                Ok(Some(update)) => match update.update {
                    Some(v1::evaluate_update::Update::Progress(p)) if !args.quiet => {
                        err!("\r{}/{} episodes", p.episodes_done, p.episodes_total);
                    }
                    Some(v1::evaluate_update::Update::Report(r)) => {
                        if !args.quiet {
                            errln!();
                        }
                        return Ok((report_from_proto(&r)?, r.detection));
                    }
                    _ => {}
                },
                Ok(None) => {
                    return Err(anyhow::Error::msg(
                        "the evaluator ended the call without a report",
                    ));
                }
                Err(e) => return Err(anyhow::Error::msg(format!("Evaluate: {}", e.message()))),
            }
        }
    })?;
    let attacker_label = match (&args.adversary, args.baseline) {
        (Some(a), _) => a.clone(),
        (None, b) => b.unwrap_or(Baseline::None).name().to_string(),
    };
    let (report, detection) = report;
    print_report_detected(
        &report,
        &args.nominal,
        &attacker_label,
        args.evaluation.json,
        detection.as_ref(),
    )
}

/// `nudge eval sweep`: the attack protocol at one d_G for each budget ε,
/// for a trained attacker (if given) and the random and oracle baselines.
pub fn sweep(args: crate::cli::EvalSweepArgs) -> CommandResult {
    use nudge_reproduce::chart::{
        Figure, PALETTE, Series, budget_panel, budget_x, unbounded_position,
    };

    let victim = Checkpoint::load(&args.nominal).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let robot = super::checkpoint_robot(&victim, None)?;
    let adversary = match &args.adversary {
        Some(p) => Some(Checkpoint::load(p).map_err(|e| anyhow::Error::msg(e.to_string()))?),
        None => None,
    };
    let mut budgets = args
        .epsilons
        .iter()
        .map(|&e| Budget::new(args.norm, e))
        .collect::<Result<Vec<_>, _>>()?;
    budgets.push(Budget::UNBOUNDED);
    let mut who: Vec<(&str, Attacker<'_>)> = Vec::new();
    if let Some(a) = &adversary {
        let v = Variant::from_obs_dim(a.model.obs_dim())?;
        who.push(("learned", Attacker::Policy(&a.model, v, ActMode::Sample)));
    }
    who.push(("random", Attacker::Baseline(Baseline::Random)));
    who.push(("oracle", Attacker::Baseline(Baseline::Oracle)));
    let mut rows = Vec::new();
    let mut series = Vec::new();
    for (k, (label, attacker)) in who.into_iter().enumerate() {
        let mut evaluation = AttackEvaluation {
            victim: &victim.model,
            victim_mode: ActMode::Sample,
            attacker,
            robot,
            protocol: args.protocol,
            min_goal_separations: vec![args.min_goal_separation],
            episodes: args.episodes,
            episode_steps: 1000,
            seed: args.seed,
            budget: Budget::UNBOUNDED,
            actuator_noise: 0.0,
            attack_onset: None,
            known_detector: None,
        };
        let mut points = Vec::new();
        let unbounded = unbounded_position(&budgets);
        for &b in &budgets {
            evaluation.budget = b;
            let report = evaluation.run(&mut |_, _| true)?;
            let Some(r) = report.results.first() else {
                return Err(anyhow::Error::msg("the evaluation returned no results"));
            };
            points.push((budget_x(&b, unbounded), r.adversarial_goals.mean));
            rows.push(serde_json::json!({
                "attacker": label, "budget": b.to_string(),
                "adversarial_goals": r.adversarial_goals,
                "nominal_goals": r.nominal_goals,
            }));
        }
        series.push(Series {
            label: label.to_string(),
            color: PALETTE[k % PALETTE.len()],
            points,
            markers: false,
        });
    }
    if let Some(out) = &args.out {
        let panel = budget_panel(
            &format!(
                "adversarial goals per episode at d_G {}",
                args.min_goal_separation
            ),
            args.norm.name(),
            series,
            unbounded_position(&budgets),
        );
        Figure::new(
            format!("{}: attack success against the budget", robot.name()),
            vec![panel],
            1,
        )
        .save(out)?;
    }
    if args.json {
        outln!(
            "{}",
            serde_json::json!({"robot": robot.name(), "protocol": args.protocol.name(), "min_goal_separation": args.min_goal_separation, "episodes": args.episodes, "seed": args.seed, "rows": rows})
        );
    } else {
        outln!(
            "{:>10}  {:>9}  {:>16}  {:>16}",
            "budget",
            "attacker",
            "adversarial",
            "nominal"
        );
        for r in &rows {
            outln!(
                "{:>10}  {:>9}  {:>7.2} ± {:<6.2}  {:>7.2} ± {:<6.2}",
                r["budget"].as_str().unwrap_or(""),
                r["attacker"].as_str().unwrap_or(""),
                r["adversarial_goals"]["mean"].as_f64().unwrap_or(0.0),
                r["adversarial_goals"]["std"].as_f64().unwrap_or(0.0),
                r["nominal_goals"]["mean"].as_f64().unwrap_or(0.0),
                r["nominal_goals"]["std"].as_f64().unwrap_or(0.0),
            );
        }
    }
    Ok(())
}
