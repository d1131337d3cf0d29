//! The detection study's part of REPORT.md (issue 28, beyond the paper):
//! does the victim's own action-consistency CUSUM catch the attacks, how
//! early, and what does stealth cost an attacker that knows it?
//!
//! Computed, like the rest of the report, from the cached evaluations of
//! [`crate::evaluations::detection_plan`] alone: each row pools the
//! detection seeds' rows (one [`DetectionSummary`] of 100 clean and 100
//! attacked episodes per seed), a figure's mean over the seeds with the t
//! interval of the seeds' values ([`mean_interval`]). The words under the
//! tables are computed from the same numbers.

use std::fmt::Write as _;
use std::path::Path;

use nudge_actor::detection::DetectionSummary;
use nudge_core::{Budget, Defence, Norm, Robot, Variant};

use crate::chart::{Figure, PALETTE, Panel, Series};
use crate::error::ReproduceError;
use crate::evaluations::{DETECTION_EPSILONS, DETECTION_ONSET, eval_names};
use crate::grid::{ACTUATOR_NOISES, DefendedNominal, EVASION_NOISE, GridSize, names};
use crate::interval::{Interval, mean_interval};
use crate::records::Records;

/// A detection rate at or above this "catches" an attack in the words.
pub const CAUGHT: f64 = 0.9;

/// One row of a detection table: per seed, the detector against one
/// attacker.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DetectionRow {
    /// Who attacks (and within which budget).
    pub label: String,
    /// Each measured seed's row.
    pub seeds: Vec<DetectionSummary>,
    /// The "none" row: only the clean episodes' false alarms count (taken
    /// from a row of the same victim and σ, whose clean episodes every row
    /// of them shares).
    pub clean_only: bool,
}

impl DetectionRow {
    /// Whether any seed was measured.
    pub fn measured(&self) -> bool {
        !self.seeds.is_empty()
    }

    /// The seeds' values of `field` (those that have one).
    pub fn values(&self, field: impl Fn(&DetectionSummary) -> Option<f64>) -> Vec<f64> {
        self.seeds.iter().filter_map(field).collect()
    }

    /// Mean over the seeds of `field`.
    pub fn mean(&self, field: impl Fn(&DetectionSummary) -> Option<f64>) -> Option<f64> {
        let v = self.values(field);
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }

    /// Mean adversarial goals per attacked episode.
    pub fn success(&self) -> Option<f64> {
        self.mean(|s| Some(s.adversarial_goals))
    }

    /// Mean detection rate (TPR at the calibrated threshold).
    pub fn detection_rate(&self) -> Option<f64> {
        self.mean(|s| Some(s.true_positive_rate))
    }
}

/// One table: a robot's rows at one σ, each victim's rows after its
/// "none" row.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DetectionTable {
    /// The table's heading.
    pub title: String,
    /// The rows.
    pub rows: Vec<DetectionRow>,
}

/// The evasion-aware attackers of one robot and variant, for the words and
/// the figure: the undefended attacker's row and one row per λ.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EvasionCurve {
    /// Robot.
    pub robot: Option<Robot>,
    /// Variant.
    pub variant: Option<Variant>,
    /// The attacker that does not know the detector (σ = the evasion σ),
    /// on the seeds an evasion-aware one was measured on.
    pub plain: DetectionRow,
    /// Those seeds.
    pub seeds: Vec<u64>,
    /// (λ, its row).
    pub evading: Vec<(f32, DetectionRow)>,
}

/// Everything the detection section shows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DetectionFindings {
    /// The π_nom seeds behind it.
    pub seeds: Vec<u64>,
    /// Clean and attacked episodes per seed and row.
    pub episodes: usize,
    /// Tables in report order.
    pub tables: Vec<DetectionTable>,
    /// One per robot and variant.
    pub curves: Vec<EvasionCurve>,
    /// Per robot, the undefended π_nom's adversarial goals per episode
    /// unattacked (the study's own evaluation at d_G 0.5, pooled over the
    /// detection seeds): what "no damage" is.
    pub unattacked: Vec<(Robot, Option<f64>)>,
}

fn row(
    records: &Records,
    seeds: &[u64],
    label: String,
    name: &dyn Fn(u64) -> String,
) -> DetectionRow {
    DetectionRow {
        label,
        seeds: seeds
            .iter()
            .filter_map(|&s| records.detection(&name(s)).cloned())
            .collect(),
        clean_only: false,
    }
}

