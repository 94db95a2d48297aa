//! Algorithm 3 and the plan checker: the paper's 1-D example, clustering
//! constraints, complete and deterministic plans that the independent replay
//! accepts, and hand-written plans whose faults the checker must name.

use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use tidemark::planning::one_d::{Action1D, plan as plan_1d};
use tidemark::planning::{Action, Plan, check, cluster_until_radius, find_tour, plan, spread};
use tidemark::scene::Scene;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_one_dimensional_plan_of_section_three() {
    // Beacons at −0.1 and 0.1, task at 0.7, Σ(r) = r², C = 1 − Σ ≥ 0.95:
    // MOVEBEACON(b1, 0.324), MOVEBEACON(b2, 0.548), COMPLETE(t1).
    let actions = plan_1d(&[-0.1, 0.1], 0.7, &|r| r * r, &|s| 1.0 - s, 0.95).expect("a plan");
    assert_eq!(actions.len(), 3, "{actions:?}");
    match (&actions[0], &actions[1], &actions[2]) {
        (
            Action1D::MoveBeacon { beacon: 0, to: a },
            Action1D::MoveBeacon { beacon: 1, to: b },
            Action1D::Complete { task },
        ) => {
            assert!((a - 0.324).abs() < 1e-3, "{a}");
            assert!((b - 0.548).abs() < 1e-3, "{b}");
            assert_eq!(*task, 0.7);
        }
        other => panic!("unexpected plan {other:?}"),
    }
}

#[test]
fn clusters_partition_the_layer_within_the_radius() {
    let pts: Vec<nalgebra::Vector2<f64>> = (0..12)
        .flat_map(|i| (0..9).map(move |j| nalgebra::Vector2::new(i as f64 * 0.3, j as f64 * 0.3)))
        .collect();
    for r in [0.5, 0.8, 1.3] {
        let clusters = cluster_until_radius(&pts, r, 4, 7).expect("clusters");
        let mut seen = vec![0; pts.len()];
        for c in &clusters {
            assert!(c.len() >= 4, "r {r}: a cluster of {}", c.len());
            let p: Vec<_> = c.iter().map(|&i| pts[i]).collect();
            assert!(spread(&p) <= r + 1e-9, "r {r}: spread {}", spread(&p));
            for &i in c {
                seen[i] += 1;
            }
        }
        assert!(
            seen.iter().all(|&n| n == 1),
            "every slot in exactly one cluster"
        );
        assert_eq!(
            cluster_until_radius(&pts, r, 4, 7),
            Some(clusters),
            "deterministic"
        );
    }
    let fine = cluster_until_radius(&pts, 0.5, 4, 7).unwrap().len();
    let coarse = cluster_until_radius(&pts, 1.3, 4, 7).unwrap().len();
    assert!(fine > coarse, "{fine} clusters at r = 0.5, {coarse} at 1.3");
    // Too small a radius for four slots is refused.
    assert!(cluster_until_radius(&pts, 0.1, 4, 7).is_none());
}

#[test]
fn the_tour_of_points_on_a_line_is_in_order() {
    let xs = [3.0, -1.0, 7.0, 0.5, 5.0, 2.0];
    let pts: Vec<nalgebra::Vector2<f64>> =
        xs.iter().map(|&x| nalgebra::Vector2::new(x, 0.0)).collect();
    let order = find_tour(&pts, &nalgebra::Vector2::new(-5.0, 0.0));
    let visited: Vec<f64> = order.iter().map(|&i| xs[i]).collect();
    assert_eq!(visited, vec![-1.0, 0.5, 2.0, 3.0, 5.0, 7.0]);
}

fn wall() -> Scene {
    Scene::load(&root().join("scenes/wall.ron")).unwrap()
}

#[test]
fn the_wall_plan_is_complete_feasible_and_deterministic() {
    let scene = wall();
    let p = plan(&scene, scene.cluster_radius).unwrap();
    let placed: Vec<_> = p
        .actions
        .iter()
        .filter_map(|a| {
            if let Action::PlaceBlock { slot } = a {
                Some(*slot)
            } else {
                None
            }
        })
        .collect();
    let mut sorted = placed.clone();
    sorted.sort();
    let mut slots = scene.slots.clone();
    slots.sort();
    assert_eq!(sorted, slots, "every slot exactly once");
    let c = check(&scene, &p);
    assert!(c.feasible(), "{:?}", c.problems);
    assert_eq!(c.two_in_view, 1.0);
    assert!(c.p_success > 0.0 && c.p_success < 1.0);
    // The product over steps, each a C* in (0, 1]; moves count twice.
    assert_eq!(c.steps.len(), c.blocks + 2 * c.marker_moves);
    let product: f64 = c.steps.iter().map(|s| s.probability).product();
    assert!((product - c.p_success).abs() < 1e-12);
    assert!(
        c.steps.iter().all(|s| s.certainty >= scene.certainty
            || s.kind == tidemark::planning::StepKind::PlaceBlock)
    );
    // The same scene plans the same, and a JSON round trip checks the same.
    assert_eq!(plan(&scene, scene.cluster_radius).unwrap(), p);
    let again = Plan::from_json(&p.to_json(), Path::new("p.json"), &scene).unwrap();
    assert_eq!(check(&scene, &again).p_success, c.p_success);
}

#[test]
fn a_marker_beyond_the_scene_range_is_not_in_view() {
    // Markers in cells (-1, 0), (1, -1) and (0, 1) of 0.205 m, faces 0.25 m
    // up; the camera 0.6 m above the faces over cell (3, 0): the markers
    // are 1.02, 0.755 and 0.88 m away.
    let text = |range: &str| {
        format!(
            "(structure: Wall(length: 6, height: 1), markers: (start: [(-1, 0, 0), (1, -1, 0), (0, 1, 0)]{range}), altitude: 0.6)"
        )
    };
    let at = |scene: &Scene| {
        let world = tidemark::planning::World::new(scene);
        let camera =
            scene.marker_face(&[3, 0, 0]) + nalgebra::Vector3::new(0.0, 0.0, scene.altitude);
        (0..3).filter(|&m| world.sees(&camera, m).is_some()).count()
    };
    let path = root().join("tests/data/range.ron");
    let all = Scene::parse(&text(""), &path).unwrap();
    let far = Scene::parse(&text(", range: 2.0"), &path).unwrap();
    let near = Scene::parse(&text(", range: 0.95"), &path).unwrap();
    assert_eq!(at(&all), 3);
    assert_eq!(at(&far), 3);
    assert_eq!(at(&near), 2, "the marker 1.02 m away is beyond 0.95 m");
    // So short a range that the markers do not cover each other where they
    // start: the planner refuses the scene.
    let short = Scene::parse(&text(", range: 0.5"), &path).unwrap();
    let e = tidemark::planning::check_start(&short).unwrap_err();
    assert!(e.to_string().contains("markers.start"), "{e}");
    let e = plan(&short, short.cluster_radius).unwrap_err();
    assert!(e.to_string().contains("markers.start"), "{e}");
}

#[test]
fn a_layer_in_two_parts_is_built_by_walking_across_the_gap() {
    let scene = Scene::parse(
        "(structure: Slots([(0,0,0),(1,0,0),(2,0,0),(3,0,0),(4,0,0),(9,0,0),(10,0,0),(11,0,0),(12,0,0),(13,0,0)]), markers: (start: [(-1, 0, 0), (1, -1, 0), (0, 1, 0)]), altitude: 0.6, cluster_radius: 0.5)",
        &root().join("tests/data/gap.ron"),
    )
    .unwrap();
    let p = plan(&scene, 0.5).unwrap();
    let c = check(&scene, &p);
    assert!(c.feasible(), "{:?}", c.problems);
    assert!(c.missing_slots.is_empty());
}

fn checked(scene: &Scene, actions: Vec<Action>) -> tidemark::planning::Check {
    check(
        scene,
        &Plan {
            actions,
            summary: Default::default(),
        },
    )
}

