//! The scheduler's log of its training sessions, `DIR/schedule.jsonl`, and
//! the study's training wall time read back from it.
//!
//! A full grid is trained over many sessions, most of them stopped before
//! they end (a session of work ends, the machine is needed), and sometimes
//! by two `reproduce` processes side by side (one per robot). So a session
//! writes a line when it starts, after every run it finishes and when it
//! ends, each line giving its start (Unix seconds) and its length so far:
//! a stopped session still counts up to its last finished run. The wall
//! time is the union of the sessions' intervals, so sessions that ran at
//! the same time are counted once, and "at a time" is the most runs the
//! sessions had going together.
//!
//! Lines of the older format (`{"seconds", "jobs"}`, written once at a
//! session's end) are read as sessions of their own that overlapped no
//! other.

use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use crate::error::{ReproduceError, io, record};

/// The log's file name in the study's folder.
pub const SCHEDULE_LOG: &str = "schedule.jsonl";

/// One line of the log.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct Line {
    /// When the session started (Unix seconds); absent in the older format.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    started: Option<f64>,
    /// The session's length so far (s).
    seconds: f64,
    /// Runs it trains at a time.
    jobs: usize,
}

/// A running session's entry in the log.
pub struct SessionLog {
    path: PathBuf,
    started: f64,
    clock: Instant,
    jobs: usize,
}

impl SessionLog {
    /// Starts a session of `jobs` runs at a time in `dir` and writes its
    /// first line.
    pub fn start(dir: &Path, jobs: usize) -> Result<Self, ReproduceError> {
        let started = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_err(|e| ReproduceError::Invalid(format!("the clock is before 1970: {e}")))?
            .as_secs_f64();
        let log = SessionLog {
            path: dir.join(SCHEDULE_LOG),
            started,
            clock: Instant::now(),
            jobs,
        };
        log.touch()?;
        Ok(log)
    }

    /// Appends the session's length so far.
    pub fn touch(&self) -> Result<(), ReproduceError> {
        use std::io::Write as _;
        let line = Line {
            started: Some(self.started),
            seconds: self.clock.elapsed().as_secs_f64(),
            jobs: self.jobs,
        };
        let text = serde_json::to_string(&line).map_err(record("a session line"))? + "\n";
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.path)
            .and_then(|mut f| f.write_all(text.as_bytes()))
            .map_err(io(format!("cannot write {}", self.path.display())))?;
        Ok(())
    }
}

/// The training wall time of every session logged in `dir` (s) and the
/// most runs trained at once; `None` for a study with no log.
pub fn wall_time(dir: &Path) -> Option<(f64, usize)> {
    let text = std::fs::read_to_string(dir.join(SCHEDULE_LOG)).ok()?;
    let lines: Vec<Line> = text
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    (!lines.is_empty()).then(|| union_of(&lines))
}

/// Wall time and most runs at once of the sessions in `lines`.
fn union_of(lines: &[Line]) -> (f64, usize) {
    // Each session's interval: its last (longest) line. Older lines stand
    // alone.
    let mut sessions: Vec<(f64, f64, usize)> = Vec::new();
    let (mut alone_seconds, mut alone_jobs) = (0.0, 0);
    for line in lines {
        match line.started {
            None => {
                alone_seconds += line.seconds;
                alone_jobs = alone_jobs.max(line.jobs);
            }
            Some(start) => {
                let end = start + line.seconds.max(0.0);
                match sessions.iter_mut().find(|s| s.0 == start) {
                    Some(s) => {
                        s.1 = s.1.max(end);
                        s.2 = s.2.max(line.jobs);
                    }
                    None => sessions.push((start, end, line.jobs)),
                }
            }
        }
    }
    // Sweep the starts and ends in time order: the union's length, and the
    // most jobs going at one instant (an end before a start at a tie, so
    // sessions that only touch do not add up).
    let mut events: Vec<(f64, i64)> = Vec::with_capacity(sessions.len() * 2);
    for &(start, end, jobs) in &sessions {
        events.push((start, jobs as i64));
        events.push((end, -(jobs as i64)));
    }
    events.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let (mut covered, mut going, mut most, mut since) = (0.0, 0i64, 0i64, 0.0);
    for (t, change) in events {
        if going > 0 {
            covered += t - since;
        }
        going += change;
        most = most.max(going);
        since = t;
    }
    (
        covered + alone_seconds,
        (most as usize).max(alone_jobs).max(1),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(started: Option<f64>, seconds: f64, jobs: usize) -> Line {
        Line {
            started,
            seconds,
            jobs,
        }
    }

    #[test]
    fn a_session_counts_up_to_its_last_line() {
        let lines = [
            line(Some(1000.0), 0.0, 2),
            line(Some(1000.0), 300.0, 2),
            line(Some(1000.0), 900.0, 2),
        ];
        assert_eq!(union_of(&lines), (900.0, 2));
    }

    #[test]
    fn sessions_side_by_side_count_once_and_add_their_jobs() {
        // 0..600 with 1 job, 300..1200 with 1 job: 1200 s, 2 at a time.
        let lines = [line(Some(0.0), 600.0, 1), line(Some(300.0), 900.0, 1)];
        assert_eq!(union_of(&lines), (1200.0, 2));
    }

    #[test]
    fn sessions_apart_add_up_and_touching_ones_do_not_stack_jobs() {
        let lines = [
            line(Some(0.0), 100.0, 2),
            line(Some(100.0), 50.0, 2),
            line(Some(1000.0), 10.0, 1),
        ];
        assert_eq!(union_of(&lines), (160.0, 2));
    }

    #[test]
    fn older_lines_are_sessions_of_their_own() {
        let lines = [line(None, 700.0, 2), line(Some(0.0), 100.0, 1)];
        assert_eq!(union_of(&lines), (800.0, 2));
    }

    #[test]
    fn the_log_is_written_as_the_session_goes_and_read_back() {
        let dir = std::env::temp_dir().join(format!("nudge-sessions-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let log = SessionLog::start(&dir, 3).expect("start");
        log.touch().expect("touch");
        let text = std::fs::read_to_string(dir.join(SCHEDULE_LOG)).expect("log");
        assert_eq!(text.lines().count(), 2);
        let (seconds, jobs) = wall_time(&dir).expect("a wall time");
        assert!((0.0..60.0).contains(&seconds), "{seconds}");
        assert_eq!(jobs, 3);
        // An older line beside it still reads.
        std::fs::write(
            dir.join(SCHEDULE_LOG),
            text + "{\"seconds\":5.0,\"jobs\":1}\n",
        )
        .expect("write");
        let (with_older, _) = wall_time(&dir).expect("a wall time");
        assert!((with_older - seconds - 5.0).abs() < 1e-9);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
