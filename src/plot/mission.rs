//! A mission's figures: localization error, C* and markers in view against
//! time, and a top view of the true and believed paths over the structure
//! — from the report's series (`run --report`) or from a recording (`run
//! --record`), which carry the same samples.

use super::{Figure, Line};
use crate::error::Error;
use crate::mission::{Series, quantile};
use foxglove::Decode;
use foxglove::messages as fx;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// What a mission's figures need.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct MissionSeries {
    pub scene: String,
    /// The scene's required C*.
    pub required_certainty: f64,
    /// The planned blocks' slot centres (world frame, m) and a block's side.
    #[serde(default)]
    pub slots: Vec<[f64; 3]>,
    #[serde(default)]
    pub block_side: f64,
    pub series: Series,
}

/// The figures of a report's fields from a report file.
pub fn read_report(path: &Path, text: &str) -> Result<MissionSeries, Error> {
    serde_json::from_str(text).map_err(|e| Error::Syntax {
        file: path.to_path_buf(),
        line: e.line(),
        reason: format!("not a mission report: {e}"),
    })
}

/// The same samples from a recording: `/mission`'s ticks, `/tf`'s
/// vehicle and estimate at those ticks, the slots' ghosts on `/scene`,
/// the `tidemark` metadata's certainty; a file cut short is read up to
/// its last whole chunk. At most `Series::MAX` samples (every k-th tick).
pub fn read_recording(path: &Path, bytes: &[u8]) -> Result<MissionSeries, Error> {
    let bad = |what: String| Error::io(path, what);
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let stream = mcap::MessageStream::new_with_options(bytes, options)
        .map_err(|e| bad(format!("not an MCAP file: {e}")))?;
    let mut out = MissionSeries::default();
    let mut ticks: Vec<(u64, serde_json::Value)> = Vec::new();
    let mut vehicle: BTreeMap<u64, [f64; 3]> = BTreeMap::new();
    let mut estimate: BTreeMap<u64, [f64; 3]> = BTreeMap::new();
    let mut slots: BTreeMap<String, [f64; 3]> = BTreeMap::new();
    for m in stream {
        // A file cut short ends in a damaged chunk: what came before stands.
        let Ok(m) = m else { break };
        match m.channel.topic.as_str() {
            "/mission" => {
                let v: serde_json::Value = serde_json::from_slice(&m.data)
                    .map_err(|e| bad(format!("/mission at {} ns: {e}", m.log_time)))?;
                ticks.push((m.log_time, v));
            }
            "/tf" => {
                let tf = fx::FrameTransforms::decode(&m.data[..])
                    .map_err(|e| bad(format!("/tf at {} ns: {e}", m.log_time)))?;
                for t in tf.transforms {
                    let Some(p) = t.translation else { continue };
                    let p = [p.x, p.y, p.z];
                    match (t.parent_frame_id.as_str(), t.child_frame_id.as_str()) {
                        ("world", "vehicle") => vehicle.insert(m.log_time, p),
                        ("world", "vehicle_estimate") => estimate.insert(m.log_time, p),
                        _ => None,
                    };
                }
            }
            "/scene" => {
                let s = fx::SceneUpdate::decode(&m.data[..])
                    .map_err(|e| bad(format!("/scene at {} ns: {e}", m.log_time)))?;
                for e in s.entities {
                    if e.id.starts_with("slot_")
                        && let Some(c) = e.cubes.first()
                        && let Some(p) = c.pose.and_then(|p| p.position)
                    {
                        out.block_side = c.size.map_or(0.0, |s| s.x);
                        slots.insert(e.id, [p.x, p.y, p.z]);
                    }
                }
            }
            _ => {}
        }
    }
    let meta = metadata(bytes);
    if let Some(m) = meta.get("tidemark") {
        out.scene = m.get("scene").cloned().unwrap_or_default();
        out.required_certainty = m
            .get("certainty")
            .and_then(|c| c.parse().ok())
            .unwrap_or(0.0);
    }
    if ticks.is_empty() {
        return Err(bad("no /mission messages: not a tidemark recording".into()));
    }
    out.slots = slots.into_values().collect();
    let every = ticks.len().div_ceil(Series::MAX);
    let mut s = Series {
        period: 0.0,
        ..Default::default()
    };
    let at = |map: &BTreeMap<u64, [f64; 3]>, t: u64| map.range(..=t).next_back().map(|(_, p)| *p);
    for (t, v) in ticks.iter().step_by(every) {
        let (Some(truth), Some(belief)) = (at(&vehicle, *t), at(&estimate, *t)) else {
            continue;
        };
        s.time.push(*t as f64 * 1e-9);
        s.truth.push(truth);
        s.belief.push(belief);
        s.error.push(v["error"].as_f64());
        s.certainty.push(v["certainty"].as_f64().unwrap_or(0.0));
        s.markers_in_view
            .push(v["markers_in_view"].as_u64().unwrap_or(0) as usize);
        s.action.push(v["action"].as_u64().map(|a| a as usize));
    }
    if s.time.len() > 1 {
        s.period = s.time[1] - s.time[0];
    }
    out.series = s;
    Ok(out)
}

