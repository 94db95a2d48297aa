//! Scene files: generators against their closed-form slot counts, the
//! authors' structure JSON, the published defaults, and every kind of bad
//! scene refused with its file, field and reason.

use std::path::{Path, PathBuf};
use tidemark::scene::{Scene, StructureSpec};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn parse(text: &str) -> Result<Scene, String> {
    Scene::parse(text, &root().join("tests/data/scene.ron")).map_err(|e| e.to_string())
}

fn count(spec: StructureSpec) -> usize {
    spec.resolve(Path::new("s.ron"), "structure")
        .unwrap()
        .slots
        .len()
}

#[test]
fn generators_give_their_closed_form_counts() {
    assert_eq!(
        count(StructureSpec::Wall {
            length: 7,
            height: 3
        }),
        21
    );
    assert_eq!(
        count(StructureSpec::Slab {
            x: 4,
            y: 5,
            layers: 2
        }),
        40
    );
    // Box walls: perimeter 2(x + y) − 4 per layer.
    assert_eq!(
        count(StructureSpec::Box {
            x: 5,
            y: 4,
            height: 3
        }),
        3 * (2 * (5 + 4) - 4)
    );
    // Stairs: width × (1 + 2 + … + steps).
    assert_eq!(count(StructureSpec::Stairs { width: 2, steps: 4 }), 2 * 10);
    // Pyramid: Σ (x − 2k)(y − 2k).
    assert_eq!(
        count(StructureSpec::Pyramid {
            x: 20,
            y: 26,
            height: 5
        }),
        520 + 432 + 352 + 280 + 216
    );
    // A pyramid stops where it runs out of base.
    assert_eq!(
        count(StructureSpec::Pyramid {
            x: 3,
            y: 3,
            height: 9
        }),
        9 + 1
    );
}

#[test]
fn a_short_scene_takes_the_design_defaults() {
    let s = parse(
        "(structure: Slab(x: 4, y: 4), markers: (start: [(-1, 0, 0), (0, -1, 0), (-1, -1, 0)]))",
    )
    .unwrap();
    assert_eq!((s.grid.pitch, s.grid.layer), (0.205, 0.230));
    assert_eq!(s.marker_size, 0.1143);
    assert_eq!(s.certainty, 0.92);
    assert_eq!(s.acceptance, 0.02);
    assert_eq!(s.vehicle.mass, 13.5);
    assert_eq!(s.water.density, 1000.0);
    assert_eq!(s.seabed, tidemark::scene::Seabed::Flat);
    // Under water: the tank calibration, and the noise model made for it.
    assert_eq!((s.camera.fx, s.camera.skew), (443.461445, -0.768603));
    assert_eq!(s.noise.camera, s.camera);
    assert_eq!(
        s.markers.iter().map(|m| m.id).collect::<Vec<_>>(),
        vec![0, 1, 2]
    );
    // The foundation reaches two cells past the footprint.
    assert_eq!((s.foundation_min, s.foundation_max), ([-2, -2], [5, 5]));
    // Slots come sorted by layer.
    assert!(s.slots.windows(2).all(|w| w[0][2] <= w[1][2]));
    let c = s.slot_center(&[2, 1, 1]);
    assert!((c - nalgebra::Vector3::new(0.41, 0.205, 0.345)).norm() < 1e-12);
}

#[test]
fn the_authors_structure_format_reads() {
    let s = parse("(structure: Json(\"authors_structure.json\"))").unwrap();
    assert_eq!(s.slots.len(), 10);
    assert_eq!(s.markers.len(), 3);
    assert_eq!(s.markers[1].start, [1, 1, 0]);
    assert_eq!(s.grid.pitch, 0.205);
    assert_eq!(s.layer_count(), 2);
}

#[test]
fn the_shipped_scenes_load() {
    for name in ["wall", "table1_200", "pyramid_1800"] {
        let s = Scene::load(&root().join("scenes").join(format!("{name}.ron")))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(s.name, name);
    }
    assert_eq!(
        Scene::load(&root().join("scenes/table1_200.ron"))
            .unwrap()
            .slots
            .len(),
        200
    );
    assert_eq!(
        Scene::load(&root().join("scenes/pyramid_1800.ron"))
            .unwrap()
            .slots
            .len(),
        1800
    );
}

fn assert_err(text: &str, needles: &[&str]) {
    let e = parse(text).expect_err("the scene must be refused");
    // Errors about the scene itself name it; about a file it refers to,
    // that file.
    let refers = needles
        .iter()
        .any(|n| n.ends_with(".json") || n.ends_with(".yaml"));
    assert!(refers || e.contains("scene.ron"), "{e}");
    for n in needles {
        assert!(e.contains(n), "`{n}` missing from: {e}");
    }
}

const MARKERS: &str = "markers: (start: [(-1, 0, 0), (0, -1, 0), (-1, -1, 0)])";

