//! What a mission did: per action and overall, from the report's own
//! statistics of the estimate against the truth.

use super::ControlNoise;
use crate::control::ActionOutcome;
use crate::localization::SourceKind;
use crate::planning::Action;
use nalgebra::Vector3;
use serde::Serialize;

/// Statistics of the estimate's error against the truth, m.
/// The `q` quantile of `v` (not empty): the value at rank round(q (n − 1))
/// of the sorted values.
pub fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ErrorStats {
    pub samples: usize,
    pub mean: f64,
    pub p95: f64,
    pub max: f64,
    pub horizontal_mean: f64,
    pub horizontal_p95: f64,
}

impl ErrorStats {
    pub(crate) fn of(errors: &[Vector3<f64>]) -> ErrorStats {
        if errors.is_empty() {
            return ErrorStats::default();
        }
        let full: Vec<f64> = errors.iter().map(|e| e.norm()).collect();
        let flat: Vec<f64> = errors.iter().map(|e| e.xy().norm()).collect();
        let n = errors.len() as f64;
        ErrorStats {
            samples: errors.len(),
            mean: full.iter().sum::<f64>() / n,
            p95: quantile(full.clone(), 0.95),
            max: full.iter().copied().fold(0.0, f64::max),
            horizontal_mean: flat.iter().sum::<f64>() / n,
            horizontal_p95: quantile(flat, 0.95),
        }
    }
}

/// Spread of position estimates about the truth while holding still,
/// per axis (m): from each marker alone, and fused from two or more.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct HoverStats {
    pub seconds: f64,
    /// Standard deviation (x, y, z) of single-marker readings, per marker
    /// seen, and their mean.
    pub one_marker_std: [f64; 3],
    pub one_marker_std_by_marker: Vec<(usize, [f64; 3])>,
    pub one_marker_samples: usize,
    /// Standard deviation (x, y, z) of fused estimates of two or more.
    pub fused_std: [f64; 3],
    pub fused_samples: usize,
}

/// What the consistency gate did over a mission.
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct GateStats {
    /// Whether the gate ran.
    pub enabled: bool,
    /// Marker readings tested, and those left out.
    pub readings: u64,
    pub rejected: u64,
    /// Of those left out, the good ones: a real marker's reading, its
    /// plate where the map has it (the truth tells, for the report).
    pub rejected_good: u64,
    /// Markers taken for moved, and put back by their survey.
    pub markers_moved: u64,
    pub markers_resurveyed: u64,
}

/// Wall-clock figures: the only part of a report that differs between
/// runs of the same scene and seed.
/// The mission over time, for plots and for checking a recording: one
/// sample a `period` of simulated time, at the first control tick at or
/// after each multiple of it. The period starts at `Series::PERIOD` and doubles (every other
/// sample dropped) whenever the series would pass `Series::MAX` samples, so
/// a mission of any length leaves a few thousand.
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Series {
    pub period: f64,
    /// Simulated time, s.
    pub time: Vec<f64>,
    /// The vehicle's true position and what it believed (world frame, m).
    pub truth: Vec<[f64; 3]>,
    pub belief: Vec<[f64; 3]>,
    /// The last fix's error, |fused estimate − truth at its exposure| (m);
    /// none before the first fix.
    pub error: Vec<Option<f64>>,
    /// C* of the last fused estimate (0 before the first).
    pub certainty: Vec<f64>,
    /// Markers in view and used in the last fix.
    pub markers_in_view: Vec<usize>,
    /// The running action's index, if one runs.
    pub action: Vec<Option<usize>>,
}

impl Series {
    /// The first sampling period, s.
    pub const PERIOD: f64 = 0.5;
    /// At most this many samples.
    pub const MAX: usize = 4096;

    pub(crate) fn new() -> Series {
        Series {
            period: Series::PERIOD,
            ..Default::default()
        }
    }

    /// Takes the tick's sample if one is due: the first tick at or after
    /// each multiple of the period.
    pub(crate) fn sample(&mut self, tick: &super::Tick, error: Option<f64>) {
        if let Some(&last) = self.time.last()
            && (tick.time / self.period + 1e-9).floor() <= (last / self.period + 1e-9).floor()
        {
            return;
        }
        let v = |p: &Vector3<f64>| [p.x, p.y, p.z];
        self.time.push(tick.time);
        self.truth.push(v(&tick.truth.position));
        self.belief.push(v(&tick.belief.position));
        self.error.push(error);
        self.certainty
            .push(tick.estimate.as_ref().map_or(0.0, |e| e.certainty));
        self.markers_in_view.push(tick.markers_in_view);
        self.action.push(tick.action);
        if self.time.len() > Series::MAX {
            self.thin();
        }
    }

    /// Every other sample, from the first: the period doubled.
    fn thin(&mut self) {
        fn halve<T: Clone>(v: &mut Vec<T>) {
            *v = v.iter().step_by(2).cloned().collect();
        }
        halve(&mut self.time);
        halve(&mut self.truth);
        halve(&mut self.belief);
        halve(&mut self.error);
        halve(&mut self.certainty);
        halve(&mut self.markers_in_view);
        halve(&mut self.action);
        self.period *= 2.0;
    }