#[test]
fn the_checker_names_what_is_wrong_with_a_plan() {
    let scene = wall();
    let first = scene.slots[0];
    // A block twice into the same slot.
    let c = checked(
        &scene,
        vec![
            Action::PlaceBlock { slot: first },
            Action::PlaceBlock { slot: first },
        ],
    );
    assert!(
        c.problems
            .iter()
            .any(|p| p.contains("already holds a block")),
        "{:?}",
        c.problems
    );
    assert_eq!(c.p_success, 0.0);
    // A block with nothing under it.
    let upper = *scene.slots.iter().find(|s| s[2] == 1).unwrap();
    let c = checked(&scene, vec![Action::PlaceBlock { slot: upper }]);
    assert!(
        c.problems.iter().any(|p| p.contains("no block below")),
        "{:?}",
        c.problems
    );
    // A marker moved from where it is not.
    let c = checked(
        &scene,
        vec![Action::MoveMarker {
            marker: 0,
            from: [5, 5, 0],
            to: [6, 5, 0],
            yaw: None,
        }],
    );
    assert!(
        c.problems.iter().any(|p| p.contains("not at `from`")),
        "{:?}",
        c.problems
    );
    // A marker carried far from the others: nothing covers the drop.
    let start = scene.markers[0].start;
    let c = checked(
        &scene,
        vec![Action::MoveMarker {
            marker: 0,
            from: start,
            to: [11, 2, 0],
            yaw: None,
        }],
    );
    assert!(
        c.problems
            .iter()
            .any(|p| p.contains("in view") || p.contains("no coverage")),
        "{:?}",
        c.problems
    );
    // A block into the cell a marker stands in.
    let scene2 = Scene::parse("(structure: Wall(length: 6, height: 1), markers: (start: [(0, 0, 0), (1, -1, 0), (0, 1, 0)]), altitude: 0.6)", &root().join("tests/data/w.ron")).unwrap();
    let c = checked(&scene2, vec![Action::PlaceBlock { slot: [0, 0, 0] }]);
    assert!(
        c.problems
            .iter()
            .any(|p| p.contains("marker 0 stands in the slot")),
        "{:?}",
        c.problems
    );
    // An empty plan leaves the structure unbuilt.
    let c = checked(&scene, vec![]);
    assert!(
        c.problems.iter().any(|p| p.contains("left empty")),
        "{:?}",
        c.problems
    );
}

#[test]
fn plan_files_naming_what_the_scene_lacks_are_errors() {
    let scene = wall();
    let e = Plan::from_json(
        r#"{"actions": [{"kind": "move_marker", "marker": 7, "from": [0,0,0], "to": [1,0,0]}]}"#,
        Path::new("p.json"),
        &scene,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("p.json") && e.contains("actions[0].marker") && e.contains('7'),
        "{e}"
    );
    let e = Plan::from_json(
        r#"{"actions": [{"kind": "place_block", "slot": [40, 0, 0]}]}"#,
        Path::new("p.json"),
        &scene,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("actions[0].slot") && e.contains("(40, 0, 0)"),
        "{e}"
    );
    let e = Plan::from_json(
        r#"{"actions": [{"kind": "fly", "slot": [0, 0, 0]}]}"#,
        Path::new("p.json"),
        &scene,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("p.json: line 1") && e.contains("column"), "{e}");
}

