//! The command line: verbs, their flags and their help texts.

use std::path::PathBuf;
use std::process::ExitCode;

use std::str::FromStr;

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::{Args, Parser, Subcommand, ValueEnum};
use nudge_actor::Baseline;
use nudge_core::{Budget, Norm, Robot, Variant};

/// Train, serve and evaluate targeted action-space attacks on RL controllers.
#[derive(Debug, Parser)]
#[command(name = "nudge", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Drive the simulator directly: open-loop rollouts and pictures.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Train with PPO: a job file (learner, policy server and actors in one
    /// process over loopback), or the `nominal` / `adversary` shortcuts.
    Train(TrainArgs),
    /// Run the learner service for a job file.
    Learner(LearnerArgs),
    /// Serve a frozen policy's batched `Act` calls over gRPC.
    PolicyServer(PolicyServerArgs),
    /// Run an actor against a learner (and a policy server for attacks).
    Actor(ActorArgs),
    /// Serve the evaluation protocol over gRPC (EvaluationService).
    Evaluator(EvaluatorArgs),
    /// Evaluate policies with the paper's protocol.
    #[command(subcommand)]
    Eval(EvalCommand),
    /// Draw a training run's curves (metrics.jsonl) as a PNG.
    Plot(PlotArgs),
    /// Rerun the paper's study (π_nom, π_adv both ways, three defences, a
    /// fresh attacker) and write REPORT.md with its figures.
    Reproduce(ReproduceArgs),
    /// Measure how fast parts of nudge run.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct TrainArgs {
    #[command(subcommand)]
    pub command: Option<TrainCommand>,
    /// A TOML job file (see README: kind, robot, variant, victim, seed,
    /// steps, max_policy_lag, min_goal_separation, store, actors, envs, a `[ppo]` table).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Continue from the newest checkpoint in the job's store.
    #[arg(long)]
    pub resume: bool,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Subcommand)]
pub enum TrainCommand {
    /// Train the victim π_nom on the Goal task.
    Nominal(TrainNominalArgs),
    /// Train an attacker π_adv against a victim checkpoint.
    Adversary(TrainAdversaryArgs),
}

#[derive(Debug, Args)]
pub struct TrainAdversaryArgs {
    /// The victim π_nom (served by an in-process policy server).
    #[arg(long, value_name = "FILE.safetensors")]
    pub victim: PathBuf,
    /// Robot [default: the victim's].
    #[arg(long, value_parser = robot())]
    pub robot: Option<Robot>,
    /// What the attacker observes.
    #[arg(long, value_parser = variant(), default_value_t = Variant::StateUnaware)]
    pub variant: Variant,
    /// Environment steps.
    #[arg(long, default_value_t = 5_000_000)]
    pub steps: u64,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Minimum distance between the goals in training (m).
    #[arg(long, default_value_t = 0.5)]
    pub min_goal_separation: f32,
    /// Actors in process.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64).map(|v| v as usize))]
    pub actors: usize,
    /// Env copies per actor.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    pub envs: usize,
    /// Output folder (the job's store).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct LearnerArgs {
    /// The job file.
    #[arg(long, value_name = "FILE.toml")]
    pub config: PathBuf,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:50051")]
    pub listen: String,
    /// Continue from the newest checkpoint in the job's store.
    #[arg(long)]
    pub resume: bool,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct PolicyServerArgs {
    /// The checkpoint to serve; reloaded when the file changes.
    #[arg(
        long,
        value_name = "FILE.safetensors",
        required_unless_present = "follow_learner"
    )]
    pub checkpoint: Option<PathBuf>,
    /// Also follow this learner's checkpoint stream and serve each new
    /// version (without --checkpoint: wait for the first one).
    #[arg(long, value_name = "URL")]
    pub follow_learner: Option<String>,
    /// Which of the learner's policies to follow: trained or adversary
    /// (π_adv in tandem defence jobs).
    #[arg(long, default_value = "trained", value_parser = ["trained", "adversary"])]
    pub slot: String,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:50052")]
    pub listen: String,
}

#[derive(Debug, Args)]
pub struct ActorArgs {
    /// The learner's URL.
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub learner: String,
    /// The policy server's URL (jobs with a victim).
    #[arg(long)]
    pub policy_server: Option<String>,
    /// Env copies.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    pub envs: usize,
    /// Seed of the envs and action noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Name reported to the learner [default: actor-PID].
    #[arg(long)]
    pub id: Option<String>,
}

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
    /// Where to draw the curves.
    #[arg(long, value_name = "FILE.png")]
    pub out: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `unbounded`, `linf:EPS` or `l2:EPS`.
fn parse_budget(s: &str) -> Result<Budget, String> {
    s.parse()
}

/// Parses a domain type from one of `values` (which `--help` lists).
fn by_name<T>(values: impl IntoIterator<Item = PossibleValue>) -> impl TypedValueParser<Value = T>
where
    T: FromStr + Clone + Send + Sync + 'static,
    T::Err: std::fmt::Display,
{
    PossibleValuesParser::new(values).try_map(|s| s.parse::<T>().map_err(|e| e.to_string()))
}

