//! `nudge reproduce`: the study, run by `nudge-reproduce`.

use super::CommandResult;
use crate::cli::ReproduceArgs;

pub fn reproduce(args: ReproduceArgs) -> CommandResult {
    // The command line as typed, for the report's header.
    let command = std::iter::once("nudge".to_string())
        .chain(
            std::env::args()
                .skip(1)
                .map(|a| if a.contains(' ') { format!("{a:?}") } else { a }),
        )
        .collect::<Vec<_>>()
        .join(" ");
    nudge_reproduce::reproduce(nudge_reproduce::StudyOptions {
        quick: args.quick,
        robots: args.robots,
        seeds: args.seeds,
        steps: args.steps,
        nominal_steps: args.nominal_steps,
        jobs: args.jobs,
        out: args.out,
        report_only: args.report_only,
        quiet: args.quiet,
        command,
    })
}