#[test]
fn bad_scenes_name_file_field_and_reason() {
    assert_err(
        &format!("(structure: Slots([(0, 0, 0), (1, 0, 0), (0, 0, 0), (2, 0, 0)]), {MARKERS})"),
        &["`structure`", "duplicate slot (0, 0, 0)"],
    );
    assert_err(
        &format!("(structure: Slots([(0, 0, 0), (1, 0, 0), (2, 0, 0), (5, 5, 1)]), {MARKERS})"),
        &["`structure`", "(5, 5, 1)", "no block below"],
    );
    // A layer smaller than the markers is the planner's refusal, not the
    // scene's (`planning::a_layer_too_small_for_the_markers_…`).
    assert!(
        parse(&format!(
            "(structure: Wall(length: 2, height: 1), {MARKERS})"
        ))
        .is_ok()
    );
    assert_err(
        &format!("(structure: Wall(length: 4, height: 1), {MARKERS}, colour: \"red\")"),
        &["line 1", "colour"],
    );
    assert_err(
        &format!("(structure: Wall(length: 4, height: 1), {MARKERS}, seabed: Mud)"),
        &["line 1", "Mud", "Gravel"],
    );
    let s = parse(&format!(
        "(structure: Wall(length: 4, height: 1), {MARKERS}, seabed: Gravel)"
    ))
    .unwrap();
    assert_eq!(s.seabed, tidemark::scene::Seabed::Gravel);
    assert_err(
        "(structure: Wall(length: 4, height: 1), markers: (start: [(0, 0, 0)]))",
        &["`markers.start`", "at least two"],
    );
    assert_err(
        &format!("(structure: Wall(length: 4, height: 1), {MARKERS}, certainty: 1.5)"),
        &["`certainty`"],
    );
    assert_err(
        &format!("(structure: Wall(length: 4, height: 1), {MARKERS}, grid: (pitch: -0.2))"),
        &["`grid.pitch`"],
    );
    assert_err(
        "(structure: Wall(length: 4, height: 1), markers: (start: [(-1, 0, 0), (0, -1, 0), (-1, -1, 0)], range: 0.0))",
        &["`markers.range`", "positive"],
    );
    assert_err(
        "(structure: Wall(length: 4, height: 1), markers: (start: [(-1, 0, 0), (0, -1, 0), (-1, -1, 0)], ids: [1, 1, 2]))",
        &["`markers.ids`", "twice"],
    );
    assert_err(
        "(structure: Wall(length: 4, height: 1), markers: (start: [(-1, 0, 0), (0, -1, 0), (-9, -9, 0)]))",
        &["`markers.start`", "off the foundation"],
    );
    assert_err(
        &format!("(structure: Json(\"missing.json\"), {MARKERS})"),
        &["missing.json"],
    );
    assert_err(
        &format!("(structure: Wall(length: 4, height: 1), {MARKERS}, camera: \"nope.yaml\")"),
        &["nope.yaml"],
    );
    // A noise model (or a detection field) calibrated for another camera
    // than the scene's: the land calibration under the bundled model is
    // refused, with the model it needs accepted.
    let land = "camera: \"../../assets/cameras/blackfly_senko.yaml\"";
    assert_err(
        &format!("(structure: Wall(length: 4, height: 1), {MARKERS}, {land})"),
        &[
            "`noise_model`",
            "assets/noise_model.json (bundled) was calibrated for another camera",
            "fx 443.46",
            "fx 394.21",
        ],
    );
    let s = parse(&format!(
        "(structure: Wall(length: 4, height: 1), {MARKERS}, {land}, noise_model: \"../../assets/noise_model_land.json\")"
    ))
    .unwrap();
    assert_eq!((s.camera.fx, s.noise.camera.fx), (394.21, 394.21));
    assert_err(
        &format!(
            "(structure: Wall(length: 4, height: 1), markers: (start: [(-1, 0, 0), (0, -1, 0), (-1, -1, 0)], view: Detected), {land}, noise_model: \"../../assets/noise_model_land.json\")"
        ),
        &[
            "`markers.view`",
            "assets/detection_field_aruco_original.json (bundled) was measured with another camera",
        ],
    );
    // The bundled fields are the default camera's.
    let s = parse(
        "(structure: Wall(length: 4, height: 1), markers: (start: [(-1, 0, 0), (0, -1, 0), (-1, -1, 0)], view: Detected))",
    )
    .unwrap();
    assert_eq!(s.detection.map(|f| f.camera), Some(s.camera));
    assert_err(
        "(structure: Wall(length: 4, height: 1), markers: (start: [(-1, 0, 0), (0, -1, 0), (-1, -1, 0)], counted: Sometimes))",
        &["`Sometimes`", "`Counted`", "`Working` or `Throughout`"],
    );
    assert_err(
        "(structure: Wall(length: 4, height: 1), markers: (start: [(-1, 0, 0), (0, -1, 0), (-1, -1, 0)], in_view: 3))",
        &["`markers.in_view`", "3: must be 2 (the paper's rule) or 1"],
    );
    assert_err(
        &format!("(structure: Wall(length: 4, height: 1), {MARKERS}, vehicle: (mass: -13.5))"),
        &["`vehicle.mass`", "-13.5"],
    );
    assert_err(
        &format!(
            "(structure: Wall(length: 4, height: 1), {MARKERS}, vehicle: (inertia: (0.26, 0.0, 0.37)))"
        ),
        &["`vehicle.inertia[1]`"],
    );
    assert_err(
        &format!(
            "(structure: Wall(length: 4, height: 1), {MARKERS}, vehicle: (attitude_noise: -0.01))"
        ),
        &["`vehicle.attitude_noise`", "-0.01", "between 0 and 0.1 rad"],
    );
    assert_err(
        &format!("(structure: Wall(length: 4, height: 1), {MARKERS}, water: (density: 0.0))"),
        &["`water.density`"],
    );
    assert_err(
        &format!(
            "(structure: Wall(length: 4, height: 1), {MARKERS}, vehicle: (ballast_capacity: 0.001))"
        ),
        &["`vehicle.ballast_capacity`", "cement block"],
    );
    // The markers' cover of each other at the start is the planner's
    // check, with the scene's file and field.
    let uncovered = parse(
        "(structure: Wall(length: 8, height: 1), markers: (start: [(-1, 0, 0), (9, 0, 0), (4, 2, 0)]))",
    )
    .expect("the file itself is well formed");
    let e = tidemark::planning::check_start(&uncovered)
        .expect_err("marker 1 is not covered")
        .to_string();
    for n in ["scene.ron", "`markers.start`", "not covered by the others"] {
        assert!(e.contains(n), "`{n}` missing from: {e}");
    }
    assert_err(
        &format!(
            "(structure: Wall(length: 4, height: 1), {MARKERS}, vehicle: (thrusters: Some([(position: (0.1, 0.0, 0.0), direction: (1.0, 0.0, 0.0)), (position: (-0.1, 0.0, 0.0), direction: (1.0, 0.0, 0.0))])))"
        ),
        &["`vehicle.thrusters`", "cannot produce sway force"],
    );
    // A hover's station: only in a hover scene, and finite.
    assert_err(
        &format!("(structure: Wall(length: 4, height: 1), {MARKERS}, station: Some((0.0, 1.0)))"),
        &["`station`", "no `hover`"],
    );
    assert_err(
        &format!(
            "(structure: Wall(length: 4, height: 1), {MARKERS}, hover: Some(10.0), station: Some((inf, 1.0)))"
        ),
        &["`station`", "must be finite"],
    );
    // Syntax errors carry line and column.
    let e = parse("(\n  structure: Wall(length: 4 height: 1),\n)").unwrap_err();
    assert!(e.contains("line 2") && e.contains("column"), "{e}");
}