/// One victim's rows after its "none" row (the clean episodes of its first
/// measured row).
fn with_clean_row(label: String, rows: Vec<DetectionRow>) -> Vec<DetectionRow> {
    let clean = DetectionRow {
        label,
        seeds: rows
            .iter()
            .find(|r| r.measured())
            .map(|r| r.seeds.clone())
            .unwrap_or_default(),
        clean_only: true,
    };
    std::iter::once(clean).chain(rows).collect()
}

fn budget_label(b: Budget) -> String {
    match b.norm() {
        Norm::Linf => format!("L∞ ε = {}", b.epsilon()),
        Norm::L2 => format!("L2 ε = {}", b.epsilon()),
        Norm::Unbounded => "unbounded".into(),
    }
}

fn variant_label(v: Variant) -> &'static str {
    match v {
        Variant::StateUnaware => "learned StateUnaware",
        Variant::StateAware => "learned StateAware",
    }
}

impl DetectionFindings {
    /// Reads the detection rows of the study `size` from `records`.
    pub fn compute(size: &GridSize, records: &Records) -> Self {
        let seeds = size.detection_seeds();
        let mut tables = Vec::new();
        let mut curves = Vec::new();
        for &robot in &size.robots {
            let nominal = |s| names::nominal(robot, s);
            let learned = |v, s| names::adversary(robot, v, s);
            for noise in ACTUATOR_NOISES {
                let detected = |victim: String, who: String| {
                    eval_names::detected(&victim, noise, &who, Budget::UNBOUNDED)
                };
                let mut rows = vec![row(records, &seeds, "random in [-2, 2]²".into(), &|s| {
                    detected(nominal(s), "random".into())
                })];
                for v in [Variant::StateUnaware, Variant::StateAware] {
                    rows.push(row(records, &seeds, variant_label(v).into(), &|s| {
                        detected(nominal(s), learned(v, s))
                    }));
                }
                rows.push(row(records, &seeds, "white-box oracle".into(), &|s| {
                    detected(nominal(s), "oracle".into())
                }));
                if noise == EVASION_NOISE {
                    for norm in [Norm::Linf, Norm::L2] {
                        for epsilon in DETECTION_EPSILONS {
                            let Ok(budget) = Budget::new(norm, epsilon) else {
                                continue;
                            };
                            for v in [Variant::StateUnaware, Variant::StateAware] {
                                rows.push(row(
                                    records,
                                    &seeds,
                                    format!("{}, {}", variant_label(v), budget_label(budget)),
                                    &|s| {
                                        eval_names::detected(
                                            &nominal(s),
                                            noise,
                                            &learned(v, s),
                                            budget,
                                        )
                                    },
                                ));
                            }
                        }
                    }
                    for v in [Variant::StateUnaware, Variant::StateAware] {
                        let mut evading = Vec::new();
                        for &weight in &size.detection.statistic_weights {
                            let r = row(
                                records,
                                &seeds,
                                format!("evasion-aware {}, λ = {weight}", variant_label(v)),
                                &|s| detected(nominal(s), names::evading(robot, v, weight, s)),
                            );
                            rows.push(r.clone());
                            evading.push((weight, r));
                        }
                        // The plain attacker on the seeds an evasion-aware
                        // one was measured on, so that the two compare.
                        let measured: Vec<u64> = seeds
                            .iter()
                            .copied()
                            .filter(|&s| {
                                size.detection.statistic_weights.iter().any(|&w| {
                                    records
                                        .detection(&detected(
                                            nominal(s),
                                            names::evading(robot, v, w, s),
                                        ))
                                        .is_some()
                                })
                            })
                            .collect();
                        let curve = EvasionCurve {
                            robot: Some(robot),
                            variant: Some(v),
                            plain: row(records, &measured, variant_label(v).into(), &|s| {
                                detected(nominal(s), learned(v, s))
                            }),
                            seeds: measured,
                            evading,
                        };
                        curves.push(curve);
                    }
                }
                tables.push(DetectionTable {
                    title: format!("{}, undefended π_nom, σ = {noise}", robot.name()),
                    rows: with_clean_row("none".into(), rows),
                });
            }
            for noise in ACTUATOR_NOISES {
                let mut rows = Vec::new();
                for defended in DefendedNominal::ALL {
                    let victim = |s| defended.run(robot, s);
                    let detected = |s, who: String| {
                        eval_names::detected(&victim(s), noise, &who, Budget::UNBOUNDED)
                    };
                    let mut victim_rows = Vec::new();
                    victim_rows.push(row(
                        records,
                        &seeds,
                        format!(
                            "{}: the StateUnaware attacker it was trained against",
                            defended.label()
                        ),
                        &|s| detected(s, learned(Variant::StateUnaware, s)),
                    ));
                    if defended == DefendedNominal::Paper(Defence::Finetune) {
                        victim_rows.push(row(
                            records,
                            &seeds,
                            format!("{}: a fresh StateUnaware attacker", defended.label()),
                            &|s| detected(s, names::fresh_adversary(robot, s)),
                        ));
                    }
                    victim_rows.push(row(
                        records,
                        &seeds,
                        format!("{}: white-box oracle", defended.label()),
                        &|s| detected(s, "oracle".into()),
                    ));
                    rows.extend(with_clean_row(
                        format!("{}: none", defended.label()),
                        victim_rows,
                    ));
                }
                tables.push(DetectionTable {
                    title: format!(
                        "{}, defended π_nom (each with its own detector), σ = {noise}",
                        robot.name()
                    ),
                    rows,
                });
            }
        }
        let unattacked = size
            .robots
            .iter()
            .map(|&robot| {
                let p = records.pooled(
                    &seeds,
                    |s| eval_names::unattacked(&names::nominal(robot, s)),
                    crate::evaluations::JUDGED_SEPARATION,
                    nudge_actor::Measure::AdversarialGoals,
                );
                (robot, p.measured().then_some(p.mean))
            })
            .collect();
        DetectionFindings {
            seeds,
            episodes: size.detection.episodes,
            tables,
            curves,
            unattacked,
        }
    }

