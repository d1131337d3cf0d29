//! The observability files name only what nudge exports: every metric in
//! the Grafana dashboard's panels and in the Prometheus rules is a series
//! a learner, a policy server, an actor or an evaluator serves (scraped
//! from real processes), a recording rule's name, or Prometheus's `up`;
//! the dashboard's panels are well formed; promtool, when installed,
//! checks the rules and runs their unit tests (CI installs it and runs
//! deploy/observability/check.sh as well).

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

mod common;
use common::{http_get, spawn_actor, start_service, temp_dir};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/observability");

/// The metric names a PromQL expression uses (nudge's, process_*, the
/// recording rules' and `up`); label names and functions are not metrics.
fn metrics_in(expr: &str) -> BTreeSet<String> {
    let mut names = BTreeSet::new();
    // Strings ("...") hold label values, not names.
    let mut outside = String::new();
    let mut quoted = false;
    for c in expr.chars() {
        if c == '"' {
            quoted = !quoted;
        } else if !quoted {
            outside.push(c);
        }
    }
    for token in outside.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == ':')) {
        if token.starts_with("nudge_")
            || token.starts_with("nudge:")
            || token.starts_with("process_")
            || token == "up"
        {
            names.insert(token.to_string());
        }
    }
    names
}

/// Sample names on a Prometheus text page.
fn exported(page: &str) -> BTreeSet<String> {
    page.lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .filter_map(|l| l.split(['{', ' ']).next())
        .map(str::to_string)
        .collect()
}

#[test]
fn the_dashboard_and_the_rules_name_only_metrics_nudge_exports() {
    let dir = temp_dir("observability");
    let job = common::nominal_job(&dir, "watched", 4, 512, 0);
    let learner = common::start_learner_service(&job, &["--metrics-listen", "127.0.0.1:0"]);
    let checkpoint = common::save_victim_in(&dir);
    let policy = common::start_policy_service(&checkpoint, &["--metrics-listen", "127.0.0.1:0"]);
    let evaluator = start_service(&[
        "evaluator",
        "--listen",
        "127.0.0.1:0",
        "--runs",
        dir.to_str().unwrap(),
        "--metrics-listen",
        "127.0.0.1:0",
    ]);
    let actor_metrics = format!("127.0.0.1:{}", common::free_port());
    let _actor = spawn_actor(&[
        "--learner",
        &learner.url,
        "--envs",
        "2",
        "--metrics-listen",
        &actor_metrics,
    ]);
    let mut known = BTreeSet::from(["up".to_string()]);
    for url in [
        learner.metrics.clone().unwrap(),
        policy.metrics.clone().unwrap(),
        evaluator.metrics.clone().unwrap(),
        format!("http://{actor_metrics}"),
    ] {
        let page = (0..50)
            .find_map(|_| {
                let got = http_get(&format!("{url}/metrics"))
                    .ok()
                    .filter(|(code, _)| *code == 200);
                if got.is_none() {
                    std::thread::sleep(std::time::Duration::from_millis(100));
                }
                got
            })
            .unwrap_or_else(|| panic!("{url} serves no metrics"))
            .1;
        known.extend(exported(&page));
    }
    let rules = std::fs::read_to_string(Path::new(DIR).join("rules.yml")).unwrap();
    let mut rule_exprs = Vec::new();
    let mut lines = rules.lines().peekable();
    while let Some(line) = lines.next() {
        let line = line.trim();
        if let Some(name) = line.strip_prefix("- record: ") {
            known.insert(name.trim().to_string());
        } else if let Some(expr) = line.strip_prefix("expr: ") {
            let mut expr = expr.trim_start_matches('|').to_string();
            // A block scalar: the indented lines below.
            while let Some(next) = lines.peek() {
                let next = next.trim();
                if next.is_empty() || next.contains(": ") || next.starts_with("- ") {
                    break;
                }
                expr.push(' ');
                expr.push_str(next);
                lines.next();
            }
            rule_exprs.push(expr);
        }
    }
    assert!(rule_exprs.len() >= 10, "{rule_exprs:?}");
    let dashboard: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(Path::new(DIR).join("dashboard.json")).unwrap(),
    )
    .unwrap();
    let panels = dashboard["panels"].as_array().expect("panels");
    assert!(panels.len() >= 10);
    let mut ids = BTreeSet::new();
    let mut panel_exprs = Vec::new();
    for panel in panels {
        assert!(
            ids.insert(panel["id"].as_u64().expect("an id")),
            "ids repeat"
        );
        assert!(panel["title"].as_str().is_some_and(|t| !t.is_empty()));
        assert!(panel["gridPos"]["w"].as_u64().is_some());
        let targets = panel["targets"].as_array().expect("targets");
        assert!(!targets.is_empty(), "{panel}");
        for t in targets {
            panel_exprs.push(t["expr"].as_str().expect("an expr").to_string());
        }
    }
    for (what, exprs) in [("dashboard", &panel_exprs), ("rules", &rule_exprs)] {
        for expr in exprs {
            let used = metrics_in(expr);
            assert!(!used.is_empty(), "{what}: {expr} names no metric");
            for name in used {
                assert!(
                    known.contains(&name),
                    "{what}: {name} (in {expr}) is not exported by nudge"
                );
            }
        }
    }
    drop((learner, policy, evaluator));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn promtool_checks_the_rules_and_runs_their_tests() {
    if Command::new("promtool").arg("--version").output().is_err() {
        eprintln!(
            "skipped: promtool is not installed (apt-get install prometheus; CI runs deploy/observability/check.sh)"
        );
        return;
    }
    let out = Command::new(Path::new(DIR).join("check.sh"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
