//! `tidemark plot`, `plan --plot`, `noise validate --plot`: each file a
//! valid PNG (decoded by the `image` crate) or SVG, drawing the series it
//! was given, point for point.

mod common;

use common::{scene_path, scratch, tidemark};
use std::path::Path;
use std::process::Output;

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The first series' colour (`plot::PALETTE[0]`) as SVG writes it.
const FIRST: &str = "#0072B2";

/// The points of each polyline drawn in `colour` at width 2 (the series;
/// legends are drawn at width 1).
fn series(svg: &str, colour: &str) -> Vec<usize> {
    let tag = format!("stroke=\"{colour}\" stroke-width=\"2\" points=\"");
    svg.match_indices(&tag)
        .map(|(i, _)| {
            let rest = &svg[i + tag.len()..];
            rest[..rest.find('"').unwrap()].split_whitespace().count()
        })
        .collect()
}

/// A PNG of `w`×`h` pixels with at least `n` pixels of the first series'
/// colour.
fn png(path: &Path, w: u32, h: u32, n: usize) {
    let img = image::open(path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (w, h), "{path:?}");
    let drawn = img.pixels().filter(|p| p.0 == [0, 114, 178]).count();
    assert!(drawn >= n, "{path:?}: {drawn} pixels of the first series");
}

#[test]
fn a_missions_report_and_its_recording_plot_the_same_series() {
    let dir = scratch("plot-mission");
    let (report, record) = (dir.join("report.json"), dir.join("run.mcap"));
    ok(&tidemark(&[
        "run",
        &scene_path("wall.ron"),
        "--localization",
        "projected",
        "--time-limit",
        "120",
        "--report",
        s(&report),
        "--record",
        s(&record),
    ]));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let samples = r["series"]["time"].as_array().unwrap().len();
    assert_eq!(samples, 241, "a sample at 0, 0.5, …, 120 s");
    let errors = r["series"]["error"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| !e.is_null())
        .count();
    for (input, out) in [
        (&report, dir.join("from_report")),
        (&record, dir.join("from_mcap")),
    ] {
        let o = tidemark(&["plot", s(input), "--out", s(&out)]);
        ok(&o);
        for name in ["error", "certainty", "markers", "top"] {
            png(&out.join(format!("{name}.png")), 1000, 420, 200);
            let svg = std::fs::read_to_string(out.join(format!("{name}.svg"))).unwrap();
            assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        }
        let svg = |n: &str| std::fs::read_to_string(out.join(format!("{n}.svg"))).unwrap();
        if input == &report {
            // One point per sample: C* and markers at every sample, the
            // error from the first fix on (none missing after it).
            assert_eq!(series(&svg("certainty"), FIRST), [samples]);
            assert_eq!(series(&svg("markers"), FIRST), [samples]);
            assert_eq!(series(&svg("error"), FIRST), [errors]);
            assert_eq!(series(&svg("top"), FIRST), [samples]);
        } else {
            // The recording holds every control tick: 4000 of 120 s.
            let n = series(&svg("certainty"), FIRST);
            assert_eq!(n.len(), 1);
            assert!((3990..=4001).contains(&n[0]), "{n:?}");
        }
        let c = svg("certainty");
        assert!(c.contains("required ("), "the scene's certainty drawn");
        assert!(svg("error").contains("95th percentile"));
    }
    // Not a report: refused by name, nothing written.
    let bad = dir.join("bad.json");
    std::fs::write(&bad, "{\"scene\": \"x\"}").unwrap();
    let out = dir.join("never");
    let o = tidemark(&["plot", s(&bad), "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.json") && err.contains("series"), "{err}");
    assert!(!out.exists());
}

#[test]
fn a_sweep_plots_its_rates_with_their_intervals_and_table_one_its_rows() {
    let dir = scratch("plot-sweep");
    let out = dir.join("sweep.json");
    ok(&tidemark(&[
        "sweep",
        &scene_path("hover_fusion.ron"),
        "--seeds",
        "3",
        "--control-noise",
        "none;realistic;realistic*2",
        "--localization",
        "projected",
        "--out",
        s(&out),
    ]));
    let figs = dir.join("figs");
    ok(&tidemark(&["plot", s(&out), "--out", s(&figs)]));
    let svg = std::fs::read_to_string(figs.join("success.svg")).unwrap();
    for level in ["none", "realistic", "realistic*2"] {
        assert!(svg.lines().any(|l| l.trim() == level), "{level}");
    }
    // A dot and an error bar per level.
    assert!(svg.matches(&format!("fill=\"{FIRST}\"")).count() >= 3);
    png(&figs.join("success.png"), 1000, 420, 30);

    for ext in ["png", "svg"] {
        let table = dir.join(format!("table.{ext}"));
        ok(&tidemark(&[
            "plan",
            &scene_path("table1_200.ron"),
            "--sweep-radius",
            "1.0,1.5",
            "--plot",
            s(&table),
        ]));
        if ext == "png" {
            png(&table, 1000, 840, 50);
        } else {
            let svg = std::fs::read_to_string(&table).unwrap();
            assert_eq!(series(&svg, FIRST), [2, 2], "P and steps at two radii");
        }
    }

    let fig = dir.join("fig3b.png");
    ok(&tidemark(&[
        "noise",
        "validate",
        "--samples",
        "10",
        "--plot",
        s(&fig),
    ]));
    png(&fig, 1000, 840, 100);
}
