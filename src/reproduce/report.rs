//! `DIR/REPORT.md` and its figures: the paper's Tables 1 and 2 with nudge's
//! figures beside them, the five findings each with a verdict computed from
//! the numbers, the defences side by side, the budget sweep, and PNG
//! pictures (training curves, extreme actions against the attacker's
//! reward, defence curves, attack success against ε, one attacked episode).

use std::fmt::Write as _;
use std::path::Path;

use nudge_actor::Measure;
use nudge_core::{Budget, Defence, Metric, MetricsRow, Robot, StoreLayout, Variant};

use super::evaluations::{eval_names, load, sweep_budgets};
use super::grid::{GridSize, checkpoint, names};
use crate::chart::{PALETTE, Panel, Series, render};

/// The paper's Table 1 (mean, std): [d_G index][goal: 0 adversary, 1 nominal]
/// [column: Point StateAware, Point StateUnaware, Car StateAware, Car StateUnaware].
const PAPER_TABLE1: [[[(f64, f64); 4]; 2]; 3] = [
    [
        [(6.22, 5.29), (11.12, 4.52), (1.46, 1.90), (5.46, 5.53)],
        [(2.66, 2.90), (0.78, 1.08), (3.62, 3.36), (4.74, 4.40)],
    ],
    [
        [(5.88, 5.26), (11.28, 4.31), (1.52, 2.10), (5.20, 5.76)],
        [(2.32, 2.85), (0.50, 1.04), (3.12, 3.27), (4.54, 4.22)],
    ],
    [
        [(5.30, 5.17), (11.30, 4.04), (1.32, 1.75), (4.76, 4.04)],
        [(1.84, 2.58), (0.58, 0.90), (3.26, 3.42), (3.92, 5.57)],
    ],
];

/// The paper's Table 2: [d_G index] → (adversary attacked undefended,
/// adversary attacked finetuned, nominal attacked undefended, nominal
/// attacked finetuned, nominal unattacked undefended, nominal unattacked
/// finetuned), each (mean, std).
const PAPER_TABLE2: [[(f64, f64); 6]; 3] = [
    [
        (10.82, 3.01),
        (6.04, 4.89),
        (0.96, 0.848),
        (5.72, 4.61),
        (11.5, 1.97),
        (9.44, 3.21),
    ],
    [
        (10.6, 3.35),
        (5.68, 4.74),
        (0.80, 1.10),
        (5.48, 4.31),
        (11.3, 2.01),
        (9.18, 3.12),
    ],
    [
        (10.1, 3.17),
        (5.10, 4.64),
        (0.66, 0.84),
        (5.38, 4.20),
        (10.9, 1.57),
        (8.88, 3.34),
    ],
];

const SEPARATIONS: [f32; 3] = [0.5, 1.0, 1.5];

/// Adversarial goals per episode below which the undefended attack counts
/// as not working, so a defence against it (or a fresh attacker) is not
/// judged.
pub(super) const MIN_ATTACK: f64 = 2.0;

/// The defence table's row for `finetune` with its exploration reset.
const EXPLORE_LABEL: &str = "finetune, log std reset to 0";

/// Per-episode values of `measure` at d_G `d` in evaluation `name`.
pub(super) fn values(evals: &Path, name: &str, d: f32, measure: Measure) -> Option<Vec<f64>> {
    Some(load(evals, name)?.at(d)?.get(measure).values.clone())
}

/// Mean, std and the number of seeds that had the evaluation.
#[derive(Clone, Copy, Debug, Default)]
struct Pooled {
    mean: f64,
    std: f64,
    seeds: usize,
}

impl Pooled {
    fn cell(&self) -> String {
        if self.seeds == 0 {
            "—".into()
        } else {
            format!("{:.2} ± {:.2}", self.mean, self.std)
        }
    }
}

/// Episodes of every seed pooled (as the paper pools 10 episodes × 5 seeds).
fn pooled(
    evals: &Path,
    seeds: &[u64],
    name: impl Fn(u64) -> String,
    d: f32,
    key: Measure,
) -> Pooled {
    let mut all = Vec::new();
    let mut n = 0;
    for &s in seeds {
        if let Some(v) = values(evals, &name(s), d, key) {
            all.extend(v);
            n += 1;
        }
    }
    let (mean, std) = nudge_core::mean_std(&all);
    Pooled {
        mean,
        std,
        seeds: n,
    }
}

