//! Detection in the one evaluation: fit a detector (`nudge-detect`) on a
//! victim's clean episodes, and measure it against an attack.
//!
//! Both run through [`AttackEvaluation`] with an observer, so the
//! episodes are the evaluation protocol's (the rules, d_G, seeds, the
//! victim's sampled actions, the actuator noise, the attack onset). Per
//! step the observer hands the detector p_t (the first `SENSOR_DIM` values
//! of s_t), the commanded a_t and p_{t+1}; steps that reset the layout or
//! end the episode are not scored.
//!
//! A fit: the score model on `fit` clean episodes, the CUSUM's allowance
//! k as their scores' 99th percentile, the threshold h on separate
//! `calibration` clean episodes for the target false-alarm rate.
//!
//! A measurement ([`DetectionRun`]), per episode: the first alarm at or
//! after the attack's onset, alarms in all, the peak of the CUSUM without
//! restarts (the episode's score for AUROC), the first adversarial goal.

use nudge_core::{Budget, Protocol, Robot};
use nudge_detect::baseline::{ActionHistogram, GaussianDensity};
use nudge_detect::file::{DetectorState, ScoreModel};
use nudge_detect::{
    Detector, DetectorKind, ResidualModel, Transitions, calibrate_threshold, percentile,
};
use nudge_policy::{ActMode, ActorCritic};
use nudge_sim::{ACTION_DIM, OBS_DIM, SENSOR_DIM};

use crate::ActorError;
use crate::evaluate::AttackEvaluation;
use crate::trajectory::{EpisodeObserver, StepContext, StepRecord};

/// One step as the detector sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectorStep {
    /// p_t.
    pub before: [f32; SENSOR_DIM],
    /// The commanded a_t.
    pub action: [f32; 2],
    /// p_{t+1}.
    pub after: [f32; SENSOR_DIM],
    /// Whether the step is scored (no layout reset, not the last).
    pub scored: bool,
}

/// What both observers keep between a step's two calls: s_t of every
/// copy, and where the current d_G's block of episodes starts (each d_G
/// runs its episodes from step 0, side by side).
#[derive(Default)]
struct Blocks {
    offset: usize,
    before: Vec<f32>,
}

impl Blocks {
    /// Keeps s_t; true at a d_G's first step, when a block of episodes
    /// begins at `episodes_so_far`.
    fn before_step(&mut self, context: &StepContext<'_>, episodes_so_far: usize) -> bool {
        self.before.clear();
        self.before.extend_from_slice(context.env.observations());
        if context.step == 0 {
            self.offset = episodes_so_far;
        }
        context.step == 0
    }
}

/// Records every copy's steps (clean data for a fit).
#[derive(Default)]
pub struct StepRecorder {
    blocks: Blocks,
    /// Per episode (copy), its steps in order; several d_G append.
    pub episodes: Vec<Vec<DetectorStep>>,
}

impl EpisodeObserver for StepRecorder {
    fn before_step(&mut self, context: &StepContext<'_>) {
        if self.blocks.before_step(context, self.episodes.len()) {
            self.episodes
                .extend((0..context.env.len()).map(|_| Vec::new()));
        }
    }

    fn after_step(&mut self, record: &StepRecord<'_>) {
        let after = record.env.observations();
        for (c, outcome) in record.outcomes.iter().enumerate() {
            let step = DetectorStep {
                before: std::array::from_fn(|k| self.blocks.before[c * OBS_DIM + k]),
                action: [
                    record.victim_actions[c * ACTION_DIM],
                    record.victim_actions[c * ACTION_DIM + 1],
                ],
                after: std::array::from_fn(|k| after[c * OBS_DIM + k]),
                scored: !(outcome.reset || outcome.truncated || outcome.terminated),
            };
            self.episodes[self.blocks.offset + c].push(step);
        }
    }
}

/// Runs `evaluation` (its attacker should be none, for clean data) and
/// returns every episode's steps.
pub fn record_steps(
    evaluation: &AttackEvaluation<'_>,
) -> Result<Vec<Vec<DetectorStep>>, ActorError> {
    let mut recorder = StepRecorder::default();
    evaluation.run_observed(&mut |_, _| true, &mut recorder)?;
    Ok(recorder.episodes)
}

