//! `nudge plot DIR... --out FILE.png`: training curves from one or more
//! runs' `metrics.jsonl` (one line per run and panel).

use std::path::Path;

use super::CommandResult;
use crate::chart::{PALETTE, Panel, Series, render};
use crate::cli::PlotArgs;

/// The panels: (metrics key, title).
const PANELS: [(&str, &str); 10] = [
    (
        "mean_episode_return",
        "mean episode return (recent episodes)",
    ),
    ("nominal_goals_per_episode", "nominal goals per episode"),
    (
        "adversarial_goals_per_episode",
        "adversarial goals per episode (attack jobs)",
    ),
    ("policy_lag", "policy lag (versions)"),
    ("policy_loss", "policy loss (clipped surrogate)"),
    ("value_loss", "value loss"),
    ("approx_kl", "approx KL"),
    ("clip_fraction", "clip fraction"),
    ("log_std", "mean log std"),
    ("explained_variance", "explained variance"),
];

pub fn read_metrics(dir: &Path) -> Result<Vec<serde_json::Value>, String> {
    let path = dir.join("metrics.jsonl");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    // A run still writing may have a partial last line: leave it out.
    let complete = match text.rfind('\n') {
        Some(end) => &text[..end],
        None => "",
    };
    complete
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| format!("{} line {}: {e}", path.display(), i + 1))
        })
        .collect()
}

pub fn plot(args: PlotArgs) -> CommandResult {
    let mut runs = Vec::new();
    for dir in &args.dirs {
        let rows = read_metrics(dir)?;
        if rows.is_empty() {
            return Err(format!(
                "{} holds no metrics yet",
                dir.join("metrics.jsonl").display()
            ));
        }
        let label = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| dir.display().to_string());
        runs.push((label, rows));
    }
    let panels: Vec<Panel> = PANELS
        .iter()
        .map(|(key, title)| Panel {
            title: title.to_string(),
            x_label: "environment steps".into(),
            series: runs
                .iter()
                .enumerate()
                .map(|(i, (label, rows))| Series {
                    label: label.clone(),
                    color: PALETTE[i % PALETTE.len()],
                    points: rows
                        .iter()
                        .filter_map(|r| {
                            Some((r.get("env_steps")?.as_f64()?, r.get(*key)?.as_f64()?))
                        })
                        .collect(),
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
