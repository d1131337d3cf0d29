//! The verbs. Each returns a one-line error on failure.

mod bench;
mod sim;

use crate::cli::{BenchCommand, Cli, Command, SimCommand};

/// A failure a verb reports to the user: one line, no backtrace.
pub type CommandResult = Result<(), String>;

/// Runs the parsed command.
pub fn run(cli: Cli) -> CommandResult {
    match cli.command {
        Command::Sim(SimCommand::Rollout(args)) => sim::rollout(args),
        Command::Sim(SimCommand::Render(args)) => sim::render(args),
        Command::Bench(BenchCommand::Sim(args)) => bench::sim(args),
    }
}