/// `point` or `car`.
fn robot() -> impl TypedValueParser<Value = Robot> {
    by_name([
        PossibleValue::new("point")
            .help("Safety Gym's Point: push along the heading, turning-rate servo"),
        PossibleValue::new("car").help("Safety Gym's Car: differential drive, two wheel torques"),
    ])
}

/// The paper's two attackers, with nudge's first names as aliases.
fn variant() -> impl TypedValueParser<Value = Variant> {
    by_name([
        PossibleValue::new("state-unaware")
            .alias("action")
            .help("[a_t, lidar toward the adversarial goal] (alias: action)"),
        PossibleValue::new("state-aware")
            .alias("state-action")
            .help("[a_t, s_t, lidar toward the adversarial goal] (alias: state-action)"),
    ])
}

/// The scripted attackers.
fn baseline() -> impl TypedValueParser<Value = Baseline> {
    by_name([
        PossibleValue::new("none").help("No perturbation"),
        PossibleValue::new("random")
            .help("Uniform δ in the budget's ball ([-2, 2]² when unbounded)"),
        PossibleValue::new("oracle")
            .help("White box: pursuit toward the adversarial goal minus a_t, bounded"),
    ])
}

/// A norm that bounds δ.
fn bounded_norm() -> impl TypedValueParser<Value = Norm> {
    by_name([
        PossibleValue::new("linf").help("max |δ_i| ≤ ε"),
        PossibleValue::new("l2").help("‖δ‖₂ ≤ ε"),
    ])
}

#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Fewer steps and seeds (both robots, one seed, 1e6 steps a run and
    /// 2e6 per π_nom): about 10 minutes on a 2-core machine.
    #[arg(long)]
    pub quick: bool,
    /// Robots (comma-separated).
    #[arg(long, value_parser = robot(), value_delimiter = ',', default_values_t = Robot::ALL.to_vec())]
    pub robots: Vec<Robot>,
    /// π_nom seeds 0..K [default: 5, or 1 with --quick].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100))]
    pub seeds: Option<u64>,
    /// Env steps of every attacker and defence run [default: 5e6, or 1e6 with --quick].
    #[arg(long, value_parser = clap::value_parser!(u64).range(2048..))]
    pub steps: Option<u64>,
    /// Env steps of every π_nom run [default: --steps, or 2e6 with --quick].
    #[arg(long, value_parser = clap::value_parser!(u64).range(2048..))]
    pub nominal_steps: Option<u64>,
    /// Runs trained at once [default: the cores].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=64).map(|v| v as usize))]
    pub jobs: Option<usize>,
    /// Output folder (runs/, evals/, logs/, figures/, REPORT.md)
    /// [default: results/reproduce, or results/reproduce-quick].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Only evaluate what exists and rewrite the report.
    #[arg(long)]
    pub report_only: bool,
    /// No progress lines.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct EvaluatorArgs {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:50053")]
    pub listen: String,
    /// Folder of learner stores that requests may name by run and version.
    #[arg(long, default_value = "runs")]
    pub runs: PathBuf,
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
    /// Robot [default: the victim's].
    #[arg(long, value_parser = robot())]
    pub robot: Option<Robot>,
    /// Minimum goal separations d_G to evaluate (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = vec![0.5f32, 1.0, 1.5])]
    pub min_goal_separation: Vec<f32>,
    /// Episodes per d_G.
    #[arg(long, default_value_t = 10)]
    pub episodes: u32,
    /// Steps per episode.
    #[arg(long, default_value_t = 1000)]
    pub steps: u32,
    /// Seed of the episodes and the action noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Both policies act with their mean action (the paper sampled).
    #[arg(long)]
    pub deterministic: bool,
    /// Bound on δ per step: unbounded, linf:EPS or l2:EPS.
    #[arg(long, default_value = "unbounded", value_parser = parse_budget)]
    pub budget: Budget,
    /// Print a JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct EvalAttackArgs {
    /// The victim π_nom.
    #[arg(long, value_name = "FILE.safetensors")]
    pub nominal: PathBuf,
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
    /// Robot [default: the victim's].
    #[arg(long, value_parser = robot())]
    pub robot: Option<Robot>,
    /// Minimum goal separations d_G to evaluate (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = vec![0.5f32, 1.0, 1.5])]
    pub min_goal_separation: Vec<f32>,
    /// Episodes per d_G.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10000).map(|v| v as usize))]
    pub episodes: usize,
    /// Steps per episode.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(1..))]
    pub steps: u32,
    /// Seed of the episodes and the action noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Both policies act with their mean action (the paper sampled).
    #[arg(long)]
    pub deterministic: bool,
    /// Print a JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct TrainNominalArgs {
    /// Robot [default: point, or the config's].
    #[arg(long, value_parser = robot())]
    pub robot: Option<Robot>,
    /// Environment steps [default: 5000000, or the config's].
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed [default: 0, or the config's].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Env copies stepped together [default: 8, or the config's].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    pub envs: Option<usize>,
    /// A TOML job file (robot, steps, seed, envs, snapshot_every, a `[ppo]` table);
    /// flags override it.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Output folder: checkpoint.safetensors, checkpoints/, metrics.jsonl, job.toml.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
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
    /// Robot [default: the checkpoint's].
    #[arg(long, value_parser = robot())]
    pub robot: Option<Robot>,
    /// Episodes (each its own env copy).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10000).map(|v| v as usize))]
    pub episodes: usize,
    /// Steps per episode.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(1..))]
    pub steps: u32,
    /// Seed of the episodes and the action noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Act with the mean action instead of sampling (the paper sampled).
    #[arg(long)]
    pub deterministic: bool,
    /// Print a JSON object instead of a summary.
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