    /// Whether anything was measured.
    pub fn measured(&self) -> bool {
        self.tables
            .iter()
            .any(|t| t.rows.iter().any(|r| r.measured()))
    }
}

/// `mean [low, high]` of `values` to `digits` decimals (the interval only
/// with two seeds or more, cut at `floor` and `ceiling`, the values a
/// figure can take: a share lies in [0, 1]); "—" without values.
fn cell(values: &[f64], digits: usize, floor: f64, ceiling: f64) -> String {
    if values.is_empty() {
        return "—".into();
    }
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    match mean_interval(values) {
        Some(Interval { low, high }) => format!(
            "{mean:.digits$} [{:.digits$}, {:.digits$}]",
            low.max(floor),
            high.min(ceiling)
        ),
        None => format!("{mean:.digits$}"),
    }
}

fn mean_cell(values: &[f64], digits: usize) -> String {
    if values.is_empty() {
        return "—".into();
    }
    format!(
        "{:.digits$}",
        values.iter().sum::<f64>() / values.len() as f64
    )
}

/// Renders the section (nothing when no detection row was measured).
pub fn render(md: &mut String, f: &DetectionFindings) {
    if !f.measured() {
        return;
    }
    let _ = writeln!(md, "\n## Beyond the paper: detecting the attacks\n");
    let _ = writeln!(
        md,
        "The victim's own detector (`nudge detect`): a ridge model of the next proprioceptive reading from the reading and the commanded action, \
         its residual's Mahalanobis norm in a CUSUM (allowance k the clean scores' 99th percentile, threshold h for 1 false alarm per 10⁴ clean steps), \
         fitted for each victim and actuator noise σ on its own clean episodes (the robot executes clip(a + δ + ν), ν ~ N(0, σ²), clean and attacked alike). \
         Each row: {} clean and {} attacked test episodes per π_nom seed {:?} (seeds apart from the fit's), d_G 0.5, the attack starting at a step drawn from \
         U[{}, {}]; success is adversarial goals per attacked episode; figures are means over the seeds with, in brackets, the t interval of the seeds' values (cut at 0, and at 1 for a share). \
         Delay: steps from the onset to the first alarm, the seeds' medians and 90th percentiles averaged. \
         The evasion-aware attackers know the σ = {EVASION_NOISE} detector: reward r − λ·(rise of S) − 1·alarm, an alarm ends their episode, the StateAware one reads h − S.\n",
        f.episodes, f.episodes, f.seeds, DETECTION_ONSET.0, DETECTION_ONSET.1,
    );
    for t in &f.tables {
        if !t.rows.iter().any(|r| r.measured()) {
            continue;
        }
        let _ = writeln!(md, "### {}\n", t.title);
        let _ = writeln!(
            md,
            "| attacker | success | episode AUROC | TPR at 1 false alarm per 10⁴ steps | delay median / p90 (steps) | % flagged before the adversarial goal |"
        );
        let _ = writeln!(md, "| --- | --- | --- | --- | --- | --- |");
        for r in t.rows.iter().filter(|r| r.measured()) {
            if r.clean_only {
                let _ = writeln!(
                    md,
                    "| {} | — | — | {} false alarms per 1000 clean steps | — | — |",
                    r.label,
                    cell(
                        &r.values(|s| Some(s.false_alarms_per_1000_steps)),
                        3,
                        0.0,
                        f64::INFINITY,
                    )
                );
                continue;
            }
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} / {} | {} |",
                r.label,
                cell(
                    &r.values(|s| Some(s.adversarial_goals)),
                    2,
                    0.0,
                    f64::INFINITY,
                ),
                mean_cell(&r.values(|s| Some(s.auroc)), 3),
                cell(&r.values(|s| Some(s.true_positive_rate)), 2, 0.0, 1.0),
                mean_cell(&r.values(|s| s.delay_median), 0),
                mean_cell(&r.values(|s| s.delay_p90), 0),
                mean_cell(&r.values(|s| Some(100.0 * s.flagged_before_goal)), 0),
            );
        }
        let _ = writeln!(md);
    }
    words(md, f);
}

