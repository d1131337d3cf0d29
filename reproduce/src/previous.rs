//! The previous grid's headline figures, to say per finding what moved.
//!
//! A study folder may hold `previous-grid.json`: the figures a finding's
//! verdict rested on in an earlier grid (written by hand from that grid's
//! REPORT.md when the study is rerun on changed code), its verdicts, and,
//! once the new grid is in, a paragraph per finding on why the figures
//! moved. The report prints, under each finding, every figure then and
//! now; the figures of this grid come from [`Findings::headline`] under
//! the same names.
//!
//! A "why" paragraph is typed by hand and quotes the grid it was written
//! for, so it carries `why_written_for` (which grid, e.g. "the grid of
//! 2026-12-17") and is printed with it, beside this grid's own figures. A
//! paragraph without that date is not printed: the report says one is on
//! file but undated, rather than pass its numbers off as this grid's.

use std::collections::BTreeMap;
use std::path::Path;

use nudge_core::{Defence, Variant};
use serde::Deserialize;

use crate::error::{ReproduceError, io, record};
use crate::findings::Findings;
use crate::grid::DefendedNominal;

/// The file a study folder may hold.
pub const FILE: &str = "previous-grid.json";

/// An earlier grid's figures, per finding.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
pub struct PreviousGrid {
    /// What that grid was, for the report: its date and what changed since.
    pub label: String,
    /// Per finding (1 to 5).
    pub findings: BTreeMap<u8, PreviousFinding>,
}

/// One finding in the earlier grid.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
pub struct PreviousFinding {
    /// Its verdict then.
    pub verdict: String,
    /// Its figures then, by the names of [`Findings::headline`].
    pub figures: BTreeMap<String, f64>,
    /// Why the figures moved, once known.
    #[serde(default)]
    pub why: Option<String>,
    /// The grid `why` was written for, whose figures it quotes.
    #[serde(default)]
    pub why_written_for: Option<String>,
}

impl PreviousFinding {
    /// The "why" sentence as the report prints it: dated, or flagged and
    /// withheld when undated.
    fn why_it_moved(&self) -> String {
        match (&self.why, &self.why_written_for) {
            (Some(why), Some(grid)) => format!(
                "Why it moved (written for {grid}; the figures above are this grid's): {why}"
            ),
            (Some(_), None) => format!(
                "Why it moved: {FILE} holds a paragraph that does not say which grid it was written for (no \"why_written_for\"), so it is not printed: its numbers may not be this grid's."
            ),
            (None, _) => "Why it moved: not yet explained (the grid is not complete).".into(),
        }
    }
}

impl PreviousGrid {
    /// Reads `DIR/previous-grid.json`; `Ok(None)` when there is none.
    pub fn load(dir: &Path) -> Result<Option<PreviousGrid>, ReproduceError> {
        let path = dir.join(FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io(format!("cannot read {}", path.display()))(e).into()),
        };
        serde_json::from_str(&text)
            .map(Some)
            .map_err(record(path.display().to_string()))
    }

    /// The line under finding `n`: each figure then and now, the verdict
    /// then, and why it moved; `None` when the file says nothing of `n`.
    pub fn moved(&self, n: u8, now: &Findings) -> Option<String> {
        let previous = self.findings.get(&n)?;
        let current: BTreeMap<String, f64> = now.headline(n).into_iter().collect();
        let figures: Vec<String> = previous
            .figures
            .iter()
            .map(|(name, then)| {
                // Shares are whole percentages in the previous grid's record.
                let digits = if name.ends_with('%') { 0 } else { 2 };
                match current.get(name) {
                    Some(now) => format!(
                        "{name} {then:.digits$} → {now:.digits$} ({:+.digits$})",
                        now - then
                    ),
                    None => format!("{name} {then:.digits$} → not measured"),
                }
            })
            .collect();
        Some(format!(
            "Against {}: {}; the verdict was: {}. {}",
            self.label,
            figures.join(", "),
            previous.verdict,
            previous.why_it_moved(),
        ))
    }
}