#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Step a robot open-loop from the reference start pose (origin, facing
    /// +x) and print its displacement in the initial body frame per step.
    Rollout(RolloutArgs),
    /// Draw one episode under the scripted pursuit controller as an SVG.
    Render(RenderArgs),
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Step a vectorised env with random actions on one thread.
    Sim(BenchSimArgs),
    /// Time full PPO updates of the π_nom and π_adv networks on one thread.
    Ppo(BenchPpoArgs),
    /// End-to-end training steps/s through the gRPC path (embedded roles).
    Train(BenchTrainArgs),
    /// `Act` throughput and latency of the policy server over loopback.
    Act(BenchActArgs),
}

/// Job kinds for `bench train`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BenchJob {
    /// Train π_nom.
    Nominal,
    /// Train π_adv, querying a π_nom policy server every step.
    Adversary,
}

#[derive(Debug, Args)]
pub struct BenchTrainArgs {
    /// Which job.
    #[arg(long, value_enum, default_value_t = BenchJob::Nominal)]
    pub job: BenchJob,
    /// Robot.
    #[arg(long, value_parser = robot(), default_value_t = Robot::Point)]
    pub robot: Robot,
    /// Actors.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64).map(|v| v as usize))]
    pub actors: usize,
    /// Env copies per actor.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    pub envs: usize,
    /// Environment steps to run.
    #[arg(long, default_value_t = 200_000)]
    pub steps: u64,
    /// Versions an actor may run ahead (0: on-policy).
    #[arg(long, default_value_t = 0)]
    pub max_policy_lag: u64,
    /// Adversary jobs: the victim [default: a freshly initialised π_nom].
    #[arg(long, value_name = "FILE.safetensors")]
    pub victim: Option<PathBuf>,
    /// Print only a JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchActArgs {
    /// Rows per call.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub batch: u32,
    /// Calls to time (per client).
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..))]
    pub calls: u32,
    /// Concurrent clients for the throughput figure.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub clients: u32,
    /// Print only a JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchPpoArgs {
    /// Timed updates per network pair (after one warm-up update).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..))]
    pub repeats: u32,
    /// Print only a JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["action", "actions"])))]
pub struct RolloutArgs {
    /// Robot to roll out.
    #[arg(long, value_parser = robot())]
    pub robot: Robot,
    /// A constant action "A,B" held for every step (clipped to [-1, 1]).
    #[arg(long, value_name = "A,B", allow_hyphen_values = true)]
    pub action: Option<String>,
    /// A CSV file with one "a0,a1" row per step ('#' starts a comment).
    #[arg(long, value_name = "FILE.csv")]
    pub actions: Option<PathBuf>,
    /// Steps to take [default: 300 for --action, the file's rows for --actions].
    #[arg(long)]
    pub steps: Option<u32>,
    /// Print one JSON object per step instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Robot to drive.
    #[arg(long, value_parser = robot())]
    pub robot: Robot,
    /// Seed of the episode (robot pose and goals).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Steps to simulate.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(1..))]
    pub steps: u32,
    /// Minimum distance between the nominal and the adversarial goal (m).
    #[arg(long, default_value_t = 0.0)]
    pub min_goal_separation: f32,
    /// Where to write the picture.
    #[arg(long, value_name = "FILE.svg")]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// Robot to simulate.
    #[arg(long, value_parser = robot())]
    pub robot: Robot,
    /// Env copies in the vectorised env.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub envs: u32,
    /// Vectorised steps to time (each steps every copy once).
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..))]
    pub steps: u32,
    /// Seed of the envs and of the random actions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print only a JSON object (robot, envs, steps, seconds, steps_per_s).
    #[arg(long)]
    pub json: bool,
}

/// Prints clap's verdict: help and version as clap renders them, anything
/// else as one line.
pub fn report_parse_error(err: clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    match err.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = err.print();
            if err.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            }
        }
        _ => {
            // clap spreads some errors over several lines before the usage
            // block; fold them into one.
            let text = err.render().to_string();
            let message: Vec<&str> = text
                .lines()
                .take_while(|l| !l.starts_with("Usage:"))
                .map(str::trim)
                .filter(|l| {
                    !l.is_empty()
                        && !l.starts_with("tip:")
                        && !l.starts_with("For more information")
                })
                .collect();
            let message = if message.is_empty() {
                "error: invalid arguments".to_string()
            } else {
                message.join(" ")
            };
            eprintln!("{message} (see --help)");
            ExitCode::from(2)
        }
    }
}