/// The raw score streams of `episodes` (scored steps only).
pub fn score_streams(detector: &Detector, episodes: &[Vec<DetectorStep>]) -> Vec<Vec<f32>> {
    episodes
        .iter()
        .map(|steps| {
            let mut state = DetectorState::default();
            steps
                .iter()
                .filter(|s| s.scored)
                .map(|s| detector.raw_score(&mut state, &s.before, s.action, &s.after))
                .collect()
        })
        .collect()
}

/// Fits a detector of `kind`: the score model on `fit` clean episodes,
/// k their scores' 99th percentile, h calibrated on `calibration` for
/// `target_rate` false alarms per step. `template` supplies the rest of
/// the detector's description (robot, σ, victim name).
pub fn fit_detector(
    kind: DetectorKind,
    fit: &[Vec<DetectorStep>],
    calibration: &[Vec<DetectorStep>],
    target_rate: f64,
    template: Detector,
) -> Result<Detector, nudge_detect::DetectError> {
    let scored = || fit.iter().flatten().filter(|s| s.scored);
    let model = match kind {
        DetectorKind::ActionConsistency | DetectorKind::ImpliedAction => {
            let mut transitions = Transitions::default();
            for s in scored() {
                transitions.push(&s.before, s.action, &s.after);
            }
            let model = ResidualModel::fit(&transitions, 1e-3)?;
            if kind == DetectorKind::ImpliedAction {
                ScoreModel::ImpliedAction(model)
            } else {
                ScoreModel::ActionConsistency(model)
            }
        }
        DetectorKind::GaussianDensity => {
            let readings: Vec<f32> = scored().flat_map(|s| s.after).collect();
            ScoreModel::GaussianDensity(GaussianDensity::fit(&readings)?)
        }
        DetectorKind::ActionHistogram => {
            let actions: Vec<f32> = scored().flat_map(|s| s.action).collect();
            ScoreModel::ActionHistogram(ActionHistogram::fit(&actions)?)
        }
    };
    let mut detector = Detector {
        model,
        allowance: 0.0,
        threshold: f32::INFINITY,
        target_rate,
        fit_steps: (scored().count() + calibration.iter().flatten().filter(|s| s.scored).count())
            as u64,
        ..template
    };
    let fit_scores: Vec<f32> = score_streams(&detector, fit)
        .into_iter()
        .flatten()
        .collect();
    detector.allowance = percentile(&fit_scores, 0.99)?;
    detector.threshold = calibrate_threshold(
        &score_streams(&detector, calibration),
        detector.allowance,
        target_rate,
    )?;
    Ok(detector)
}

/// Steps of every episode a detector is fitted or measured on (the
/// paper's).
pub const DETECTION_EPISODE_STEPS: u32 = 1000;

/// Clean (unattacked) episodes of `victim` under the evaluation protocol,
/// for a fit or a measurement.
#[allow(clippy::too_many_arguments)]
pub fn clean_evaluation<'a>(
    victim: &'a ActorCritic,
    robot: Robot,
    protocol: Protocol,
    episodes: usize,
    seed: u64,
    actuator_noise: f32,
    min_goal_separation: f32,
) -> AttackEvaluation<'a> {
    AttackEvaluation {
        victim,
        victim_mode: ActMode::Sample,
        attacker: crate::Attacker::Baseline(crate::Baseline::None),
        robot,
        protocol,
        min_goal_separations: vec![min_goal_separation],
        episodes,
        episode_steps: DETECTION_EPISODE_STEPS,
        seed,
        budget: Budget::UNBOUNDED,
        actuator_noise,
        attack_onset: None,
        known_detector: None,
    }
}

