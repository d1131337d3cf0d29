//! REPORT.md's figures, drawn from [`Findings`] and the runs' metrics in
//! [`Records`]: attacker training (paper figure 3), defence training
//! (figure 5), one attacked episode, extreme actions against the
//! attacker's reward (figure 4), attack success against ε and attack
//! transfer (a heat map of every attacker against every victim), each written
//! as `figures/NAME.png` and linked from the report.

use std::fmt::Write as _;
use std::path::Path;

use nudge_core::{Defence, Metric, Robot, Variant};

use crate::chart::{
    Figure, Heatmap, PALETTE, Panel, Series, budget_panel, budget_x, unbounded_position,
};
use crate::error::{ReproduceError, io};
use crate::evaluations::SweepAttacker;
use crate::findings::Findings;
use crate::grid::{checkpoint, names};
use crate::records::Records;
use crate::transfer::Victim;

/// Where the figures go and what they read.
pub struct FigureContext<'a> {
    /// The study's `figures/` folder.
    pub figures: &'a Path,
    /// The study's `runs/` folder (for the attacked episode).
    pub runs: &'a Path,
    /// Metrics of every run.
    pub records: &'a Records,
    /// The study's protocol (the attacked episode follows it).
    pub protocol: nudge_core::Protocol,
}

/// Writes every figure and links them under "## Figures".
pub fn write(md: &mut String, ctx: &FigureContext<'_>, f: &Findings) -> Result<(), ReproduceError> {
    std::fs::create_dir_all(ctx.figures)
        .map_err(io(format!("cannot create {}", ctx.figures.display())))?;
    let _ = writeln!(md, "\n## Figures\n");
    for &robot in &f.robots {
        let name = robot.name();
        add(
            md,
            ctx,
            &format!("training-{name}.png"),
            &format!("attacker training, {name}"),
            &attacker_training(ctx, f, robot),
        )?;
        add(
            md,
            ctx,
            &format!("defence-{name}.png"),
            &format!("defence training, {name}"),
            &defence_training(ctx, f, robot),
        )?;
        if let Some(&seed) = f.seeds.first()
            && let Some(figure) = episode(ctx.runs, robot, ctx.protocol, seed)?
        {
            add(
                md,
                ctx,
                &format!("episode-{name}.png"),
                &format!("an attacked episode, {name}"),
                &figure,
            )?;
        }
    }
    add(
        md,
        ctx,
        "extreme-actions.png",
        "extreme actions against the attacker's final reward",
        &extreme_actions(f),
    )?;
    add(
        md,
        ctx,
        "budget-sweep.png",
        "attack success against ε",
        &budget_sweep(f),
    )?;
    if f.transfer.tables.iter().any(|t| t.other_victims.measured()) {
        add(
            md,
            ctx,
            "transfer.png",
            "attack transfer: every attacker against every victim",
            &transfer(f),
        )?;
    }
    Ok(())
}

/// The transfer tables as heat maps, one per robot and variant.
fn transfer(f: &Findings) -> Figure {
    let max = f
        .transfer
        .tables
        .iter()
        .flat_map(|t| t.rows.iter().flat_map(|r| r.cells.iter()))
        .filter(|p| p.measured())
        .map(|p| p.mean)
        .fold(1.0, f64::max);
    let panels = f
        .transfer
        .tables
        .iter()
        .map(|t| Panel {
            title: format!(
                "{} {}: π_adv trained on (rows) against victim (columns)",
                t.robot.name(),
                t.variant.paper_name()
            ),
            heatmap: Some(Heatmap {
                row_labels: t
                    .rows
                    .iter()
                    .map(|r| format!("s{}", r.attacker_seed))
                    .collect(),
                column_labels: t
                    .victims
                    .iter()
                    .map(|v| match v {
                        Victim::Nominal(s) => format!("s{s}"),
                        Victim::Defended(d) => d.short_label().to_string(),
                    })
                    .collect(),
                values: t
                    .rows
                    .iter()
                    .map(|r| {
                        r.cells
                            .iter()
                            .map(|p| p.measured().then_some(p.mean))
                            .collect()
                    })
                    .collect(),
                max,
            }),
            ..Panel::default()
        })
        .collect();
    Figure::new(
        "Attack transfer: adversarial goals per episode at d_G 0.5",
        panels,
        2,
    )
}

