//! Runs the grid's training runs as child processes of this binary
//! (`nudge train --config`), as many at a time as asked (one per core),
//! each as soon as the runs it needs are finished. A run whose store
//! already holds a finished checkpoint is skipped and a partial one is
//! resumed, so a rerun after Ctrl-C or a crash picks up where it stopped.

use std::collections::HashSet;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use nudge_core::{Protocol, StoreLayout};
use nudge_policy::Checkpoint;

use super::grid::{Run, checkpoint};
use super::sessions::SessionLog;
use crate::error::{ReproduceError, io};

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

/// The protocol the runs under `runs` were trained by, read from each
/// run's job file; `None` when there are none. Runs of two protocols in one
/// folder are refused: they make no one study.
pub fn protocol_of_runs(runs: &Path) -> Result<Option<Protocol>, ReproduceError> {
    let Ok(entries) = std::fs::read_dir(runs) else {
        return Ok(None);
    };
    let mut found: Option<(Protocol, String)> = None;
    let mut names: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    names.sort();
    for dir in names {
        let file = StoreLayout::new(&dir).job_file();
        if !file.exists() {
            continue;
        }
        let job = nudge_learner::JobConfig::load(&file)?;
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        match &found {
            None => found = Some((job.protocol, name)),
            Some((p, first)) if *p != job.protocol => {
                return Err(ReproduceError::Invalid(format!(
                    "{} holds runs of two protocols ({first}: {p}, {name}: {}); one study is one protocol",
                    runs.display(),
                    job.protocol
                )));
            }
            Some(_) => {}
        }
    }
    Ok(found.map(|(p, _)| p))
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

/// How the scheduler starts one training run as a process of its own. The
/// binary implements it (`nudge train --quiet --config JOB [--resume]`):
/// this library names the contract instead of assuming a command line.
pub trait TrainCommand {
    /// The command that trains the job in `job_file`, resuming its store
    /// when `resume`; its output goes to the run's log.
    fn command(&self, job_file: &Path, resume: bool) -> Command;
}

/// Trains every run not yet finished, `parallel` at a time, each by the
/// process `train` makes. Returns the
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
    train: &dyn TrainCommand,
) -> Result<Vec<String>, ReproduceError> {
    std::fs::create_dir_all(logs).map_err(io(format!("cannot create {}", logs.display())))?;
    let mut s = Scheduler {
        runs_dir,
        logs,
        quiet,
        total: plan.len(),
        finished: HashSet::new(),
        failed: Vec::new(),
        pending: Vec::new(),
        running: Vec::new(),
        start: Instant::now(),
    };
    for run in plan {
        if run_state(runs_dir, run) == RunState::Finished {
            s.finished.insert(run.name.clone());
        } else {
            s.pending.push(run.clone());
        }
    }
    // Stable: within a stage, the plan's order (robot, then seed).
    s.pending.sort_by_key(|r| r.stage);
    if !quiet {
        let _ = writeln!(
            std::io::stderr(),
            "reproduce: {} of {} runs already trained, {} to go ({parallel} at a time)",
            s.finished.len(),
            s.total,
            s.pending.len()
        );
    }
    let mut last_line = Instant::now() - Duration::from_secs(60);
    loop {
        while s.running.len() < parallel.max(1) && s.start_next(train)? {}
        s.drop_blocked();
        if s.running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
        s.reap(session)?;
        if !quiet && last_line.elapsed() > Duration::from_secs(30) {
            last_line = Instant::now();
            let _ = writeln!(std::io::stderr(), "{}", s.progress_line());
        }
    }
    Ok(s.failed)
}

/// The scheduler's state while it trains.
struct Scheduler<'a> {
    runs_dir: &'a Path,
    logs: &'a Path,
    quiet: bool,
    /// Runs in the plan.
    total: usize,
    finished: HashSet<String>,
    /// Runs that failed, and those that needed them.
    failed: Vec<String>,
    /// Runs not started, in the order to start them.
    pending: Vec<Run>,
    running: Vec<Running>,
    start: Instant,
}

