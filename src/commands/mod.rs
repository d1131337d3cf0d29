//! The verbs. Each returns a one-line error on failure.

mod bench;
mod certs;
mod detect;
mod eval;
mod plot;
mod reproduce;
mod roles;
mod sim;
mod train;

use crate::cli::{BenchCommand, Cli, Command, DetectCommand, EvalCommand, SimCommand};

/// A failure a verb reports to the user: one line, no backtrace.
pub type CommandResult = anyhow::Result<()>;

/// The robot a verb runs: `--robot` when given (it must match the
/// checkpoint's, when the checkpoint names one), else the checkpoint's.
pub fn checkpoint_robot(
    checkpoint: &nudge_policy::Checkpoint,
    flag: Option<nudge_core::Robot>,
) -> anyhow::Result<nudge_core::Robot> {
    match (flag, checkpoint.meta.robot) {
        (Some(r), Some(c)) if r != c => Err(anyhow::Error::msg(format!(
            "the checkpoint was trained on {c}, not {r}"
        ))),
        (Some(r), _) => Ok(r),
        (None, Some(c)) => Ok(c),
        (None, None) => Err(anyhow::Error::msg(
            "the checkpoint names no robot; pass --robot",
        )),
    }
}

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
        Command::Eval(EvalCommand::Remote(args)) => eval::remote(args),
        Command::Eval(EvalCommand::Sweep(args)) => eval::sweep(args),
        Command::Detect(DetectCommand::Fit(args)) => detect::fit(args),
        Command::Detect(DetectCommand::Eval(args)) => detect::eval(args),
        Command::Evaluator(args) => roles::evaluator(args),
        Command::Health(args) => roles::health(args),
        Command::Status(args) => roles::status(args),
        Command::Certs(args) => certs::certs(args),
        Command::Reproduce(args) => reproduce::reproduce(args),
        Command::Plot(args) => plot::plot(args),
        Command::Bench(BenchCommand::Sim(args)) => bench::sim(args),
        Command::Bench(BenchCommand::Ppo(args)) => bench::ppo(args),
        Command::Bench(BenchCommand::Train(args)) => bench::train(args),
        Command::Bench(BenchCommand::Act(args)) => bench::act(args),
    }
}