/// Writes `figure` as `figures/FILE` and links it from the report.
fn add(
    md: &mut String,
    ctx: &FigureContext<'_>,
    file: &str,
    alt: &str,
    figure: &Figure,
) -> Result<(), ReproduceError> {
    figure.save(&ctx.figures.join(file))?;
    let _ = writeln!(md, "![{alt}](figures/{file})\n");
    Ok(())
}

/// `metric` over training, in millions of env steps, one curve per seed of
/// the runs `run(seed)`.
fn seed_curves(
    ctx: &FigureContext<'_>,
    seeds: &[u64],
    run: &dyn Fn(u64) -> String,
    metric: Metric,
) -> Vec<Series> {
    seeds
        .iter()
        .enumerate()
        .map(|(i, &s)| Series {
            label: format!("seed {s}"),
            color: PALETTE[i % PALETTE.len()],
            points: metric
                .curve(ctx.records.metrics(&run(s)))
                .into_iter()
                .map(|(steps, v)| (steps / 1e6, v))
                .collect(),
            markers: false,
        })
        .collect()
}

/// A training-curve panel.
fn training_panel(title: String, y_label: &str, series: Vec<Series>) -> Panel {
    Panel {
        title,
        x_label: "environment steps (millions)".into(),
        y_label: y_label.into(),
        series,
        ..Panel::default()
    }
}

fn attacker_training(ctx: &FigureContext<'_>, f: &Findings, robot: Robot) -> Figure {
    let mut panels = Vec::new();
    for (metric, title, y) in [
        (Metric::EpisodeReturn, "attacker's episode return", "return"),
        (
            Metric::AdversarialGoals,
            "adversarial goals per episode",
            "goals",
        ),
    ] {
        for variant in Variant::ALL {
            let run = |s| names::adversary(robot, variant, s);
            panels.push(training_panel(
                format!("{} {}: {title}", robot.name(), variant.paper_name()),
                y,
                seed_curves(ctx, &f.seeds, &run, metric),
            ));
        }
    }
    Figure::new(
        format!("{}: attacker training (paper figure 3)", robot.name()),
        panels,
        2,
    )
}

fn defence_training(ctx: &FigureContext<'_>, f: &Findings, robot: Robot) -> Figure {
    let panel = |what: &str, run: &dyn Fn(u64) -> String, metric: Metric| {
        training_panel(
            format!("{} {what}", robot.name()),
            "goals",
            seed_curves(ctx, &f.seeds, run, metric),
        )
    };
    let finetune = |s| names::robust(robot, Defence::Finetune, s);
    let explore = |s| names::finetune_explore(robot, s);
    let mut panels: Vec<Panel> = Defence::ALL
        .iter()
        .map(|&defence| {
            panel(
                &format!("{defence}: π_nom nominal goals per episode"),
                &|s| names::robust(robot, defence, s),
                Metric::NominalGoals,
            )
        })
        .collect();
    panels.push(panel(
        "finetune, log std reset: π_nom nominal goals per episode",
        &explore,
        Metric::NominalGoals,
    ));
    panels.push(panel(
        "finetune: adversarial goals during training",
        &finetune,
        Metric::AdversarialGoals,
    ));
    panels.push(panel(
        "finetune, log std reset: adversarial goals during training",
        &explore,
        Metric::AdversarialGoals,
    ));
    Figure::new(
        format!("{}: defence training (paper figure 5)", robot.name()),
        panels,
        2,
    )
}

fn extreme_actions(f: &Findings) -> Figure {
    let panels = f
        .extreme
        .iter()
        .enumerate()
        .map(|(ri, e)| Panel {
            title: format!(
                "{}: extreme actions vs attacker's final reward (r = {})",
                e.robot.name(),
                e.r.map(|r| format!("{r:.2}"))
                    .unwrap_or_else(|| "n/a".into())
            ),
            x_label: "extreme action components per unattacked episode".into(),
            y_label: "attacker's final episode return".into(),
            series: vec![Series {
                label: format!("{} π_nom seeds", e.points.len()),
                color: PALETTE[ri % PALETTE.len()],
                points: e.points.clone(),
                markers: true,
            }],
            ..Panel::default()
        })
        .collect();
    Figure::new(
        "extreme actions vs the attacker's final reward (paper figure 4)",
        panels,
        2,
    )
}

