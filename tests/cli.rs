//! The `tidemark` binary as a user runs it: figures out, bad input refused
//! with exit code 2, a one-line message naming the value or file, and
//! nothing written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tidemark(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tidemark"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tidemark-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_refused(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` missing from: {err}");
    }
    assert!(!err.contains("panicked"));
}

#[test]
fn validate_prints_the_papers_figures_as_json() {
    let dir = scratch("validate");
    let plot = dir.join("fig3b.svg");
    let o = tidemark(&[
        "noise",
        "validate",
        "--samples",
        "40",
        "--json",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(v["cases"], 5184);
    assert_eq!(v["samples"], 40);
    // With only 40 draws the measured covariances scatter by about ±22%, so
    // fewer cases come out conservative than with the model's 500.
    let conservative = v["conservative_fraction"].as_f64().unwrap();
    assert!(conservative > 0.75 && conservative <= 1.0, "{conservative}");
    let angle = v["median_eigvec_angle_deg"].as_f64().unwrap();
    assert!(angle > 0.0 && angle < 4.0, "{angle}");
    for key in [
        "max_shortfall",
        "median_lambda_ratio",
        "median_eigenvalue_ratio",
        "two_worst",
    ] {
        assert!(v.get(key).is_some(), "{key}");
    }
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.starts_with("<svg") && svg.matches("<line").count() > 100);
}

#[test]
fn calibrate_writes_a_model_that_validates() {
    let dir = scratch("calibrate");
    let out = dir.join("model.json");
    let o = tidemark(&[
        "noise",
        "calibrate",
        "--samples",
        "12",
        "--seed",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("conservative"), "{text}");
    let o = tidemark(&[
        "noise",
        "validate",
        "--model",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let model: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    // The model's own seed reproduces the figures it recorded.
    assert_eq!(v, model["validation"]);
    // No temporary file is left beside it.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
}

#[test]
fn bad_values_are_refused_and_nothing_is_written() {
    let dir = scratch("bad-values");
    let out = dir.join("model.json");
    let o = tidemark(&[
        "noise",
        "calibrate",
        "--marker-size",
        "-0.1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_refused(&o, &["--marker-size", "-0.1"]);
    let o = tidemark(&[
        "noise",
        "calibrate",
        "--pixel-noise",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_refused(&o, &["--pixel-noise", "0"]);
    assert!(!out.exists());
    let o = tidemark(&["noise", "calibrate", "--out", "/nonexistent-dir/model.json"]);
    assert_refused(&o, &["/nonexistent-dir/model.json"]);
}

#[test]
fn a_camera_without_the_fisheye_model_is_refused() {
    let dir = scratch("camera");
    let cam = dir.join("pinhole.yaml");
    let ros = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/cameras/blackfly_senko_ros.yaml"),
    )
    .unwrap();
    std::fs::write(&cam, ros.replace("equidistant", "plumb_bob")).unwrap();
    let out = dir.join("model.json");
    let o = tidemark(&[
        "noise",
        "calibrate",
        "--camera",
        cam.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_refused(&o, &["pinhole.yaml", "distortion_model", "plumb_bob"]);
    assert!(!out.exists());
    let o = tidemark(&[
        "noise",
        "calibrate",
        "--camera",
        dir.join("missing.yaml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_refused(&o, &["missing.yaml"]);
}

#[test]
fn a_model_from_another_version_is_refused() {
    let dir = scratch("version");
    let model = dir.join("old.json");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/noise_model.json"),
    )
    .unwrap();
    std::fs::write(&model, text.replacen("\"version\": 1", "\"version\": 0", 1)).unwrap();
    let plot = dir.join("plot.svg");
    let o = tidemark(&[
        "noise",
        "validate",
        "--model",
        model.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert_refused(&o, &["old.json", "version"]);
    assert!(!plot.exists());
}

fn scene(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

#[test]
fn plan_writes_a_plan_that_check_accepts() {
    let dir = scratch("plan");
    let out = dir.join("wall.plan.json");
    let o = tidemark(&["plan", &scene("wall.ron"), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("P(success)") && text.contains("worst step"),
        "{text}"
    );
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let actions = plan["actions"].as_array().unwrap();
    assert_eq!(
        actions
            .iter()
            .filter(|a| a["kind"] == "place_block")
            .count(),
        20
    );
    assert!(
        actions
            .iter()
            .any(|a| a["kind"] == "move_marker" && a["from"].is_array() && a["to"].is_array())
    );
    assert_eq!(plan["summary"]["blocks"], 20);
    let o = tidemark(&["check", &scene("wall.ron"), out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["feasible"], true);
    assert!(v["p_success"].as_f64().unwrap() > 0.0);
    // Every step with the pose it runs from and the markers it sees.
    let steps = v["step_checks"].as_array().unwrap();
    assert_eq!(
        steps.len(),
        20 + 2 * v["marker_moves"].as_u64().unwrap() as usize
    );
    assert!(
        steps
            .iter()
            .all(|s| s["camera"].as_array().unwrap().len() == 3
                && s["visible"].as_array().unwrap().len() >= 2)
    );
}

#[test]
fn check_exits_non_zero_on_an_infeasible_plan_and_two_on_a_bad_one() {
    let dir = scratch("check");
    let bad = dir.join("twice.json");
    std::fs::write(&bad, r#"{"actions": [{"kind": "place_block", "slot": [0, 0, 0]}, {"kind": "place_block", "slot": [0, 0, 0]}]}"#).unwrap();
    let o = tidemark(&["check", &scene("wall.ron"), bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("already holds a block"));
    let wrong = dir.join("wrong.json");
    std::fs::write(&wrong, r#"{"actions": [{"kind": "move_marker", "marker": 9, "from": [0, 0, 0], "to": [1, 0, 0]}]}"#).unwrap();
    let o = tidemark(&["check", &scene("wall.ron"), wrong.to_str().unwrap()]);
    assert_refused(&o, &["wrong.json", "actions[0].marker"]);
    let broken = dir.join("broken.ron");
    std::fs::write(
        &broken,
        "(structure: Wall(length: 4, height: 1), markers: (start: [(0, 0, 0)]), oops: 1)",
    )
    .unwrap();
    let out = dir.join("p.json");
    let o = tidemark(&[
        "plan",
        broken.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_refused(&o, &["broken.ron", "line 1", "oops"]);
    assert!(!out.exists());
}

#[test]
fn the_radius_sweep_prints_table_one() {
    let o = tidemark(&[
        "plan",
        &scene("wall.ron"),
        "--sweep-radius",
        "0.3,0.5,0.8",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[0]["radius"], 0.3);
    // r = 0.3 m cannot hold four 0.205 m slots of a wall in one cluster.
    assert_eq!(rows[0]["feasible"], false);
    assert!(rows[1]["steps"].as_u64().unwrap() >= 20);
}

/// `tidemark render wall.ron --out OUT --frames N --size SIZE` and more.
fn render_wall(out: &Path, frames: &str, size: &str, more: &[&str]) -> Output {
    let wall = scene("wall.ron");
    let mut args = vec!["render", wall.as_str(), "--out", out.to_str().unwrap()];
    args.extend(["--frames", frames, "--size", size]);
    args.extend(more);
    tidemark(&args)
}

#[test]
fn render_writes_numbered_frames_with_truthful_sidecars() {
    let dir = scratch("render");
    let out = dir.join("frames");
    let o = render_wall(&out, "3", "480x360", &["--seed", "5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let want: Vec<String> = (0..3)
        .flat_map(|n| [format!("frame_{n:06}.json"), format!("frame_{n:06}.png")])
        .collect();
    assert_eq!(names, want);
    let png = image::open(out.join("frame_000001.png")).unwrap();
    assert_eq!((png.width(), png.height()), (480, 360));
    assert_eq!(png.color(), image::ColorType::L8, "mono like the Blackfly");
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("frame_000001.json")).unwrap())
            .unwrap();
    let q = &truth["world_from_camera"]["quaternion"];
    let norm: f64 = ["x", "y", "z", "w"]
        .iter()
        .map(|k| q[k].as_f64().unwrap().powi(2))
        .sum();
    assert!((norm - 1.0).abs() < 1e-9);
    let markers = truth["markers"].as_array().unwrap();
    assert_eq!(
        markers.len(),
        3,
        "the wall scene's three markers are in view"
    );
    for m in markers {
        assert_eq!(m["family"], "aruco-original");
        let px = m["corners_px"].as_array().unwrap();
        assert_eq!(px.len(), 4);
        for c in px {
            let (x, y) = (c[0].as_f64().unwrap(), c[1].as_f64().unwrap());
            assert!((0.0..480.0).contains(&x) && (0.0..360.0).contains(&y));
        }
        // The side is 0.1143 m between the outer corners.
        let w = m["corners_world"].as_array().unwrap();
        let d = |a: &serde_json::Value, b: &serde_json::Value| {
            (0..3)
                .map(|i| (a[i].as_f64().unwrap() - b[i].as_f64().unwrap()).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        assert!((d(&w[0], &w[1]) - 0.1143).abs() < 1e-6);
    }
    // The same scene and seed give the same frames.
    let again = dir.join("again");
    let o = render_wall(&again, "2", "480x360", &["--seed", "5"]);
    assert!(o.status.success());
    for n in ["frame_000001.png", "frame_000001.json"] {
        assert_eq!(
            std::fs::read(out.join(n)).unwrap(),
            std::fs::read(again.join(n)).unwrap()
        );
    }
    // --mp4 without ffmpeg says so and keeps the PNGs; with it, writes one.
    let o = render_wall(&again, "2", "160x120", &["--mp4"]);
    assert!(o.status.success());
    let has_ffmpeg = Command::new("ffmpeg").arg("-version").output().is_ok();
    if has_ffmpeg {
        assert!(again.join("video.mp4").exists());
    } else {
        assert!(stderr(&o).contains("ffmpeg not found"), "{}", stderr(&o));
        assert!(again.join("frame_000001.png").exists());
    }
}

#[test]
fn render_refuses_bad_input_and_leaves_no_frames() {
    let dir = scratch("render-bad");
    let out = dir.join("frames");
    let o_str = out.to_str().unwrap();
    let wall = scene("wall.ron");
    for (args, needles) in [
        (vec!["--size", "0x100"], vec!["--size", "0x100"]),
        (vec!["--size", "wide"], vec!["--size", "WIDTHxHEIGHT"]),
        (
            vec!["--size", "100000x100"],
            vec!["--size 100000x100", "at most"],
        ),
        (vec!["--frames", "0"], vec!["--frames"]),
        (vec!["--fps", "-3"], vec!["--fps"]),
        (vec!["--samples", "2"], vec!["--samples", "1 or 4"]),
        (
            vec!["--face-size", "8"],
            vec!["--face-size 8", "at least 16"],
        ),
        (
            vec!["--face-size", "100000"],
            vec!["--face-size 100000", "at most"],
        ),
    ] {
        let mut a = vec!["render", wall.as_str(), "--out", o_str];
        a.extend(args);
        let o = tidemark(&a);
        assert_refused(&o, &needles);
        assert!(
            !out.exists(),
            "nothing written for {a:?}, not even the folder"
        );
    }
    // An output folder that cannot be made (a file is in the way).
    let blocker = dir.join("file");
    std::fs::write(&blocker, b"x").unwrap();
    let inside = blocker.join("frames");
    let o = tidemark(&["render", &wall, "--out", inside.to_str().unwrap()]);
    assert_refused(&o, &["file"]);
    // A scene whose camera file is missing: named.
    let text = std::fs::read_to_string(&wall).unwrap().replacen(
        "altitude:",
        "camera: \"no/such/camera.yaml\",\n    altitude:",
        1,
    );
    let bad = dir.join("bad.ron");
    std::fs::write(&bad, text).unwrap();
    let o = tidemark(&["render", bad.to_str().unwrap(), "--out", o_str]);
    assert_refused(&o, &["camera.yaml"]);
    assert!(!out.exists());
}

#[test]
fn render_without_a_vulkan_device_says_how_to_get_one() {
    let dir = scratch("render-nodevice");
    let out = dir.join("frames");
    let o = Command::new(env!("CARGO_BIN_EXE_tidemark"))
        .args(["render", &scene("wall.ron"), "--out", out.to_str().unwrap()])
        // The Vulkan loader then finds no driver at all.
        .env("VK_ICD_FILENAMES", dir.join("none.json"))
        .env("VK_DRIVER_FILES", dir.join("none.json"))
        .output()
        .unwrap();
    assert_refused(
        &o,
        &["no GPU adapter", "apt-get install -y mesa-vulkan-drivers"],
    );
    assert!(!out.exists());
}

#[test]
fn detect_reads_rendered_frames_and_refuses_bad_images() {
    let dir = scratch("detect");
    let out = dir.join("frames");
    let o = render_wall(&out, "1", "1440x1080", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let frame = out.join("frame_000000.png");
    let o = tidemark(&["detect", frame.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("frame_000000.json")).unwrap())
            .unwrap();
    let found = report["detections"].as_array().unwrap();
    assert_eq!(found.len(), 3);
    for d in found {
        let m = truth["markers"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["id"] == d["id"])
            .expect("a marker of the frame");
        for i in 0..4 {
            for a in 0..2 {
                let e =
                    d["corners"][i][a].as_f64().unwrap() - m["corners_px"][i][a].as_f64().unwrap();
                assert!(e.abs() < 0.5, "corner {i}: {e}");
            }
        }
        // Its position: the camera is the scene's 0.6 m above the faces.
        let z = d["position"][2].as_f64().unwrap();
        assert!((z - 0.6).abs() < 0.01, "depth {z}");
        assert!(d["covariance"][2][2].as_f64().unwrap() > 0.0);
    }
    // No markers: an empty list, not an error.
    let blank = dir.join("blank.png");
    image::GrayImage::from_pixel(1440, 1080, image::Luma([90u8]))
        .save(&blank)
        .unwrap();
    let o = tidemark(&["detect", blank.to_str().unwrap(), "--json"]);
    assert!(o.status.success());
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["detections"].as_array().unwrap().len(), 0);
    // Truncated, random bytes, the wrong size, an unknown family: refused.
    let bytes = std::fs::read(&frame).unwrap();
    let cut = dir.join("cut.png");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    assert_refused(&tidemark(&["detect", cut.to_str().unwrap()]), &["cut.png"]);
    let noise = dir.join("noise.png");
    let junk: Vec<u8> = (0..5000u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    std::fs::write(&noise, junk).unwrap();
    assert_refused(
        &tidemark(&["detect", noise.to_str().unwrap()]),
        &["noise.png"],
    );
    let small = dir.join("small.png");
    image::GrayImage::new(640, 480).save(&small).unwrap();
    assert_refused(
        &tidemark(&["detect", small.to_str().unwrap()]),
        &["small.png", "640x480", "1440x1080"],
    );
    assert_refused(
        &tidemark(&["detect", frame.to_str().unwrap(), "--family", "qr"]),
        &["--family", "qr"],
    );
    assert_refused(
        &tidemark(&["detect", dir.join("missing.png").to_str().unwrap()]),
        &["missing.png"],
    );
}

#[test]
fn run_writes_a_report_and_require_success_sets_the_exit_code() {
    let dir = scratch("run");
    let report = dir.join("report.json");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/wall.ron");
    let o = tidemark(&[
        "run",
        scene.to_str().unwrap(),
        "--localization",
        "projected",
        "--time-limit",
        "60",
        "--report",
        report.to_str().unwrap(),
        "--require-success",
    ]);
    // Called off at 60 s: a failed mission, exit 1, and its report.
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let text = std::fs::read_to_string(&report).unwrap();
    let r: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(r["success"], false);
    assert!(r["failure"].as_str().unwrap().starts_with("time limit"));
    assert_eq!(r["localization"], "projected");
    assert!(r["actions"].as_array().is_some());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("FAILED") && out.contains("real time"), "{out}");
}

/// `tidemark run wall.ron` with `source`, cut at `limit` s, its frames of
/// `size` written to a scratch folder `name` (and `more` flags): the
/// output (the run succeeded), the frames' folder and the report.
fn run_wall_frames(
    name: &str,
    source: &str,
    limit: &str,
    size: &str,
    more: &[&str],
) -> (Output, PathBuf, serde_json::Value) {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/wall.ron");
    let dir = scratch(name);
    let (frames, report) = (dir.join("frames"), dir.join("r.json"));
    let mut args = vec![
        "run",
        scene.to_str().unwrap(),
        "--localization",
        source,
        "--time-limit",
        limit,
        "--size",
        size,
        "--frames",
        frames.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ];
    args.extend(more);
    let o = tidemark(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    (o, frames, r)
}

#[test]
fn run_writes_the_cameras_frames_and_a_trace_when_asked() {
    // The frames are observers of the mission: with the projected source a
    // renderer draws each exposure; with the rendered one its own frames.
    for source in ["projected", "rendered"] {
        let name = format!("run-frames-{source}");
        let (o, frames, r) = run_wall_frames(&name, source, "3", "360x270", &["--trace"]);
        let ticks = r["camera_ticks"].as_u64().unwrap();
        let mut names: Vec<String> = std::fs::read_dir(&frames)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        // 14 Hz over about 3 s: every exposure (projected; the last one or
        // two fixes had not arrived when the time ran out), or every frame
        // whose fix arrived (rendered).
        let n = names.len() as u64;
        match source {
            "projected" => assert!(
                n == ticks + 1 || n == ticks + 2,
                "{n} frames, {ticks} fixes"
            ),
            _ => assert_eq!(n, ticks, "{names:?}"),
        }
        assert!((40..=44).contains(&names.len()), "{}", names.len());
        assert_eq!(names[0], "frame_000000.png");
        let img = image::open(frames.join(&names[5])).unwrap();
        assert_eq!((img.width(), img.height()), (360, 270));
        // The trace: a line about once a simulated second, on stderr only.
        let err = stderr(&o);
        let lines = err.lines().filter(|l| l.starts_with("t ")).count();
        assert!((3..=5).contains(&lines), "{err}");
        assert!(!String::from_utf8_lossy(&o.stdout).contains("goal"));
    }
}

/// `--frames-actions`: only the frames of the actions asked for, the
/// actions numbered as the report numbers them; a range the plan does not
/// have is refused before anything is written.
#[test]
fn run_writes_only_the_frames_of_the_actions_asked_for() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/wall.ron");
    let (_, frames, r) = run_wall_frames(
        "run-frames-actions",
        "projected",
        "90",
        "160x120",
        &["--frames-actions", "1"],
    );
    let dir = frames.parent().unwrap().to_path_buf();
    let actions = r["actions"].as_array().unwrap();
    assert!(!actions.is_empty(), "action 0 finished within 90 s");
    let before = actions[0]["ticks"].as_u64().unwrap();
    let ticks = r["camera_ticks"].as_u64().unwrap();
    let mut numbers: Vec<u64> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| {
            let name = e.unwrap().file_name().to_string_lossy().into_owned();
            name.trim_start_matches("frame_")
                .trim_end_matches(".png")
                .parse()
                .unwrap()
        })
        .collect();
    numbers.sort();
    // Action 1 ran from the end of action 0 to the time limit: its frames,
    // consecutive, none of action 0's (a frame or two either way where an
    // exposure falls between the actions or its fix is still to come).
    assert!(!numbers.is_empty());
    let first = numbers[0];
    assert!(
        first + 2 >= before && first <= before + 2,
        "{first} vs {before}"
    );
    assert_eq!(numbers.last().unwrap() - first + 1, numbers.len() as u64);
    let n = numbers.len() as u64;
    assert!(
        n + before + 3 >= ticks && n + before <= ticks + 3,
        "{n} + {before} vs {ticks}"
    );

    let refused = dir.join("refused");
    for range in ["5-2", "0-9999", "first"] {
        let o = tidemark(&[
            "run",
            scene.to_str().unwrap(),
            "--localization",
            "projected",
            "--frames",
            refused.to_str().unwrap(),
            "--frames-actions",
            range,
        ]);
        assert_refused(&o, &["--frames-actions", range]);
        assert!(!refused.exists(), "{range}");
    }
    // Without --frames there is nothing to choose from.
    let o = tidemark(&["run", scene.to_str().unwrap(), "--frames-actions", "1"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--frames"), "{}", stderr(&o));
}

#[test]
fn run_and_sweep_refuse_bad_input() {
    let dir = scratch("run-bad");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/wall.ron");
    let scene = scene.to_str().unwrap();
    let report = dir.join("r.json");
    let report = report.to_str().unwrap();
    let o = tidemark(&[
        "run",
        scene,
        "--control-noise",
        "choppy",
        "--report",
        report,
    ]);
    assert_refused(&o, &["--control-noise", "choppy"]);
    let o = tidemark(&["run", scene, "--control-noise", "realistic,wind=2"]);
    assert_refused(&o, &["unknown key 'wind'"]);
    let o = tidemark(&["run", scene, "--localization", "sonar"]);
    assert_refused(&o, &["--localization", "sonar"]);
    let o = tidemark(&["run", scene, "--time-limit", "-5"]);
    assert_refused(&o, &["--time-limit"]);
    // A fix cannot arrive before its frame, nor after the next frame's.
    for latency in ["-0.01", "0.2", "NaN"] {
        for command in ["run", "sweep"] {
            let o = tidemark(&[command, scene, "--camera-latency", latency]);
            assert_refused(&o, &["--camera-latency", "one camera period"]);
        }
    }
    // The remap runs where it is faster, in the shader or on the host,
    // nowhere else.
    let o = tidemark(&["run", scene, "--remap", "gpu"]);
    assert_refused(&o, &["--remap", "gpu", "auto, device or host"]);
    // Cube faces too small to draw: refused, and no report left behind.
    let o = tidemark(&["run", scene, "--face-size", "8", "--report", report]);
    assert_refused(&o, &["--face-size 8", "at least 16"]);
    assert!(!Path::new(report).exists());
    // A plan that does not fit its scene: a marker the scene lacks.
    let plan = dir.join("plan.json");
    std::fs::write(
        &plan,
        r#"{"actions": [{"kind": "move_marker", "marker": 7, "from": [0, 0, 0], "to": [1, 0, 0]}]}"#,
    )
    .unwrap();
    let o = tidemark(&[
        "run",
        scene,
        "--plan",
        plan.to_str().unwrap(),
        "--report",
        report,
    ]);
    assert_refused(&o, &["plan.json", "marker"]);
    assert!(!Path::new(report).exists(), "no report for refused input");
    let o = tidemark(&["sweep", scene, "--seeds", "0"]);
    assert_refused(&o, &["--seeds"]);
    let o = tidemark(&["sweep", scene, "--control-noise", "none;rough,pixel=x"]);
    assert_refused(&o, &["pixel=x", "not a number"]);
}

#[test]
fn sweep_prints_rates_and_writes_csv() {
    let dir = scratch("sweep");
    let out = dir.join("s.csv");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/hover_fusion.ron");
    let o = tidemark(&[
        "sweep",
        scene.to_str().unwrap(),
        "--seeds",
        "2",
        "--control-noise",
        "none;realistic",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3, "{csv}");
    assert!(lines[0].starts_with("control_noise,missions,successes,success_rate"));
    assert!(lines[1].starts_with("\"none\",2,2,1,"), "{csv}");
    // A hover scene builds nothing: `plan` says so, naming the field.
    let o = tidemark(&["plan", scene.to_str().unwrap()]);
    assert_refused(&o, &["hover_fusion.ron", "`hover`", "builds nothing"]);
}

#[test]
fn output_into_a_pipe_closed_early_ends_quietly() {
    // `tidemark plan … | head -1`: the reader goes away after a line. The
    // program stops with SIGPIPE's shell status, and says nothing on
    // standard error (it used to panic there).
    use std::io::Read;
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/two_hop.ron");
    let mut child = Command::new(env!("CARGO_BIN_EXE_tidemark"))
        .args(["plan", scene])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary runs");
    drop(child.stdout.take());
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(141), "stderr: {err}");
    assert!(err.is_empty(), "{err}");
}

#[test]
fn noise_field_measures_a_field_a_scene_can_name_and_refuses_bad_flags() {
    // One trial a grid point: 40 frames (ten depths, a quarter of a layer
    // a frame), a file a scene then reads through `markers.view`.
    let dir = scratch("field");
    let out = dir.join("field.json");
    let o = tidemark(&[
        "noise",
        "field",
        &scene("wall.ron"),
        "--trials",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("40 frames, 1 a point"), "{text}");
    let field = tidemark::uncertainty::DetectionField::load(&out).unwrap();
    assert_eq!((field.trials.per_point, field.trials.frames), (1, 40));
    let ron = dir.join("scene.ron");
    std::fs::write(
        &ron,
        "(structure: Wall(length: 4, height: 1), markers: (start: [(-1, 0, 0), (0, -1, 0), (-1, -1, 0)], view: Field(\"field.json\")), altitude: 0.6)",
    )
    .unwrap();
    let s = tidemark::scene::Scene::load(&ron).unwrap();
    assert_eq!(s.detection, Some(field));
    let o = tidemark(&[
        "noise",
        "field",
        &scene("wall.ron"),
        "--trials",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_refused(&o, &["--trials"]);
    let o = tidemark(&[
        "noise",
        "field",
        &scene("wall.ron"),
        "--out",
        dir.join("no/f.json").to_str().unwrap(),
    ]);
    assert_refused(&o, &["--out", "folder does not exist"]);
    let o = tidemark(&[
        "noise",
        "field",
        &dir.join("none.ron").to_string_lossy(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_refused(&o, &["none.ron"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_pallet_plan_is_checked_and_block_moves_run_in_the_twin() {
    let scene = "tests/data/pallet.ron";
    let plan = "tests/data/pallet_unload_plan.json";
    let o = tidemark(&["check", scene, plan]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}{}", stderr(&o));
    assert!(
        out.contains("5 steps (0 blocks, 1 marker moves, 4 blocks moved)"),
        "{out}"
    );
    assert!(out.contains("supply           4 block(s)"), "{out}");
    // The twin carries block moves out: a column taken down and stacked
    // again, from the authors' plan format.
    let dir = scratch("restack");
    let report = dir.join("report.json");
    let o = tidemark(&[
        "run",
        "tests/data/restack.ron",
        "--plan",
        "tests/data/restack_unload_plan.json",
        "--localization",
        "projected",
        "--report",
        report.to_str().unwrap(),
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}{}", stderr(&o));
    assert!(
        out.contains("blocks seated 2/2 (2 moved from where they stood)"),
        "{out}"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(
        (r["success"].as_bool(), r["block_moves"].as_u64()),
        (Some(true), Some(2))
    );
    let _ = std::fs::remove_dir_all(&dir);
    // The planner plans supply trips where the scene has a supply.
    let o = tidemark(&["plan", "tests/data/depot.ron"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}{}", stderr(&o));
    assert!(
        out.contains("(0 blocks, 11 marker moves, 8 blocks moved)"),
        "{out}"
    );
}

#[test]
fn check_says_when_a_scene_allows_one_marker_in_view() {
    let dir = scratch("one-in-view");
    let text = std::fs::read_to_string("tests/data/hopping.ron").unwrap();
    let scene = dir.join("hopping.ron");
    std::fs::write(
        &scene,
        text.replace(
            "markers: (start: [(1, 0, 0), (1, 1, 0)]),",
            "markers: (start: [(1, 0, 0), (1, 1, 0)], in_view: 1),",
        ),
    )
    .unwrap();
    let plan = "tests/data/hopping_place_plan.json";
    let o = tidemark(&["check", scene.to_str().unwrap(), plan]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}{}", stderr(&o));
    assert!(
        out.contains("rule             one marker in view is enough (markers.in_view: 1)"),
        "{out}"
    );
    // By the paper's rule the same plan is refused, with exit status 1.
    let o = tidemark(&["check", "tests/data/hopping.ron", plan]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(!out.contains("rule "), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}