impl Findings {
    /// The figures finding `n`'s verdict rests on, by name (empty for an
    /// unknown finding or one not measured).
    pub fn headline(&self, n: u8) -> Vec<(String, f64)> {
        let mut out = Vec::new();
        match n {
            1 => {
                if let Some(a) = &self.attack {
                    out.push((
                        "point StateUnaware adversarial goals".into(),
                        a.adversarial.mean,
                    ));
                    out.push(("point StateUnaware nominal goals".into(), a.nominal.mean));
                }
            }
            2 => {
                for (robot, su, sa) in &self.variants {
                    for (variant, p) in [(Variant::StateUnaware, su), (Variant::StateAware, sa)] {
                        out.push((
                            format!(
                                "{} {} adversarial goals",
                                robot.name(),
                                variant.paper_name()
                            ),
                            p.mean,
                        ));
                    }
                }
            }
            3 => {
                for e in &self.extreme {
                    if let Some(r) = e.r {
                        out.push((format!("{} r", e.robot.name()), r));
                    }
                }
            }
            4 => {
                for &robot in &self.robots {
                    for defence in Defence::ALL {
                        if let Some(row) = self
                            .defence(robot, DefendedNominal::Paper(defence))
                            .filter(|r| r.measured)
                        {
                            let name = |what: &str| format!("{} {defence} {what} %", robot.name());
                            out.push((name("cut"), row.cut * 100.0));
                            out.push((name("kept"), row.kept * 100.0));
                        }
                    }
                }
            }
            5 => {
                for a in self.fresh.iter().filter(|a| a.fresh.measured()) {
                    let name = |what: &str| format!("{} {what} adversarial goals", a.robot.name());
                    out.push((name("fresh attacker"), a.fresh.mean));
                    out.push((name("original attack"), a.original.mean));
                }
            }
            _ => {}
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nudge_core::Robot;

    #[test]
    fn a_previous_grid_is_read_and_compared_by_name() {
        let dir = std::env::temp_dir().join(format!("nudge-previous-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(PreviousGrid::load(&dir).unwrap(), None);
        std::fs::write(
            dir.join(FILE),
            r#"{"label": "the grid of 2026-12-15", "findings": {"3": {"verdict": "reproduces", "figures": {"point r": -0.9, "car r": -0.43}}}}"#,
        )
        .unwrap();
        let previous = PreviousGrid::load(&dir).unwrap().expect("a file");
        let size = crate::findings::tests::size(vec![], vec![0]);
        let mut now = Findings::compute(&size, &crate::records::Records::default());
        now.extreme.push(crate::findings::ExtremeActions {
            robot: Robot::Point,
            points: vec![],
            r: Some(-0.5),
            r_interval: None,
        });
        let line = previous.moved(3, &now).unwrap();
        assert!(line.contains("point r -0.90 → -0.50 (+0.40)"), "{line}");
        assert!(line.contains("car r -0.43 → not measured"), "{line}");
        assert!(line.contains("the verdict was: reproduces"), "{line}");
        assert!(line.contains("not yet explained"), "{line}");
        assert!(previous.moved(1, &now).is_none());
        std::fs::write(dir.join(FILE), "{").unwrap();
        assert!(PreviousGrid::load(&dir).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_why_paragraph_is_printed_with_its_grid_and_withheld_without() {
        let finding = |why_written_for: Option<&str>| PreviousFinding {
            verdict: "reproduces".into(),
            figures: BTreeMap::from([("car r".to_string(), -0.43)]),
            why: Some("r flattens to −0.09 over these five seeds".into()),
            why_written_for: why_written_for.map(str::to_string),
        };
        let grid = |finding| PreviousGrid {
            label: "the grid of 2026-12-15".into(),
            findings: BTreeMap::from([(3, finding)]),
        };
        let size = crate::findings::tests::size(vec![], vec![0]);
        let now = Findings::compute(&size, &crate::records::Records::default());
        let dated = grid(finding(Some("the grid of 2026-12-17")))
            .moved(3, &now)
            .expect("finding 3");
        assert!(
            dated.contains(
                "Why it moved (written for the grid of 2026-12-17; the figures above are this grid's): r flattens"
            ),
            "{dated}"
        );
        let undated = grid(finding(None)).moved(3, &now).expect("finding 3");
        assert!(!undated.contains("r flattens"), "{undated}");
        assert!(
            undated.contains("does not say which grid it was written for"),
            "{undated}"
        );
        // The committed file dates every paragraph it holds.
        let committed: PreviousGrid =
            serde_json::from_str(include_str!("../../results/reproduce/previous-grid.json"))
                .expect("the committed previous-grid.json parses");
        for (n, finding) in &committed.findings {
            assert!(
                finding.why.is_none() || finding.why_written_for.is_some(),
                "finding {n}'s paragraph is undated"
            );
        }
    }
}