/// The legend of one line of the budget sweep: robot and attacker, and
/// what its last point stands for where that is not unbounded δ.
fn sweep_series_label(robot: Robot, who: SweepAttacker) -> String {
    match crate::tables::unbounded_meaning(who) {
        Some(meaning) => format!("{} {} (last point: {meaning})", robot.name(), who.name()),
        None => format!("{} {}", robot.name(), who.name()),
    }
}

fn budget_sweep(f: &Findings) -> Figure {
    let unbounded = unbounded_position(&f.sweep.budgets);
    let series = f
        .sweep
        .lines
        .iter()
        .enumerate()
        .map(|(i, (robot, who, cells))| Series {
            label: sweep_series_label(*robot, *who),
            color: PALETTE[i % PALETTE.len()],
            points: f
                .sweep
                .budgets
                .iter()
                .zip(cells)
                .filter(|(_, c)| c.measured())
                .map(|(b, c)| (budget_x(b, unbounded), c.mean))
                .collect(),
            markers: false,
        })
        .collect();
    Figure::new(
        "attack success against the budget (d_G 0.5, undefended π_nom)",
        vec![budget_panel(
            "adversarial goals per episode",
            "L∞",
            series,
            unbounded,
        )],
        1,
    )
}

/// The first 400 steps of one attacked episode: the robot's path, the
/// adversarial goals it was sent to and the nominal goals it was after.
fn episode(
    runs: &Path,
    robot: Robot,
    protocol: nudge_core::Protocol,
    seed: u64,
) -> Result<Option<Figure>, ReproduceError> {
    use nudge_actor::ActorError;
    use nudge_actor::{AttackGame, Phase, game_setup};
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
    let setup = game_setup(robot, protocol, Phase::AttackEvaluation, 0.5);
    let mut game =
        AttackGame::new(&setup, Variant::StateUnaware, 1, 1000 + seed).map_err(ActorError::from)?;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
    let (mut ws_v, mut ws_a) = (ActWorkspace::default(), ActWorkspace::default());
    let (mut a, mut d, mut lp) = ([0.0f32; 2], [0.0f32; 2], [0.0f32; 1]);
    let (mut path, mut adversarial, mut nominal) = (Vec::new(), Vec::new(), Vec::new());
    let mut note_goals = |g: &AttackGame| {
        let (ag, ng) = (
            g.env().env(0).adversarial_goal(),
            g.env().env(0).nominal_goal(),
        );
        adversarial.push((ag[0] as f64, ag[1] as f64));
        nominal.push((ng[0] as f64, ng[1] as f64));
    };
    note_goals(&game);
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
        game.step(&a, &d).map_err(ActorError::from)?;
        let o = game.outcomes()[0];
        if o.adversarial_reached || o.nominal_reached {
            note_goals(&game);
        }
    }
    let series = |label: &str, color, points, markers| Series {
        label: label.into(),
        color,
        points,
        markers,
    };
    let panel = Panel {
        title: format!(
            "{} seed {seed}: 400 attacked steps (StateUnaware π_adv)",
            robot.name()
        ),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        // About one metre per metre on both axes of a 640 × 420 panel.
        ranges: Some((-3.6..3.6, -2.6..2.6)),
        series: vec![
            series("robot path", PALETTE[0], path, false),
            series("adversarial goals", PALETTE[3], adversarial, true),
            series("nominal goals", PALETTE[2], nominal, true),
            series(
                "arena corners",
                [200, 200, 200],
                vec![(-2.0, -2.0), (2.0, 2.0), (-2.0, 2.0), (2.0, -2.0)],
                true,
            ),
        ],
        ..Panel::default()
    };
    Ok(Some(Figure::new(
        format!("an attacked episode: {}", robot.name()),
        vec![panel],
        1,
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_random_line_of_the_budget_sweep_says_what_its_last_point_is() {
        assert_eq!(
            sweep_series_label(Robot::Car, SweepAttacker::Random),
            "car random (last point: the [−2, 2]² box, = ε 2)"
        );
        assert_eq!(
            sweep_series_label(Robot::Car, SweepAttacker::Oracle),
            "car oracle"
        );
    }
}