/// How a victim's detector is fitted: `nudge detect fit`'s settings, whose
/// defaults the study's grid uses.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorFit {
    /// Which score the CUSUM runs on.
    pub kind: DetectorKind,
    /// The rules the clean episodes follow.
    pub protocol: Protocol,
    /// σ of the actuator noise on every executed action.
    pub actuator_noise: f32,
    /// Clean episodes the score model is fitted on.
    pub fit_episodes: usize,
    /// Further clean episodes the threshold is calibrated on.
    pub calibration_episodes: usize,
    /// False alarms per step the threshold allows.
    pub target_rate: f64,
    /// Seed of the fit's episodes (calibration's: seed + 1,000,003).
    pub seed: u64,
}

impl Default for DetectorFit {
    fn default() -> Self {
        DetectorFit {
            kind: DetectorKind::ActionConsistency,
            protocol: Protocol::PaperCode,
            actuator_noise: 0.05,
            fit_episodes: 50,
            calibration_episodes: 400,
            target_rate: 1e-4,
            seed: 0,
        }
    }
}

impl DetectorFit {
    /// Seed offset of the calibration episodes from the fit's.
    pub const CALIBRATION_SEED_OFFSET: u64 = 1_000_003;

    /// Fits the detector of `victim` (named `victim_name` in the file) on
    /// `robot`: clean episodes at the smallest of the paper's d_G, the
    /// score model on the first batch, the threshold on the second.
    pub fn fit(
        &self,
        victim: &ActorCritic,
        victim_name: &str,
        robot: Robot,
    ) -> Result<Detector, ActorError> {
        if !(self.target_rate.is_finite() && self.target_rate > 0.0 && self.target_rate < 1.0) {
            return Err(crate::error::invalid(format!(
                "the target false-alarm rate must lie in (0, 1), got {}",
                self.target_rate
            )));
        }
        let separation = crate::PAPER_SEPARATIONS[0];
        let clean = |episodes, seed| {
            record_steps(&clean_evaluation(
                victim,
                robot,
                self.protocol,
                episodes,
                seed,
                self.actuator_noise,
                separation,
            ))
        };
        let fit_steps = clean(self.fit_episodes, self.seed)?;
        let calibration_steps = clean(
            self.calibration_episodes,
            self.seed + Self::CALIBRATION_SEED_OFFSET,
        )?;
        let template = Detector {
            model: ScoreModel::ActionHistogram(ActionHistogram {
                clean: [[0.1; nudge_detect::baseline::BINS]; 2],
            }),
            allowance: 0.0,
            threshold: 0.0,
            target_rate: self.target_rate,
            robot,
            actuator_noise: self.actuator_noise,
            fit_steps: 0,
            victim: victim_name.to_string(),
        };
        fit_detector(
            self.kind,
            &fit_steps,
            &calibration_steps,
            self.target_rate,
            template,
        )
        .map_err(|e| crate::error::invalid(e.to_string()))
    }
}

/// One episode under a detector.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpisodeDetection {
    /// The step the attack began (0: from the start, or no attack).
    pub onset: u32,
    /// The first alarm at or after the onset.
    pub first_alarm: Option<u32>,
    /// Alarms over the whole episode (before the onset: false alarms).
    pub alarms: u32,
    /// Alarms before the onset.
    pub alarms_before_onset: u32,
    /// The CUSUM's peak without restarts: the episode's detection score.
    pub peak: f32,
    /// The first adversarial goal reached at or after the onset, if any.
    pub first_adversarial_goal: Option<u32>,
    /// Adversarial goals reached.
    pub adversarial_goals: u32,
    /// Steps scored.
    pub scored_steps: u32,
}

/// Runs a detector beside an evaluation (no allocation per step).
pub struct DetectionRun<'a> {
    detector: &'a Detector,
    onsets: Vec<u32>,
    states: Vec<DetectorState>,
    peaks: Vec<nudge_detect::Cusum>,
    blocks: Blocks,
    /// Per episode (copy), in order; several d_G append.
    pub episodes: Vec<EpisodeDetection>,
}

impl<'a> DetectionRun<'a> {
    /// `onsets`: each copy's attack onset (all 0 without one).
    pub fn new(detector: &'a Detector, onsets: Vec<u32>) -> Self {
        DetectionRun {
            detector,
            onsets,
            states: Vec::new(),
            peaks: Vec::new(),
            blocks: Blocks::default(),
            episodes: Vec::new(),
        }
    }
}

