//! `nudge plot DIR... --out FILE.png`: training curves from one or more
//! runs' `metrics.jsonl` (one line per run and panel).

use nudge_core::{Metric, StoreLayout};

use super::CommandResult;
use crate::chart::{PALETTE, Panel, Series, render};
use crate::cli::PlotArgs;

pub fn plot(args: PlotArgs) -> CommandResult {
    let mut runs = Vec::new();
    for dir in &args.dirs {
        let store = StoreLayout::new(dir);
        let rows = store.read_metrics()?;
        if rows.is_empty() {
            return Err(format!(
                "{} holds no metrics yet",
                store.metrics().display()
            ));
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
            x_label: "environment steps".into(),
            series: runs
                .iter()
                .enumerate()
                .map(|(i, (label, rows))| Series {
                    label: label.clone(),
                    color: PALETTE[i % PALETTE.len()],
                    points: metric.curve(rows),
                    markers: false,
                })
                .collect(),
        })
        .collect();
    let title = format!(
        "nudge training curves: {}",
        runs.iter()
            .map(|r| r.0.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let png = render(&title, &panels, 2).to_png()?;
    std::fs::write(&args.out, png)
        .map_err(|e| format!("cannot write {}: {e}", args.out.display()))?;
    println!(
        "wrote {} ({} runs, {} panels)",
        args.out.display(),
        runs.len(),
        panels.len()
    );
    Ok(())
}