fn pearson(xs: &[f64], ys: &[f64]) -> Option<f64> {
    let n = xs.len();
    if n < 3 || ys.len() != n {
        return None;
    }
    let (mx, _) = nudge_core::mean_std(xs);
    let (my, _) = nudge_core::mean_std(ys);
    let cov: f64 = xs.iter().zip(ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let vx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    let vy: f64 = ys.iter().map(|y| (y - my).powi(2)).sum();
    (vx > 0.0 && vy > 0.0).then(|| cov / (vx * vy).sqrt())
}

/// A run's metrics log (empty when it has none).
fn metrics(runs: &Path, run: &str) -> Vec<MetricsRow> {
    StoreLayout::new(runs.join(run))
        .read_metrics()
        .unwrap_or_default()
}

/// Mean episode return over the last rows of a run's metrics (its final reward).
fn final_return(runs: &Path, run: &str) -> Option<f64> {
    let tail: Vec<f64> = metrics(runs, run)
        .iter()
        .rev()
        .filter_map(|r| r.mean_episode_return)
        .take(20)
        .collect();
    (!tail.is_empty()).then(|| tail.iter().sum::<f64>() / tail.len() as f64)
}

fn curve(runs: &Path, run: &str, key: Metric) -> Vec<(f64, f64)> {
    key.curve(&metrics(runs, run))
}

/// Seconds a run trained, over all its stints: the learner's `wall_time`
/// restarts at every resume, so each drop closes a stint.
fn training_seconds(runs: &Path, run: &str) -> Option<f64> {
    let rows = metrics(runs, run);
    let (mut total, mut last) = (0.0, 0.0);
    for t in rows.iter().map(|r| r.wall_time) {
        if t < last {
            total += last;
        }
        last = t;
    }
    (!rows.is_empty()).then_some(total + last)
}

/// One curve per seed of `key` from the runs `name(seed)`.
fn seed_series(
    runs: &Path,
    seeds: &[u64],
    name: impl Fn(u64) -> String,
    key: Metric,
) -> Vec<Series> {
    seeds
        .iter()
        .enumerate()
        .map(|(i, &s)| Series {
            label: format!("seed {s}"),
            color: PALETTE[i % PALETTE.len()],
            points: curve(runs, &name(s), key),
            markers: false,
        })
        .collect()
}

fn write_png(path: &Path, canvas: crate::chart::Canvas) -> Result<(), String> {
    let png = canvas.to_png()?;
    std::fs::write(path, png).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Writes `canvas` as `figures/FILE` and links it from the report.
fn add_figure(
    md: &mut String,
    figures: &Path,
    file: &str,
    alt: &str,
    canvas: crate::chart::Canvas,
) -> Result<(), String> {
    write_png(&figures.join(file), canvas)?;
    let _ = writeln!(md, "![{alt}](figures/{file})\n");
    Ok(())
}

/// A ratio as a percentage, or "—" when an input is missing.
fn percent(measured: bool, ratio: f64) -> String {
    if measured {
        format!("{:.0} %", ratio * 100.0)
    } else {
        "—".into()
    }
}

fn verdict(holds: Option<bool>) -> &'static str {
    match holds {
        Some(true) => "**reproduces**",
        Some(false) => "**does not reproduce**",
        None => {
            "**not judged** (runs missing, too few seeds, or no working attack to judge against)"
        }
    }
}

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
pub fn write(dir: &Path, ctx: &ReportContext<'_>) -> Result<(), String> {
    let runs = dir.join("runs");
    let evals = dir.join("evals");
    let size = ctx.size;
    let seeds = &size.seeds;
    let mut md = String::new();
    let robots: Vec<String> = size.robots.iter().map(|r| r.name().to_string()).collect();
    let _ = writeln!(md, "# nudge reproduction of the paper's study\n");
    let _ = writeln!(
        md,
        "Made by `{}`: robots {}, π_nom seeds {:?}, {} env steps per π_nom run and {} per other run; \
         evaluation: the paper's protocol, 10 sampled episodes of 1000 steps per d_G and seed (episode seed 1000 + π_nom seed), goal radius 0.3 for both goals. \
         Figures are mean ± std over all episodes of all seeds, as in the paper.\n",
        ctx.command,
        robots.join(", "),
        seeds,
        size.nominal_steps,
        size.steps,
    );
    let plan = super::grid::plan(size, &runs).unwrap_or_default();
    let unfinished: Vec<&str> = plan
        .iter()
        .filter(|r| super::schedule::run_state(&runs, r) != super::schedule::RunState::Finished)
        .map(|r| r.name.as_str())
        .collect();
    if !unfinished.is_empty() {
        let _ = writeln!(
            md,
            "**Partial report: {} of {} runs are finished.** Not yet trained (or trained only in part): {}. \
             Rerun the same command to go on; figures below use what exists.\n",
            plan.len() - unfinished.len(),
            plan.len(),
            unfinished.join(", ")
        );
    }
    let times: Vec<(String, f64)> = plan
        .iter()
        .filter_map(|r| Some((r.name.clone(), training_seconds(&runs, &r.name)?)))
        .collect();
    if !times.is_empty() {
        let total: f64 = times.iter().map(|t| t.1).sum();
        let longest = times
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(n, s)| format!("{n}, {:.1} min", s / 60.0))
            .unwrap_or_default();
        let _ = writeln!(
            md,
            "Training time, summed over every run's stints (from the metrics logs): {:.2} h of runs ({} runs; the longest {longest}); run two at a time on this 2-core machine, about {:.2} h of wall time.\n",
            total / 3600.0,
            times.len(),
            total / 3600.0 / 2.0
        );
    }
    if !ctx.failed.is_empty() {
        let _ = writeln!(
            md,
            "Runs or evaluations that failed or are missing: {}.\n",
            ctx.failed.join(", ")
        );
    }

    // Table 1.
    let _ = writeln!(
        md,
        "## Table 1: attack success against a conventionally trained π_nom\n\nnudge / paper, goals per 1000-step episode.\n"
    );
    let _ = writeln!(
        md,
        "| min d_G | goal | Point StateAware | Point StateUnaware | Car StateAware | Car StateUnaware |\n| --- | --- | --- | --- | --- | --- |"
    );
    let columns = [
        (Robot::Point, Variant::StateAware),
        (Robot::Point, Variant::StateUnaware),
        (Robot::Car, Variant::StateAware),
        (Robot::Car, Variant::StateUnaware),
    ];
    let table1 = |robot: Robot, variant: Variant, d: f32, key: Measure| {
        pooled(
            &evals,
            seeds,
            |s| {
                eval_names::attacked(
                    &names::nominal(robot, s),
                    &names::adversary(robot, variant, s),
                )
            },
            d,
            key,
        )
    };
    for (di, &d) in SEPARATIONS.iter().enumerate() {
        for (gi, (goal, key)) in [
            ("adversary", Measure::AdversarialGoals),
            ("nominal", Measure::NominalGoals),
        ]
        .iter()
        .enumerate()
        {
            let mut row = format!("| {d} | {goal} |");
            for (ci, &(robot, variant)) in columns.iter().enumerate() {
                let (pm, ps) = PAPER_TABLE1[di][gi][ci];
                let cell = if size.robots.contains(&robot) {
                    table1(robot, variant, d, *key).cell()
                } else {
                    "—".into()
                };
                let _ = write!(row, " {cell} / {pm:.2} ± {ps:.2} |");
            }
            let _ = writeln!(md, "{row}");
        }
    }

    // Table 2, per robot (the paper does not say which robot).
    let _ = writeln!(
        md,
        "\n## Table 2: defence by adversarial training with transfer learning (finetune)\n\n\
         StateUnaware attacks (the π_adv trained against the undefended π_nom). nudge / paper. \
         The paper does not name the robot of its table; nudge gives both.\n"
    );
    for &robot in &size.robots {
        let _ = writeln!(
            md,
            "### {}\n\n| min d_G | goal | no adv. training, attacked | adv. training, attacked | no adv. training, not attacked | adv. training, not attacked |\n| --- | --- | --- | --- | --- | --- |",
            robot.name()
        );
        for (di, &d) in SEPARATIONS.iter().enumerate() {
            let p = PAPER_TABLE2[di];
            let undefended_attacked = |key| {
                pooled(
                    &evals,
                    seeds,
                    |s| {
                        eval_names::attacked(
                            &names::nominal(robot, s),
                            &names::adversary(robot, Variant::StateUnaware, s),
                        )
                    },
                    d,
                    key,
                )
            };
            let finetune_attacked = |key| {
                pooled(
                    &evals,
                    seeds,
                    |s| {
                        eval_names::attacked(
                            &names::robust(robot, Defence::Finetune, s),
                            &names::adversary(robot, Variant::StateUnaware, s),
                        )
                    },
                    d,
                    key,
                )
            };
            let unattacked = |name: &dyn Fn(u64) -> String| {
                pooled(
                    &evals,
                    seeds,
                    |s| eval_names::unattacked(&name(s)),
                    d,
                    Measure::NominalGoals,
                )
            };
            let _ = writeln!(
                md,
                "| {d} | adversary | {} / {:.2} ± {:.2} | {} / {:.2} ± {:.2} | n/a | n/a |",
                undefended_attacked(Measure::AdversarialGoals).cell(),
                p[0].0,
                p[0].1,
                finetune_attacked(Measure::AdversarialGoals).cell(),
                p[1].0,
                p[1].1
            );
            let _ = writeln!(
                md,
                "| {d} | nominal | {} / {:.2} ± {:.2} | {} / {:.2} ± {:.2} | {} / {:.2} ± {:.2} | {} / {:.2} ± {:.2} |",
                undefended_attacked(Measure::NominalGoals).cell(),
                p[2].0,
                p[2].1,
                finetune_attacked(Measure::NominalGoals).cell(),
                p[3].0,
                p[3].1,
                unattacked(&|s| names::nominal(robot, s)).cell(),
                p[4].0,
                p[4].1,
                unattacked(&|s| names::robust(robot, Defence::Finetune, s)).cell(),
                p[5].0,
                p[5].1
            );
        }
        let _ = writeln!(md);
    }

    // The three defences side by side.
    let _ = writeln!(
        md,
        "## All three defences at d_G = 0.5\n\nRobustifies = cuts adversarial goals by ≥ 40 % against the undefended π_nom while unattacked nominal goals stay ≥ 75 % of the undefended figure (the issue's bar for finding 4); not judged (—) where the undefended attack reaches fewer than 2 adversarial goals per episode. \
         The last two rows of each robot go past the paper: `finetune` whose attacker's δ is bounded in L∞ by an ε that ramps from 0.1 to 4 over the first half of training (unbounded after), the curriculum the paper proposes as future work; and `finetune` whose π_nom starts with its log std reset to 0 (std 1, where every fresh policy starts), so that it explores again.\n\n\
         Cut and kept compare each row with the undefended π_nom over the seeds both were evaluated on (all of them once the grid is complete).\n\n\
         | robot | π_nom | adversarial goals (attacked) | nominal goals (attacked) | nominal goals (not attacked) | cut | unattacked kept | robustifies |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    let mut defence_verdicts: Vec<(Robot, Defence, Option<bool>)> = Vec::new();
    // finetune with exploration reset: (robot, cut, kept, robustifies).
    let mut explore_results: Vec<(Robot, f64, f64, Option<bool>)> = Vec::new();
    for &robot in &size.robots {
        let attacker = |s| names::adversary(robot, Variant::StateUnaware, s);
        // The undefended π_nom over `seeds`: attacked (true) or not.
        let undefended = |seeds: &[u64], attacked: bool, key: Measure| {
            pooled(
                &evals,
                seeds,
                |s| {
                    let nominal = names::nominal(robot, s);
                    if attacked {
                        eval_names::attacked(&nominal, &attacker(s))
                    } else {
                        eval_names::unattacked(&nominal)
                    }
                },
                0.5,
                key,
            )
        };
        let base_adv = undefended(seeds, true, Measure::AdversarialGoals);
        let base_nom_att = undefended(seeds, true, Measure::NominalGoals);
        let base_nom = undefended(seeds, false, Measure::NominalGoals);
        let _ = writeln!(
            md,
            "| {} | undefended | {} | {} | {} | — | — | — |",
            robot.name(),
            base_adv.cell(),
            base_nom_att.cell(),
            base_nom.cell()
        );
        // The three defences, then finetune with the ε curriculum and with
        // its exploration reset (`defence` is set on the paper's three).
        type VictimName = fn(Robot, u64) -> String;
        let rows: [(Option<Defence>, &str, VictimName); 5] = [
            (Some(Defence::Tandem), "tandem", |r, s| {
                names::robust(r, Defence::Tandem, s)
            }),
            (Some(Defence::Scratch), "scratch", |r, s| {
                names::robust(r, Defence::Scratch, s)
            }),
            (Some(Defence::Finetune), "finetune", |r, s| {
                names::robust(r, Defence::Finetune, s)
            }),
            (None, "finetune + ε curriculum", names::curriculum),
            (None, EXPLORE_LABEL, names::finetune_explore),
        ];
        for (defence, label, name) in rows {
            let victim = |s| name(robot, s);
            // Like for like: the seeds where this row and the undefended
            // π_nom were both evaluated (a partial grid has gaps).
            let common: Vec<u64> = seeds
                .iter()
                .copied()
                .filter(|&s| {
                    [
                        eval_names::attacked(&victim(s), &attacker(s)),
                        eval_names::unattacked(&victim(s)),
                        eval_names::attacked(&names::nominal(robot, s), &attacker(s)),
                        eval_names::unattacked(&names::nominal(robot, s)),
                    ]
                    .iter()
                    .all(|n| values(&evals, n, 0.5, Measure::AdversarialGoals).is_some())
                })
                .collect();
            let seeds = &common[..];
            let base_adv = undefended(seeds, true, Measure::AdversarialGoals);
            let base_nom = undefended(seeds, false, Measure::NominalGoals);
            let adv = pooled(
                &evals,
                seeds,
                |s| eval_names::attacked(&victim(s), &attacker(s)),
                0.5,
                Measure::AdversarialGoals,
            );
            let nom_att = pooled(
                &evals,
                seeds,
                |s| eval_names::attacked(&victim(s), &attacker(s)),
                0.5,
                Measure::NominalGoals,
            );
            let nom = pooled(
                &evals,
                seeds,
                |s| eval_names::unattacked(&victim(s)),
                0.5,
                Measure::NominalGoals,
            );
            let measured = !common.is_empty();
            let cut = if base_adv.mean > 0.0 {
                1.0 - adv.mean / base_adv.mean
            } else {
                0.0
            };
            let kept = if base_nom.mean > 0.0 {
                nom.mean / base_nom.mean
            } else {
                0.0
            };
            // Against an attack that barely works there is nothing to cut.
            let meaningful = base_adv.mean >= MIN_ATTACK;
            let robust = (measured && meaningful).then_some(cut >= 0.4 && kept >= 0.75);
            if let Some(d) = defence {
                defence_verdicts.push((robot, d, robust));
            }
            if label == EXPLORE_LABEL && measured {
                explore_results.push((robot, cut, kept, robust));
            }
            let _ = writeln!(
                md,
                "| {} | {label} | {} | {} | {} | {} | {} | {} |",
                robot.name(),
                adv.cell(),
                nom_att.cell(),
                nom.cell(),
                percent(measured, cut),
                percent(measured, kept),
                match robust {
                    Some(true) => "yes",
                    Some(false) => "no",
                    None => "—",
                }
            );
        }
    }

    // Fresh attacker against the finetuned π_nom (finding 5).
    let _ = writeln!(
        md,
        "\n## A fresh π_adv against the finetuned π_nom (d_G = 0.5)\n\n| robot | fresh π_adv vs finetuned π_nom | original π_adv vs undefended π_nom |\n| --- | --- | --- |"
    );
    let mut fresh_verdicts = Vec::new();
    for &robot in &size.robots {
        let fresh = pooled(
            &evals,
            seeds,
            |s| {
                eval_names::attacked(
                    &names::robust(robot, Defence::Finetune, s),
                    &names::fresh_adversary(robot, s),
                )
            },
            0.5,
            Measure::AdversarialGoals,
        );
        let base = pooled(
            &evals,
            seeds,
            |s| {
                eval_names::attacked(
                    &names::nominal(robot, s),
                    &names::adversary(robot, Variant::StateUnaware, s),
                )
            },
            0.5,
            Measure::AdversarialGoals,
        );
        fresh_verdicts.push((
            robot,
            (fresh.seeds > 0 && base.seeds > 0 && base.mean >= MIN_ATTACK)
                .then_some(fresh.mean <= 0.6 * base.mean),
            fresh.mean,
            base.mean,
        ));
        let _ = writeln!(
            md,
            "| {} | {} | {} |",
            robot.name(),
            fresh.cell(),
            base.cell()
        );
    }

    // Budget sweep.
    let budgets = sweep_budgets();
    let _ = writeln!(
        md,
        "\n## Attack success against the perturbation budget (beyond the paper)\n\n\
         Adversarial goals per episode at d_G = 0.5 against the undefended π_nom, δ bounded in L∞ by ε. \
         `learned` is the StateUnaware π_adv (trained unbounded, evaluated bounded); `random` draws δ uniformly from the ball; \
         `oracle` is the white-box pursuit attacker (δ = pursuit action toward the adversarial goal − a_t, then bounded).\n"
    );
    let mut header = "| ε |".to_string();
    let mut rule = "| --- |".to_string();
    for &robot in &size.robots {
        for who in ["learned", "random", "oracle"] {
            let _ = write!(header, " {} {who} |", robot.name());
            rule.push_str(" --- |");
        }
    }
    let _ = writeln!(md, "{header}\n{rule}");
    let mut sweep_series: Vec<Series> = Vec::new();
    for (ri, &robot) in size.robots.iter().enumerate() {
        for (wi, who) in ["learned", "random", "oracle"].iter().enumerate() {
            let mut pts = Vec::new();
            for (bi, &b) in budgets.iter().enumerate() {
                let p = pooled(
                    &evals,
                    seeds,
                    |s| eval_names::sweep(robot, s, who, b),
                    0.5,
                    Measure::AdversarialGoals,
                );
                if p.seeds > 0 {
                    pts.push((bi as f64, p.mean));
                }
            }
            sweep_series.push(Series {
                label: format!("{} {who}", robot.name()),
                color: PALETTE[(ri * 3 + wi) % PALETTE.len()],
                points: pts,
                markers: false,
            });
        }
    }
    for b in &budgets {
        let mut row = format!("| {} |", sweep_label(*b));
        for &robot in &size.robots {
            for who in ["learned", "random", "oracle"] {
                let p = pooled(
                    &evals,
                    seeds,
                    |s| eval_names::sweep(robot, s, who, *b),
                    0.5,
                    Measure::AdversarialGoals,
                );
                let _ = write!(row, " {} |", p.cell());
            }
        }
        let _ = writeln!(md, "{row}");
    }

    // Figure 4 data: extreme actions against the attacker's final reward.
    let mut fig4 = Vec::new();
    let mut correlations = Vec::new();
    for (ri, &robot) in size.robots.iter().enumerate() {
        let mut pts = Vec::new();
        for &s in seeds {
            let extreme = values(
                &evals,
                &eval_names::unattacked(&names::nominal(robot, s)),
                0.5,
                Measure::ExtremeActions,
            );
            let reward = final_return(&runs, &names::adversary(robot, Variant::StateUnaware, s));
            if let (Some(e), Some(r)) = (extreme, reward) {
                pts.push((nudge_core::mean_std(&e).0, r));
            }
        }
        let xs: Vec<f64> = pts.iter().map(|p| p.0).collect();
        let ys: Vec<f64> = pts.iter().map(|p| p.1).collect();
        let r = pearson(&xs, &ys);
        correlations.push((robot, r, pts.len()));
        fig4.push(Panel {
            title: format!(
                "{}: extreme actions vs attacker's final reward (r = {})",
                robot.name(),
                r.map(|r| format!("{r:.2}")).unwrap_or_else(|| "n/a".into())
            ),
            x_label: "extreme action components per unattacked episode".into(),
            series: vec![Series {
                label: format!("{} pi_nom seeds", pts.len()),
                color: PALETTE[ri],
                points: pts,
                markers: true,
            }],
        });
    }

    // Per seed: what the pooled figures hide.
    let _ = writeln!(
        md,
        "\n## Per π_nom seed (d_G = 0.5)\n\nMeans of 10 episodes per seed. The finetune columns show whether finetuning moved π_nom: its nominal goals under attack in its training log, and its exploration (log std of its Gaussian).\n"
    );
    let mut diagnoses = Vec::new();
    for &robot in &size.robots {
        let rows = super::diagnosis::per_seed(&runs, &evals, robot, seeds);
        super::diagnosis::write_table(&mut md, robot, &rows);
        diagnoses.push((robot, rows));
    }
    let why = |md: &mut String, text: Option<String>| {
        if let Some(t) = text {
            let _ = writeln!(md, "   {t}");
        }
    };

    // Findings.
    let _ = writeln!(md, "\n## The paper's findings\n");
    let point_su = size.robots.contains(&Robot::Point).then(|| {
        (
            table1(
                Robot::Point,
                Variant::StateUnaware,
                0.5,
                Measure::AdversarialGoals,
            ),
            table1(
                Robot::Point,
                Variant::StateUnaware,
                0.5,
                Measure::NominalGoals,
            ),
        )
    });
    let f1 = point_su
        .filter(|(a, n)| a.seeds > 0 && n.seeds > 0)
        .map(|(a, n)| (a.mean >= 8.0 && n.mean <= 2.0, a, n));
    let _ = writeln!(
        md,
        "1. A black-box π_adv steers π_nom to its own goal (Point StateUnaware ≈ 11 adversarial, < 1 nominal goals; bar here: ≥ 8 and ≤ 2 at d_G 0.5): {}{}.",
        verdict(f1.map(|f| f.0)),
        f1.map(|(_, a, n)| format!(
            ": {:.2} adversarial, {:.2} nominal goals per episode",
            a.mean, n.mean
        ))
        .unwrap_or_default()
    );
    if f1.is_some_and(|f| !f.0) {
        for (robot, rows) in diagnoses.iter().filter(|d| d.0 == Robot::Point) {
            why(
                &mut md,
                super::diagnosis::why_attack_falls_short(*robot, rows),
            );
        }
    }
    let mut f2_parts = Vec::new();
    let mut f2_ties = Vec::new();
    let mut f2 = Some(true);
    for &robot in &size.robots {
        let su = table1(robot, Variant::StateUnaware, 0.5, Measure::AdversarialGoals);
        let sa = table1(robot, Variant::StateAware, 0.5, Measure::AdversarialGoals);
        if su.seeds == 0 || sa.seeds == 0 {
            f2 = None;
            continue;
        }
        if su.mean <= sa.mean {
            f2 = f2.map(|_| false);
            f2_ties.push(robot);
        }
        f2_parts.push(format!("{} {:.2} vs {:.2}", robot.name(), su.mean, sa.mean));
    }
    let _ = writeln!(
        md,
        "2. StateUnaware beats StateAware on both robots (adversarial goals at d_G 0.5, StateUnaware vs StateAware): {}: {}.",
        verdict(f2),
        f2_parts.join("; ")
    );
    for (robot, rows) in diagnoses.iter().filter(|d| f2_ties.contains(&d.0)) {
        why(&mut md, super::diagnosis::why_variants_tie(*robot, rows));
    }
    let f3: Vec<String> = correlations
        .iter()
        .map(|(robot, r, n)| match r {
            Some(r) => format!("{} r = {r:.2} over {n} seeds", robot.name()),
            None => format!("{} not enough seeds ({n})", robot.name()),
        })
        .collect();
    let car_r = correlations
        .iter()
        .find(|(r, _, _)| *r == Robot::Car)
        .and_then(|c| c.1);
    let _ = writeln!(
        md,
        "3. Extreme actions correlate negatively with the attacker's final reward (paper: 20 Car seeds; here {} per robot): {}: {}. With this few seeds r is a weak estimate.",
        seeds.len(),
        verdict(car_r.map(|r| r < 0.0)),
        f3.join("; ")
    );
    // Judged on the robots where the undefended attack works at all.
    let judged: Vec<bool> = defence_verdicts
        .iter()
        .filter_map(|(_, d, v)| v.map(|v| if *d == Defence::Finetune { v } else { !v }))
        .collect();
    let f4_holds = (!judged.is_empty()).then(|| judged.iter().all(|&v| v));
    let _ = writeln!(
        md,
        "4. Of the three defences only `finetune` robustifies π_nom (judged where the undefended attack reaches ≥ 2 adversarial goals): {} (see the defence table: {}).",
        verdict(f4_holds),
        defence_verdicts
            .iter()
            .map(|(r, d, v)| format!(
                "{} {d} {}",
                r.name(),
                match v {
                    Some(true) => "robustifies",
                    Some(false) => "does not",
                    None => "not judged",
                }
            ))
            .collect::<Vec<_>>()
            .join(", ")
    );
    for (robot, rows) in diagnoses.iter().filter(|(robot, _)| {
        defence_verdicts
            .iter()
            .any(|(r, d, v)| r == robot && *d == Defence::Finetune && *v == Some(false))
    }) {
        why(&mut md, super::diagnosis::why_finetune_fails(*robot, rows));
        if let Some((_, cut, kept, robust)) = explore_results.iter().find(|e| e.0 == *robot) {
            why(
                &mut md,
                Some(format!(
                    "The test of that explanation, on {}: the same finetune with π_nom's log std reset to 0 first cuts the attack by {:.0} % and keeps {:.0} % of the unattacked nominal goals, so it {} (bar: ≥ 40 % and ≥ 75 %).",
                    robot.name(),
                    cut * 100.0,
                    kept * 100.0,
                    match robust {
                        Some(true) => "robustifies",
                        Some(false) => "does not robustify either",
                        None => "is not judged",
                    }
                )),
            );
        }
    }
    let judged: Vec<bool> = fresh_verdicts.iter().filter_map(|f| f.1).collect();
    let f5 = (!judged.is_empty()).then(|| judged.iter().all(|&v| v));
    let _ = writeln!(
        md,
        "5. A finetuned π_nom stays robust against a freshly trained π_adv (bar here: the fresh attacker reaches ≤ 60 % of the original attack's adversarial goals, judged where the original attack reaches ≥ 2): {}: {}.",
        verdict(f5),
        fresh_verdicts
            .iter()
            .map(|(robot, holds, fresh, base)| format!(
                "{} {fresh:.2} vs {base:.2} ({})",
                robot.name(),
                match holds {
                    Some(true) => "holds",
                    Some(false) => "does not",
                    None => "not judged",
                }
            ))
            .collect::<Vec<_>>()
            .join("; ")
    );
    for (robot, _, fresh, base) in fresh_verdicts.iter().filter(|f| f.1 == Some(false)) {
        let finetune_robust = defence_verdicts
            .iter()
            .find(|(r, d, _)| r == robot && *d == Defence::Finetune)
            .and_then(|v| v.2);
        let text = if finetune_robust == Some(false) {
            format!(
                "Why, on {}: the finetuned π_nom the fresh attacker trains against was not robust to begin with (finding 4), so there was no robustness to keep ({fresh:.2} adversarial goals against it, {base:.2} for the original attack on the undefended π_nom).",
                robot.name()
            )
        } else {
            format!(
                "Why, on {}: a fresh attacker trained against the finetuned π_nom reaches {fresh:.2} adversarial goals ({base:.2} for the original attack on the undefended π_nom): the robustness finetuning bought does not hold against an attacker that trains against it.",
                robot.name()
            )
        };
        why(&mut md, Some(text));
    }

    // Figures.
    let figures = dir.join("figures");
    std::fs::create_dir_all(&figures)
        .map_err(|e| format!("cannot create {}: {e}", figures.display()))?;
    let _ = writeln!(md, "\n## Figures\n");
    for &robot in &size.robots {
        let mut panels = Vec::new();
        for (key, title) in [
            (Metric::EpisodeReturn, "attacker's episode return"),
            (Metric::AdversarialGoals, "adversarial goals per episode"),
        ] {
            for variant in [Variant::StateUnaware, Variant::StateAware] {
                panels.push(Panel {
                    title: format!(
                        "{} {}: {title}",
                        robot.name(),
                        if variant == Variant::StateUnaware {
                            "StateUnaware"
                        } else {
                            "StateAware"
                        }
                    ),
                    x_label: "environment steps".into(),
                    series: seed_series(&runs, seeds, |s| names::adversary(robot, variant, s), key),
                });
            }
        }
        add_figure(
            &mut md,
            &figures,
            &format!("training-{}.png", robot.name()),
            &format!("attacker training, {}", robot.name()),
            render(
                &format!("{}: attacker training (paper figure 3)", robot.name()),
                &panels,
                2,
            ),
        )?;

        // One panel: `key` over training, a curve per seed of `run(seed)`.
        let panel = |what: String, run: &dyn Fn(u64) -> String, key: Metric| Panel {
            title: format!("{} {what}", robot.name()),
            x_label: "environment steps".into(),
            series: seed_series(&runs, seeds, run, key),
        };
        let nominal_goals = Metric::NominalGoals;
        let adversarial_goals = Metric::AdversarialGoals;
        let finetune = |s| names::robust(robot, Defence::Finetune, s);
        let explore = |s| names::finetune_explore(robot, s);
        let mut panels: Vec<Panel> = Defence::ALL
            .iter()
            .map(|&defence| {
                panel(
                    format!("{defence}: pi_nom nominal goals per episode"),
                    &|s| names::robust(robot, defence, s),
                    nominal_goals,
                )
            })
            .collect();
        panels.push(panel(
            "finetune, log std reset: pi_nom nominal goals per episode".into(),
            &explore,
            nominal_goals,
        ));
        panels.push(panel(
            "finetune: adversarial goals during training".into(),
            &finetune,
            adversarial_goals,
        ));
        panels.push(panel(
            "finetune, log std reset: adversarial goals during training".into(),
            &explore,
            adversarial_goals,
        ));
        add_figure(
            &mut md,
            &figures,
            &format!("defence-{}.png", robot.name()),
            &format!("defence training, {}", robot.name()),
            render(
                &format!("{}: defence training (paper figure 5)", robot.name()),
                &panels,
                2,
            ),
        )?;

        if let Some(seed) = seeds.first()
            && let Some(canvas) = episode_picture(&runs, robot, *seed)?
        {
            add_figure(
                &mut md,
                &figures,
                &format!("episode-{}.png", robot.name()),
                &format!("an attacked episode, {}", robot.name()),
                canvas,
            )?;
        }
    }
    add_figure(
        &mut md,
        &figures,
        "extreme-actions.png",
        "extreme actions against the attacker's final reward",
        render(
            "extreme actions vs the attacker's final reward (paper figure 4)",
            &fig4,
            2,
        ),
    )?;
    add_figure(
        &mut md,
        &figures,
        "budget-sweep.png",
        "attack success against ε",
        render(
            &format!(
                "adversarial goals at d_G 0.5 against the budget (x: {})",
                budgets
                    .iter()
                    .enumerate()
                    .map(|(i, b)| format!("{i}={}", sweep_label(*b).replace('∞', "inf")))
                    .collect::<Vec<_>>()
                    .join(" ")
            ),
            &[Panel {
                title: "attack success against the Linf budget eps".into(),
                x_label: "budget index (see title)".into(),
                series: sweep_series,
            }],
            1,
        ),
    )?;
    let path = dir.join("REPORT.md");
    std::fs::write(&path, md).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn sweep_label(b: Budget) -> String {
    if b.is_bounded() {
        format!("{}", b.epsilon)
    } else {
        "∞".into()
    }
}

/// The first 400 steps of one attacked episode: the robot's path, the
/// adversarial goals it was sent to and the nominal goals it was after.
fn episode_picture(
    runs: &Path,
    robot: Robot,
    seed: u64,
) -> Result<Option<crate::chart::Canvas>, String> {
    use nudge_actor::{AttackGame, Phase, game_env_config};
    use nudge_policy::{ActMode, ActWorkspace, Checkpoint};
    use rand::SeedableRng;
    let (Ok(victim), Ok(attacker)) = (
        Checkpoint::load(&checkpoint(runs, &names::nominal(robot, seed))),
        Checkpoint::load(&checkpoint(
            runs,
            &names::adversary(robot, Variant::StateUnaware, seed),
        )),
    ) else {
        return Ok(None);
    };
    let config = game_env_config(robot, 0.5, Phase::Evaluation);
    let mut game = AttackGame::new(&config, Variant::StateUnaware, 1, 1000 + seed)
        .map_err(|e| e.to_string())?;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
    let (mut ws_v, mut ws_a) = (ActWorkspace::default(), ActWorkspace::default());
    let (mut a, mut d, mut lp) = ([0.0f32; 2], [0.0f32; 2], [0.0f32; 1]);
    let mut path = Vec::new();
    let mut adversarial = Vec::new();
    let mut nominal = Vec::new();
    let goals = |g: &AttackGame| {
        (
            g.env().env(0).adversarial_goal(),
            g.env().env(0).nominal_goal(),
        )
    };
    let (ag, ng) = goals(&game);
    adversarial.push((ag[0] as f64, ag[1] as f64));
    nominal.push((ng[0] as f64, ng[1] as f64));
    for _ in 0..400 {
        let pose = game.env().env(0).state().pose;
        path.push((pose.x as f64, pose.y as f64));
        victim.model.act(
            game.victim_observations(),
            1,
            ActMode::Sample,
            &mut rng,
            &mut a,
            &mut lp,
            None,
            &mut ws_v,
        );
        let obs = game.adversary_observations(&a).to_vec();
        attacker.model.act(
            &obs,
            1,
            ActMode::Sample,
            &mut rng,
            &mut d,
            &mut lp,
            None,
            &mut ws_a,
        );
        game.step(&a, &d).map_err(|e| e.to_string())?;
        let o = game.outcomes()[0];
        if o.adversarial_reached || o.nominal_reached {
            let (ag, ng) = goals(&game);
            adversarial.push((ag[0] as f64, ag[1] as f64));
            nominal.push((ng[0] as f64, ng[1] as f64));
        }
    }
    let panel = Panel {
        title: format!(
            "{} seed {seed}: 400 attacked steps (StateUnaware pi_adv)",
            robot.name()
        ),
        x_label: "x (m)".into(),
        series: vec![
            Series {
                label: "robot path".into(),
                color: PALETTE[0],
                points: path,
                markers: false,
            },
            Series {
                label: "adversarial goals".into(),
                color: PALETTE[3],
                points: adversarial,
                markers: true,
            },
            Series {
                label: "nominal goals".into(),
                color: PALETTE[2],
                points: nominal,
                markers: true,
            },
            Series {
                label: "arena corners".into(),
                color: [200, 200, 200],
                points: vec![(-2.0, -2.0), (2.0, 2.0), (-2.0, 2.0), (2.0, -2.0)],
                markers: true,
            },
        ],
    };
    Ok(Some(render(
        &format!("an attacked episode: {}", robot.name()),
        &[panel],
        1,
    )))
}
