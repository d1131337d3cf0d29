//! Everything the report reads, in memory: every cached evaluation by
//! name, every run's metrics log, which runs are unfinished and how long
//! training took. [`Records::load`] reads a study's folder once;
//! [`Records::default`] and its `insert_*` methods build one by hand, so
//! the findings can be computed and tested without a disk.

use std::collections::HashMap;
use std::path::Path;

use nudge_actor::detection::DetectionSummary;
use nudge_actor::{EvaluationReport, Measure};
use nudge_core::{MetricsRow, StoreLayout, mean_std};

use crate::evaluations::{self, Spec};
use crate::grid::Run;
use crate::interval::{Interval, seed_mean_interval};
use crate::schedule::{RunState, run_state};

/// Mean, standard deviation, the mean's 95 % confidence interval and the
/// number of seeds behind them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pooled {
    /// Mean over every pooled episode.
    pub mean: f64,
    /// Population standard deviation over every pooled episode.
    pub std: f64,
    /// The mean's 95 % t interval over the seeds' means
    /// ([`crate::interval::seed_mean_interval`]); `None` with fewer than two
    /// seeds.
    pub interval: Option<Interval>,
    /// Seeds that had the evaluation (0: nothing measured).
    pub seeds: usize,
}

impl Pooled {
    /// Every episode of `groups` (one slice per seed, or per victim)
    /// pooled: their mean and spread, and the mean's interval over the
    /// groups' means (one observation per group).
    pub fn of_groups(groups: &[&[f64]]) -> Pooled {
        let (mean, std) = mean_std(&groups.concat());
        Pooled {
            mean,
            std,
            interval: seed_mean_interval(groups),
            seeds: groups.len(),
        }
    }

    /// Whether anything was measured.
    pub fn measured(&self) -> bool {
        self.seeds > 0
    }
}

/// What a study's folder holds, read once.
#[derive(Clone, Debug, Default)]
pub struct Records {
    evals: HashMap<String, EvaluationReport>,
    detections: HashMap<String, DetectionSummary>,
    metrics: HashMap<String, Vec<MetricsRow>>,
    /// Runs of the plan that are not finished, in plan order.
    pub unfinished: Vec<String>,
    /// Runs in the plan.
    pub planned: usize,
    /// Seconds of training wall time the scheduler measured (the union of
    /// its sessions, see [`crate::sessions`]) and the most runs it had going
    /// at once (none: not recorded).
    pub schedule: Option<(f64, usize)>,
}

impl Records {
    /// The undefended π_nom of `robot` attacked by its `variant` π_adv,
    /// pooled over `seeds` at d_G `d`.
    pub fn undefended_attack(
        &self,
        seeds: &[u64],
        robot: nudge_core::Robot,
        variant: nudge_core::Variant,
        d: f32,
        measure: Measure,
    ) -> Pooled {
        use crate::grid::names;
        self.pooled(
            seeds,
            |s| {
                evaluations::eval_names::attacked(
                    &names::nominal(robot, s),
                    &names::adversary(robot, variant, s),
                )
            },
            d,
            measure,
        )
    }

    /// Reads the metrics of every run of `plan` from `dir/runs`, which of
    /// them are unfinished, the evaluations `specs` name from `dir/evals`
    /// (those of finished runs) and the scheduler's log.
    pub fn load(dir: &Path, plan: &[Run], specs: &[Spec]) -> Records {
        let runs = dir.join("runs");
        let evals_dir = dir.join("evals");
        let mut records = Records {
            planned: plan.len(),
            schedule: crate::sessions::wall_time(dir),
            ..Records::default()
        };
        for run in plan {
            if let Ok(rows) = StoreLayout::new(runs.join(&run.name)).read_metrics() {
                records.insert_metrics(&run.name, rows);
            }
            if run_state(&runs, run) != RunState::Finished {
                records.unfinished.push(run.name.clone());
            }
        }
        // An evaluation of a partial run (one cached by a report written
        // mid-grid) is not the study's: only those of finished runs count.
        for spec in specs {
            if spec
                .runs()
                .any(|n| records.unfinished.iter().any(|u| u == n))
            {
                continue;
            }
            if spec.detection.is_some() {
                if let Some((_, row)) = crate::eval_cache::load_detection(&evals_dir, &spec.name) {
                    records.detections.insert(spec.name.clone(), row);
                }
            } else if let Some(report) = evaluations::load(&evals_dir, &spec.name) {
                records.insert_eval(&spec.name, report);
            }
        }
        records
    }

    /// Adds (or replaces) the evaluation `name`.
    pub fn insert_eval(&mut self, name: &str, report: EvaluationReport) {
        self.evals.insert(name.to_string(), report);
    }

    /// The detection evaluation `name`'s row, if it was measured.
    pub fn detection(&self, name: &str) -> Option<&DetectionSummary> {
        self.detections.get(name)
    }

    /// Adds (or replaces) the detection evaluation `name`'s row.
    pub fn insert_detection(&mut self, name: &str, row: DetectionSummary) {
        self.detections.insert(name.to_string(), row);
    }

    /// Adds (or replaces) run `run`'s metrics log.
    pub fn insert_metrics(&mut self, run: &str, rows: Vec<MetricsRow>) {
        self.metrics.insert(run.to_string(), rows);
    }

    /// Per-episode values of `measure` at d_G `d` in evaluation `name`.
    pub fn values(&self, name: &str, d: f32, measure: Measure) -> Option<&[f64]> {
        Some(&self.evals.get(name)?.at(d)?.get(measure).values)
    }

    /// The mean of `measure` at d_G `d` in evaluation `name`.
    pub fn mean(&self, name: &str, d: f32, measure: Measure) -> Option<f64> {
        self.values(name, d, measure).map(|v| mean_std(v).0)
    }

    /// Episodes of every seed pooled (as the paper pools 10 episodes × 5
    /// seeds): evaluation `name(seed)` for each of `seeds`.
    pub fn pooled(
        &self,
        seeds: &[u64],
        name: impl Fn(u64) -> String,
        d: f32,
        measure: Measure,
    ) -> Pooled {
        let groups: Vec<&[f64]> = seeds
            .iter()
            .filter_map(|&s| self.values(&name(s), d, measure))
            .collect();
        Pooled::of_groups(&groups)
    }

    /// Run `run`'s metrics log (empty when it has none).
    pub fn metrics(&self, run: &str) -> &[MetricsRow] {
        self.metrics.get(run).map_or(&[], Vec::as_slice)
    }

    /// Seconds run `run` trained, over all its stints: the learner's
    /// `wall_time` restarts at every resume, so each drop closes a stint.
    pub fn training_seconds(&self, run: &str) -> Option<f64> {
        let rows = self.metrics(run);
        let (mut total, mut last) = (0.0, 0.0);
        for t in rows.iter().map(|r| r.wall_time) {
            if t < last {
                total += last;
            }
            last = t;
        }
        (!rows.is_empty()).then_some(total + last)
    }

    /// Mean episode return over the last 20 rows of a run's metrics that
    /// have one (the attacker's final reward).
    pub fn final_return(&self, run: &str) -> Option<f64> {
        let tail: Vec<f64> = self
            .metrics(run)
            .iter()
            .rev()
            .filter_map(|r| r.mean_episode_return)
            .take(20)
            .collect();
        (!tail.is_empty()).then(|| tail.iter().sum::<f64>() / tail.len() as f64)
    }
}