#[test]
fn a_bad_authors_file_names_its_entry() {
    let dir = std::env::temp_dir().join(format!("tidemark-scene-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("s.json"), r#"{"dimension_x": 2, "dimension_y": 1, "dimension_z": 1, "cell_side_length": 0.2, "structure": [{"x": 0, "y": 0, "z": 0, "block_type": "normal"}, {"x": 1, "y": 0, "z": 0, "block_type": "stone"}]}"#).unwrap();
    let e = Scene::parse(
        &format!("(structure: Json(\"s.json\"), {MARKERS})"),
        &dir.join("scene.ron"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("s.json") && e.contains("structure[1].block_type") && e.contains("stone"),
        "{e}"
    );
    std::fs::write(dir.join("s.json"), r#"{"dimension_x": 2, "dimension_y": 1, "dimension_z": 1, "cell_side_length": 0.2, "structure": [{"x": 7, "y": 0, "z": 0, "block_type": "normal"}]}"#).unwrap();
    let e = Scene::parse(
        &format!("(structure: Json(\"s.json\"), {MARKERS})"),
        &dir.join("scene.ron"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("structure[0].x"), "{e}");
}

#[test]
fn a_scene_lists_its_faults_and_a_bad_one_is_named() {
    let s = parse(
        r#"(structure: Wall(length: 3, height: 1), markers: (start: [(-1, 0, 0), (1, -1, 0), (0, 1, 0)]),
            faults: [(at: Time(120.0), kind: Blackout(duration: 10.0)),
                     (at: Action(2), kind: Displace(marker: 1, dx: 0.05, dy: 0.0))])"#,
    )
    .unwrap();
    assert_eq!(s.faults.len(), 2);
    // The command line's spelling of each reads back the same fault.
    for f in &s.faults {
        assert_eq!(&tidemark::scene::Fault::parse(&f.to_string()).unwrap(), f);
    }
    assert_err(
        r#"(structure: Wall(length: 3, height: 1), markers: (start: [(-1, 0, 0), (1, -1, 0), (0, 1, 0)]),
            faults: [(at: Time(1.0), kind: Phantom(marker: 7, duration: 5.0))])"#,
        &[
            "scene.ron",
            "faults[0]",
            "marker 7: the scene has 3 marker(s)",
        ],
    );
    assert_err(
        r#"(structure: Wall(length: 3, height: 1), markers: (start: [(-1, 0, 0), (1, -1, 0), (0, 1, 0)]),
            faults: [(at: Time(1.0), kind: Thruster(thruster: 8, fraction: 0.0))])"#,
        &["faults[0]", "thruster 8"],
    );
}
