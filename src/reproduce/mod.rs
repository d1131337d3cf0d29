//! `nudge reproduce`: the paper's whole study in one command. Trains the
//! grid ([`grid`]) through `nudge train` in parallel child processes
//! ([`schedule`]), evaluates everything through the one attack protocol
//! ([`evaluations`]), and writes `DIR/REPORT.md` with its figures
//! ([`report`]), with the per-seed figures that explain it
//! ([`diagnosis`]). A rerun skips finished runs and evaluations.

pub mod diagnosis;
pub mod evaluations;
pub mod grid;
pub mod report;
pub mod schedule;

use std::time::Instant;

use crate::cli::ReproduceArgs;
use crate::commands::CommandResult;

/// `--quick`: both robots, one seed, short runs (about 10 minutes here).
const QUICK_STEPS: u64 = 1_000_000;
const QUICK_NOMINAL_STEPS: u64 = 2_000_000;

pub fn reproduce(args: ReproduceArgs) -> CommandResult {
    let robots = args.robots.clone();
    let seeds = args.seeds.unwrap_or(if args.quick { 1 } else { 5 });
    let steps = args
        .steps
        .unwrap_or(if args.quick { QUICK_STEPS } else { 5_000_000 });
    let nominal_steps = args.nominal_steps.unwrap_or(if args.quick {
        QUICK_NOMINAL_STEPS.max(steps)
    } else {
        steps
    });
    let size = grid::GridSize {
        robots,
        seeds: (0..seeds).collect(),
        nominal_steps,
        steps,
    };
    let out = args.out.clone().unwrap_or_else(|| {
        std::path::PathBuf::from(if args.quick {
            "results/reproduce-quick"
        } else {
            "results/reproduce"
        })
    });
    let runs = out.join("runs");
    std::fs::create_dir_all(&runs).map_err(|e| format!("cannot create {}: {e}", runs.display()))?;
    let plan = grid::plan(&size, &runs)?;
    let parallel = args.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(2)
    });
    let start = Instant::now();
    let mut failed = if args.report_only {
        Vec::new()
    } else {
        schedule::train_all(&runs, &out.join("logs"), &plan, parallel, args.quiet)?
    };
    let specs = evaluations::plan(&size);
    let missing =
        evaluations::evaluate_all(&specs, &runs, &out.join("evals"), parallel, args.quiet)?;
    if !args.quiet && !missing.is_empty() {
        eprintln!(
            "reproduce: {} evaluations could not run (their runs are missing)",
            missing.len()
        );
    }
    failed.extend(
        missing
            .into_iter()
            .filter_map(|m| m.split(':').next().map(|s| s.to_string()))
            .take(20),
    );
    let command = std::iter::once("nudge".to_string())
        .chain(
            std::env::args()
                .skip(1)
                .map(|a| if a.contains(' ') { format!("{a:?}") } else { a }),
        )
        .collect::<Vec<_>>()
        .join(" ");
    // The command that trained the grid, kept for later --report-only runs.
    let command_file = out.join("command.txt");
    let command = if args.report_only {
        std::fs::read_to_string(&command_file)
            .map(|c| c.trim().to_string())
            .unwrap_or(command)
    } else {
        let _ = std::fs::write(&command_file, &command);
        command
    };
    report::write(
        &out,
        &report::ReportContext {
            size: &size,
            command,
            failed,
        },
    )?;
    println!(
        "wrote {} ({} runs, {:.1} min)",
        out.join("REPORT.md").display(),
        plan.len(),
        start.elapsed().as_secs_f64() / 60.0
    );
    Ok(())
}