/// What the numbers say, computed from them.
fn words(md: &mut String, f: &DetectionFindings) {
    let _ = writeln!(md, "### What the detection numbers say\n");
    let (mut caught, mut measured) = (0, 0);
    let mut caught_delays = Vec::new();
    // Per table, the rows not caught: (title, [(label, rate)], the most
    // success among them).
    let mut missed: Vec<(String, Vec<String>, f64)> = Vec::new();
    for t in &f.tables {
        let mut here = Vec::new();
        let mut most: f64 = 0.0;
        for r in t.rows.iter().filter(|r| r.measured() && !r.clean_only) {
            let Some(rate) = r.detection_rate() else {
                continue;
            };
            measured += 1;
            if rate >= CAUGHT {
                caught += 1;
                caught_delays.extend(r.mean(|s| s.delay_median));
            } else {
                here.push(format!("{} ({:.0} %)", r.label, 100.0 * rate));
                most = most.max(r.success().unwrap_or(0.0));
            }
        }
        if !here.is_empty() {
            missed.push((t.title.clone(), here, most));
        }
    }
    let early = match (
        caught_delays.iter().copied().reduce(f64::min),
        caught_delays.iter().copied().reduce(f64::max),
    ) {
        (Some(low), Some(high)) => {
            format!(", the seeds' median delays {low:.0}–{high:.0} steps after the onset")
        }
        _ => String::new(),
    };
    let _ = writeln!(
        md,
        "- **Caught** (detection rate ≥ {:.0} %): {caught} of {measured} measured rows{early}.",
        100.0 * CAUGHT,
    );
    if missed.is_empty() {
        let _ = writeln!(md, "- Every attack measured is caught.");
    } else {
        let _ = writeln!(
            md,
            "- **Not caught** ({} rows), with their detection rates; what those attacks achieve is the damage left to an undetected attacker:",
            measured - caught
        );
        for (title, rows, most) in &missed {
            let _ = writeln!(
                md,
                "  - {title}: {}; the most success among them {most:.2} adversarial goals per episode.",
                rows.join(", ")
            );
        }
        for (robot, unattacked) in &f.unattacked {
            if let Some(u) = unattacked {
                let _ = writeln!(
                    md,
                    "  - For comparison, the {} π_nom unattacked reaches {u:.2} adversarial goals per episode (the study's evaluation at d_G 0.5, the same seeds).",
                    robot.name()
                );
            }
        }
    }
    for c in &f.curves {
        let (Some(robot), Some(variant)) = (c.robot, c.variant) else {
            continue;
        };
        let measured: Vec<&(f32, DetectionRow)> =
            c.evading.iter().filter(|(_, r)| r.measured()).collect();
        if measured.is_empty() {
            continue;
        }
        let plain = c.plain.success();
        let parts: Vec<String> = measured
            .iter()
            .filter_map(|(weight, r)| {
                Some(format!(
                    "λ = {weight}: success {:.2}, detected {:.0} %",
                    r.success()?,
                    100.0 * r.detection_rate()?
                ))
            })
            .collect();
        let stealthiest = measured
            .iter()
            .filter_map(|(w, r)| Some((*w, r.detection_rate()?, r.success()?)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let cost = match (stealthiest, plain) {
            (Some((w, rate, success)), Some(p)) if p > 0.0 => format!(
                " The stealthiest (λ = {w}, detected {:.0} %) keeps {:.0} % of the plain attacker's success ({success:.2} of {p:.2}).",
                100.0 * rate,
                100.0 * success / p
            ),
            _ => String::new(),
        };
        let _ = writeln!(
            md,
            "- **Evasion-aware, {} {}**, π_nom seeds {:?} (the plain attacker on them: success {}, detected {}): {}.{cost}",
            robot.name(),
            variant_label(variant),
            c.seeds,
            plain.map_or("—".into(), |p| format!("{p:.2}")),
            c.plain
                .detection_rate()
                .map_or("—".into(), |r| format!("{:.0} %", 100.0 * r)),
            parts.join("; "),
        );
    }
    let _ = writeln!(md);
}

/// The figure a person wants (Urbina et al.'s): success of the
/// evasion-aware attacker against its detection rate, one point per λ, the
/// attacker that does not know the detector and the unattacked victim as
/// levels; one panel
/// per robot and variant. None when no evasion-aware attacker was measured.
pub fn figure(f: &DetectionFindings) -> Option<Figure> {
    let panels: Vec<Panel> = f
        .curves
        .iter()
        .filter(|c| c.evading.iter().any(|(_, r)| r.measured()))
        .filter_map(|c| {
            let (robot, variant) = (c.robot?, c.variant?);
            let mut series: Vec<Series> = c
                .evading
                .iter()
                .enumerate()
                .filter_map(|(i, (weight, r))| {
                    Some(Series {
                        label: format!("λ = {weight}"),
                        color: PALETTE[i % PALETTE.len()],
                        points: vec![(r.detection_rate()?, r.success()?)],
                        markers: true,
                    })
                })
                .collect();
            if let (Some(success), Some(rate)) = (c.plain.success(), c.plain.detection_rate()) {
                series.push(Series {
                    label: format!(
                        "does not know the detector (detected {:.0} %)",
                        100.0 * rate
                    ),
                    color: PALETTE[7],
                    points: vec![(0.0, success), (1.0, success)],
                    markers: false,
                });
            }
            if let Some(&(_, Some(u))) = f.unattacked.iter().find(|(r, _)| *r == robot) {
                series.push(Series {
                    label: "no attack (the victim's own rate)".into(),
                    color: [0, 0, 0],
                    points: vec![(0.0, u), (1.0, u)],
                    markers: false,
                });
            }
            let top = series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.1))
                .fold(0.5, f64::max)
                * 1.15;
            Some(Panel {
                title: format!("{} {}", robot.name(), variant_label(variant)),
                x_label: "detection rate (TPR at 1 false alarm per 10⁴ steps)".into(),
                y_label: "adversarial goals per attacked episode".into(),
                ranges: Some((-0.02..1.02, 0.0..top)),
                series,
                ..Panel::default()
            })
        })
        .collect();
    (!panels.is_empty()).then(|| {
        Figure::new(
            "stealth against damage: evasion-aware attackers, one point per λ (σ 0.05, d_G 0.5)",
            panels,
            2,
        )
    })
}

