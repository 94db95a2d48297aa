//! Sweeps: missions over seeds and control-noise levels, run in parallel
//! (rayon), each deterministic by its seed, with the success rate of each
//! level and its Wilson score interval.

use super::{ControlNoise, Mission, MissionConfig, MissionError};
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
    /// Faults put into every mission, and the vehicle's responses.
    pub faults: Vec<crate::scene::Fault>,
    pub responses: super::Responses,
    /// Record every case to an MCAP file in a folder (`Recorder`).
    pub record: Option<CaseRecording>,
}

/// Where a sweep's cases are recorded: `dir/case_NNNN_seedS.mcap`, every
/// `image_every`-th camera image kept (`Recorder::create`).
#[derive(Clone, Debug, PartialEq)]
pub struct CaseRecording {
    pub dir: std::path::PathBuf,
    pub image_every: u32,
}

impl CaseRecording {
    /// The file of case `case`.
    pub fn path(&self, case: &Case) -> std::path::PathBuf {
        self.dir
            .join(format!("case_{:04}_seed{}.mcap", case.index, case.seed))
    }
}

/// One noise level's missions.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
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
    /// Retries a mission, and the share of missions that needed any.
    pub mean_retries: f64,
    pub with_retries: f64,
    /// The largest true lateral error of a seated block in a successful
    /// mission, m.
    pub max_placement_error: f64,
    /// Each failed seed and why.
    pub failures: Vec<(u64, String)>,
}

#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct SweepResult {
    pub scene: String,
    pub localization: SourceKind,
    pub levels: Vec<LevelResult>,
}

impl SweepResult {
    /// The results as CSV: a header, then one row per level.
    pub fn to_csv(&self) -> String {
        let mut t = String::from(
            "control_noise,missions,successes,success_rate,ci_low,ci_high,mean_blocks_seated,mean_two_in_view,mean_localization_error,mean_retries,with_retries,max_placement_error\n",
        );
        for l in &self.levels {
            t += &format!(
                "\"{}\",{},{},{},{},{},{},{},{},{},{},{}\n",
                l.noise.name,
                l.missions,
                l.successes,
                l.success_rate,
                l.interval[0],
                l.interval[1],
                l.mean_blocks_seated,
                l.mean_two_in_view,
                l.mean_localization_error,
                l.mean_retries,
                l.with_retries,
                l.max_placement_error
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

/// One mission of a sweep: its number in the sweep's fixed order (level
/// by level, seed by seed), its level and its seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Case {
    pub index: usize,
    pub level: usize,
    pub seed: u64,
}

impl SweepConfig {
    /// Every case, in order: case `l · seeds + s` is level `l`, seed
    /// `first_seed + s`.
    pub fn cases(&self) -> Vec<Case> {
        let seeds = self.seeds as usize;
        (0..self.levels.len() * seeds)
            .map(|index| Case {
                index,
                level: index / seeds,
                seed: self.first_seed + (index % seeds) as u64,
            })
            .collect()
    }
}

/// Shard `index` of `count` (counted from 0): the cases whose number is
/// `index` modulo `count`, so that every shard gets levels and seeds alike.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub fn new(index: usize, count: usize) -> Result<Shard, crate::error::Error> {
        if count == 0 || index >= count {
            return Err(crate::error::Error::value(
                "shard",
                format!("{index}/{count}"),
                "must be I/N with N ≥ 1 and 0 ≤ I < N (I counts from 0)",
            ));
        }
        Ok(Shard { index, count })
    }

    /// This shard's cases of `cases`.
    pub fn of(&self, cases: &[Case]) -> Vec<Case> {
        cases
            .iter()
            .copied()
            .filter(|c| c.index % self.count == self.index)
            .collect()
    }
}

/// What one case gave, as a shard's output holds it (one JSON line): enough
/// to merge shards into the table the whole sweep gives.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct CaseResult {
    pub case: usize,
    /// Cases in the whole sweep, and seeds a level.
    pub cases: usize,
    pub seeds: u64,
    pub scene: String,
    pub localization: SourceKind,
    pub level: usize,
    pub noise: ControlNoise,
    pub seed: u64,
    pub success: bool,
    pub failure: Option<String>,
    pub blocks_seated: usize,
    pub two_in_view: f64,
    pub localization_error: f64,
    pub simulated_time: f64,
    /// Retries the mission took, and its largest true lateral error of a
    /// seated block (m); absent from shard files written before they were.
    #[serde(default)]
    pub retries: usize,
    #[serde(default)]
    pub max_placement_error: f64,
}

