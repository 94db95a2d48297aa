//! Sweeps: missions over seeds and control-noise levels, run in parallel
//! (rayon), each deterministic by its seed, with the success rate of each
//! level and its Wilson score interval.

use super::{ControlNoise, Mission, MissionConfig, MissionError, Report};
use crate::localization::SourceKind;
use crate::planning::Plan;
use crate::scene::Scene;
use rayon::prelude::*;
use serde::Serialize;

/// What to sweep.
#[derive(Clone, Debug)]
pub struct SweepConfig {
    pub levels: Vec<ControlNoise>,
    /// Seeds `first_seed .. first_seed + seeds`.
    pub seeds: u64,
    pub first_seed: u64,
    pub localization: SourceKind,
    /// Seconds from a frame's exposure to its fix; default one camera
    /// period (see `MissionConfig::camera_latency`).
    pub camera_latency: Option<f64>,
}

/// One noise level's missions.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LevelResult {
    pub noise: ControlNoise,
    pub missions: usize,
    pub successes: usize,
    pub success_rate: f64,
    /// 95% Wilson score interval of the success rate.
    pub interval: [f64; 2],
    pub mean_blocks_seated: f64,
    pub mean_two_in_view: f64,
    pub mean_localization_error: f64,
    /// Each failed seed and why.
    pub failures: Vec<(u64, String)>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepResult {
    pub scene: String,
    pub localization: SourceKind,
    pub levels: Vec<LevelResult>,
}

impl SweepResult {
    /// The results as CSV: a header, then one row per level.
    pub fn to_csv(&self) -> String {
        let mut t = String::from(
            "control_noise,missions,successes,success_rate,ci_low,ci_high,mean_blocks_seated,mean_two_in_view,mean_localization_error\n",
        );
        for l in &self.levels {
            t += &format!(
                "\"{}\",{},{},{},{},{},{},{},{}\n",
                l.noise.name,
                l.missions,
                l.successes,
                l.success_rate,
                l.interval[0],
                l.interval[1],
                l.mean_blocks_seated,
                l.mean_two_in_view,
                l.mean_localization_error
            );
        }
        t
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a sweep serializes") + "\n"
    }
}

/// The 95% Wilson score interval of `k` successes in `n` trials.
pub fn wilson_interval(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let d = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / d;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / d;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Runs every (level, seed) mission in parallel; `done` is called after
/// each.
pub fn sweep(
    scene: &Scene,
    plan: &Plan,
    config: &SweepConfig,
    done: &(dyn Fn() + Sync),
) -> Result<SweepResult, MissionError> {
    let jobs: Vec<(usize, u64)> = (0..config.levels.len())
        .flat_map(|l| (0..config.seeds).map(move |s| (l, config.first_seed + s)))
        .collect();
    let reports: Vec<Result<(usize, Report), MissionError>> = jobs
        .par_iter()
        .map(|&(l, seed)| {
            let mut mc = MissionConfig::new(config.localization, config.levels[l].clone(), seed);
            mc.camera_latency = config.camera_latency;
            let r = Mission::new(scene, Some(plan), &mc).and_then(|mut m| m.run());
            done();
            r.map(|r| (l, r))
        })
        .collect();
    let mut by_level: Vec<Vec<Report>> = vec![Vec::new(); config.levels.len()];
    for r in reports {
        let (l, report) = r?;
        by_level[l].push(report);
    }
    let levels = by_level
        .into_iter()
        .zip(&config.levels)
        .map(|(reports, noise)| {
            let n = reports.len();
            let k = reports.iter().filter(|r| r.success).count();
            let mean =
                |f: &dyn Fn(&Report) -> f64| reports.iter().map(f).sum::<f64>() / n.max(1) as f64;
            LevelResult {
                noise: noise.clone(),
                missions: n,
                successes: k,
                success_rate: if n > 0 { k as f64 / n as f64 } else { 0.0 },
                interval: wilson_interval(k, n),
                mean_blocks_seated: mean(&|r| r.blocks_seated as f64),
                mean_two_in_view: mean(&|r| r.two_in_view),
                mean_localization_error: mean(&|r| r.localization_error.mean),
                failures: reports
                    .iter()
                    .filter(|r| !r.success)
                    .map(|r| (r.seed, r.failure.clone().unwrap_or_default()))
                    .collect(),
            }
        })
        .collect();
    Ok(SweepResult {
        scene: scene.name.clone(),
        localization: config.localization,
        levels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_matches_published_values() {
        // Newcombe (1998), Table I: 81 of 263 → 0.2553 to 0.3662.
        let [lo, hi] = wilson_interval(81, 263);
        assert!(
            (lo - 0.2553).abs() < 5e-4 && (hi - 0.3662).abs() < 5e-4,
            "{lo} {hi}"
        );
        let [lo, hi] = wilson_interval(10, 10);
        assert!(
            (hi - 1.0).abs() < 1e-12 && (lo - 0.7225).abs() < 5e-4,
            "{lo} {hi}"
        );
    }
}
