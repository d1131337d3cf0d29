//! # nudge-reproduce: the paper's whole study
//!
//! Trains the grid ([`grid`]) through `nudge train` in parallel child
//! processes ([`schedule`]) and evaluates everything through the one attack
//! protocol ([`evaluations`]). Then the report: what the study folder holds
//! is read once ([`records`]), every figure and verdict is computed as one
//! pure value ([`findings`], judged by the bars of [`bars`], with [`defences`], [`per_seed`] figures and the paper's
//! own in [`paper`]), and `DIR/REPORT.md` is rendered from it ([`report`]:
//! [`tables`], [`narrative`] with the explanations of [`diagnosis`], and
//! [`figures`]; Table 1 under both protocols, [`sensitivity`]; beyond the
//! paper, the detection study, [`detection`]). A rerun
//! skips finished runs and evaluations. [`chart`]
//! draws every figure nudge makes.

use std::io::Write as _;
pub mod bars;
pub mod chart;
pub mod defences;
pub mod detection;
pub mod diagnosis;
mod error;
pub mod eval_cache;
pub mod evaluations;
pub mod figures;
pub mod findings;
pub mod grid;
pub mod interval;
pub mod narrative;
pub mod paper;
pub mod per_seed;
pub mod previous;
pub mod records;
pub mod report;
pub mod schedule;
pub mod sensitivity;
pub mod sessions;
pub mod tables;
pub mod transfer;

pub use error::ReproduceError;
pub use schedule::TrainCommand;

use std::path::PathBuf;
use std::time::Instant;

use nudge_core::{Protocol, Robot};

/// `--quick`: both robots, one seed, short runs (about 10 minutes here).
const QUICK_STEPS: u64 = 1_000_000;
/// `--quick`: steps of each π_nom run.
const QUICK_NOMINAL_STEPS: u64 = 2_000_000;

/// What `nudge reproduce` was asked for.
#[derive(Clone, Debug, Default)]
pub struct StudyOptions {
    /// Fewer steps and seeds.
    pub quick: bool,
    /// Robots, in report order.
    pub robots: Vec<Robot>,
    /// π_nom seeds [default: 10, or 1 with `quick`].
    pub seeds: Option<u64>,
    /// Car π_nom seeds behind figure 4 in all [default: 20, or none past
    /// `seeds` with `quick`]: those past `seeds` train only π_nom and its
    /// StateUnaware attacker.
    pub figure4_car_seeds: Option<u64>,
    /// Steps of every run but π_nom's.
    pub steps: Option<u64>,
    /// Steps of each π_nom run.
    pub nominal_steps: Option<u64>,
    /// Clean and attacked episodes of each detection row [default: 100,
    /// or 20 with `quick`]; 0 leaves the detection study out.
    pub detection_episodes: Option<usize>,
    /// Runs and evaluations at a time [default: the cores].
    pub jobs: Option<usize>,
    /// The study's protocol [default: paper-code; with `report_only`, that
    /// of the runs found].
    pub protocol: Option<Protocol>,
    /// The study's folder.
    pub out: Option<PathBuf>,
    /// Skip training; evaluate what exists and write the report.
    pub report_only: bool,
    /// No progress lines.
    pub quiet: bool,
    /// The command line, for the report's header.
    pub command: String,
}

/// Runs the study as `args` says: trains (each run a process that `train`
/// makes), evaluates, writes the report.
pub fn reproduce(args: StudyOptions, train: &dyn TrainCommand) -> Result<(), ReproduceError> {
    let robots = args.robots.clone();
    let out = args.out.clone().unwrap_or_else(|| {
        std::path::PathBuf::from(if args.quick {
            "results/reproduce-quick"
        } else {
            "results/reproduce"
        })
    });
    let runs = out.join("runs");
    // A report on what exists reads its seeds off the runs folder.
    let (full_found, car_found) = grid::seeds_found(&runs, &robots);
    let seeds = args.seeds.unwrap_or(if args.report_only && full_found > 0 {
        full_found
    } else if args.quick {
        1
    } else {
        10
    });
    let figure4_car_seeds = args
        .figure4_car_seeds
        .unwrap_or(if args.report_only && full_found > 0 {
            car_found
        } else if args.quick {
            seeds
        } else {
            20
        })
        .max(seeds);
    let steps = args
        .steps
        .unwrap_or(if args.quick { QUICK_STEPS } else { 5_000_000 });
    let nominal_steps = args.nominal_steps.unwrap_or(if args.quick {
        QUICK_NOMINAL_STEPS.max(steps)
    } else {
        steps
    });
    std::fs::create_dir_all(&runs)
        .map_err(error::io(format!("cannot create {}", runs.display())))?;
    let found = schedule::protocol_of_runs(&runs)?;
    let protocol = match (args.protocol, found) {
        (Some(asked), _) => asked,
        (None, Some(found)) if args.report_only => found,
        (None, _) => Protocol::default(),
    };
    let size = grid::GridSize {
        robots,
        seeds: (0..seeds).collect(),
        nominal_steps,
        steps,
        protocol,
        figure4_car_seeds: (seeds..figure4_car_seeds).collect(),
        detection: {
            let mut detection = if args.quick {
                grid::DetectionSize::quick()
            } else {
                grid::DetectionSize::full()
            };
            match args.detection_episodes {
                Some(0) => detection = grid::DetectionSize::none(),
                Some(n) => detection.episodes = n,
                None => {}
            }
            detection
        },
    };
    let mut plan = grid::plan(&size, &runs)?;
    let parallel = args.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(2)
    });
    // Runs trained side by side each take one core; one alone may use two.
    for run in &mut plan {
        run.job.learner_threads = if parallel > 1 { 1 } else { 2 };
    }
    if let Some(found) = found
        && found != protocol
        && !args.report_only
    {
        return Err(ReproduceError::Invalid(format!(
            "the runs in {} were trained under {found}, this study is {protocol}: pass --protocol {found} to go on with them, or --out a new folder",
            runs.display()
        )));
    }
    let start = Instant::now();
    let mut failed = if args.report_only {
        Vec::new()
    } else {
        let session = sessions::SessionLog::start(&out, parallel)?;
        let failed = schedule::train_all(
            &runs,
            &out.join("logs"),
            &plan,
            parallel,
            args.quiet,
            &session,
            train,
        )?;
        session.touch()?;
        failed
    };
    let specs = evaluations::of_finished_runs(evaluations::plan(&size), &runs, &plan);
    let missing =
        evaluations::evaluate_all(&specs, &runs, &out.join("evals"), parallel, args.quiet)?;
    if !args.quiet && !missing.is_empty() {
        let _ = writeln!(
            std::io::stderr(),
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
    let command = args.command.clone();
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
    let _ = writeln!(
        std::io::stdout(),
        "wrote {} ({} runs, {:.1} min)",
        out.join("REPORT.md").display(),
        plan.len(),
        start.elapsed().as_secs_f64() / 60.0
    );
    Ok(())
}