/// The metadata records before any damage.
fn metadata(bytes: &[u8]) -> BTreeMap<String, BTreeMap<String, String>> {
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let Ok(records) = mcap::read::ChunkFlattener::new_with_options(bytes, options) else {
        return BTreeMap::new();
    };
    records
        .map_while(|r| r.ok())
        .filter_map(|r| match r {
            mcap::records::Record::Metadata(m) => Some((m.name, m.metadata)),
            _ => None,
        })
        .collect()
}

/// The running actions' spans of time, from the samples.
fn action_spans(s: &Series) -> Vec<(f64, f64, String)> {
    let mut spans: Vec<(f64, f64, String)> = Vec::new();
    let mut open: Option<(usize, f64)> = None;
    for (k, a) in s.action.iter().enumerate() {
        let t = s.time[k];
        match (open, a) {
            (Some((i, _)), Some(j)) if i == *j => {}
            (Some((i, t0)), _) => {
                spans.push((t0, t, format!("action {i}")));
                open = a.map(|j| (j, t));
            }
            (None, Some(j)) => open = Some((*j, t)),
            (None, None) => {}
        }
    }
    if let (Some((i, t0)), Some(&t)) = (open, s.time.last()) {
        spans.push((t0, t, format!("action {i}")));
    }
    spans
}

/// The mission's figures, each with the file stem it is written under.
pub fn mission_figures(m: &MissionSeries) -> Vec<(&'static str, Figure)> {
    let s = &m.series;
    let t = &s.time;
    let title = |what: &str| format!("{}: {what}", m.scene);
    let errors: Vec<f64> = s.error.iter().flatten().map(|e| 1e3 * e).collect();
    let mut error = Figure {
        title: title("localization error"),
        x_label: "simulated time, s".into(),
        y_label: "|estimate − truth|, mm".into(),
        lines: vec![Line {
            label: "last fix's error".into(),
            points: t
                .iter()
                .zip(&s.error)
                .map(|(t, e)| e.map(|e| (*t, 1e3 * e)))
                .collect(),
        }],
        ..Default::default()
    };
    if !errors.is_empty() {
        // The report's rule for its own 95th percentile.
        error
            .levels
            .push(("95th percentile".into(), quantile(errors, 0.95)));
    }
    let certainty = Figure {
        title: title("certainty C* of the fused estimate"),
        x_label: "simulated time, s".into(),
        y_label: "C*".into(),
        lines: vec![Line {
            label: "C*".into(),
            points: t
                .iter()
                .zip(&s.certainty)
                .map(|(t, c)| Some((*t, *c)))
                .collect(),
        }],
        levels: vec![("required".into(), m.required_certainty)],
        y_range: Some((0.0, 1.02)),
        legend_below: true,
        ..Default::default()
    };
    let markers = Figure {
        title: title("markers in view and used (actions shaded)"),
        x_label: "simulated time, s".into(),
        y_label: "markers".into(),
        lines: vec![Line {
            label: "markers in view".into(),
            points: t
                .iter()
                .zip(&s.markers_in_view)
                .map(|(t, n)| Some((*t, *n as f64)))
                .collect(),
        }],
        spans: action_spans(s),
        levels: vec![("two".into(), 2.0)],
        ..Default::default()
    };
    let half = 0.5 * m.block_side;
    let top = Figure {
        title: title("top view: true and believed paths over the structure"),
        x_label: "x, m".into(),
        y_label: "y, m".into(),
        lines: vec![
            Line {
                label: "truth".into(),
                points: s.truth.iter().map(|p| Some((p[0], p[1]))).collect(),
            },
            Line {
                label: "belief".into(),
                points: s.belief.iter().map(|p| Some((p[0], p[1]))).collect(),
            },
        ],
        rects: m
            .slots
            .iter()
            .map(|c| [c[0] - half, c[1] - half, c[0] + half, c[1] + half])
            .collect(),
        equal_aspect: true,
        ..Default::default()
    };
    vec![
        ("error", error),
        ("certainty", certainty),
        ("markers", markers),
        ("top", top),
    ]
}