impl CaseResult {
    pub fn to_json_line(&self) -> String {
        serde_json::to_string(self).expect("a case serializes") + "\n"
    }
}

/// Runs `cases` of the sweep in parallel; `done` is told of each as it
/// finishes (from the worker threads, in no fixed order). The results come
/// back in the cases' order.
pub fn run_cases(
    scene: &Scene,
    plan: &Plan,
    config: &SweepConfig,
    cases: &[Case],
    done: &(dyn Fn(&CaseResult) + Sync),
) -> Result<Vec<CaseResult>, MissionError> {
    let total = config.levels.len() * config.seeds as usize;
    cases
        .par_iter()
        .map(|c| {
            let noise = config.levels[c.level].clone();
            let mut mc = MissionConfig::new(config.localization, noise.clone(), c.seed);
            mc.camera_latency = config.camera_latency;
            mc.faults = config.faults.clone();
            mc.responses = config.responses;
            let mut mission = Mission::new(scene, Some(plan), &mc)?;
            let r = match &config.record {
                Some(rec) => {
                    let mut recorder =
                        super::Recorder::create(&rec.path(c), &mission, rec.image_every)?;
                    let r = mission.run_with(&mut [&mut recorder])?;
                    recorder.finish()?;
                    r
                }
                None => mission.run()?,
            };
            let result = CaseResult {
                case: c.index,
                cases: total,
                seeds: config.seeds,
                scene: scene.name.clone(),
                localization: config.localization,
                level: c.level,
                noise,
                seed: c.seed,
                success: r.success,
                failure: r.failure.clone(),
                blocks_seated: r.blocks_seated,
                two_in_view: r.two_in_view,
                localization_error: r.localization_error.mean,
                simulated_time: r.simulated_time,
                retries: r.retries,
                max_placement_error: r.max_placement_error,
            };
            done(&result);
            Ok(result)
        })
        .collect()
}

/// The table of a sweep from its cases' results (any order; each case
/// once): per level in order, the success rate with its interval and the
/// means, over the seeds in order.
pub fn summarize(results: &[CaseResult]) -> SweepResult {
    let mut sorted: Vec<&CaseResult> = results.iter().collect();
    sorted.sort_by_key(|r| r.case);
    let mut levels: Vec<LevelResult> = Vec::new();
    let mut start = 0;
    while start < sorted.len() {
        let level = sorted[start].level;
        let end = start
            + sorted[start..]
                .iter()
                .take_while(|r| r.level == level)
                .count();
        levels.push(level_result(&sorted[start..end]));
        start = end;
    }
    SweepResult {
        scene: sorted.first().map(|r| r.scene.clone()).unwrap_or_default(),
        localization: sorted
            .first()
            .map_or(SourceKind::Projected, |r| r.localization),
        levels,
    }
}

fn level_result(cases: &[&CaseResult]) -> LevelResult {
    let n = cases.len();
    let k = cases.iter().filter(|r| r.success).count();
    let mean =
        |f: &dyn Fn(&CaseResult) -> f64| cases.iter().map(|r| f(r)).sum::<f64>() / n.max(1) as f64;
    LevelResult {
        noise: cases[0].noise.clone(),
        missions: n,
        successes: k,
        success_rate: if n > 0 { k as f64 / n as f64 } else { 0.0 },
        interval: wilson_interval(k, n),
        mean_blocks_seated: mean(&|r| r.blocks_seated as f64),
        mean_two_in_view: mean(&|r| r.two_in_view),
        mean_localization_error: mean(&|r| r.localization_error),
        mean_retries: mean(&|r| r.retries as f64),
        with_retries: mean(&|r| if r.retries > 0 { 1.0 } else { 0.0 }),
        max_placement_error: cases
            .iter()
            .filter(|r| r.success)
            .map(|r| r.max_placement_error)
            .fold(0.0, f64::max),
        failures: cases
            .iter()
            .filter(|r| !r.success)
            .map(|r| (r.seed, r.failure.clone().unwrap_or_default()))
            .collect(),
    }
}

/// Runs every (level, seed) mission in parallel; `done` is called after
/// each.
pub fn sweep(
    scene: &Scene,
    plan: &Plan,
    config: &SweepConfig,
    done: &(dyn Fn() + Sync),
) -> Result<SweepResult, MissionError> {
    let results = run_cases(scene, plan, config, &config.cases(), &|_| done())?;
    let mut table = summarize(&results);
    table.scene = scene.name.clone();
    table.localization = config.localization;
    Ok(table)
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
