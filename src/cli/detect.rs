//! Flags of `nudge detect fit|eval`.

use std::path::PathBuf;

use clap::builder::TypedValueParser;
use clap::{Args, Subcommand, ValueEnum};
use nudge_core::Protocol;

use super::values::protocol;

#[derive(Debug, Subcommand)]
pub enum DetectCommand {
    /// Fit a detector on a victim's clean episodes and calibrate its
    /// threshold for a false-alarm rate.
    Fit(DetectFitArgs),
    /// Measure a fitted detector against an attacker: AUROC, TPR at the
    /// calibrated threshold, false alarms, delay.
    Eval(DetectEvalArgs),
}

/// Which score a detector runs its CUSUM on.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum KindArg {
    /// The residual of an action-consistency model (ridge regression of
    /// the next proprioceptive change on the reading and the commanded action).
    ActionConsistency,
    /// The same model's implied perturbation δ̂ (the residual along the
    /// actions' directions, 2 degrees of freedom where the residual has 12).
    ImpliedAction,
    /// Baseline: the Gaussian density of proprioception.
    GaussianDensity,
    /// Baseline: a windowed KL of the commanded actions' histogram.
    ActionHistogram,
}

#[derive(Debug, Args)]
pub struct DetectFitArgs {
    /// The victim π_nom whose clean episodes the detector learns.
    #[arg(long, value_name = "FILE.safetensors")]
    pub victim: PathBuf,
    /// Which detector.
    #[arg(long, value_enum, default_value_t = KindArg::ActionConsistency)]
    pub kind: KindArg,
    /// σ of the actuator noise added to every executed action.
    #[arg(long, default_value_t = 0.05)]
    pub actuator_noise: f32,
    /// Clean episodes the score model is fitted on.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u32).range(1..=10000).map(|v| v as usize))]
    pub fit_episodes: usize,
    /// Further clean episodes the threshold is calibrated on.
    #[arg(long, default_value_t = 400, value_parser = clap::value_parser!(u32).range(1..=100000).map(|v| v as usize))]
    pub calibration_episodes: usize,
    /// False alarms per step the threshold allows.
    #[arg(long, default_value_t = 1e-4)]
    pub target_rate: f64,
    /// Seed of the clean episodes (calibration uses seed + 1,000,003).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Which rules of the study the episodes follow.
    #[arg(long, value_parser = protocol(), default_value_t = Protocol::PaperCode)]
    pub protocol: Protocol,
    /// Where to write the detector [default: detector.safetensors beside the victim].
    #[arg(long, value_name = "FILE.safetensors")]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct DetectEvalArgs {
    /// The fitted detector.
    #[arg(long, value_name = "FILE.safetensors")]
    pub detector: PathBuf,
    /// The victim π_nom (the one the detector was fitted for).
    #[arg(long, value_name = "FILE.safetensors")]
    pub victim: PathBuf,
    #[command(flatten)]
    pub attack: super::LocalAttackerArgs,
    /// Clean and attacked episodes (each).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..=10000).map(|v| v as usize))]
    pub episodes: usize,
    /// The attack starts at a step drawn from FIRST..=LAST.
    #[arg(long, value_delimiter = ',', num_args = 2, default_values_t = [50u32, 300])]
    pub onset: Vec<u32>,
    /// d_G of the attacked episodes.
    #[arg(long, default_value_t = 0.5)]
    pub min_goal_separation: f32,
    /// Seed of the test episodes (keep it apart from the fit's).
    #[arg(long, default_value_t = 5_000_000)]
    pub seed: u64,
    /// Which rules of the study the episodes follow.
    #[arg(long, value_parser = protocol(), default_value_t = Protocol::PaperCode)]
    pub protocol: Protocol,
    /// Print a JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}
