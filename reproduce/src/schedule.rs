//! Runs the grid's training runs as child processes of this binary
//! (`nudge train --config`), as many at a time as asked (one per core),
//! each as soon as the runs it needs are finished. A run whose store
//! already holds a finished checkpoint is skipped and a partial one is
//! resumed, so a rerun after Ctrl-C or a crash picks up where it stopped.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use nudge_core::StoreLayout;
use nudge_policy::Checkpoint;

use super::grid::{Run, checkpoint};
use super::sessions::SessionLog;

/// Where a run stands on disk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunState {
    /// Never started.
    Fresh,
    /// A checkpoint after this many env steps, short of the job's.
    Partial(u64),
    /// Trained to its step budget.
    Finished,
}

/// Reads a run's state from its store.
pub fn run_state(runs: &Path, run: &Run) -> RunState {
    match Checkpoint::load(&checkpoint(runs, &run.name)) {
        Ok(c) => {
            let steps = nudge_learner::trained_env_steps(&c);
            if steps >= run.job.steps {
                RunState::Finished
            } else {
                RunState::Partial(steps)
            }
        }
        Err(_) => RunState::Fresh,
    }
}

/// The env steps in the last complete line of a run's metrics log.
fn logged_steps(store: &Path) -> u64 {
    StoreLayout::new(store)
        .last_metrics()
        .map_or(0, |row| row.env_steps)
}

struct Running {
    run: Run,
    child: Child,
    log: PathBuf,
}

/// Trains every run not yet finished, `parallel` at a time. Returns the
/// names of runs that failed (their dependants are skipped too).
///
/// `session` gets a line after every run that finishes, so that a session
/// stopped midway still counts its time up to then.
pub fn train_all(
    runs_dir: &Path,
    logs: &Path,
    plan: &[Run],
    parallel: usize,
    quiet: bool,
    session: &SessionLog,
) -> Result<Vec<String>, String> {
    std::fs::create_dir_all(logs).map_err(|e| format!("cannot create {}: {e}", logs.display()))?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find this binary: {e}"))?;
    let mut finished: HashSet<String> = HashSet::new();
    let mut failed: Vec<String> = Vec::new();
    let mut pending: Vec<Run> = Vec::new();
    for run in plan {
        if run_state(runs_dir, run) == RunState::Finished {
            finished.insert(run.name.clone());
        } else {
            pending.push(run.clone());
        }
    }
    // Stable: within a stage, the plan's order (robot, then seed).
    pending.sort_by_key(|r| r.stage);
    let total = plan.len();
    if !quiet {
        eprintln!(
            "reproduce: {} of {total} runs already trained, {} to go ({parallel} at a time)",
            finished.len(),
            pending.len()
        );
    }
    let mut running: Vec<Running> = Vec::new();
    let start = Instant::now();
    let mut last_line = Instant::now() - Duration::from_secs(60);
    loop {
        // Start what is ready.
        while running.len() < parallel.max(1) {
            let blocked: HashSet<&String> = failed.iter().collect();
            let Some(i) = pending.iter().position(|r| {
                r.needs.iter().all(|n| finished.contains(n))
                    && !r.needs.iter().any(|n| blocked.contains(n))
            }) else {
                break;
            };
            let run = pending.remove(i);
            let job_file = runs_dir.join(format!("{}.toml", run.name));
            let text = run.job.to_toml()?;
            std::fs::write(&job_file, text)
                .map_err(|e| format!("cannot write {}: {e}", job_file.display()))?;
            let resume = matches!(run_state(runs_dir, &run), RunState::Partial(_));
            let log = logs.join(format!("{}.log", run.name));
            let out = std::fs::File::create(&log)
                .map_err(|e| format!("cannot create {}: {e}", log.display()))?;
            let err = out.try_clone().map_err(|e| e.to_string())?;
            let mut cmd = Command::new(&exe);
            cmd.args(["train", "--quiet", "--config"]).arg(&job_file);
            if resume {
                cmd.arg("--resume");
            }
            let child = cmd
                .stdin(Stdio::null())
                .stdout(out)
                .stderr(err)
                .spawn()
                .map_err(|e| format!("cannot start {}: {e}", run.name))?;
            if !quiet {
                eprintln!(
                    "reproduce: {} {}",
                    if resume { "resuming" } else { "starting" },
                    run.name
                );
            }
            running.push(Running { run, child, log });
        }
        // Drop what can never start: a run that needs a failed one.
        let blocked: HashSet<String> = failed.iter().cloned().collect();
        let (dead, alive): (Vec<Run>, Vec<Run>) = pending
            .into_iter()
            .partition(|r| r.needs.iter().any(|n| blocked.contains(n)));
        pending = alive;
        for r in dead {
            failed.push(r.name);
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
        let mut still = Vec::new();
        for mut r in running {
            match r.child.try_wait() {
                Ok(Some(status)) => {
                    let ok = status.success() && run_state(runs_dir, &r.run) == RunState::Finished;
                    if ok {
                        finished.insert(r.run.name.clone());
                        if let Err(e) = session.touch() {
                            eprintln!("reproduce: {e}");
                        }
                        if !quiet {
                            eprintln!(
                                "reproduce: finished {} ({}/{total} runs, {:.0} min in)",
                                r.run.name,
                                finished.len(),
                                start.elapsed().as_secs_f64() / 60.0
                            );
                        }
                    } else {
                        eprintln!(
                            "reproduce: {} failed ({status}); see {}",
                            r.run.name,
                            r.log.display()
                        );
                        failed.push(r.run.name.clone());
                    }
                }
                Ok(None) => still.push(r),
                Err(e) => return Err(format!("waiting for {}: {e}", r.run.name)),
            }
        }
        running = still;
        if !quiet && last_line.elapsed() > Duration::from_secs(30) {
            last_line = Instant::now();
            let parts: Vec<String> = running
                .iter()
                .map(|r| {
                    let steps = logged_steps(r.run.job.store.as_deref().unwrap_or(Path::new(".")));
                    format!(
                        "{} {:.0}%",
                        r.run.name,
                        100.0 * steps as f64 / r.run.job.steps.max(1) as f64
                    )
                })
                .collect();
            eprintln!(
                "reproduce: {}/{total} runs done, {:.0} min in; running: {}",
                finished.len(),
                start.elapsed().as_secs_f64() / 60.0,
                parts.join(", ")
            );
        }
    }
    Ok(failed)
}
