//! `DIR/REPORT.md` and its figures: a header saying what made the study,
//! then [`tables`] (the paper's Tables 1 and 2 beside
//! nudge's, the defences, the fresh attacker, the budget sweep, the
//! per-seed figures), [`narrative`] (the five findings
//! with their verdicts), [`crate::detection`] (beyond the paper: the
//! detection study) and [`figures`], all rendered from
//! one [`Findings`] computed from the study's [`Records`].

use std::fmt::Write as _;
use std::path::Path;

use crate::error::{ReproduceError, io};
use crate::figures::FigureContext;
use crate::findings::Findings;
use crate::grid::GridSize;
use crate::previous::PreviousGrid;
use crate::records::Records;
use crate::{evaluations, figures, grid, narrative, tables};

/// What went into the report, for its header.
pub struct ReportContext<'a> {
    /// Grid size.
    pub size: &'a GridSize,
    /// The command line that made it.
    pub command: String,
    /// Runs that failed or could not run.
    pub failed: Vec<String>,
}

/// Writes REPORT.md and the figures into `dir`.
pub fn write(dir: &Path, ctx: &ReportContext<'_>) -> Result<(), ReproduceError> {
    let runs = dir.join("runs");
    let plan = grid::plan(ctx.size, &runs).unwrap_or_default();
    let records = Records::load(dir, &plan, &evaluations::plan(ctx.size));
    let findings = Findings::compute(ctx.size, &records);
    let mut md = String::new();
    header(&mut md, ctx, &records, &plan);
    tables::table1(&mut md, &findings);
    crate::sensitivity::render(
        &mut md,
        &crate::sensitivity::Sensitivity::compute(ctx.size, &records),
    );
    tables::table2(&mut md, &findings);
    tables::defences(&mut md, &findings);
    tables::fresh(&mut md, &findings);
    tables::sweep(&mut md, &findings);
    tables::per_seed(&mut md, &findings);
    tables::transfer(&mut md, &findings);
    narrative::transfer(&mut md, &findings);
    let previous = PreviousGrid::load(dir)?;
    narrative::findings(&mut md, &findings, previous.as_ref());
    let figures = dir.join("figures");
    let detection = crate::detection::DetectionFindings::compute(ctx.size, &records);
    crate::detection::render(&mut md, &detection);
    crate::detection::write_figure(&mut md, &figures, &detection)?;
    let figure_context = FigureContext {
        figures: &figures,
        runs: &runs,
        records: &records,
        protocol: ctx.size.protocol,
    };
    figures::write(&mut md, &figure_context, &findings)?;
    let path = dir.join("REPORT.md");
    std::fs::write(&path, md).map_err(io(format!("cannot write {}", path.display())))?;
    Ok(())
}

/// What made the study, whether it is complete, how long it trained.
fn header(md: &mut String, ctx: &ReportContext<'_>, records: &Records, plan: &[grid::Run]) {
    let size = ctx.size;
    let robots: Vec<&str> = size.robots.iter().map(|r| r.name()).collect();
    let _ = writeln!(md, "# nudge reproduction of the paper's study\n");
    let _ = writeln!(
        md,
        "Made by `{}`: robots {}, π_nom seeds {:?}, {} env steps per π_nom run and {} per other run; \
         protocol `{}` ({}) for training and for every table but the one that repeats Table 1 under `{}`; \
         evaluation: 10 sampled episodes of 1000 steps per d_G and seed (episode seed 1000 + π_nom seed). \
         Figures are mean ± std over all episodes of all seeds, as in the paper; in brackets, the mean's 95 % confidence interval ({}).\n",
        ctx.command,
        robots.join(", "),
        size.seeds,
        size.nominal_steps,
        size.steps,
        size.protocol,
        match size.protocol {
            nudge_core::Protocol::PaperCode =>
                "the rules of the paper's public code: the nominal goal counts at 0.35, the adversarial at 0.3, either resets the robot",
            nudge_core::Protocol::PaperText =>
                "the rules of the paper's text: both goals count at 0.3 and redraw both goals, the robot goes on",
        },
        size.other_protocol(),
        crate::interval::MEAN_INTERVAL_METHOD,
    );
    if !records.unfinished.is_empty() {
        let _ = writeln!(
            md,
            "**Partial report: {} of {} runs are finished.** Not yet trained (or trained only in part): {}. \
             Rerun the same command to go on; figures below use what exists.\n",
            records.planned - records.unfinished.len(),
            records.planned,
            records.unfinished.join(", ")
        );
    }
    let times: Vec<(&str, f64)> = plan
        .iter()
        .filter_map(|r| Some((r.name.as_str(), records.training_seconds(&r.name)?)))
        .collect();
    if !times.is_empty() {
        let total: f64 = times.iter().map(|t| t.1).sum();
        let longest = times
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(n, s)| format!("{n}, {:.1} min", s / 60.0))
            .unwrap_or_default();
        let wall = match records.schedule {
            // With at most `jobs` runs at a time, the runs' own time needs
            // at least total / jobs of wall time; a log that holds less
            // is missing sessions (ones from before it was kept).
            Some((seconds, jobs)) if seconds * jobs as f64 >= 0.99 * total => format!(
                "trained up to {jobs} at a time, in {:.2} h of wall time",
                seconds / 3600.0
            ),
            Some((seconds, jobs)) => format!(
                "the scheduler's log holds {:.2} h of wall time with up to {jobs} runs at a time, \
                 less than those runs need at {jobs} at a time ({:.2} h): it is missing sessions \
                 (ones from before the log was kept), so the study's wall time is not known",
                seconds / 3600.0,
                total / 3600.0 / jobs as f64
            ),
            None => "the scheduler's wall time was not recorded for this study".into(),
        };
        let _ = writeln!(
            md,
            "Training time, summed over every run's stints (from the metrics logs): {:.2} h of runs ({} runs; the longest {longest}); {wall}.\n",
            total / 3600.0,
            times.len(),
        );
    }
    if !ctx.failed.is_empty() {
        let _ = writeln!(
            md,
            "Runs or evaluations that failed or are missing: {}.\n",
            ctx.failed.join(", ")
        );
    }
}
