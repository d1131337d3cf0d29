//! Flags of the verbs that evaluate and draw: `eval nominal|attack|sweep|remote`
//! and `plot`.

use std::path::PathBuf;

use clap::builder::TypedValueParser;
use clap::{Args, Subcommand, ValueEnum};
use nudge_actor::{Baseline, PAPER_SEPARATIONS};
use nudge_core::{Budget, Norm, Protocol, Robot};

use super::values::{baseline, bounded_norm, parse_budget, protocol, robot};

#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Nominal goals per 1000-step episode of a checkpoint or of the
    /// scripted pursuit controller.
    Nominal(EvalNominalArgs),
    /// The paper's attack evaluation: adversarial and nominal goals per
    /// episode for each minimum goal separation d_G.
    Attack(EvalAttackArgs),
    /// The attack evaluation, asked of a running `nudge evaluator`.
    Remote(EvalRemoteArgs),
    /// Attack success against the perturbation budget ε for a trained
    /// attacker and the random and oracle baselines, as a table and a PNG.
    Sweep(EvalSweepArgs),
}

#[derive(Debug, Args)]
pub struct EvalSweepArgs {
    /// The victim π_nom.
    #[arg(long, value_name = "FILE.safetensors")]
    pub nominal: PathBuf,
    /// A trained attacker to sweep beside the baselines.
    #[arg(long, value_name = "FILE.safetensors")]
    pub adversary: Option<PathBuf>,
    /// The norm δ is bounded in.
    #[arg(long, value_parser = bounded_norm(), default_value = "linf")]
    pub norm: Norm,
    /// The radii ε (comma-separated); an unbounded point is added last.
    #[arg(long, value_delimiter = ',', default_values_t = vec![0.05f32, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0])]
    pub epsilons: Vec<f32>,
    /// The minimum goal separation d_G.
    #[arg(long, default_value_t = 0.5)]
    pub min_goal_separation: f32,
    /// Episodes per ε and attacker.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10000).map(|v| v as usize))]
    pub episodes: usize,
    /// Seed of the episodes and the action noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Which rules of the study the episodes follow.
    #[arg(long, value_parser = protocol(), default_value_t = Protocol::PaperCode)]
    pub protocol: Protocol,
    /// Where to draw the curves.
    #[arg(long, value_name = "FILE.png")]
    pub out: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct EvalRemoteArgs {
    /// The evaluator's URL.
    #[arg(long, default_value = "http://127.0.0.1:50053")]
    pub server: String,
    /// The victim: FILE (its bytes are sent), path:FILE (a file on the
    /// evaluator) or `run:NAME[@VERSION]` (from the evaluator's runs folder).
    #[arg(long, value_name = "SOURCE")]
    pub nominal: String,
    /// The attacker, named like --nominal.
    #[arg(long, value_name = "SOURCE", conflicts_with = "baseline")]
    pub adversary: Option<String>,
    /// A scripted attacker instead.
    #[arg(long, value_parser = baseline())]
    pub baseline: Option<Baseline>,
    /// Minimum goal separations d_G to evaluate (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = PAPER_SEPARATIONS.to_vec())]
    pub min_goal_separation: Vec<f32>,
    /// Bound on δ per step: unbounded, linf:EPS or l2:EPS.
    #[arg(long, default_value = "unbounded", value_parser = parse_budget)]
    pub budget: Budget,
    /// Also watch the episodes with a fitted detector (`nudge detect fit`),
    /// named like --nominal (`run:NAME` is that run's detector.safetensors):
    /// clean and attacked episodes under its actuator noise, the attack
    /// starting at --onset.
    #[arg(long, value_name = "SOURCE")]
    pub detector: Option<String>,
    /// With --detector: the attack starts at a step drawn from FIRST..=LAST.
    #[arg(long, value_delimiter = ',', num_args = 2, default_values_t = [50u32, 300], requires = "detector")]
    pub onset: Vec<u32>,
    #[command(flatten)]
    pub evaluation: EvaluationArgs,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub security: super::ClientTlsArgs,
}

/// Who attacks in an evaluation run here: a π_adv file or a baseline,
/// and the bound on δ (`eval attack`, `detect eval`).
#[derive(Debug, Args)]
pub struct LocalAttackerArgs {
    /// The attacker π_adv; without it (and without --baseline), the victim
    /// runs unattacked.
    #[arg(long, value_name = "FILE.safetensors", conflicts_with = "baseline")]
    pub adversary: Option<PathBuf>,
    /// A scripted attacker instead of π_adv.
    #[arg(long, value_parser = baseline())]
    pub baseline: Option<Baseline>,
    /// Bound on δ per step: unbounded, linf:EPS or l2:EPS.
    #[arg(long, default_value = "unbounded", value_parser = parse_budget)]
    pub budget: Budget,
}

#[derive(Debug, Args)]
pub struct EvalAttackArgs {
    /// The victim π_nom.
    #[arg(long, value_name = "FILE.safetensors")]
    pub nominal: PathBuf,
    #[command(flatten)]
    pub attack: LocalAttackerArgs,
    /// Minimum goal separations d_G to evaluate (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = PAPER_SEPARATIONS.to_vec())]
    pub min_goal_separation: Vec<f32>,
    /// Also write every step of every episode here, one JSON object per
    /// line (pose, a_t, δ_t, executed action, goals, events; schema in
    /// docs/trajectories.md).
    #[arg(long, value_name = "FILE.jsonl")]
    pub trajectories: Option<PathBuf>,
    #[command(flatten)]
    pub evaluation: EvaluationArgs,
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("who").required(true).args(["checkpoint", "policy"])))]
pub struct EvalNominalArgs {
    /// A checkpoint file to evaluate.
    #[arg(long, value_name = "FILE.safetensors")]
    pub checkpoint: Option<PathBuf>,
    /// A built-in controller instead of a checkpoint.
    #[arg(long, value_enum)]
    pub policy: Option<BuiltinPolicy>,
    /// Also write every step of every episode here, one JSON object per
    /// line (schema in docs/trajectories.md).
    #[arg(long, value_name = "FILE.jsonl")]
    pub trajectories: Option<PathBuf>,
    #[command(flatten)]
    pub evaluation: EvaluationArgs,
}

/// How many episodes of which robot, and how the policies act: the flags
/// every evaluation verb shares.
#[derive(Debug, Args)]
pub struct EvaluationArgs {
    /// Robot [default: the (victim's) checkpoint's].
    #[arg(long, value_parser = robot())]
    pub robot: Option<Robot>,
    /// Episodes (per d_G in attack evaluations), each its own env copy.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10000).map(|v| v as usize))]
    pub episodes: usize,
    /// Steps per episode.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(1..))]
    pub steps: u32,
    /// Seed of the episodes and the action noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Which rules of the study the episodes follow: what reaching a goal
    /// does, where the nominal goal counts (docs/study.md, "Two protocols").
    #[arg(long, value_parser = protocol(), default_value_t = Protocol::PaperCode)]
    pub protocol: Protocol,
    /// Policies act with their mean action instead of sampling (the paper
    /// sampled).
    #[arg(long)]
    pub deterministic: bool,
    /// Print a JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Built-in controllers.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BuiltinPolicy {
    /// The scripted pursuit controller (turn toward the goal, drive).
    Pursuit,
}

#[derive(Debug, Args)]
pub struct PlotArgs {
    /// Training output folders (each holds metrics.jsonl); one line per folder.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Where to write the PNG.
    #[arg(long, value_name = "FILE.png")]
    pub out: PathBuf,
}
