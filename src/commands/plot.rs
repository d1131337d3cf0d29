//! `nudge plot DIR... --out FILE.png`: training curves from one or more
//! runs' `metrics.jsonl` (one line per run and panel).

use crate::output::outln;

use nudge_core::{Metric, StoreLayout};

use super::CommandResult;
use crate::cli::PlotArgs;
use nudge_reproduce::chart::{Figure, PALETTE, Panel, Series};

pub fn plot(args: PlotArgs) -> CommandResult {
    let mut runs = Vec::new();
    for dir in &args.dirs {
        let store = StoreLayout::new(dir);
        let rows = store.read_metrics()?;
        if rows.is_empty() {
            return Err(anyhow::Error::msg(format!(
                "{} holds no metrics yet",
                store.metrics().display()
            )));
        }
        let label = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| dir.display().to_string());
        runs.push((label, rows));
    }
    let panels: Vec<Panel> = Metric::PLOTTED
        .iter()
        .map(|&metric| Panel {
            title: metric.title().to_string(),
            x_label: "environment steps (millions)".into(),
            series: runs
                .iter()
                .enumerate()
                .map(|(i, (label, rows))| Series {
                    label: label.clone(),
                    color: PALETTE[i % PALETTE.len()],
                    points: metric
                        .curve(rows)
                        .into_iter()
                        .map(|(steps, v)| (steps / 1e6, v))
                        .collect(),
                    markers: false,
                })
                .collect(),
            ..Panel::default()
        })
        .collect();
    let title = format!(
        "nudge training curves: {}",
        runs.iter()
            .map(|r| r.0.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let panel_count = panels.len();
    Figure::new(title, panels, 2).save(&args.out)?;
    outln!(
        "wrote {} ({} runs, {} panels)",
        args.out.display(),
        runs.len(),
        panel_count
    );
    Ok(())
}
