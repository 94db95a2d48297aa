//! `run --record`: the MCAP file read back with the `mcap` crate's reader
//! (not the writer's own code) and checked against what the same run
//! wrote besides it: the frames `--frames` writes, the report's series.

mod common;

use common::{scene_path, scratch, tidemark};
use foxglove::Decode;
use foxglove::messages as fx;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_tidemark"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every metadata record of a file, by name.
fn metadata(bytes: &[u8]) -> BTreeMap<String, BTreeMap<String, String>> {
    mcap::read::ChunkFlattener::new(bytes)
        .unwrap()
        .filter_map(|r| match r.unwrap() {
            mcap::records::Record::Metadata(m) => Some((m.name, m.metadata)),
            _ => None,
        })
        .collect()
}

fn nanos(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

#[test]
fn a_recorded_wall_reads_back_as_the_run_and_its_frames() {
    let dir = scratch("record-wall");
    let (file, frames, report) = (
        dir.join("wall.mcap"),
        dir.join("frames"),
        dir.join("report.json"),
    );
    let o = tidemark(&[
        "run",
        &scene_path("wall.ron"),
        "--time-limit",
        "20",
        "--record",
        s(&file),
        "--frames",
        s(&frames),
        "--report",
        s(&report),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let bytes = std::fs::read(&file).unwrap();

    // The channels and their schemas, from the file's own records.
    let messages: Vec<mcap::Message> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    let mut channels: BTreeMap<String, (String, String)> = BTreeMap::new();
    for m in &messages {
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        channels.insert(
            m.channel.topic.clone(),
            (schema.to_string(), m.channel.message_encoding.clone()),
        );
    }
    let want = [
        (
            "/camera/calibration",
            "foxglove.CameraCalibration",
            "protobuf",
        ),
        ("/camera/image", "foxglove.CompressedImage", "protobuf"),
        ("/detections", "foxglove.ImageAnnotations", "protobuf"),
        ("/log", "foxglove.Log", "protobuf"),
        ("/mission", "tidemark.Tick", "json"),
        ("/scene", "foxglove.SceneUpdate", "protobuf"),
        ("/tf", "foxglove.FrameTransforms", "protobuf"),
    ];
    let got: Vec<(&str, &str, &str)> = channels
        .iter()
        .map(|(t, (s, e))| (t.as_str(), s.as_str(), e.as_str()))
        .collect();
    assert_eq!(got, want);

    // Timestamps never go back on any channel.
    let mut last: BTreeMap<&str, u64> = BTreeMap::new();
    for m in &messages {
        let t = last.entry(m.channel.topic.as_str()).or_insert(0);
        assert!(
            m.log_time >= *t,
            "{} went back at {}",
            m.channel.topic,
            m.log_time
        );
        *t = m.log_time;
    }

    // One image per camera tick whose fix arrived, each the very PNG that
    // --frames wrote for it, and an annotation beside each.
    let on = |topic: &'static str| messages.iter().filter(move |m| m.channel.topic == topic);
    let images: Vec<fx::CompressedImage> = on("/camera/image")
        .map(|m| fx::CompressedImage::decode(&m.data[..]).unwrap())
        .collect();
    let ticks = report["camera_ticks"].as_u64().unwrap() as usize;
    assert!(ticks > 200, "{ticks} camera ticks in 20 s");
    assert_eq!(images.len(), ticks);
    assert_eq!(on("/detections").count(), ticks);
    let mut pngs: Vec<PathBuf> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    pngs.sort();
    assert_eq!(pngs.len(), ticks);
    for (image, png) in images.iter().zip(&pngs) {
        assert_eq!(image.format, "png");
        assert!(image.data[..] == std::fs::read(png).unwrap()[..], "{png:?}");
    }
    // The detector's quads: the markers it found, a few pixels from the
    // sidecar's (the second set of quads on each image).
    let found = on("/detections")
        .map(|m| fx::ImageAnnotations::decode(&m.data[..]).unwrap())
        .filter(|a| !a.texts.is_empty())
        .count();
    assert!(
        found > ticks * 9 / 10,
        "markers found on {found} of {ticks}"
    );

    // The calibration is the camera's, Kannala–Brandt.
    let cal: Vec<fx::CameraCalibration> = on("/camera/calibration")
        .map(|m| fx::CameraCalibration::decode(&m.data[..]).unwrap())
        .collect();
    assert_eq!(cal.len(), 1);
    assert_eq!(cal[0].distortion_model, "kannala_brandt");
    assert_eq!((cal[0].width, cal[0].height), (1440, 1080));
    assert_eq!(cal[0].d.len(), 4);

    // The vehicle's true transform at each of the report's samples is the
    // report's truth there.
    let mut vehicle: BTreeMap<u64, [f64; 3]> = BTreeMap::new();
    for m in on("/tf") {
        for t in fx::FrameTransforms::decode(&m.data[..]).unwrap().transforms {
            if t.parent_frame_id == "world" && t.child_frame_id == "vehicle" {
                let v = t.translation.unwrap();
                vehicle.insert(m.log_time, [v.x, v.y, v.z]);
            }
        }
    }
    let series = &report["series"];
    let times = series["time"].as_array().unwrap();
    assert!(times.len() >= 39, "{} samples", times.len());
    for (t, truth) in times.iter().zip(series["truth"].as_array().unwrap()) {
        let at = vehicle[&nanos(t.as_f64().unwrap())];
        for k in 0..3 {
            assert!((at[k] - truth[k].as_f64().unwrap()).abs() < 1e-9, "{t}");
        }
    }

    // The mission channel, once a control tick, and the end record.
    let ticks_json: Vec<serde_json::Value> = on("/mission")
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    assert!(ticks_json.len() > 600, "{}", ticks_json.len());
    assert!(
        ticks_json
            .iter()
            .any(|t| t["markers_in_view"].as_u64() >= Some(2))
    );
    let logs: Vec<String> = on("/log")
        .map(|m| fx::Log::decode(&m.data[..]).unwrap().message)
        .collect();
    assert!(
        logs.iter().any(|l| l.starts_with("action 0 started")),
        "{logs:?}"
    );
    let meta = metadata(&bytes);
    assert_eq!(meta["tidemark"]["localization"], "rendered");
    assert_eq!(meta["tidemark.end"]["interrupted"], "false");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Waits until the file holds `size` bytes (or a minute passes).
fn grown(path: &Path, size: u64) {
    let start = Instant::now();
    while std::fs::metadata(path).map_or(0, |m| m.len()) < size
        && start.elapsed() < Duration::from_secs(60)
    {
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn a_recording_cut_short_reads_up_to_its_last_chunk_and_an_interrupted_one_says_so() {
    let dir = scratch("record-cut");
    let file = dir.join("killed.mcap");
    let args = [
        "run",
        &scene_path("two_hop.ron"),
        "--localization",
        "projected",
    ];
    // Killed outright: no footer, no end record.
    let mut child = spawn(&[&args[..], &["--record", s(&file)]].concat());
    grown(&file, 4 << 20);
    child.kill().unwrap();
    child.wait().unwrap();
    let bytes = std::fs::read(&file).unwrap();
    assert!(
        mcap::read::footer(&bytes).is_err(),
        "a killed file has no footer"
    );
    let mut read = 0;
    let mut tf = 0;
    for m in
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap()
    {
        let Ok(m) = m else { break };
        read += 1;
        if m.channel.topic == "/tf" {
            fx::FrameTransforms::decode(&m.data[..]).unwrap();
            tf += 1;
        }
    }
    assert!(read > 1000 && tf > 300, "{read} messages, {tf} on /tf");
    assert!(!metadata_lenient(&bytes).contains_key("tidemark.end"));

    // Interrupted (SIGINT): the mission stops, the file is closed whole
    // and says so; no report; exit 130.
    let file = dir.join("interrupted.mcap");
    let report = dir.join("report.json");
    let child = spawn(&[&args[..], &["--record", s(&file), "--report", s(&report)]].concat());
    grown(&file, 2 << 20);
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130));
    assert!(String::from_utf8_lossy(&o.stderr).contains("flagged as interrupted"));
    assert!(!report.exists());
    let bytes = std::fs::read(&file).unwrap();
    assert!(mcap::MessageStream::new(&bytes).unwrap().all(|m| m.is_ok()));
    let meta = metadata(&bytes);
    assert_eq!(meta["tidemark.end"]["interrupted"], "true");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The metadata records before the first damaged record.
fn metadata_lenient(bytes: &[u8]) -> BTreeMap<String, BTreeMap<String, String>> {
    mcap::read::ChunkFlattener::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
        .unwrap()
        .map_while(|r| r.ok())
        .filter_map(|r| match r {
            mcap::records::Record::Metadata(m) => Some((m.name, m.metadata)),
            _ => None,
        })
        .collect()
}

/// A build without the `live` feature says so for `--live`, before the
/// mission starts (tests/live.rs tests the view itself, with the feature).
#[cfg(not(feature = "live"))]
#[test]
fn live_in_a_build_without_the_feature_is_refused_with_how_to_get_it() {
    let o = tidemark(&[
        "run",
        &scene_path("wall.ron"),
        "--localization",
        "projected",
        "--live",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--live = 127.0.0.1:8765") && err.contains("--features live"),
        "{err}"
    );
    assert!(o.stdout.is_empty());
}

#[test]
fn an_unwritable_recording_path_is_refused_before_the_mission_starts() {
    let dir = scratch("record-bad");
    let file = dir.join("no/such/folder/x.mcap");
    let o = tidemark(&[
        "run",
        &scene_path("wall.ron"),
        "--localization",
        "projected",
        "--record",
        s(&file),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--record") && err.contains("folder does not exist"),
        "{err}"
    );
    // Refused before the mission: nothing of it printed.
    assert!(o.stdout.is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_sweep_records_each_case_to_its_own_file() {
    let dir = scratch("record-sweep");
    let (record, cases) = (dir.join("recordings"), dir.join("cases.jsonl"));
    let o = tidemark(&[
        "sweep",
        &scene_path("hover_fusion.ron"),
        "--seeds",
        "2",
        "--control-noise",
        "realistic;realistic*2",
        "--cases",
        s(&cases),
        "--record",
        s(&record),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lines = std::fs::read_to_string(&cases).unwrap();
    let results: Vec<serde_json::Value> = lines
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(results.len(), 4);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&record)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 4);
    for r in &results {
        let (case, seed) = (r["case"].as_u64().unwrap(), r["seed"].as_u64().unwrap());
        let file = record.join(format!("case_{case:04}_seed{seed}.mcap"));
        let meta = metadata(&std::fs::read(&file).unwrap());
        assert_eq!(meta["tidemark"]["seed"], seed.to_string());
        assert_eq!(
            meta["tidemark"]["control_noise"],
            r["noise"]["name"].as_str().unwrap()
        );
        let end = &meta["tidemark.end"];
        assert_eq!(end["interrupted"], "false");
        assert_eq!(end["success"], r["success"].to_string());
        let t: f64 = end["simulated_time"].parse().unwrap();
        assert_eq!(t, r["simulated_time"].as_f64().unwrap());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_recorded_render_holds_each_frame_its_truth_and_the_camera() {
    let dir = scratch("record-render");
    let (file, out) = (dir.join("footage.mcap"), dir.join("frames"));
    let o = tidemark(&[
        "render",
        &scene_path("wall.ron"),
        "--out",
        s(&out),
        "--frames",
        "3",
        "--size",
        "360x270",
        "--record",
        s(&file),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&file).unwrap();
    let messages: Vec<mcap::Message> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    let on = |topic: &'static str| messages.iter().filter(move |m| m.channel.topic == topic);
    let calibration: Vec<_> = on("/camera/calibration")
        .map(|m| fx::CameraCalibration::decode(&m.data[..]).unwrap())
        .collect();
    assert_eq!(calibration.len(), 1);
    assert_eq!((calibration[0].width, calibration[0].height), (360, 270));
    assert_eq!(calibration[0].distortion_model, "kannala_brandt");
    let images: Vec<_> = on("/camera/image").collect();
    let tfs: Vec<_> = on("/tf").collect();
    let annotations: Vec<_> = on("/detections").collect();
    assert_eq!((images.len(), tfs.len(), annotations.len()), (3, 3, 3));
    for (n, ((image, tf), notes)) in images.iter().zip(&tfs).zip(&annotations).enumerate() {
        let stem = out.join(format!("frame_{n:06}"));
        let sidecar: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(stem.with_extension("json")).unwrap())
                .unwrap();
        let t = nanos(sidecar["time"].as_f64().unwrap());
        assert_eq!((image.log_time, tf.log_time), (t, t));
        // The image is the PNG the render wrote.
        let png = fx::CompressedImage::decode(&image.data[..]).unwrap();
        assert!(png.data[..] == std::fs::read(stem.with_extension("png")).unwrap()[..]);
        // The camera's pose is the sidecar's.
        let camera = &fx::FrameTransforms::decode(&tf.data[..])
            .unwrap()
            .transforms[0];
        assert_eq!(
            (
                camera.parent_frame_id.as_str(),
                camera.child_frame_id.as_str()
            ),
            ("world", "camera")
        );
        let at = camera.translation.as_ref().unwrap();
        let want = &sidecar["world_from_camera"]["translation"];
        for (got, want) in [at.x, at.y, at.z].iter().zip(want.as_array().unwrap()) {
            assert!((got - want.as_f64().unwrap()).abs() < 1e-12);
        }
        // A quad for each marker the truth lists, half a pixel over (the
        // pixel's corner at 0 in Foxglove, its centre in ours).
        let quads = fx::ImageAnnotations::decode(&notes.data[..])
            .unwrap()
            .points;
        let markers = sidecar["markers"].as_array().unwrap();
        assert_eq!(quads.len(), markers.len());
        for (q, m) in quads.iter().zip(markers) {
            let c = m["corners_px"][0].as_array().unwrap();
            assert!((q.points[0].x - c[0].as_f64().unwrap() - 0.5).abs() < 1e-9);
        }
    }
    let meta = metadata(&bytes);
    assert_eq!(meta["tidemark"]["kind"], "render");
    assert_eq!(meta["tidemark.end"]["interrupted"], "false");
    assert_eq!(meta["tidemark.end"]["frames"], "3");
    let _ = std::fs::remove_dir_all(&dir);
}
