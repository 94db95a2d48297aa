//! A sweep's figure (success rate against control-noise level, with the
//! Wilson intervals) and Table I's (P(success) and steps against r).

use super::{Figure, Line, Points};
use crate::error::Error;
use crate::mission::{LevelResult, SweepResult};
use std::path::Path;

/// A sweep's table from its JSON file (`sweep --out FILE.json`).
pub fn read_sweep(path: &Path, text: &str) -> Result<SweepResult, Error> {
    serde_json::from_str(text).map_err(|e| Error::Syntax {
        file: path.to_path_buf(),
        line: e.line(),
        reason: format!("not a sweep's JSON: {e}"),
    })
}

/// Success rate against the level, each with its 95% Wilson interval.
pub fn sweep_figure(scene: &str, levels: &[LevelResult]) -> Figure {
    Figure {
        title: format!("{scene}: success rate against control noise"),
        x_label: "control noise".into(),
        y_label: "success rate (95% Wilson interval)".into(),
        points: vec![Points {
            label: format!(
                "missions succeeded, of {}",
                levels.first().map_or(0, |l| l.missions)
            ),
            points: levels
                .iter()
                .enumerate()
                .map(|(k, l)| (k as f64, l.success_rate, l.interval[0], l.interval[1]))
                .collect(),
        }],
        x_names: Some(levels.iter().map(|l| l.noise.name.clone()).collect()),
        y_range: Some((0.0, 1.05)),
        ..Default::default()
    }
}

/// Table I: P(success) and steps against the cluster radius (rows of r,
/// steps, P; a radius without a plan left out), two panels.
pub fn table_one_figure(scene: &str, rows: &[(f64, usize, f64)]) -> Vec<Figure> {
    let line = |label: &str, v: &[(f64, usize, f64)], f: fn(&(f64, usize, f64)) -> f64| Line {
        label: label.into(),
        points: v.iter().map(|r| Some((r.0, f(r)))).collect(),
    };
    let p = Figure {
        title: format!("{scene}: predicted P(success) against cluster radius"),
        x_label: "cluster radius r, m".into(),
        y_label: "P(success)".into(),
        lines: vec![line("P(success)", rows, |r| r.2)],
        y_range: Some((0.0, 1.05)),
        ..Default::default()
    };
    let steps = Figure {
        title: format!("{scene}: steps against cluster radius"),
        x_label: "cluster radius r, m".into(),
        y_label: "steps (blocks + marker moves)".into(),
        lines: vec![line("steps", rows, |r| r.1 as f64)],
        ..Default::default()
    };
    vec![p, steps]
}
