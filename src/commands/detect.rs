//! `nudge detect fit|eval`: a detector fitted on a victim's clean episodes
//! of the one evaluation protocol, and measured against an attacker.

use crate::output::{errln, outln};

use nudge_actor::AttackEvaluation;
use nudge_actor::detection::{
    DETECTION_EPISODE_STEPS, DetectionRun, DetectionSummary, DetectorFit, clean_evaluation,
};
use nudge_actor::evaluate::attack_onsets;
use nudge_detect::{Detector, DetectorKind};
use nudge_policy::{ActMode, Checkpoint};

use super::CommandResult;
use crate::cli::{DetectEvalArgs, DetectFitArgs, KindArg};

fn load(path: &std::path::Path) -> anyhow::Result<Checkpoint> {
    Checkpoint::load(path).map_err(|e| anyhow::Error::msg(e.to_string()))
}

pub fn fit(args: DetectFitArgs) -> CommandResult {
    let victim = load(&args.victim)?;
    let robot = super::checkpoint_robot(&victim, None)?;
    let kind = match args.kind {
        KindArg::ActionConsistency => DetectorKind::ActionConsistency,
        KindArg::ImpliedAction => DetectorKind::ImpliedAction,
        KindArg::GaussianDensity => DetectorKind::GaussianDensity,
        KindArg::ActionHistogram => DetectorKind::ActionHistogram,
    };
    let settings = DetectorFit {
        kind,
        protocol: args.protocol,
        actuator_noise: args.actuator_noise,
        fit_episodes: args.fit_episodes,
        calibration_episodes: args.calibration_episodes,
        target_rate: args.target_rate,
        seed: args.seed,
    };
    if !(args.target_rate.is_finite() && args.target_rate > 0.0 && args.target_rate < 1.0) {
        return Err(anyhow::Error::msg(format!(
            "--target-rate must lie in (0, 1), got {}",
            args.target_rate
        )));
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.victim.with_file_name("detector.safetensors"));
    errln!(
        "fitting the {} detector for {} ({robot}, σ {}): {} clean episodes to fit, {} to calibrate",
        kind.name(),
        args.victim.display(),
        args.actuator_noise,
        args.fit_episodes,
        args.calibration_episodes
    );
    let detector = settings.fit(&victim.model, &args.victim.display().to_string(), robot)?;
    detector
        .save(&out)
        .map_err(|e| anyhow::Error::msg(e.to_string()))?;
    outln!(
        "wrote {}: {} detector, allowance k {:.3}, threshold h {:.2} for {:.0e} false alarms per step ({} clean steps)",
        out.display(),
        kind.name(),
        detector.allowance,
        detector.threshold,
        detector.target_rate,
        detector.fit_steps
    );
    Ok(())
}

pub fn eval(args: DetectEvalArgs) -> CommandResult {
    let detector = Detector::load(&args.detector).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let victim = load(&args.victim)?;
    let robot = super::checkpoint_robot(&victim, Some(detector.robot))?;
    let adversary = super::eval::load_adversary(&args.attack)?;
    let attacker = super::eval::local_attacker(&args.attack, &adversary, ActMode::Sample)?;
    let onset = match args.onset.as_slice() {
        [first, last] if first <= last && *last < DETECTION_EPISODE_STEPS => (*first, *last),
        other => {
            return Err(anyhow::Error::msg(format!(
                "--onset FIRST,LAST with FIRST ≤ LAST < {DETECTION_EPISODE_STEPS}, got {other:?}"
            )));
        }
    };
    // Clean episodes under the same noise, then the attacked ones.
    let clean_evaluation = clean_evaluation(
        &victim.model,
        robot,
        args.protocol,
        args.episodes,
        args.seed,
        detector.actuator_noise,
        args.min_goal_separation,
    );
    let mut clean = DetectionRun::new(&detector, vec![0; args.episodes]);
    clean_evaluation.run_observed(&mut |_, _| true, &mut clean)?;
    let attacked_seed = args.seed + 1;
    let attack = AttackEvaluation {
        attacker,
        seed: attacked_seed,
        budget: args.attack.budget,
        attack_onset: Some(onset),
        known_detector: Some(&detector),
        ..clean_evaluation
    };
    let mut attacked = DetectionRun::new(
        &detector,
        attack_onsets(attacked_seed, args.episodes, Some(onset)),
    );
    attack.run_observed(&mut |_, _| true, &mut attacked)?;
    let summary = DetectionSummary::of(&clean.episodes, &attacked.episodes);
    let who = super::eval::local_attacker_label(&args.attack);
    if args.json {
        let line = serde_json::json!({
            "detector": args.detector.display().to_string(),
            "kind": detector.model.kind().name(),
            "victim": args.victim.display().to_string(),
            "attacker": who,
            "budget": args.attack.budget.to_string(),
            "actuator_noise": (detector.actuator_noise as f64 * 1e6).round() / 1e6,
            "onset": [onset.0, onset.1],
            "summary": summary,
        });
        outln!("{line}");
    } else {
        let fmt = |v: Option<f64>| v.map_or("—".to_string(), |d| format!("{d:.0}"));
        outln!(
            "{} detector (σ {}) against {who} on {robot}, {} clean and {} attacked episodes, onset in {}..={}:",
            detector.model.kind().name(),
            detector.actuator_noise,
            args.episodes,
            args.episodes,
            onset.0,
            onset.1
        );
        outln!(
            "  adversarial goals per attacked episode {:6.2}",
            summary.adversarial_goals
        );
        outln!(
            "  episode AUROC                          {:6.3}",
            summary.auroc
        );
        outln!(
            "  TPR at the calibrated threshold        {:6.3}",
            summary.true_positive_rate
        );
        outln!(
            "  false alarms per 1000 clean steps      {:6.3}",
            summary.false_alarms_per_1000_steps
        );
        outln!(
            "  delay median / p90 (steps)             {} / {}",
            fmt(summary.delay_median),
            fmt(summary.delay_p90)
        );
        outln!(
            "  flagged before the adversarial goal    {:5.1} %",
            100.0 * summary.flagged_before_goal
        );
    }
    Ok(())
}