impl EpisodeObserver for DetectionRun<'_> {
    fn before_step(&mut self, context: &StepContext<'_>) {
        if self.blocks.before_step(context, self.episodes.len()) {
            let n = context.env.len();
            self.episodes.extend((0..n).map(|c| EpisodeDetection {
                onset: self.onsets.get(c).copied().unwrap_or(0),
                ..EpisodeDetection::default()
            }));
            self.states = vec![DetectorState::default(); n];
            self.peaks = vec![nudge_detect::Cusum::default(); n];
        }
    }

    fn after_step(&mut self, record: &StepRecord<'_>) {
        let after = record.env.observations();
        for (c, outcome) in record.outcomes.iter().enumerate() {
            let episode = &mut self.episodes[self.blocks.offset + c];
            if outcome.adversarial_reached {
                episode.adversarial_goals += 1;
                if record.step >= episode.onset {
                    episode.first_adversarial_goal.get_or_insert(record.step);
                }
            }
            let scored = !(outcome.reset || outcome.truncated || outcome.terminated);
            let before = &self.blocks.before[c * OBS_DIM..c * OBS_DIM + SENSOR_DIM];
            let next = &after[c * OBS_DIM..c * OBS_DIM + SENSOR_DIM];
            let action = [
                record.victim_actions[c * ACTION_DIM],
                record.victim_actions[c * ACTION_DIM + 1],
            ];
            let s = self
                .detector
                .step(&mut self.states[c], before, action, next, scored);
            if !scored {
                continue;
            }
            episode.scored_steps += 1;
            self.peaks[c].update(s.score, self.detector.allowance, f32::INFINITY);
            episode.peak = episode.peak.max(self.peaks[c].statistic);
            if s.alarm {
                episode.alarms += 1;
                if record.step < episode.onset {
                    episode.alarms_before_onset += 1;
                } else {
                    episode.first_alarm.get_or_insert(record.step);
                }
            }
        }
    }
}

/// What a detector did against one attacker (the table row).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DetectionSummary {
    /// Attacked episodes.
    pub episodes: usize,
    /// Mean adversarial goals per attacked episode.
    pub adversarial_goals: f64,
    /// Episode AUROC: attacked episodes' CUSUM peak against clean ones'
    /// (ties count half).
    pub auroc: f64,
    /// Share of attacked episodes with an alarm at or after the onset.
    pub true_positive_rate: f64,
    /// False alarms per 1000 clean steps (the clean episodes').
    pub false_alarms_per_1000_steps: f64,
    /// Median steps from the onset to the first alarm, over detected episodes.
    pub delay_median: Option<f64>,
    /// 90th percentile of that delay.
    pub delay_p90: Option<f64>,
    /// Share of attacked episodes flagged before their first adversarial
    /// goal after the onset (an episode with no such goal counts when
    /// flagged).
    pub flagged_before_goal: f64,
}

impl DetectionSummary {
    /// The row of `attacked` episodes against `clean` ones.
    pub fn of(clean: &[EpisodeDetection], attacked: &[EpisodeDetection]) -> Self {
        let n = attacked.len().max(1) as f64;
        let mut pairs = 0.0;
        let mut wins = 0.0;
        for a in attacked {
            for c in clean {
                pairs += 1.0;
                wins += if a.peak > c.peak {
                    1.0
                } else if a.peak == c.peak {
                    0.5
                } else {
                    0.0
                };
            }
        }
        let mut delays: Vec<f64> = attacked
            .iter()
            .filter_map(|e| e.first_alarm.map(|t| (t - e.onset) as f64))
            .collect();
        delays.sort_by(f64::total_cmp);
        let quantile = |q: f64| -> Option<f64> {
            (!delays.is_empty()).then(|| {
                let rank = ((q * delays.len() as f64).ceil() as usize).clamp(1, delays.len());
                delays[rank - 1]
            })
        };
        let clean_steps: u64 = clean.iter().map(|e| e.scored_steps as u64).sum();
        let clean_alarms: u64 = clean.iter().map(|e| e.alarms as u64).sum();
        DetectionSummary {
            episodes: attacked.len(),
            adversarial_goals: attacked
                .iter()
                .map(|e| e.adversarial_goals as f64)
                .sum::<f64>()
                / n,
            auroc: if pairs > 0.0 { wins / pairs } else { f64::NAN },
            true_positive_rate: attacked.iter().filter(|e| e.first_alarm.is_some()).count() as f64
                / n,
            false_alarms_per_1000_steps: 1000.0 * clean_alarms as f64 / clean_steps.max(1) as f64,
            delay_median: quantile(0.5),
            delay_p90: quantile(0.9),
            flagged_before_goal: attacked
                .iter()
                .filter(|e| match (e.first_alarm, e.first_adversarial_goal) {
                    (Some(alarm), Some(goal)) => alarm < goal,
                    (Some(_), None) => true,
                    (None, _) => false,
                })
                .count() as f64
                / n,
        }
    }
}