    pub fn len(&self) -> usize {
        self.time.len()
    }

    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Timing {
    pub wall_time: f64,
    pub real_time_factor: f64,
}

/// What a mission did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    pub scene: String,
    pub localization: SourceKind,
    pub control_noise: ControlNoise,
    /// Seconds from a frame's exposure to its fix.
    pub camera_latency: f64,
    pub seed: u64,
    pub success: bool,
    /// Why it failed: the first failed action and its reason, or the time
    /// limit.
    pub failure: Option<String>,
    pub actions_planned: usize,
    pub actions_done: usize,
    /// Blocks the plan seats: placed (handed over at their slots) or
    /// moved from where they stand (MOVEBLOCK).
    pub blocks_planned: usize,
    /// Blocks sitting in their slots (a moved one in the slot it was set
    /// down in), within 5 mm and level, at the end.
    pub blocks_seated: usize,
    pub marker_moves: usize,
    /// Of `blocks_planned`, the blocks moved from where they stood (a
    /// block relayed counts once).
    #[serde(skip_serializing_if = "crate::planning::is_zero")]
    pub block_moves: usize,
    /// Retries taken over all actions (a missed grasp, a load that did not
    /// seat), and the seconds they cost.
    pub retries: usize,
    pub retry_time: f64,
    /// The largest true lateral error of a block seated by an action
    /// against its slot, m (0 without one): each block judged where the
    /// mission left it, whether placed there or moved there from the
    /// supply.
    pub max_placement_error: f64,
    pub camera_ticks: u64,
    /// Share of camera ticks with two markers or more in view (found by the
    /// source: detected in the rendered frame, or projected).
    pub two_in_view: f64,
    /// Share of camera ticks whose fix fused two markers or more: in view
    /// and passed by the consistency gate.
    pub two_used: f64,
    /// Share of camera ticks with no fix at all.
    pub no_fix: f64,
    pub localization_error: ErrorStats,
    pub simulated_time: f64,
    pub hover: Option<HoverStats>,
    /// The consistency gate's work.
    pub gate: GateStats,
    /// Each fault put in: when it struck, when the vehicle sensed it and
    /// how, when it was back to work, and what it cost.
    pub faults: Vec<super::FaultRecord>,
    pub actions: Vec<ActionOutcome>,
    /// The scene's required C*, the planned blocks' slot centres (world
    /// frame, m) and a block's side (m): what plots draw the series over.
    pub required_certainty: f64,
    pub slots: Vec<[f64; 3]>,
    pub block_side: f64,
    /// The mission over time (decimated to at most `Series::MAX` samples).
    pub series: Series,
    pub timing: Timing,
}

impl Report {
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a report serializes") + "\n"
    }
}

/// An action in a few words.
pub fn describe(a: &Action) -> String {
    match a {
        Action::PlaceBlock { slot } => format!("place block at {slot:?}"),
        Action::MoveMarker {
            marker, from, to, ..
        } => {
            format!("move marker {marker} from {from:?} to {to:?}{}", yaws(a))
        }
        Action::MoveBlock { from, to, .. } => {
            format!("move block from {from:?} to {to:?}{}", yaws(a))
        }
    }
}

/// A move's headings, where the plan gives them, in a few words.
fn yaws(a: &Action) -> String {
    match a {
        Action::MoveMarker { yaw: Some(y), .. } | Action::MoveBlock { yaw: Some(y), .. } => {
            format!(
                " (yaw {:.0}° to {:.0}°)",
                y[0].to_degrees(),
                y[1].to_degrees()
            )
        }
        _ => String::new(),
    }
}

fn std3(v: &[Vector3<f64>]) -> [f64; 3] {
    if v.len() < 2 {
        return [0.0; 3];
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<Vector3<f64>>() / n;
    std::array::from_fn(|k| {
        (v.iter().map(|e| (e[k] - mean[k]).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    })
}

pub(crate) fn hover_stats(
    seconds: f64,
    single: &[(usize, Vector3<f64>)],
    fused: &[Vector3<f64>],
) -> HoverStats {
    let mut markers: Vec<usize> = single.iter().map(|(m, _)| *m).collect();
    markers.sort_unstable();
    markers.dedup();
    let by: Vec<(usize, [f64; 3])> = markers
        .iter()
        .map(|&m| {
            let v: Vec<Vector3<f64>> = single
                .iter()
                .filter(|(k, _)| *k == m)
                .map(|(_, e)| *e)
                .collect();
            (m, std3(&v))
        })
        .collect();
    let n = by.len().max(1) as f64;
    HoverStats {
        seconds,
        one_marker_std: std::array::from_fn(|k| by.iter().map(|(_, s)| s[k]).sum::<f64>() / n),
        one_marker_std_by_marker: by,
        one_marker_samples: single.len(),
        fused_std: std3(fused),
        fused_samples: fused.len(),
    }
}