impl Scheduler<'_> {
    /// Starts the first pending run whose needs are all finished; false
    /// when none is ready.
    fn start_next(&mut self, train: &dyn TrainCommand) -> Result<bool, ReproduceError> {
        let ready = self.pending.iter().position(|r| {
            r.needs.iter().all(|n| self.finished.contains(n))
                && !r.needs.iter().any(|n| self.failed.contains(n))
        });
        let Some(i) = ready else {
            return Ok(false);
        };
        let run = self.pending.remove(i);
        if let Some(detector) = &run.detector {
            // An evasion-aware attacker knows its victim's detector: fitted
            // here (seconds) from the finished victim, once.
            match detector.ensure(self.runs_dir) {
                Ok(fitted) => {
                    if fitted && !self.quiet {
                        let _ = writeln!(
                            std::io::stderr(),
                            "reproduce: fitted {}",
                            detector.path(self.runs_dir).display()
                        );
                    }
                }
                Err(e) => {
                    let _ = writeln!(
                        std::io::stderr(),
                        "reproduce: {} cannot start: {e}",
                        run.name
                    );
                    self.failed.push(run.name.clone());
                    return Ok(true);
                }
            }
        }
        let job_file = self.runs_dir.join(format!("{}.toml", run.name));
        let text = run.job.to_toml()?;
        std::fs::write(&job_file, text)
            .map_err(io(format!("cannot write {}", job_file.display())))?;
        let resume = matches!(run_state(self.runs_dir, &run), RunState::Partial(_));
        let log = self.logs.join(format!("{}.log", run.name));
        let out =
            std::fs::File::create(&log).map_err(io(format!("cannot create {}", log.display())))?;
        let err = out
            .try_clone()
            .map_err(io(format!("cannot share {}", log.display())))?;
        let child = train
            .command(&job_file, resume)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .map_err(io(format!("cannot start {}", run.name)))?;
        if !self.quiet {
            let _ = writeln!(
                std::io::stderr(),
                "reproduce: {} {}",
                if resume { "resuming" } else { "starting" },
                run.name
            );
        }
        self.running.push(Running { run, child, log });
        Ok(true)
    }

    /// Drops what can never start: a run that needs a failed one.
    fn drop_blocked(&mut self) {
        let (dead, alive): (Vec<Run>, Vec<Run>) = std::mem::take(&mut self.pending)
            .into_iter()
            .partition(|r| r.needs.iter().any(|n| self.failed.contains(n)));
        self.pending = alive;
        self.failed.extend(dead.into_iter().map(|r| r.name));
    }

    /// Takes the runs that ended: finished (a line in `session`) or failed.
    fn reap(&mut self, session: &SessionLog) -> Result<(), ReproduceError> {
        let mut still = Vec::new();
        for mut r in std::mem::take(&mut self.running) {
            let status = match r.child.try_wait() {
                Ok(Some(status)) => status,
                Ok(None) => {
                    still.push(r);
                    continue;
                }
                Err(e) => return Err(io(format!("waiting for {}", r.run.name))(e).into()),
            };
            if status.success() && run_state(self.runs_dir, &r.run) == RunState::Finished {
                self.finished.insert(r.run.name.clone());
                if let Err(e) = session.touch() {
                    let _ = writeln!(std::io::stderr(), "reproduce: {e}");
                }
                if !self.quiet {
                    let _ = writeln!(
                        std::io::stderr(),
                        "reproduce: finished {} ({}/{} runs, {:.0} min in)",
                        r.run.name,
                        self.finished.len(),
                        self.total,
                        self.start.elapsed().as_secs_f64() / 60.0
                    );
                }
            } else {
                let _ = writeln!(
                    std::io::stderr(),
                    "reproduce: {} failed ({status}); see {}",
                    r.run.name,
                    r.log.display()
                );
                self.failed.push(r.run.name.clone());
            }
        }
        self.running = still;
        Ok(())
    }

    /// Where the grid is: runs done, and each running one's share.
    fn progress_line(&self) -> String {
        let parts: Vec<String> = self
            .running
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
        format!(
            "reproduce: {}/{} runs done, {:.0} min in; running: {}",
            self.finished.len(),
            self.total,
            self.start.elapsed().as_secs_f64() / 60.0,
            parts.join(", ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nudge_learner::JobConfig;

    fn write_job(runs: &Path, name: &str, protocol: Protocol) {
        let job = JobConfig {
            job_id: name.into(),
            protocol,
            store: Some(runs.join(name)),
            ..JobConfig::default()
        };
        let file = StoreLayout::new(runs.join(name)).job_file();
        std::fs::create_dir_all(file.parent().unwrap()).unwrap();
        std::fs::write(file, job.to_toml().unwrap()).unwrap();
    }

    /// A study reads its protocol off its runs' job files, and refuses a
    /// folder that mixes two.
    #[test]
    fn the_runs_name_their_protocol_and_two_make_no_study() {
        let runs = std::env::temp_dir().join(format!("nudge-protocols-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&runs);
        assert_eq!(protocol_of_runs(&runs).unwrap(), None, "no folder yet");
        write_job(&runs, "a", Protocol::PaperText);
        write_job(&runs, "b", Protocol::PaperText);
        assert_eq!(protocol_of_runs(&runs).unwrap(), Some(Protocol::PaperText));
        write_job(&runs, "c", Protocol::PaperCode);
        let e = protocol_of_runs(&runs).unwrap_err().to_string();
        assert!(
            e.contains("two protocols") && e.contains("c: paper-code"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&runs);
    }
}