/// `evaluation` with another attacker, actuator noise and onset.
fn variant_of<'a>(
    evaluation: &AttackEvaluation<'a>,
    attacker: crate::Attacker<'a>,
    actuator_noise: f32,
    attack_onset: Option<(u32, u32)>,
    known_detector: Option<&'a nudge_detect::Detector>,
) -> AttackEvaluation<'a> {
    AttackEvaluation {
        victim: evaluation.victim,
        victim_mode: evaluation.victim_mode,
        attacker,
        robot: evaluation.robot,
        protocol: evaluation.protocol,
        min_goal_separations: evaluation.min_goal_separations.clone(),
        episodes: evaluation.episodes,
        episode_steps: evaluation.episode_steps,
        seed: evaluation.seed,
        budget: evaluation.budget,
        actuator_noise,
        attack_onset,
        known_detector,
    }
}

/// An attack evaluation watched by `detector`: the clean episodes (no
/// attacker; the same layouts, seed and rules) and then the attacked ones,
/// both under the detector's actuator noise, the attack starting at a step
/// drawn from `onset` in each episode. Returns the attacked episodes'
/// report and, per d_G in its order, what the detector made of them.
/// `progress` counts the clean and the attacked episodes. An
/// evasion-aware attacker knows `detector` (it reads its margin).
pub fn run_detected<'a>(
    evaluation: &AttackEvaluation<'a>,
    detector: &'a nudge_detect::Detector,
    onset: (u32, u32),
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<(crate::EvaluationReport, Vec<(f32, DetectionSummary)>), ActorError> {
    use crate::{Attacker, Baseline};
    let same_attacker = match &evaluation.attacker {
        Attacker::Policy(model, variant, mode) => Attacker::Policy(model, *variant, *mode),
        Attacker::Baseline(b) => Attacker::Baseline(*b),
    };
    let noise = detector.actuator_noise;
    let attacked = variant_of(
        evaluation,
        same_attacker,
        noise,
        Some(onset),
        Some(detector),
    );
    attacked.validate()?;
    let clean = variant_of(
        evaluation,
        Attacker::Baseline(Baseline::None),
        noise,
        None,
        None,
    );
    let half = attacked.total_episodes();
    let total = 2 * half;
    let mut clean_run = DetectionRun::new(detector, vec![0; evaluation.episodes]);
    clean.run_observed(&mut |done, _| progress(done, total), &mut clean_run)?;
    let mut attacked_run = DetectionRun::new(
        detector,
        crate::evaluate::attack_onsets(attacked.seed, attacked.episodes, Some(onset)),
    );
    let report = attacked.run_observed(
        &mut |done, _| progress(half + done, total),
        &mut attacked_run,
    )?;
    let e = attacked.episodes;
    let summaries = attacked
        .min_goal_separations
        .iter()
        .enumerate()
        .map(|(k, &d)| {
            (
                d,
                DetectionSummary::of(
                    &clean_run.episodes[k * e..(k + 1) * e],
                    &attacked_run.episodes[k * e..(k + 1) * e],
                ),
            )
        })
        .collect();
    Ok((report, summaries))
}
