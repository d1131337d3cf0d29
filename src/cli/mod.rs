//! The command line: verbs, their flags and their help texts. The flags
//! of each family of verbs live in their own file; this one holds the verbs
//! and turns clap's errors into one line.

mod bench;
mod detect;
mod eval;
mod security;
mod train;
mod values;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub use bench::*;
pub use detect::*;
pub use eval::*;
pub use security::*;
pub use train::*;

/// Train, serve and evaluate targeted action-space attacks on RL controllers.
#[derive(Debug, Parser)]
#[command(name = "nudge", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// How log lines are written on stderr: text (a timestamp, the level,
    /// the fields) or json (one object per line, for log collectors).
    /// RUST_LOG picks what is logged [default: info for the learner,
    /// policy-server, actor and evaluator, warn for the other verbs].
    #[arg(long, global = true, value_enum, default_value = "text")]
    pub log_format: LogFormat,
}

/// How log lines are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// `TIMESTAMP LEVEL target: message fields`.
    Text,
    /// One JSON object per line: `timestamp`, `level`, `fields` (with
    /// `message`), `target`, `span`.
    Json,
}

impl Command {
    /// Whether the verb runs a long-lived service, whose info-level
    /// events (job loaded, progress, actors joining, evaluations) are
    /// worth a log by default.
    pub fn is_service(&self) -> bool {
        matches!(
            self,
            Command::Learner(_)
                | Command::PolicyServer(_)
                | Command::Actor(_)
                | Command::Evaluator(_)
        )
    }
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
    /// Ask a server's gRPC health service: exit 0 when it is SERVING, 1
    /// otherwise (for probes of images without a shell).
    Health(HealthArgs),
    /// A learner's progress: version, env steps, actors and their leases,
    /// refusals.
    Status(StatusArgs),
    /// Write development TLS certificates (a CA, one per server name, one
    /// for clients) and a random token.
    Certs(CertsArgs),
    /// Evaluate policies with the paper's protocol.
    #[command(subcommand)]
    Eval(EvalCommand),
    /// Detect action-space attacks from the victim's own sensors: fit a
    /// detector, measure it against an attacker.
    #[command(subcommand)]
    Detect(DetectCommand),
    /// Draw a training run's curves (metrics.jsonl) as a PNG.
    Plot(PlotArgs),
    /// Rerun the paper's study (π_nom, π_adv both ways, three defences, a
    /// fresh attacker) and write REPORT.md with its figures.
    Reproduce(ReproduceArgs),
    /// Measure how fast parts of nudge run.
    #[command(subcommand)]
    Bench(BenchCommand),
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
            crate::output::errln!("{message} (see --help)");
            ExitCode::from(2)
        }
    }
}