#[test]
fn a_part_beyond_the_markers_reach_is_refused_with_its_layer() {
    // Two walls on two foundation plates 40 cells (8.2 m) apart: no hop
    // reaches across the seabed between them.
    let text = "(structure: Slots([(0,0,0),(1,0,0),(2,0,0),(3,0,0),(4,0,0),(45,0,0),(46,0,0),(47,0,0),(48,0,0),(49,0,0)]), \
                foundation: (plates: [((-2, -2), (6, 2)), ((43, -2), (51, 2))]), \
                markers: (start: [(-1, 0, 0), (1, -1, 0), (0, 1, 0)]), altitude: 0.6, cluster_radius: 0.5)";
    let scene = Scene::parse(text, &root().join("tests/data/plates.ron")).unwrap();
    let e = plan(&scene, 0.5).unwrap_err().to_string();
    assert!(
        e.contains("plates.ron")
            && e.contains("layer 1")
            && e.contains("component of 5 slot(s) containing (4"),
        "{e}"
    );
    // The same walls on one plate are built by walking across.
    let one = text.replace(
        "plates: [((-2, -2), (6, 2)), ((43, -2), (51, 2))]",
        "margin: 2",
    );
    let scene = Scene::parse(&one, &root().join("tests/data/plates.ron")).unwrap();
    let c = check(&scene, &plan(&scene, 0.5).unwrap());
    assert!(c.feasible(), "{:?}", c.problems);
    // A slot off every plate is a scene error.
    let off = text.replace("((43, -2), (51, 2))", "((43, -2), (48, 2))");
    let e = Scene::parse(&off, &root().join("tests/data/plates.ron"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`foundation`") && e.contains("(49, 0, 0)"),
        "{e}"
    );
}

/// Plans and checks a scene at each radius: (P(success), steps, the first
/// problem) per radius; a radius the planner refuses has no steps.
fn sweep(scene: &Scene, radii: &[f64]) -> Vec<(f64, Option<usize>, Option<String>)> {
    radii
        .iter()
        .map(|&r| match plan(scene, r) {
            Ok(p) => {
                let c = check(scene, &p);
                (
                    c.p_success,
                    Some(p.actions.len()),
                    c.problems.first().cloned(),
                )
            }
            Err(e) => (0.0, None, Some(e.to_string())),
        })
        .collect()
}

/// The scene at `path` with each cluster's markers where its placements
/// are surest.
fn with_surest(path: &std::path::Path) -> Scene {
    let text = std::fs::read_to_string(path).unwrap();
    let surest = text.replace(
        "walk: Planned,",
        "walk: Planned,\n    destinations: Surest,",
    );
    assert_ne!(surest, text);
    Scene::parse(&surest, path).unwrap()
}

#[test]
fn table_one_trades_steps_for_radius_until_the_markers_cannot_reach() {
    // The paper's Table I, planned by its rule for the markers'
    // destinations (the m farthest slots of each cluster), as the scene
    // plans it: fewer steps and a lower P(success) as r grows, and at
    // r = 2.5 no plan that keeps two markers in view. Here r = 2.5 is lost
    // to reach: clusters that wide lie beyond what one marker's coverage
    // (C* ≥ 0.92 out to 2.70 m from below the camera at this scene's
    // scale, inside the calibrated field's 1.5 m off the axis at the
    // calibration's) lets a marker hop across with both ends covered from
    // their corners. (With the calibration box's 2.1 m diagonals counted
    // as in view, it was lost to occlusion, as the paper's.)
    let path = root().join("scenes/table1_200.ron");
    let text = std::fs::read_to_string(&path).unwrap();
    let scene = Scene::load(&path).unwrap();
    let rows = sweep(&scene, &[1.0, 1.5, 2.0, 2.5]);
    for (p, steps, problem) in &rows[..3] {
        assert!(problem.is_none() && steps.is_some() && *p > 0.5, "{rows:?}");
    }
    let steps: Vec<usize> = rows[..3].iter().map(|r| r.1.unwrap()).collect();
    assert!(
        steps.windows(2).all(|w| w[1] < w[0]),
        "steps must fall with r: {rows:?}"
    );
    assert!(
        rows[..3].windows(2).all(|w| w[1].0 < w[0].0),
        "P(success) must fall with r: {rows:?}"
    );
    // Measured: 289, 242, 238 steps at 0.999, 0.990, 0.922 (the paper:
    // 345, 259, 240 at 0.99, 0.96, 0.82): no more steps than the paper's at
    // a P(success) at least the paper's, at every r where it plans.
    for ((p, steps, _), (paper_steps, paper_p)) in
        rows[..3]
            .iter()
            .zip([(345, 0.99), (259, 0.96), (240, 0.82)])
    {
        assert!(steps.unwrap() <= paper_steps && *p >= paper_p, "{rows:?}");
    }
    assert!(rows[2].0 < 0.95, "{rows:?}");
    let (p, steps, problem) = &rows[3];
    assert_eq!((*p, *steps), (0.0, None), "{rows:?}");
    let problem = problem.as_deref().unwrap_or("");
    assert!(
        problem.contains("cannot reach") && problem.contains("both ends covered"),
        "{problem}"
    );
    // What makes P fall is the attitude sensor's error, common to every
    // marker in view and turned into position by the markers' lever arms,
    // which grow with the clusters: with Algorithm 2 alone P stays near 1
    // whatever r is.
    let paper = text.replace("attitude_noise: 0.00698", "attitude_noise: 0.0");
    assert_ne!(paper, text, "the scene names its attitude sensor");
    let paper = Scene::parse(&paper, &path).unwrap();
    for (p, _, problem) in &sweep(&paper, &[1.0, 1.5, 2.0]) {
        assert!(problem.is_none() && *p > 0.985, "{p} {problem:?}");
    }
}

/// The scene at `path` with its markers walked by the paper's gait.
fn with_gait(path: &std::path::Path) -> Scene {
    let text = std::fs::read_to_string(path).unwrap();
    let gait = text.replace("walk: Planned", "walk: Gait");
    assert_ne!(gait, text);
    Scene::parse(&gait, path).unwrap()
}

#[test]
fn the_planned_walk_builds_table_one_in_fewer_steps_than_the_paper_and_the_gait() {
    // Table I's structure as the scene plans it: the paper's steps at
    // r = 1.0, 1.5 and 2.0 are 345, 259 and 240. The gait (Algorithm 3 as
    // written: each marker lifted onto a block of the finished cluster,
    // then hopped greedily) takes 404, 301 and 284 here. The planned walk
    // lets a marker leave its slot straight for the next cluster and
    // searches for the surest short walk: fewer steps than the gait and
    // than the paper everywhere (289, 242, 238), and surer than the gait at
    // r = 1.0 and 1.5. (At r = 2.0 the search needs the budget its
    // 100-slot layers give it, twice a small layer's.)
    let path = root().join("scenes/table1_200.ron");
    let planned = sweep(&Scene::load(&path).unwrap(), &[1.0, 1.5, 2.0]);
    let gait = sweep(&with_gait(&path), &[1.0, 1.5, 2.0]);
    for ((p, g), paper) in planned.iter().zip(&gait).zip([345, 259, 240]) {
        assert!(p.2.is_none() && g.2.is_none(), "{planned:?} {gait:?}");
        let (steps, gait_steps) = (p.1.unwrap(), g.1.unwrap());
        assert!(steps <= paper && steps < gait_steps, "{planned:?} {gait:?}");
    }
    assert!(planned[0].0 >= 0.99, "{planned:?}");
    for r in 0..2 {
        assert!(planned[r].0 > gait[r].0, "{planned:?} {gait:?}");
    }
}

#[test]
fn the_surest_destinations_are_surer_where_the_clusters_are_wide() {
    // The farthest slots (the paper's rule, as the scene plans) put a
    // cluster's markers at its corners, so a placement at a free corner
    // is seen from markers two and three cluster widths away and the
    // common attitude error grows with that lever arm. With the markers
    // where the placements are surest: at r = 1.5 fewer steps and surer
    // (234 at 0.9999 against 242 at 0.990), at r = 2.0 surer at more
    // steps (249 at 0.993 against 238 at 0.922); at r = 1.0 the two are
    // alike (292 and 289 steps, both 0.999).
    let path = root().join("scenes/table1_200.ron");
    let radii = [1.0, 1.5, 2.0];
    let surest = sweep(&with_surest(&path), &radii);
    let farthest = sweep(&Scene::load(&path).unwrap(), &radii);
    for (s, f) in surest.iter().zip(&farthest) {
        assert!(s.2.is_none() && f.2.is_none(), "{surest:?} {farthest:?}");
        assert!(s.0 > 0.99 * f.0, "{surest:?} {farthest:?}");
    }
    assert!(surest[1].0 > farthest[1].0 && surest[1].1 < farthest[1].1);
    assert!(
        surest[2].0 > farthest[2].0 + 0.05,
        "{surest:?} {farthest:?}"
    );
    // Both meet the issue's bar at r = 1.5: no more than 259 steps at
    // P ≥ 0.96 under the scene's attitude sensor.
    for t in [&surest[1], &farthest[1]] {
        assert!(
            t.1.unwrap() <= 259 && t.0 >= 0.96,
            "{surest:?} {farthest:?}"
        );
    }
}

#[test]
fn the_planned_walk_builds_the_pyramid_in_fewer_steps_and_surer() {
    // The 1800-block pyramid at r = 1.5: the paper predicts P(success)
    // 0.91; the gait takes 2600 steps at 0.928.
    let path = root().join("scenes/pyramid_1800.ron");
    let planned = sweep(&Scene::load(&path).unwrap(), &[1.5]);
    let gait = sweep(&with_gait(&path), &[1.5]);
    let (p, g) = (&planned[0], &gait[0]);
    assert!(p.2.is_none() && g.2.is_none(), "{planned:?} {gait:?}");
    assert!(p.1.unwrap() < g.1.unwrap(), "{planned:?} {gait:?}");
    assert!(p.0 >= 0.91 && p.0 >= g.0, "{planned:?} {gait:?}");
    // Every block, once.
    assert!(p.1.unwrap() >= 1800);
}

#[test]
fn dave_slab_plans_its_build_in_no_more_steps_than_the_paper_with_two_markers_in_view() {
    // The DAVE build (paper §VI.D: 74 steps, two markers in view all the
    // time). `dave_slab` counts a marker in view where the bundled
    // detection field says the detector finds it, and at the jaws' height
    // too (`counted: Throughout`): no more steps than the paper's (70),
    // every block once, two markers in view at every step and past the
    // plate on every move, at P ≥ 0.97 (0.988). Its last lift needs the
    // search over lift orders: the greedy order leaves the last plate's
    // pickup with one marker in view, and with the plates as wide as their
    // print no order but the search's, asked for plates flown up in view,
    // lifts the last plate past two markers.
    let path = root().join("scenes/dave_slab.ron");
    let scene = Scene::load(&path).unwrap();
    assert!(scene.detection.is_some());
    assert_eq!(scene.counted, tidemark::scene::Counted::Throughout);
    let p = plan(&scene, scene.cluster_radius).unwrap();
    let c = check(&scene, &p);
    assert!(c.feasible(), "{:?}", c.problems);
    assert!(p.actions.len() <= 74, "{} steps", p.actions.len());
    assert_eq!(c.blocks, 48);
    assert_eq!(c.two_in_view, 1.0);
    assert!(c.blind_crossings.is_empty(), "{:?}", c.blind_crossings);
    assert!(c.p_success >= 0.97, "{}", c.p_success);
    // Counted at the working altitude alone, by the same field, with the
    // farthest destinations (69 steps), it plans a build whose grasps the
    // recount finds short: first a pickup, as in the rendered run of that
    // plan (2026-12-24, seed 1, plates then narrower than their print),
    // which saw one marker on 267 camera ticks while the jaws closed on the
    // plate of marker 0 at (4, 0, 0); with the plates as wide as their
    // print, the plate at (6, 0, 0).
    let text = std::fs::read_to_string(&path).unwrap();
    let working = text
        .replace("counted: Throughout", "counted: Working")
        .replace("destinations: Surest,", "");
    assert!(text.contains("counted: Throughout,") && text.contains("destinations: Surest,"));
    let working = Scene::parse(&working, &path).unwrap();
    let p = plan(&working, working.cluster_radius).unwrap();
    let c = check(&working, &p);
    assert!(c.feasible() && c.two_in_view == 1.0, "{:?}", c.problems);
    let grasp = tidemark::planning::grasp_check(&working, &p);
    assert!(grasp.short > 0 && grasp.two_in_view < 1.0, "{grasp:?}");
    let first = grasp.first_short.unwrap();
    assert!(
        first.starts_with("action 30 (Pickup at (6, 0, 0))"),
        "{first}"
    );
}

#[test]
fn a_grid_layer_is_tiled_with_the_largest_rectangles_within_r() {
    // 10 × 10 slots 1.2 m apart, r = 1.5: the widest rectangle of cells
    // within r of its centre is 3 × 2 (half-diagonal 1.34 m; 3 × 3 is
    // 1.70 m, 4 × 1 is 1.80 m), so 4 × 5 tiles cover the layer. No
    // partition does with fewer than 17, as no six-slot set is wider.
    let pts: Vec<nalgebra::Vector2<f64>> = (0..10)
        .flat_map(|j| (0..10).map(move |i| nalgebra::Vector2::new(i as f64 * 1.2, j as f64 * 1.2)))
        .collect();
    let clusters = cluster_until_radius(&pts, 1.5, 4, 1).expect("clusters");
    assert!(
        (17..=20).contains(&clusters.len()),
        "{} clusters",
        clusters.len()
    );
    // At r = 1.0 only 2 × 2 squares fit: exactly 25.
    assert_eq!(cluster_until_radius(&pts, 1.0, 4, 1).unwrap().len(), 25);
    // A tile that fits r exactly (5 × 4 cells 0.6 m apart: half-diagonal
    // 1.5 m) counts as fitting: a 20 × 8 layer takes eight of them.
    let fine: Vec<nalgebra::Vector2<f64>> = (0..8)
        .flat_map(|j| (0..20).map(move |i| nalgebra::Vector2::new(i as f64 * 0.6, j as f64 * 0.6)))
        .collect();
    assert_eq!(cluster_until_radius(&fine, 1.5, 4, 1).unwrap().len(), 8);
}

#[test]
fn a_hop_whose_plate_would_hide_a_marker_on_the_way_is_a_blind_crossing() {
    // two_hop's markers start at (1, −1), (2, 1) and (1, 1). Carrying the
    // one at (1, 1) to (3, 0) passes a cell's width from the one at (2, 1),
    // which the plate in the jaws hides from a camera almost above it, and
    // no side offset within reach keeps both others in view; a hop to
    // (0, 1) leads away from them.
    let scene = Scene::load(&root().join("scenes/two_hop.ron")).unwrap();
    let hop = |to: [i32; 3]| {
        checked(
            &scene,
            vec![Action::MoveMarker {
                marker: 2,
                from: [1, 1, 0],
                to,
                yaw: None,
            }],
        )
    };
    let away = hop([0, 1, 0]);
    assert_eq!((away.crossings, away.blind_crossings.clone()), (1, vec![]));
    let past = hop([3, 0, 0]);
    assert_eq!((past.crossings, past.blind_crossings.clone()), (0, vec![0]));
    // The planner's own hops all have a crossing.
    let c = check(&scene, &plan(&scene, scene.cluster_radius).unwrap());
    assert!(c.feasible(), "{:?}", c.problems);
    assert_eq!(c.crossings, c.marker_moves, "{:?}", c.blind_crossings);
}

/// The outer corners of a marker face centred at `face`.
fn face_corners(scene: &Scene, face: &Vector3<f64>) -> Vec<Vector3<f64>> {
    let half = 0.5 * scene.marker_size;
    [(-half, half), (half, half), (half, -half), (-half, -half)]
        .iter()
        .map(|&(dx, dy)| face + Vector3::new(dx, dy, 0.0))
        .collect()
}

/// Whether the segment `a`–`b` passes through the box `lo`–`hi` (slabs).
fn segment_hits_box(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    lo: &Vector3<f64>,
    hi: &Vector3<f64>,
) -> bool {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..3 {
        if d[k].abs() < 1e-15 {
            if a[k] < lo[k] || a[k] > hi[k] {
                return false;
            }
        } else {
            let (u, v) = ((lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]);
            t0 = t0.max(u.min(v));
            t1 = t1.min(u.max(v));
        }
    }
    t0 < t1
}

#[test]
fn a_marker_face_behind_a_neighbours_pin_is_not_in_view() {
    // Faces 0.20 m up, 3 cm under the tops of the 0.23 m blocks beside
    // them (as Table I's plates stand under their neighbours' tops). Marker
    // 0 at (-1, 0), a block at (0, 0) with its pin (0.045 m tall, 0.09 m
    // across at the base: 0.22 of the pitch each) on top; the camera 0.6 m
    // above the face slides away over the block, 0.15 m to the side (so
    // that a corner's line of sight runs over the pin rather than past
    // its side, the pin being narrower than the marker). The first place the
    // planner says the marker is hidden, it must be the block's cell, and
    // the pin must be what the line of sight crosses, not the block's body.
    let text = "(structure: Wall(length: 4, height: 1), \
        markers: (start: [(-1, 0, 0), (-1, -1, 0), (-1, 1, 0)], plate_height: 0.20), altitude: 0.6)";
    let scene = Scene::parse(text, Path::new("pins.ron")).unwrap();
    let mut world = tidemark::planning::World::new(&scene);
    let clear = tidemark::planning::World::new(&scene);
    world.place([0, 0, 0]);
    let (p, l) = (scene.grid.pitch, scene.grid.layer);
    let face = scene.marker_face(&[-1, 0, 0]);
    let camera = |d: f64| face + Vector3::new(d, -0.15, 0.6);
    let first = (0..200)
        .map(|c| c as f64 * 0.005)
        .find(|&d| world.look(&camera(d), 0, None).is_err())
        .expect("hidden within 1 m");
    let at = camera(first);
    match world.look(&at, 0, None) {
        Err(tidemark::planning::Unseen::Hidden { at: cell, .. }) => assert_eq!(cell, [0, 0, 0]),
        other => panic!("{first} m: {other:?}"),
    }
    // Without the block the marker is in view there.
    assert!(clear.look(&at, 0, None).is_ok());
    // Independently: some corner's line of sight crosses the pin's column
    // and none crosses the block's body (its footprint 0.98 of the pitch).
    let corners = face_corners(&scene, &face);
    let (b, pin) = (0.5 * 0.98 * p, 0.22 * p);
    let body = (Vector3::new(-b, -b, 0.0), Vector3::new(b, b, l));
    let column = (
        Vector3::new(-pin, -pin, l),
        Vector3::new(pin, pin, l + 0.22 * p),
    );
    assert!(
        corners
            .iter()
            .all(|c| !segment_hits_box(c, &at, &body.0, &body.1))
    );
    assert!(
        corners
            .iter()
            .any(|c| segment_hits_box(c, &at, &column.0, &column.1))
    );
    // And it is well inside the lens: the face 45–67° off the axis.
    let angle = first.hypot(0.15).atan2(0.6).to_degrees();
    assert!((45.0..67.0).contains(&angle), "{angle}°");
}

#[test]
fn a_marker_seen_over_a_neighbour_from_the_working_altitude_is_hidden_with_the_jaws_down() {
    // The faces 0.25 m up; marker 0 at (-1, 0), two blocks stacked at
    // (0, 0), 0.21 m over the face and a pin on top; the camera slides
    // away over them as in the pin test, at the working
    // altitude (0.6 m over the face) and where the jaws take a plate
    // (`gripper_reach`, 0.5 m, over the plate's top, the face). Lower, the
    // line of sight grazes the block sooner: where the lower camera first
    // loses the marker, the working altitude still sees it, and a step
    // counted `Throughout` is as blind as its lower camera, one counted at
    // the `Working` altitude (the default) is not.
    let text = |counted: &str| {
        format!(
            "(structure: Wall(length: 4, height: 2), \
             markers: (start: [(-1, 0, 0), (-1, -1, 0), (-1, 1, 0)], counted: {counted}), altitude: 0.6)"
        )
    };
    let working = Scene::parse(&text("Working"), Path::new("w.ron")).unwrap();
    let throughout = Scene::parse(&text("Throughout"), Path::new("t.ron")).unwrap();
    assert_eq!(working.counted, tidemark::scene::Counted::Working);
    assert_eq!(
        Scene::parse(
            &text("Working").replace(", counted: Working", ""),
            Path::new("d.ron")
        )
        .unwrap()
        .counted,
        working.counted
    );
    let (p, l) = (working.grid.pitch, working.grid.layer);
    let mut by_working = tidemark::planning::World::new(&working);
    let mut by_throughout = tidemark::planning::World::new(&throughout);
    for c in [[0, 0, 0], [0, 0, 1]] {
        by_working.place(c);
        by_throughout.place(c);
    }
    // The jaws' cameras: `gripper_reach` over the plate's top, or over the
    // tip of the pin a block is held by.
    let reach = working.vehicle.gripper_reach;
    let grasp = by_working.camera_at_plate(&[2, 0, 0]);
    assert!((grasp.z - (0.25 + reach)).abs() < 1e-12, "{grasp}");
    let set_down = by_working.camera_at_block(&[2, 0, 1]);
    assert!(
        (set_down.z - (2.0 * l + 0.22 * p + reach)).abs() < 1e-12,
        "{set_down}"
    );
    assert_eq!((grasp.x, grasp.y), (2.0 * p, 0.0));

    let face = working.marker_face(&[-1, 0, 0]);
    let camera = |d: f64, up: f64| face + Vector3::new(d, -0.15, up);
    let low = grasp.z - face.z;
    assert!((low - 0.5).abs() < 1e-12);
    let first = (0..400)
        .map(|c| c as f64 * 0.005)
        .find(|&d| by_working.look(&camera(d, low), 0, None).is_err())
        .expect("hidden within 2 m");
    let (high_at, low_at) = (camera(first, 0.6), camera(first, low));
    match by_working.look(&low_at, 0, None) {
        Err(tidemark::planning::Unseen::Hidden { at, .. }) => assert_eq!(at[..2], [0, 0]),
        other => panic!("{first} m: {other:?}"),
    }
    assert!(by_working.look(&high_at, 0, None).is_ok(), "{first} m");
    let (w, _) = by_working.worst_view(&[high_at, low_at], None, None);
    assert!(w.visible.contains(&0), "{w:?}");
    let (t, from) = by_throughout.worst_view(&[high_at, low_at], None, None);
    assert!(!t.visible.contains(&0), "{t:?}");
    assert_eq!(from, low_at);
    // Independently: from the lower camera some corner's line of sight
    // crosses the blocks' bodies or the pin, from the higher none does.
    let corners = face_corners(&working, &face);
    let (b, pin) = (0.5 * 0.98 * p, 0.22 * p);
    let boxes = [
        (Vector3::new(-b, -b, 0.0), Vector3::new(b, b, 2.0 * l)),
        (
            Vector3::new(-pin, -pin, 2.0 * l),
            Vector3::new(pin, pin, 2.0 * l + 0.22 * p),
        ),
    ];
    let hits = |at: &Vector3<f64>| {
        corners
            .iter()
            .any(|c| boxes.iter().any(|(lo, hi)| segment_hits_box(c, at, lo, hi)))
    };
    assert!(hits(&low_at), "{first} m");
    assert!(!hits(&high_at), "{first} m");
}

/// `pallet_unload_plan.json`'s quarter turn, as its digits give it.
#[allow(clippy::approx_constant)]
const QUARTER_IN_THE_FILE: f64 = 1.5708;

#[test]
fn the_authors_unload_plans_are_read_as_marker_moves_and_checked() {
    // Our own file in the format of the authors' `param/plan_*.json`: each
    // entry moves what stands in `from` to `to`. The markers start at
    // (1, 0) and (1, 1); written out by hand, the same walk is these four
    // MOVEMARKERs.
    let scene = Scene::load(&root().join("tests/data/hopping.ron")).unwrap();
    let path = root().join("tests/data/hopping_unload_plan.json");
    let plan = Plan::load(&path, &scene).unwrap();
    // Each with the file's yaws at its two ends (0, or half a turn).
    let mm = |marker, from: [i32; 2], to: [i32; 2], yaw: f64| Action::MoveMarker {
        marker,
        from: [from[0], from[1], 0],
        to: [to[0], to[1], 0],
        yaw: Some([yaw, yaw]),
    };
    // The file's own digits, not π.
    #[allow(clippy::approx_constant)]
    let half = 3.14159;
    assert_eq!(
        plan.actions,
        vec![
            mm(0, [1, 0], [4, 0], 0.0),
            mm(1, [1, 1], [1, 0], half),
            mm(1, [1, 0], [3, 0], half),
            mm(0, [4, 0], [6, 0], 0.0),
        ]
    );
    // The checker says what such a walk costs with two markers: one in
    // view while the other is carried, so no step has two.
    let report = check(&scene, &plan);
    assert_eq!(report.two_in_view, 0.0);
    assert_eq!(report.steps.len(), 8, "a pickup and a drop a move");
    assert!(
        report.steps.iter().all(|s| s.visible.len() == 1),
        "{report:?}"
    );
    assert!(
        report.steps.iter().all(|s| s.infeasible.is_none()),
        "{report:?}"
    );
    // It places no block: the slots are left empty, and said so.
    assert_eq!(report.missing_slots.len(), 2);
    // Their older files give no angles: an entry without them is flown at
    // heading 0, as one that gives 0.
    let bare = std::fs::read_to_string(&path)
        .unwrap()
        .replace(r#", "from_angle": 0, "to_angle": 0.0"#, "");
    assert!(!bare.contains(r#""x": 4, "y": 0, "z": 0}, "from_angle""#));
    let bare = Plan::from_json(&bare, &path, &scene).unwrap().actions;
    assert!(matches!(bare[0], Action::MoveMarker { yaw: None, .. }));
    let headings = |a: &[Action]| a.iter().map(Action::headings).collect::<Vec<_>>();
    assert_eq!(headings(&bare), headings(&plan.actions));
    // A step that moves what is not there (a cell with no marker and, in
    // a scene without a supply, no block), one onto a marker, an angle
    // that is not a number: refused, naming the entry.
    let text = std::fs::read_to_string(&path).unwrap();
    let refused = |edit: &str| {
        Plan::from_json(edit, &path, &scene)
            .expect_err(edit)
            .to_string()
    };
    let e = refused(&text.replacen(
        r#""from": {"x": 4, "y": 0"#,
        r#""from": {"x": 5, "y": 0"#,
        1,
    ));
    assert!(
        e.contains("hopping_unload_plan.json")
            && e.contains("unload_plan[3].from")
            && e.contains("(5, 0, 0) holds neither a marker"),
        "{e}"
    );
    let e = refused(&text.replacen(r#""to": {"x": 4, "y": 0"#, r#""to": {"x": 1, "y": 1"#, 1));
    assert!(
        e.contains("unload_plan[0].to") && e.contains("marker 1 stands there"),
        "{e}"
    );
    let e = refused(&text.replacen(r#""from_angle": 0,"#, r#""from_angle": "east","#, 1));
    assert!(
        e.contains("hopping_unload_plan.json") && e.contains("line 2"),
        "{e}"
    );
}

#[test]
fn whether_a_plate_can_be_flown_across_is_what_the_full_crossing_search_finds() {
    // `World::can_cross` (the planner's and the checker's question) tries
    // every height's straight route before any side step; it must give
    // exactly the answer of `World::crossing`, which the vehicle flies.
    // Replayed over the wall's plan, at every marker move the plan's own
    // hop and hops to every third cell of the foundation, from tight to
    // hopeless.
    let scene = wall();
    let p = plan(&scene, scene.cluster_radius).expect("the wall plans");
    let mut world = tidemark::planning::World::new(&scene);
    let (mut yes, mut no) = (0, 0);
    for action in &p.actions {
        match action {
            Action::PlaceBlock { slot } => world.place(*slot),
            Action::MoveMarker {
                marker, from, to, ..
            } => {
                world.lift(*marker);
                let start = world.camera_for_marker(from);
                let mut goals = vec![*to];
                for i in (scene.foundation_min[0]..=scene.foundation_max[0]).step_by(3) {
                    for j in (scene.foundation_min[1]..=scene.foundation_max[1]).step_by(3) {
                        goals.push([i, j, world.height(i, j)]);
                    }
                }
                for goal in goals {
                    let camera = world.camera_for_marker(&goal);
                    let hang = world.plate_hang();
                    let full = world.crossing(&start, &camera, hang).is_some();
                    assert_eq!(
                        world.can_cross(&start, &camera, hang),
                        full,
                        "marker {marker} from {from:?} to {goal:?}"
                    );
                    if full { yes += 1 } else { no += 1 }
                }
                world.drop_marker(*marker, *to);
            }
            Action::MoveBlock { .. } => unreachable!("the planner moves no block"),
        }
    }
    // Both answers were asked for, many times.
    assert!(yes > 100 && no > 100, "{yes} crossings, {no} without");
}

#[test]
fn a_pallet_is_unloaded_by_block_moves_and_the_checker_follows_its_blocks() {
    // Our own fixtures in the authors' formats: the scene's supply is a
    // structure file whose `normal` blocks are a pallet (2 × 1, two high)
    // and whose `localization` entries are the two markers; the plan moves
    // the pallet's blocks, top first, onto a stack five cells east, and
    // one marker a cell on between.
    let scene = Scene::load(&root().join("tests/data/pallet.ron")).unwrap();
    assert_eq!(
        scene.supply,
        vec![[2, 2, 0], [3, 2, 0], [2, 2, 1], [3, 2, 1]],
        "the pallet, sorted as slots are"
    );
    let starts: Vec<[i32; 3]> = scene.markers.iter().map(|m| m.start).collect();
    assert_eq!(starts, vec![[4, 1, 0], [4, 3, 0]]);
    assert_eq!(scene.grid.pitch, 0.205, "the file's cell side");
    let path = root().join("tests/data/pallet_unload_plan.json");
    let unload = Plan::load(&path, &scene).unwrap();
    let mb = |from: [i32; 3], to: [i32; 3]| Action::MoveBlock {
        from,
        to,
        yaw: None,
    };
    assert_eq!(
        unload.actions,
        vec![
            mb([2, 2, 1], [7, 2, 0]),
            mb([3, 2, 1], [8, 2, 0]),
            // The one entry with yaws: taken at 0, set down a quarter
            // turn on (a square plate seats so).
            Action::MoveMarker {
                marker: 0,
                from: [4, 1, 0],
                to: [5, 1, 0],
                yaw: Some([0.0, QUARTER_IN_THE_FILE])
            },
            mb([2, 2, 0], [7, 2, 1]),
            mb([3, 2, 0], [8, 2, 1]),
        ]
    );
    assert_eq!(
        (unload.summary.block_moves, unload.summary.marker_moves),
        (4, 1)
    );
    let report = check(&scene, &unload);
    assert_eq!(
        (report.blocks, report.marker_moves, report.block_moves),
        (0, 1, 4)
    );
    use tidemark::planning::StepKind::*;
    let kinds: Vec<_> = report.steps.iter().map(|s| s.kind).collect();
    assert_eq!(
        kinds,
        vec![
            TakeBlock, SetBlock, TakeBlock, SetBlock, Pickup, Drop, TakeBlock, SetBlock, TakeBlock,
            SetBlock
        ]
    );
    // Every block step has both markers in view; the marker's own move has
    // the other; the stack is whole at the end.
    for s in &report.steps {
        let want = if matches!(s.kind, Pickup | Drop) {
            1
        } else {
            2
        };
        assert_eq!(s.visible.len(), want, "{s:?}");
        assert!(s.infeasible.is_none() && s.probability > 0.0, "{s:?}");
    }
    assert!(
        report.feasible() && report.missing_slots.is_empty(),
        "{report:?}"
    );
    let p: f64 = report.steps.iter().map(|s| s.probability).product();
    assert!((report.p_success - p).abs() < 1e-15);
    // Moved with two markers, P(success) is low, and the checker says so
    // (measured 0.50: its set-downs lie far from both markers).
    assert!(report.p_success < 0.6, "{}", report.p_success);

    // Out of order: the pallet's bottom block taken from under its top,
    // a block set where one stands, one set on nothing. Our own format.
    let ours = |actions: &str| {
        let text = format!(r#"{{"actions": [{actions}]}}"#);
        let plan = Plan::from_json(&text, Path::new("ours.json"), &scene).unwrap();
        check(&scene, &plan)
    };
    let r = ours(r#"{"kind": "move_block", "from": [2, 2, 0], "to": [7, 2, 0]}"#);
    assert_eq!(
        r.steps[0].infeasible.as_deref(),
        Some("a block stands on it")
    );
    let r = ours(r#"{"kind": "move_block", "from": [2, 2, 1], "to": [3, 2, 1]}"#);
    assert_eq!(r.steps[1].infeasible.as_deref(), Some("a block is there"));
    let r = ours(r#"{"kind": "move_block", "from": [2, 2, 1], "to": [7, 2, 1]}"#);
    assert_eq!(
        r.steps[1].infeasible.as_deref(),
        Some("unsupported: no block below")
    );
    let r = ours(r#"{"kind": "move_block", "from": [5, 5, 0], "to": [7, 2, 0]}"#);
    assert_eq!(
        r.steps[0].infeasible.as_deref(),
        Some("no block stands there")
    );
    assert!(!r.feasible());

    // Their files give a marker the layer the vehicle works at, not where
    // its plate rests (their plan_out.json walks markers at z = 2 over
    // empty columns): a marker is found by its column and set down on the
    // top of its `to` column; a move within its column is a pickup and a
    // drop where it stands; a block is found by its cell.
    let theirs = r#"{"unload_plan": [
        {"from": {"x": 4, "y": 1, "z": 2}, "to": {"x": 2, "y": 2, "z": 2}},
        {"from": {"x": 4, "y": 3, "z": 2}, "to": {"x": 4, "y": 3, "z": 1}}
    ]}"#;
    let walked = Plan::from_json(theirs, &path, &scene).unwrap();
    assert_eq!(
        walked.actions,
        vec![
            Action::MoveMarker {
                marker: 0,
                from: [4, 1, 0],
                to: [2, 2, 2],
                yaw: None
            },
            Action::MoveMarker {
                marker: 1,
                from: [4, 3, 0],
                to: [4, 3, 0],
                yaw: None
            },
        ],
        "onto the pallet's top (two blocks high), and in place"
    );
    let e = Plan::from_json(
        &theirs.replace(r#""x": 4, "y": 1, "z": 2"#, r#""x": 2, "y": 2, "z": 0"#),
        &path,
        &scene,
    )
    .unwrap()
    .actions[0]
        .clone();
    assert_eq!(e, mb([2, 2, 0], [2, 2, 2]), "a block's own cell");
}

#[test]
fn a_supply_that_cannot_stand_is_refused_naming_the_field() {
    let path = root().join("tests/data/pallet.ron");
    let text = std::fs::read_to_string(&path).unwrap();
    let base = text.replace(
        r#"supply: Json("pallet_supply.json"),"#,
        r#"supply: Slots([(2, 2, 0), (2, 2, 1)]),
    markers: (start: [(4, 1, 0), (4, 3, 0)]),"#,
    );
    assert_ne!(base, text);
    assert!(Scene::parse(&base, &path).is_ok());
    for (supply, why) in [
        ("(2, 2, 0), (2, 2, 0)", "two blocks at (2, 2, 0)"),
        ("(2, 2, 1)", "(2, 2, 1) has no block below it to stand on"),
        ("(40, 2, 0)", "(40, 2, 0) is off the foundation"),
        ("(4, 1, 0)", "(4, 1, 0) is where a marker starts"),
    ] {
        let edit = base.replace("(2, 2, 0), (2, 2, 1)", supply);
        let e = Scene::parse(&edit, &path).expect_err(supply).to_string();
        assert!(
            e.contains("pallet.ron") && e.contains("field `supply`") && e.contains(why),
            "{supply}: {e}"
        );
    }
}

#[test]
fn a_layer_too_small_for_the_markers_is_the_planners_refusal_not_the_scenes() {
    // A column of two blocks: each layer holds one slot, fewer than the
    // three markers Algorithm 3 lifts onto every layer. The scene loads;
    // the planner refuses it, naming the structure; a plan written by hand
    // is checked all the same.
    let path = Path::new("column.ron");
    let scene = Scene::parse(
        "(structure: Slots([(0, 0, 0), (0, 0, 1)]), \
         markers: (start: [(-1, 0, 0), (1, -1, 0), (0, 1, 0)]))",
        path,
    )
    .expect("a column of blocks is a scene");
    let e = plan(&scene, 1.0)
        .expect_err("too small to plan")
        .to_string();
    assert!(
        e.contains("column.ron")
            && e.contains("field `structure`")
            && e.contains("layer 1 has 1 slot(s), fewer than the 3 markers"),
        "{e}"
    );
    let by_hand = Plan {
        actions: vec![
            Action::PlaceBlock { slot: [0, 0, 0] },
            Action::PlaceBlock { slot: [0, 0, 1] },
        ],
        summary: Default::default(),
    };
    let c = check(&scene, &by_hand);
    assert_eq!(c.steps.len(), 2);
    assert!(c.missing_slots.is_empty(), "{c:?}");
}

/// Two markers, as the authors' plans run: with one carried, one is in
/// view; a block laid 1.0 m from the one and 1.6 m from the other (out of
/// the noise model's field) has one. By the paper's rule (two in view at
/// every placement) that step is refused, saying which marker is missing
/// and why; a scene that allows one (`markers.in_view: 1`) passes it, at
/// the C* of one reading, and the plan's P(success) carries the cost.
#[test]
fn a_scene_that_allows_one_marker_in_view_says_so_and_pays_for_it() {
    let path = root().join("tests/data/hopping.ron");
    let text = std::fs::read_to_string(&path).unwrap();
    let two = Scene::parse(&text, &path).unwrap();
    assert_eq!(two.markers_needed, 2);
    let one_text = text.replace(
        "markers: (start: [(1, 0, 0), (1, 1, 0)]),",
        "markers: (start: [(1, 0, 0), (1, 1, 0)], in_view: 1),",
    );
    assert_ne!(one_text, text);
    let one = Scene::parse(&one_text, &path).unwrap();
    let plan_path = root().join("tests/data/hopping_place_plan.json");
    let p = Plan::load(&plan_path, &two).unwrap();
    let strict = check(&two, &p);
    assert!(!strict.feasible());
    assert_eq!(strict.problems.len(), 1, "{:?}", strict.problems);
    let why = &strict.problems[0];
    assert!(
        why.starts_with("action 2 (PlaceBlock at (9, 0, 0)): 1 marker(s) in view; 2 are needed")
            && why.contains("marker 1 outside the noise model's field"),
        "{why}"
    );
    let lax = check(&one, &p);
    assert!(lax.feasible(), "{:?}", lax.problems);
    // Marker 0 carried (its pickup and drop with marker 1 alone in view,
    // as with two markers they must be); the first block with both in
    // view, the second with marker 0 alone.
    let visible: Vec<&[usize]> = lax.steps.iter().map(|s| &s.visible[..]).collect();
    assert_eq!(visible, [&[1][..], &[1], &[0, 1], &[0]]);
    let (c_two, c_one) = (lax.steps[2].certainty, lax.steps[3].certainty);
    assert!(c_one < c_two, "{c_one} {c_two}");
    // P(success) is the product of the steps' C*, the one-marker step's
    // included; by the paper's rule the plan has none.
    let product: f64 = lax.steps.iter().map(|s| s.certainty).product();
    assert!((lax.p_success - product).abs() < 1e-12 && lax.p_success > 0.0);
    assert_eq!(strict.p_success, 0.0);
}

/// Where the scene has a supply, the planner plans supply trips: each
/// placement a block taken from the top of a depot column with the markers
/// in view, the plan checked as any other; a depot too small, or one out of
/// the markers' coverage, is refused by the field `supply`.
#[test]
fn a_wall_is_planned_from_a_depot_by_supply_trips() {
    let path = root().join("tests/data/depot.ron");
    let scene = Scene::load(&path).unwrap();
    let p = plan(&scene, scene.cluster_radius).unwrap();
    assert_eq!((p.summary.blocks, p.summary.block_moves), (0, 8));
    let mut taken = Vec::new();
    let mut set = Vec::new();
    for a in &p.actions {
        match a {
            Action::MoveBlock { from, to, .. } => {
                taken.push(*from);
                set.push(*to);
            }
            Action::MoveMarker { .. } => {}
            Action::PlaceBlock { .. } => panic!("a block handed over: {a:?}"),
        }
    }
    // Every depot block taken once, every slot filled once.
    taken.sort();
    let mut depot = scene.supply.clone();
    depot.sort();
    assert_eq!(taken, depot);
    set.sort();
    let mut slots = scene.slots.clone();
    slots.sort();
    assert_eq!(set, slots);
    let c = check(&scene, &p);
    assert!(c.feasible(), "{:?}", c.problems);
    assert_eq!(c.two_in_view, 1.0);
    // Fewer blocks in the depot than slots; a depot beyond the markers'
    // reach (its blocks 2 m off the wall).
    let text = std::fs::read_to_string(&path).unwrap();
    let small = text.replace("(3, 2, 0), (4, 2, 0), (5, 2, 0), (6, 2, 0)", "(3, 2, 0)");
    let e = plan(&Scene::parse(&small, &path).unwrap(), 1.0)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("field `supply`") && e.contains("5 block(s), fewer than the 8"),
        "{e}"
    );
    // A depot beyond the markers' reach, its blocks 2 m off the wall on
    // either side: relayed (see `a_depot_out_of_reach_is_relayed_within_it`),
    // each side in a batch of its own.
    let far = text
        .replace("Slots([(3, -2, 0), (4, -2, 0), (5, -2, 0), (6, -2, 0), (3, 2, 0), (4, 2, 0), (5, 2, 0), (6, 2, 0)])",
            "Slots([(3, -10, 0), (4, -10, 0), (5, -10, 0), (6, -10, 0), (3, 10, 0), (4, 10, 0), (5, 10, 0), (6, 10, 0)])")
        .replace("cluster_radius: 1.0,", "cluster_radius: 1.0,\n    foundation: (min: Some((-3, -10)), max: Some((10, 10))),");
    let s = Scene::parse(&far, &path).unwrap();
    let p = plan(&s, 1.0).unwrap();
    let c = check(&s, &p);
    assert!(c.feasible(), "{:?}", c.problems);
    assert_eq!(tidemark::planning::blocks_handled(&p.actions), (8, 8));
    // The same depot on plates of its own, 2 m off across bare seabed,
    // where no marker can stand: no relay reaches it.
    let island = far.replace(
        "foundation: (min: Some((-3, -10)), max: Some((10, 10))),",
        "foundation: (plates: [((-3, -2), (10, 2)), ((3, 10), (6, 10)), ((3, -10), (6, -10))]),",
    );
    let e = plan(&Scene::parse(&island, &path).unwrap(), 1.0)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("field `supply`")
            && e.contains("no block of the supply can be taken for the placement at")
            && e.contains("no relay brings one"),
        "{e}"
    );
}

/// Where the supply stands out of the markers' reach of the structure
/// (`tests/data/far_depot.ron`: a depot 2 m east of the wall's end), the
/// planner relays it: the markers walk out as a formation, the blocks are
/// set down nearer the wall leg by leg, and the wall is built from where
/// they were set down. The checker, replaying the plan on its own, finds
/// every take and set-down covered; every depot block ends in a slot, and
/// none is left anywhere else.
#[test]
fn a_depot_out_of_reach_is_relayed_within_it() {
    let path = root().join("tests/data/far_depot.ron");
    let scene = Scene::load(&path).unwrap();
    let p = plan(&scene, scene.cluster_radius).unwrap();
    let c = check(&scene, &p);
    assert!(c.feasible(), "{:?}", c.problems);
    assert_eq!(c.two_in_view, 1.0);
    // Follow every block from the depot: where each stands at the end.
    let mut at: Vec<[i32; 3]> = scene.supply.clone();
    let mut moves = 0;
    for a in &p.actions {
        match a {
            Action::MoveBlock { from, to, .. } => {
                let k = at
                    .iter()
                    .position(|c| c == from)
                    .expect("a block stands there");
                at[k] = *to;
                moves += 1;
            }
            Action::MoveMarker { .. } => {}
            Action::PlaceBlock { .. } => panic!("a block handed over: {a:?}"),
        }
    }
    at.sort();
    let mut slots = scene.slots.clone();
    slots.sort();
    assert_eq!(at, slots, "every depot block ends in a slot");
    // Not one trip each: none of the depot is within reach of the wall.
    assert!(moves > 8, "{moves} moves");
    assert_eq!(tidemark::planning::blocks_handled(&p.actions), (8, 8));
    // The relay's marker walks end where they started: the plan's marker
    // moves are each from where that marker stands.
    let mut markers: Vec<[i32; 3]> = scene.markers.iter().map(|m| m.start).collect();
    for a in &p.actions {
        if let Action::MoveMarker {
            marker, from, to, ..
        } = a
        {
            assert_eq!(markers[*marker], *from, "{a:?}");
            markers[*marker] = *to;
        }
    }
    // Without the relay the first placement has nothing within reach.
    let first = p
        .actions
        .iter()
        .position(|a| matches!(a, Action::MoveBlock { .. }))
        .unwrap();
    match &p.actions[first] {
        Action::MoveBlock { to, .. } => assert!(!scene.slots.contains(to), "{to:?}"),
        _ => unreachable!(),
    }
    // Counted in view only where the detector finds the markers, no relay
    // leg can walk the markers back where they stood: refused, the field
    // named (it panicked once, a relay that brought its blocks taken for
    // one whose markers were home).
    let detected = std::fs::read_to_string(&path)
        .unwrap()
        .replace("range: 0.95", "view: Detected");
    assert_ne!(detected, std::fs::read_to_string(&path).unwrap());
    let e = plan(
        &Scene::parse(&detected, &path).unwrap(),
        scene.cluster_radius,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("field `supply`") && e.contains("no relay brings one"),
        "{e}"
    );
}

/// Blocks counted once however often they are moved: a placement, a
/// block taken from the supply and moved on twice, one restacked.
#[test]
fn a_block_moved_on_again_is_one_block() {
    let mv = |from: [i32; 3], to: [i32; 3]| Action::MoveBlock {
        from,
        to,
        yaw: None,
    };
    let actions = [
        Action::PlaceBlock { slot: [0, 0, 0] },
        mv([9, 0, 0], [5, 0, 0]),
        mv([5, 0, 0], [2, 0, 0]),
        mv([2, 0, 0], [1, 0, 0]),
        mv([9, 1, 0], [1, 0, 1]),
        mv([0, 0, 0], [3, 0, 0]),
    ];
    assert_eq!(tidemark::planning::blocks_handled(&actions), (3, 2));
}

/// A blind crossing over a plate standing on a block: the lowest height
/// `World::clear_crossing` gives leaves the hanging block above the
/// plate's face by the crossing's 3 cm, and a quarter pitch lower would
/// not.
#[test]
fn a_blind_crossing_clears_a_plate_standing_on_a_block() {
    let scene = Scene::load(&root().join("tests/data/restack.ron")).unwrap();
    let mut w = tidemark::planning::World::new(&scene);
    // Marker 0 on a block at (2, 0, 0), between the two ends.
    w.place([2, 0, 0]);
    w.lift(0);
    w.drop_marker(0, [2, 0, 1]);
    w.unplace([0, 0, 1]);
    w.unplace([0, 0, 0]);
    let hang = w.block_hang();
    let (a, b) = (w.camera_for_slot(&[0, 0, 0]), w.camera_for_slot(&[4, 0, 0]));
    let c = w
        .clear_crossing(&a, &b, hang)
        .expect("a height that clears");
    // The block's bottom under the camera (the jaws `gripper_reach` below
    // it, the block `hang` deep), against the plate's top: the block's
    // layer and the face's height above it.
    let bottom = |z: f64| z - scene.vehicle.gripper_reach - hang;
    let plate_top = scene.grid.layer + scene.plate_height;
    assert!(bottom(c.cruise) >= plate_top + 0.03 - 1e-9, "{c:?}");
    assert!(
        bottom(c.cruise - 0.25 * scene.grid.pitch) < plate_top + 0.03,
        "{c:?}"
    );
    // Higher than the ends plus the transit rise, which the vehicle flew
    // before: its load would have struck the plate.
    let rise = a.z.max(b.z) + tidemark::planning::World::transit_rise(&scene);
    assert!(bottom(rise) < plate_top, "{rise} {c:?}");
}

#[test]
fn the_checker_looks_from_the_heading_a_move_is_flown_at() {
    // A marker seen with the vehicle turned a quarter turn is what the
    // camera sees of the marker turned the other way about it at heading
    // 0: the same camera-frame position, or the same reason it is not
    // usable. And the heading matters: the sensor is 1440 px wide along
    // the vehicle's x and 1080 high, so some marker off to the side is
    // off the sensor at one heading and on it at the other.
    let scene = Scene::parse(
        "(structure: Slots([(0, 0, 0), (1, 0, 0)]), \
         foundation: (min: Some((-12, -12)), max: Some((12, 12))), \
         markers: (start: [(-1, 0, 0), (1, 1, 0)]), altitude: 0.6)",
        std::path::Path::new("turned.ron"),
    )
    .unwrap();
    use tidemark::planning::World;
    let mut turned = World::new(&scene);
    let mut level = World::new(&scene);
    for w in [&mut turned, &mut level] {
        w.lift(0);
        w.lift(1);
    }
    turned.heading = std::f64::consts::FRAC_PI_2;
    let camera = turned.camera_for_marker(&[0, 0, 0]);
    let (mut differ, mut usable) = (0, 0);
    for a in -8..=8 {
        for b in -8..=8 {
            if (a, b) == (0, 0) {
                continue;
            }
            turned.drop_marker(0, [a, b, 0]);
            level.drop_marker(0, [b, -a, 0]);
            let (t, l) = (turned.look(&camera, 0, None), level.look(&camera, 0, None));
            match (t, l) {
                (Ok(rt), Ok(rl)) => {
                    assert!((rt - rl).norm() < 1e-9, "({a}, {b}): {rt:?} {rl:?}");
                    usable += 1;
                }
                (Err(et), Err(el)) => assert_eq!(
                    std::mem::discriminant(&et),
                    std::mem::discriminant(&el),
                    "({a}, {b})"
                ),
                _ => panic!("({a}, {b}): {t:?} at a quarter turn, {l:?} turned back"),
            }
            // The same cell at heading 0.
            level.lift(0);
            level.drop_marker(0, [a, b, 0]);
            if level.look(&camera, 0, None).is_ok() != turned.look(&camera, 0, None).is_ok() {
                differ += 1;
            }
            turned.lift(0);
            level.lift(0);
        }
    }
    assert!(usable > 20, "{usable}");
    assert!(
        differ > 0,
        "no cell that the heading puts on or off the sensor"
    );
}

#[test]
fn a_load_turned_off_the_square_between_its_ends_is_infeasible() {
    // A square plate seats on its pin at whole quarter turns only: a move
    // that turns the vehicle, and the plate in its jaws, 42.5° between the
    // pickup and the set-down is the checker's problem, naming the turn;
    // a quarter turn is not.
    let scene = Scene::load(&root().join("tests/data/hopping.ron")).unwrap();
    let path = root().join("tests/data/hopping_unload_plan.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let with_end = |to: &str| {
        let edited = text.replacen(
            r#""from_angle": 3.14159, "to_angle": 3.14159"#,
            &format!(r#""from_angle": 3.14159, "to_angle": {to}"#),
            1,
        );
        assert_ne!(edited, text);
        check(&scene, &Plan::from_json(&edited, &path, &scene).unwrap())
    };
    let off = with_end("2.4");
    let drop = &off.steps[3];
    assert_eq!(
        (drop.action, drop.kind),
        (1, tidemark::planning::StepKind::Drop)
    );
    let why = drop.infeasible.as_deref().unwrap_or("");
    assert!(
        why.contains("-42.5°") && why.contains("quarter turns"),
        "{why}"
    );
    assert_eq!(off.p_success, 0.0);
    let square = with_end("1.5708");
    assert!(
        square.steps[3].infeasible.is_none(),
        "{:?}",
        square.steps[3]
    );
    assert!(
        square.problems.iter().all(|p| !p.contains("quarter")),
        "{:?}",
        square.problems
    );
}