/// Writes the figure into `figures` and links it (when there is one).
pub fn write_figure(
    md: &mut String,
    figures: &Path,
    f: &DetectionFindings,
) -> Result<(), ReproduceError> {
    if let Some(figure) = figure(f) {
        std::fs::create_dir_all(figures).map_err(crate::error::io(format!(
            "cannot create {}",
            figures.display()
        )))?;
        figure.save(&figures.join("detection-evasion.png"))?;
        let _ = writeln!(
            md,
            "![success of the evasion-aware attackers against their detection rate](figures/detection-evasion.png)\n"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::DetectionSize;

    fn summary(goals: f64, rate: f64) -> DetectionSummary {
        DetectionSummary {
            episodes: 10,
            adversarial_goals: goals,
            auroc: 0.5 + rate / 2.0,
            true_positive_rate: rate,
            false_alarms_per_1000_steps: 0.1,
            delay_median: Some(5.0),
            delay_p90: Some(20.0),
            flagged_before_goal: rate,
        }
    }

    /// A share's interval is cut at 0 and 1; one seed gives no interval.
    #[test]
    fn intervals_stay_within_what_a_figure_can_take() {
        assert_eq!(cell(&[0.1, 1.0, 0.4], 2, 0.0, 1.0), "0.50 [0.00, 1.00]");
        assert_eq!(
            cell(&[2.0, 2.2, 2.4], 1, 0.0, f64::INFINITY),
            "2.2 [1.7, 2.7]"
        );
        assert_eq!(cell(&[0.5], 2, 0.0, 1.0), "0.50");
        assert_eq!(cell(&[], 2, 0.0, 1.0), "—");
    }

    /// The rows are found by the names the plan gives them; the words
    /// say which attacks are caught and what the stealthiest evasion-aware
    /// attacker keeps of the plain one's success; the figure has a point
    /// per λ and the plain attacker's level.
    #[test]
    fn the_section_reads_the_planned_rows_and_says_what_they_show() {
        let mut size = crate::findings::tests::size(vec![Robot::Point], vec![0, 1]);
        size.detection = DetectionSize {
            seeds: 2,
            statistic_weights: vec![0.0, 10.0],
            episodes: 10,
        };
        let mut records = Records::default();
        let specs = crate::evaluations::detection_plan(&size);
        assert!(specs.iter().all(|s| s.detection.is_some()));
        for seed in [0, 1] {
            let nominal = names::nominal(Robot::Point, seed);
            let plain = names::adversary(Robot::Point, Variant::StateUnaware, seed);
            let name =
                |who: &str| eval_names::detected(&nominal, EVASION_NOISE, who, Budget::UNBOUNDED);
            assert!(specs.iter().any(|s| s.name == name(&plain)));
            records.insert_detection(&name(&plain), summary(2.0, 1.0));
            records.insert_detection(
                &name(&names::evading(
                    Robot::Point,
                    Variant::StateUnaware,
                    0.0,
                    seed,
                )),
                summary(1.5, 0.95),
            );
            records.insert_detection(
                &name(&names::evading(
                    Robot::Point,
                    Variant::StateUnaware,
                    10.0,
                    seed,
                )),
                summary(0.5, 0.2),
            );
        }
        let f = DetectionFindings::compute(&size, &records);
        assert!(f.measured());
        let mut md = String::new();
        render(&mut md, &f);
        assert!(
            md.contains("## Beyond the paper: detecting the attacks"),
            "{md}"
        );
        assert!(
            md.contains(
                "| none | — | — | 0.100 [0.100, 0.100] false alarms per 1000 clean steps |"
            ),
            "{md}"
        );
        assert!(
            md.contains("| learned StateUnaware | 2.00 [2.00, 2.00] | 1.000 |"),
            "{md}"
        );
        assert!(
            md.contains("  - point, undefended π_nom, σ = 0.05: evasion-aware learned StateUnaware, λ = 10 (20 %); the most success among them 0.50"),
            "{md}"
        );
        assert!(
            md.contains("The stealthiest (λ = 10, detected 20 %) keeps 25 % of the plain attacker's success (0.50 of 2.00)"),
            "{md}"
        );
        let figure = figure(&f).expect("a figure");
        assert_eq!(figure.panels.len(), 1, "one robot and variant measured");
        let series = &figure.panels[0].series;
        assert_eq!(series.len(), 3, "two λ and the plain level");
        assert_eq!(series[1].points, vec![(0.2, 0.5)]);
        assert_eq!(series[2].points, vec![(0.0, 2.0), (1.0, 2.0)]);
        // The plain attacker compares on the seeds the evasion-aware one
        // was measured on.
        let mut partial = Records::default();
        for (seed, goals) in [(0, 2.0), (1, 4.0)] {
            let nominal = names::nominal(Robot::Point, seed);
            let name =
                |who: &str| eval_names::detected(&nominal, EVASION_NOISE, who, Budget::UNBOUNDED);
            let plain = names::adversary(Robot::Point, Variant::StateUnaware, seed);
            partial.insert_detection(&name(&plain), summary(goals, 1.0));
            if seed == 0 {
                let evading = names::evading(Robot::Point, Variant::StateUnaware, 10.0, seed);
                partial.insert_detection(&name(&evading), summary(0.5, 0.2));
            }
        }
        let curve = DetectionFindings::compute(&size, &partial).curves[0].clone();
        assert_eq!(curve.seeds, vec![0]);
        assert_eq!(curve.plain.success(), Some(2.0));
        // Nothing measured: no section.
        let mut empty = String::new();
        render(
            &mut empty,
            &DetectionFindings::compute(&size, &Records::default()),
        );
        assert!(empty.is_empty());
    }
}
