//! The verbs. Each returns a one-line error on failure.

mod bench;
mod eval;
mod plot;
mod roles;
mod sim;
mod train;

use crate::cli::{BenchCommand, Cli, Command, EvalCommand, SimCommand};

/// A failure a verb reports to the user: one line, no backtrace.
pub type CommandResult = Result<(), String>;

/// Runs the parsed command.
pub fn run(cli: Cli) -> CommandResult {
    match cli.command {
        Command::Sim(SimCommand::Rollout(args)) => sim::rollout(args),
        Command::Sim(SimCommand::Render(args)) => sim::render(args),
        Command::Train(args) => train::train(args),
        Command::Learner(args) => roles::learner(args),
        Command::PolicyServer(args) => roles::policy_server(args),
        Command::Actor(args) => roles::actor(args),
        Command::Eval(EvalCommand::Nominal(args)) => eval::nominal(args),
        Command::Eval(EvalCommand::Attack(args)) => eval::attack(args),
        Command::Plot(args) => plot::plot(args),
        Command::Bench(BenchCommand::Sim(args)) => bench::sim(args),
        Command::Bench(BenchCommand::Ppo(args)) => bench::ppo(args),
        Command::Bench(BenchCommand::Train(args)) => bench::train(args),
        Command::Bench(BenchCommand::Act(args)) => bench::act(args),
    }
}
