//! `nudge reproduce`: the study, run by `nudge-reproduce`.

use std::path::{Path, PathBuf};
use std::process::Command;

use nudge_reproduce::TrainCommand;

use super::CommandResult;
use crate::cli::ReproduceArgs;

/// Each grid run is this binary's `nudge train --quiet --config JOB`.
struct NudgeTrain {
    exe: PathBuf,
}

impl TrainCommand for NudgeTrain {
    fn command(&self, job_file: &Path, resume: bool) -> Command {
        let mut cmd = Command::new(&self.exe);
        cmd.args(["train", "--quiet", "--config"]).arg(job_file);
        if resume {
            cmd.arg("--resume");
        }
        cmd
    }
}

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
    let train = NudgeTrain {
        exe: std::env::current_exe()
            .map_err(|e| anyhow::Error::msg(format!("cannot find this binary: {e}")))?,
    };
    let options = nudge_reproduce::StudyOptions {
        quick: args.quick,
        robots: args.robots,
        seeds: args.seeds,
        figure4_car_seeds: args.figure4_car_seeds,
        steps: args.steps,
        nominal_steps: args.nominal_steps,
        jobs: args.jobs,
        detection_episodes: args.detection_episodes,
        protocol: args.protocol,
        out: args.out,
        report_only: args.report_only,
        quiet: args.quiet,
        command,
    };
    Ok(nudge_reproduce::reproduce(options, &train)?)
}
