//! Missions in the twin: a plan carried out by the vehicle localizing only
//! through its camera, and how much control noise it survives. These are
//! the regression tests of control-noise tolerance: they must be able to
//! fail, so the sweep is asserted to fall below half at `rough`.

mod common;

use tidemark::control::RetryCause;
use tidemark::localization::SourceKind;
use tidemark::mission::{ControlNoise, MissionConfig, Report, SweepConfig, run, sweep};
use tidemark::planning::{Action, Plan, plan};

use common::scene;

fn level(spec: &str) -> ControlNoise {
    ControlNoise::parse(spec).unwrap()
}

#[test]
fn two_hop_with_the_projected_source_succeeds_for_ten_seeds_at_realistic_noise() {
    let s = scene("two_hop.ron");
    let p = plan(&s, s.cluster_radius).unwrap();
    let config = SweepConfig {
        levels: vec![level("realistic")],
        seeds: 10,
        first_seed: 1,
        localization: SourceKind::Projected,
        camera_latency: None,
        faults: Vec::new(),
        responses: Default::default(),
        record: None,
    };
    let result = sweep(&s, &p, &config, &|| {}).unwrap();
    let l = &result.levels[0];
    assert_eq!(l.missions, 10);
    assert_eq!(l.successes, 10, "failures: {:?}", l.failures);
    // Every block seated, and two markers or more in view on every camera
    // tick of every mission (about 33 000 a mission): the planner's hops
    // all have a crossing that keeps two markers in view past the plate in
    // the jaws, with a quarter pitch to spare for the vehicle's straying,
    // and the vehicle flies it; the noise model's field reaches the plates
    // beside one being grasped.
    assert!((l.mean_blocks_seated - 14.0).abs() < 1e-12);
    assert_eq!(l.mean_two_in_view, 1.0);
    // Localization is good to the centimetre the connectors need.
    assert!(
        l.mean_localization_error < 0.012,
        "{}",
        l.mean_localization_error
    );
}

#[test]
fn success_falls_with_control_noise_and_below_half_at_rough() {
    let s = scene("two_hop.ron");
    let p = plan(&s, s.cluster_radius).unwrap();
    let specs = ["none", "realistic", "realistic*2", "realistic*3", "rough"];
    let config = SweepConfig {
        levels: specs.iter().map(|s| level(s)).collect(),
        seeds: 4,
        first_seed: 101,
        localization: SourceKind::Projected,
        camera_latency: None,
        faults: Vec::new(),
        responses: Default::default(),
        record: None,
    };
    let result = sweep(&s, &p, &config, &|| {}).unwrap();
    let rates: Vec<f64> = result.levels.iter().map(|l| l.success_rate).collect();
    for w in rates.windows(2) {
        assert!(w[1] <= w[0], "success rose with noise: {rates:?}");
    }
    assert_eq!(rates[0], 1.0, "{:?}", result.levels[0].failures);
    assert!(rates[4] < 0.5, "{rates:?}");
    // The interval brackets the rate.
    for l in &result.levels {
        assert!(l.interval[0] <= l.success_rate && l.success_rate <= l.interval[1]);
    }
    // A failed mission says why, in words.
    for l in &result.levels {
        for (_, why) in &l.failures {
            assert!(
                why.starts_with("action ") || why.starts_with("time limit"),
                "{why}"
            );
        }
    }
}

fn short_wall(seed: u64, source: SourceKind, spec: &str, limit: f64) -> Report {
    let s = scene("wall.ron");
    let mut config = MissionConfig::new(source, level(spec), seed);
    config.time_limit = Some(limit);
    run(&s, None, &config, &mut |_| {}).unwrap()
}

#[test]
fn the_same_scene_and_seed_give_the_same_report() {
    let a = short_wall(7, SourceKind::Projected, "realistic", 150.0);
    let b = short_wall(7, SourceKind::Projected, "realistic", 150.0);
    let c = short_wall(8, SourceKind::Projected, "realistic", 150.0);
    let strip = |r: &Report| {
        let mut r = r.clone();
        r.timing = Default::default();
        r.to_json()
    };
    assert_eq!(strip(&a), strip(&b));
    assert_ne!(strip(&a), strip(&c));
    // Two actions done in 150 s; the time limit is reported as the failure.
    assert!(a.actions_done >= 2, "{:?}", a.failure);
    assert!(a.failure.as_deref().unwrap_or("").starts_with("time limit"));
}

#[test]
fn with_the_oracle_and_no_noise_placements_are_exact_to_the_connector() {
    let r = short_wall(1, SourceKind::Oracle, "none", 400.0);
    assert!(r.actions_done >= 4, "{:?}", r.failure);
    for o in r.actions.iter().filter(|o| o.success) {
        let e = o.placement_error.expect("a placement was verified");
        // Within the connector's clearance (0.6 mm) and level.
        assert!(e.lateral < 0.002 && e.tilt < 0.01, "{o:?}");
        assert!(o.certainty.unwrap() >= 0.92);
    }
    // The oracle's estimate is the truth but for the plate's seating.
    assert!(
        r.localization_error.max < 0.005,
        "{:?}",
        r.localization_error
    );
}

#[test]
fn holding_still_over_two_markers_the_spread_follows_the_lines_of_sight() {
    let s = scene("hover_fusion.ron");
    // Camera noise alone, in the image: each marker's reading scatters
    // along its line of sight (the paper's Σ(r)); the markers lie 0.2 m to
    // either side under a camera 0.6 m up, so mostly vertically.
    let config = MissionConfig::new(SourceKind::Projected, level("pixel=1"), 3);
    let r = run(&s, None, &config, &mut |_| {}).unwrap();
    assert!(r.success, "{:?}", r.failure);
    assert_eq!(r.two_in_view, 1.0);
    let h = r.hover.expect("a hover mission reports its spread");
    assert!(h.fused_samples > 500 && h.one_marker_samples >= 2 * h.fused_samples - 10);
    let [x, y, z] = h.one_marker_std;
    assert!(z > 2.0 * x && z > 2.0 * y && z < 0.01, "{h:?}");
    // The fused estimates honour their certainty: C* bounds the share of
    // them within α of the truth from below.
    assert!(
        r.localization_error.p95 < s.acceptance,
        "{:?}",
        r.localization_error
    );
    // With no noise at all the estimate does not scatter.
    let config = MissionConfig::new(SourceKind::Projected, level("none"), 3);
    let r = run(&s, None, &config, &mut |_| {}).unwrap();
    let h = r.hover.unwrap();
    let norm = |s: [f64; 3]| (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
    assert!(
        norm(h.fused_std) < 1e-4 && norm(h.one_marker_std) < 1e-4,
        "{h:?}"
    );
}

#[test]
fn fusing_two_markers_cuts_the_hover_spread_in_x_and_y_as_on_the_hardware() {
    // The paper's §VI.B check under the `realistic` control noise: the
    // spread of fixes from both markers at least halves that of one
    // marker's, in x and in y (hardware: 6× and 4×), seed after seed.
    let s = scene("hover_fusion.ron");
    for seed in 1..=3 {
        let config = MissionConfig::new(SourceKind::Projected, level("realistic"), seed);
        let r = run(&s, None, &config, &mut |_| {}).unwrap();
        assert!(r.success, "{:?}", r.failure);
        let h = r.hover.unwrap();
        assert!(h.fused_samples > 800, "{h:?}");
        let (one, two) = (h.one_marker_std, h.fused_std);
        assert!(
            one[0] > 2.0 * two[0] && one[1] > 2.0 * two[1],
            "seed {seed}: {h:?}"
        );
    }
    // Straight over the line between the markers their lines of sight have
    // no y component, so neither has a reading's error: nothing to gain
    // in y, while x gains as before.
    let mut over = s.clone();
    over.station = None;
    let config = MissionConfig::new(SourceKind::Projected, level("realistic"), 1);
    let h = run(&over, None, &config, &mut |_| {})
        .unwrap()
        .hover
        .unwrap();
    let (one, two) = (h.one_marker_std, h.fused_std);
    assert!(one[0] > 2.0 * two[0] && one[1] < 1.6 * two[1], "{h:?}");
    assert!(one[1] < 0.5 * one[0], "{h:?}");
}

#[test]
fn rendered_readings_fuse_along_their_lines_of_sight_when_the_ahrs_is_steady() {
    // The same hover through rendered frames and the detector, 30 s, with
    // the AHRS's white jitter taken out (its 0.2° offset stays): the
    // detector's corners on the frames are all that scatters a reading,
    // and two markers' crossing lines of sight cut the spread in x and y
    // as the projected source's do (60 s, seeds 1–3: 4.1–4.8× in x,
    // 2.5–2.8× in y; 30 s, seed 1: 4.0× and 2.7×). With the jitter in (the `realistic` preset) it is
    // common to both markers and the gain is lost (1.05× and 1.17×).
    let mut s = scene("hover_fusion.ron");
    s.hover = Some(30.0);
    let _ = common::gpu();
    let config = MissionConfig::new(SourceKind::Rendered, level("realistic,attitude=0"), 1);
    let r = run(&s, None, &config, &mut |_| {}).unwrap();
    assert!(r.success, "{:?}", r.failure);
    let h = r.hover.unwrap();
    assert!(h.fused_samples > 400, "{h:?}");
    let (one, two) = (h.one_marker_std, h.fused_std);
    assert!(one[0] > 2.0 * two[0] && one[1] > 2.0 * two[1], "{h:?}");
    // And the readings are the rendered detector's, not the projected
    // source's 0.5 px: a few times steadier.
    assert!(one[0] < 5e-4 && one[1] < 5e-4, "{h:?}");
}

#[test]
fn a_plan_is_carried_out_as_given() {
    // A hand-written two-step plan: a block into a slot, a marker moved.
    let s = scene("wall.ron");
    let p = Plan {
        actions: vec![
            Action::PlaceBlock { slot: [3, 0, 0] },
            Action::MoveMarker {
                marker: 0,
                from: [-1, 0, 0],
                to: [-1, 1, 0],
                yaw: None,
            },
        ],
        summary: Default::default(),
    };
    let config = MissionConfig::new(SourceKind::Projected, level("realistic"), 2);
    let r = run(&s, Some(&p), &config, &mut |_| {}).unwrap();
    assert!(r.success, "{:?}", r.failure);
    assert_eq!(
        (r.actions_done, r.blocks_seated, r.blocks_planned),
        (2, 1, 1)
    );
    assert_eq!(r.actions[1].action, p.actions[1]);
}

#[test]
fn a_grasp_that_keeps_missing_fails_the_mission_after_the_bounded_retries() {
    // Far more attitude bias than any sensor has (8°; at 4° a retried
    // grasp takes the plate). With the consistency gate the markers'
    // readings never agree with each other (the bias turns each marker's
    // line of sight by 8°, centimetres apart across the field), so the
    // vehicle never acts on them and says so after the minute a lost fix
    // is held.
    let s = scene("wall.ron");
    let mut config = MissionConfig::new(SourceKind::Projected, level("attitude_bias=8deg"), 1);
    config.time_limit = Some(400.0);
    let r = run(&s, None, &config, &mut |_| {}).unwrap();
    let why = r.failure.unwrap();
    assert!(
        why.starts_with("no marker fix in the first 60 s: the markers' ")
            && why.ends_with("readings all disagreed with each other (the consistency gate)"),
        "{why}"
    );
    assert_eq!(r.gate.rejected, r.gate.readings);
    assert!(r.actions.is_empty());
    // Markers were in view all along, and none was used.
    assert!(r.two_in_view > 0.9, "{}", r.two_in_view);
    assert_eq!(r.two_used, 0.0);
    // Without the gate the vehicle believes it is over the plate when it
    // is not, each time it comes down again.
    config.responses.gate = false;
    let r = run(&s, None, &config, &mut |_| {}).unwrap();
    assert!(!r.success);
    // Without the gate every marker in view is used.
    assert_eq!(r.two_used, r.two_in_view);
    let why = r.failure.unwrap();
    assert!(why.starts_with("action 0 "), "{why}");
    assert!(
        why.ends_with("the gripper closed on nothing (after 3 retries)"),
        "{why}"
    );
    assert_eq!(r.actions.len(), 1);
    assert!(!r.actions[0].success);
    assert_eq!(r.retries, 3);
    assert!(
        r.actions[0]
            .retries
            .iter()
            .all(|t| t.cause == RetryCause::GraspMissed && t.cost > 0.0)
    );
}

/// Twice the realistic control noise, the projected source: the margin
/// that retries and the integrator near the goal bought (a sweep of 20
/// seeds gave 45% before, 95–100% after). Seed 4 is the mission whose
/// marker 0, let go over [6, −1, 0], used to slide off the foundation and
/// fall for ever: the world had no seabed. A plate that tips off its pin as
/// the opening jaws still hold it while the vehicle heaves (seed 5 of an
/// earlier plan) is a failure of a kind allowed one in five, named as such.
/// The vehicle believes its AHRS at 0.4°, what twice the realistic AHRS's
/// offset is: believing less, its marker readings (needles tenths of a
/// millimetre wide) disagreed by more than the gate allows, tick after
/// tick, and the gate took sound markers for moved.
#[test]
fn two_hop_holds_twice_the_realistic_noise_for_five_seeds() {
    let s = scene("two_hop.ron");
    let p = plan(&s, s.cluster_radius).unwrap();
    let config = SweepConfig {
        levels: vec![level("realistic*2")],
        seeds: 5,
        first_seed: 1,
        localization: SourceKind::Projected,
        camera_latency: None,
        faults: Vec::new(),
        responses: Default::default(),
        record: None,
    };
    let result = sweep(&s, &p, &config, &|| {}).unwrap();
    let l = &result.levels[0];
    assert!(l.successes >= 4, "failures: {:?}", l.failures);
    for (_, why) in &l.failures {
        assert!(why.contains("did not seat"), "{why}");
    }
    // Every block within α of its slot, by the truth.
    assert!(
        l.max_placement_error < s.acceptance,
        "{}",
        l.max_placement_error
    );
    // Two markers in view on all but a handful of the 170 000 camera ticks
    // (a retried drop's second settle may see one for a tick).
    assert!(l.mean_two_in_view > 0.999, "{}", l.mean_two_in_view);
}

/// Action `index` of `two_hop` at twice the realistic noise with `seed`
/// (the mission cut at `limit` s, once it is done): every action before
/// it succeeded, and it succeeded after one retry, its load seated.
fn retried(seed: u64, index: usize, limit: f64) -> tidemark::control::ActionOutcome {
    let s = scene("two_hop.ron");
    let mut config = MissionConfig::new(SourceKind::Projected, level("realistic*2"), seed);
    config.time_limit = Some(limit);
    let r = run(&s, None, &config, &mut |_| {}).unwrap();
    assert!(r.actions.len() > index, "{:?}", r.failure);
    assert!(
        r.actions[..index].iter().all(|o| o.success),
        "{:?}",
        r.failure
    );
    let a = r.actions[index].clone();
    assert!(a.success, "{:?}", a.reason);
    let e = a.placement_error.unwrap();
    assert!(e.seated && e.lateral < 0.002, "{e:?}");
    assert_eq!(a.retries.len(), 1, "{:?}", a.retries);
    a
}

/// Seed 61, action 0 (marker 1 from [2, 1, 0] to [3, 0, 0]): the grasp
/// closes on nothing; the vehicle opens, goes back up, settles and comes
/// down again, and takes the plate.
#[test]
fn a_grasp_that_missed_is_tried_again_and_the_action_succeeds() {
    let a = retried(61, 0, 150.0);
    assert_eq!(a.retries[0].cause, RetryCause::GraspMissed);
    assert_eq!(a.retries[0].reason, "the gripper closed on nothing");
    // Open, up, settle, down, close: about half a minute.
    assert!((15.0..60.0).contains(&a.retries[0].cost), "{:?}", a.retries);
}

/// Seed 5, action 0 (marker 1 from [2, 1, 0] to [3, 0, 0]): the drop is
/// judged by the depth sensor before the jaws open. Brought down, the plate stood more than the seat margin
/// above its seat (caught on the pin's side); the vehicle goes up with
/// it, settles, comes down again, and the plate seats.
#[test]
fn a_drop_that_stood_above_its_seat_is_tried_again_before_the_jaws_open() {
    let a = retried(5, 0, 150.0);
    assert_eq!(a.retries[0].cause, RetryCause::NotSeated);
    assert!(
        a.retries[0]
            .reason
            .starts_with("brought down onto its seat, the load stood "),
        "{:?}",
        a.retries
    );
}

/// Seed 64, action 4 (the block for [1, 0, 0]): let go and felt for, the
/// block was under the jaws neither where it was let go nor a pin's
/// height up (the vehicle had drifted off it); the vehicle opens, goes
/// up, settles over the slot, comes down and feels again, and finds it
/// seated.
#[test]
fn a_block_not_felt_after_it_was_let_go_is_felt_for_again_from_over_its_slot() {
    let a = retried(64, 4, 500.0);
    assert_eq!(a.retries[0].cause, RetryCause::NotFelt);
    assert_eq!(
        a.retries[0].reason,
        "felt for after it was let go, the block was not under the jaws"
    );
    assert!((10.0..60.0).contains(&a.retries[0].cost), "{:?}", a.retries);
}

#[test]
#[ignore = "the whole rendered mission, about 25 minutes here: `.ci/run` runs it as its own step"]
fn two_hop_with_the_rendered_source_succeeds() {
    // The real loop for the whole mission: wgpu frames at the camera's
    // 1440×1080 through the detector, square-marker PnP and fusion, each
    // fix a camera period after its frame, all 44 actions of the two-hop
    // plan. Lavapipe, the remap on the host's cores as `RemapAt::Auto` puts
    // it there, takes 17–25 minutes on two cores (1002 s alone, 1459 s
    // sharing them with a build, on 2026-12-21; each block set down, let
    // go and felt for; under the tank calibration, whose faces have 27%
    // more texels, 1730 s of CPU time, run beside three other rendered
    // missions): the longest test of the suite.
    let s = scene("two_hop.ron");
    let _ = common::gpu();
    let config = MissionConfig::new(SourceKind::Rendered, level("realistic"), 1);
    let r = run(&s, None, &config, &mut |_| {}).unwrap();
    assert!(r.success, "{:?}", r.failure);
    let planned = plan(&s, s.cluster_radius).unwrap().actions.len();
    assert_eq!((r.actions_done, r.blocks_seated), (planned, 14));
    for o in &r.actions {
        let e = o.placement_error.unwrap();
        assert!(e.seated && e.lateral < 0.002, "{o:?}");
    }
    // The detector finds fewer markers than the projected source counts,
    // on the far side of marker hops (99.0% of ticks with two under the
    // tank calibration, 6.5 mm mean error, on 2026-12-22; the 40-action
    // plan 99.2% and 4.9 mm on 2026-12-23; 97.0% under the
    // land one, where the projected source has every one): there, on the
    // drop of action 32 it saw one of two for 28% of the action's ticks
    // (with faces of 2·f it lost it for half of them, until the vehicle
    // came down towards the plunge and saw it again).
    assert!(r.two_in_view > 0.95, "{}", r.two_in_view);
    assert!(r.no_fix < 0.001, "{}", r.no_fix);
    assert!(
        r.localization_error.mean < 0.012 && r.localization_error.p95 < 0.02,
        "{:?}",
        r.localization_error
    );
}

/// Blocks that stand in the world at the start, moved (MOVEBLOCK, in the
/// authors' plan format): a column of two taken down, its top block first,
/// and stacked again three cells east. By the twin's own bodies at the
/// end: two blocks, each seated in its new cell within α, none left where
/// the column stood.
#[test]
fn a_column_of_blocks_is_taken_down_and_stacked_again_elsewhere() {
    use tidemark::mission::Mission;
    use tidemark::physics::BodyKind;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let s = tidemark::scene::Scene::load(&path.join("restack.ron")).unwrap();
    let p = Plan::load(&path.join("restack_unload_plan.json"), &s).unwrap();
    assert!(
        p.actions
            .iter()
            .all(|a| matches!(a, Action::MoveBlock { .. }))
    );
    let config = MissionConfig::new(SourceKind::Projected, level("realistic"), 1);
    let mut m = Mission::new(&s, Some(&p), &config).unwrap();
    let r = m.run().unwrap();
    assert!(r.success, "{:?}", r.failure);
    assert_eq!(
        (r.blocks_planned, r.block_moves, r.blocks_seated),
        (2, 2, 2)
    );
    let blocks: Vec<_> = m
        .twin()
        .bodies()
        .iter()
        .filter(|b| matches!(b.kind, BodyKind::Block))
        .map(|b| m.twin().body_pose(b.id))
        .collect();
    assert_eq!(blocks.len(), 2, "no block was handed over");
    // The seat of a block in a cell: its underside centre.
    let seat = |c: [i32; 3]| {
        nalgebra::Vector3::new(
            c[0] as f64 * s.grid.pitch,
            c[1] as f64 * s.grid.pitch,
            c[2] as f64 * s.grid.layer,
        )
    };
    let near = |c: [i32; 3], tol: f64| {
        blocks
            .iter()
            .filter(|(p, _)| (p - seat(c)).norm() < tol)
            .count()
    };
    for cell in [[4, 0, 0], [4, 0, 1]] {
        let (p, q) = blocks
            .iter()
            .find(|(p, _)| (p - seat(cell)).norm() < s.acceptance)
            .unwrap_or_else(|| panic!("no block seated in {cell:?}: {blocks:?}"));
        // On its seat and level (within 5 mm and 0.5°).
        let up = q * nalgebra::Vector3::z();
        assert!(
            (p.z - seat(cell).z).abs() < 0.005 && up.z > 0.5f64.to_radians().cos(),
            "{cell:?}: {p:?} {up:?}"
        );
    }
    for cell in [[0, 0, 0], [0, 0, 1]] {
        assert_eq!(near(cell, 0.1), 0, "a block is left in {cell:?}");
    }
}

/// The wall of the depot scene `file` built with the projected source
/// and `seed`: the scene, the report, and where its blocks stand in the
/// twin's truth at the end.
fn built_from_a_depot(
    file: &str,
    seed: u64,
) -> (tidemark::scene::Scene, Report, Vec<nalgebra::Vector3<f64>>) {
    use tidemark::physics::BodyKind;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    let s = tidemark::scene::Scene::load(&path).unwrap();
    let config = MissionConfig::new(SourceKind::Projected, level("realistic"), seed);
    let mut m = tidemark::mission::Mission::new(&s, None, &config).unwrap();
    let r = m.run().unwrap();
    assert!(r.success, "{:?}", r.failure);
    let blocks: Vec<nalgebra::Vector3<f64>> = m
        .twin()
        .bodies()
        .iter()
        .filter(|b| matches!(b.kind, BodyKind::Block))
        .map(|b| m.twin().body_pose(b.id).0)
        .collect();
    assert_eq!(blocks.len(), 8, "no block was handed over");
    // The report's largest placement error is the worst of the blocks
    // moved onto the wall, as the twin's truth has them at the end (the
    // blocks do not move once seated).
    let worst = blocks
        .iter()
        .map(|b| {
            s.slots
                .iter()
                .map(|c| (b - base(&s, c)).xy().norm())
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    assert!(
        r.max_placement_error > 0.0 && (r.max_placement_error - worst).abs() < 1e-3,
        "report {} m against the truth's {worst} m",
        r.max_placement_error
    );
    (s, r, blocks)
}

/// The base of cell `c` of scene `s`'s grid.
fn base(s: &tidemark::scene::Scene, c: &[i32; 3]) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(
        c[0] as f64 * s.grid.pitch,
        c[1] as f64 * s.grid.pitch,
        c[2] as f64 * s.grid.layer,
    )
}

/// The planner's supply trips carried out: the wall of `tests/data/
/// depot.ron` built from its depot (no block handed over), every block
/// seated in its slot by the twin's truth, none left in the depot.
#[test]
fn a_wall_is_built_from_a_depot() {
    let (s, r, blocks) = built_from_a_depot("tests/data/depot.ron", 1);
    assert_eq!((r.block_moves, r.blocks_seated), (8, 8));
    for slot in &s.slots {
        assert!(
            blocks
                .iter()
                .any(|p| (p - base(&s, slot)).norm() < s.acceptance),
            "nothing seated in {slot:?}: {blocks:?}"
        );
    }
    for c in &s.supply {
        assert!(
            blocks.iter().all(|p| (p - base(&s, c)).norm() > 0.1),
            "{c:?} still holds a block"
        );
    }
}

/// The vehicle's true heading (rad) while it grasps and while it lets go,
/// action by action.
#[derive(Default)]
struct Headings {
    grasp: Vec<(usize, f64)>,
    release: Vec<(usize, f64)>,
}

impl tidemark::mission::Observer for Headings {
    fn tick(
        &mut self,
        _: &tidemark::mission::Mission,
        t: &tidemark::mission::Tick,
    ) -> Result<(), tidemark::mission::MissionError> {
        let yaw = t.truth.attitude.euler_angles().2;
        match (t.action, t.phase) {
            (Some(a), tidemark::control::Phase::Grasp) => self.grasp.push((a, yaw)),
            (Some(a), tidemark::control::Phase::Release) => self.release.push((a, yaw)),
            _ => {}
        }
        Ok(())
    }
}

/// The difference of two headings, wrapped into (−π, π].
fn turn(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    if d > std::f64::consts::PI {
        d - std::f64::consts::TAU
    } else {
        d
    }
}

/// The authors' plans give the vehicle's yaw at each end of a move
/// (`from_angle`, `to_angle`: 0 or half a turn in their `plan_hopping.json`,
/// as in our fixture): the vehicle grasps at the first and lets go at the
/// second, and the plate it carried turned with it by their difference
/// (here a quarter turn on one move), which the twin's own body shows.
#[test]
fn the_authors_yaws_are_flown_and_the_plate_turns_with_the_vehicle() {
    use tidemark::mission::Mission;
    use tidemark::physics::BodyKind;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let s = tidemark::scene::Scene::load(&path.join("hopping.ron")).unwrap();
    let file = path.join("hopping_unload_plan.json");
    // Marker 1's first move: taken facing west (π), set down facing north
    // (π/2), so its plate ends a quarter turn clockwise of how it started.
    let text = std::fs::read_to_string(&file).unwrap().replacen(
        r#""to": {"x": 1, "y": 0, "z": 0}, "from_angle": 3.14159, "to_angle": 3.14159"#,
        r#""to": {"x": 1, "y": 0, "z": 0}, "from_angle": 3.14159, "to_angle": 1.5708"#,
        1,
    );
    assert!(text.contains("1.5708"));
    let p = Plan::from_json(&text, &file, &s).unwrap();
    let config = MissionConfig::new(SourceKind::Projected, level("realistic"), 1);
    let mut m = Mission::new(&s, Some(&p), &config).unwrap();
    let plate_yaw = |m: &Mission, marker: usize| {
        let twin = m.twin();
        let b = twin
            .bodies()
            .iter()
            .find(|b| matches!(b.kind, BodyKind::Plate { marker: Some(k), .. } if k == marker))
            .expect("the marker's plate");
        twin.body_pose(b.id).1.euler_angles().2
    };
    let start = [plate_yaw(&m, 0), plate_yaw(&m, 1)];
    let mut seen = Headings::default();
    let r = m.run_with(&mut [&mut seen]).unwrap();
    assert!(r.success, "{:?}", r.failure);
    for (n, action) in p.actions.iter().enumerate() {
        let [from, to] = action.headings();
        for (phase, at, want) in [("grasp", &seen.grasp, from), ("release", &seen.release, to)] {
            let yaws: Vec<f64> = at.iter().filter(|(a, _)| *a == n).map(|y| y.1).collect();
            assert!(!yaws.is_empty(), "action {n} has no {phase}");
            // Held within 3° of the plan's heading throughout.
            let worst = yaws
                .iter()
                .map(|y| turn(*y, want).abs())
                .fold(0.0, f64::max);
            assert!(
                worst < 3f64.to_radians(),
                "action {n} {phase}: {worst} rad off {want}"
            );
        }
    }
    // Marker 0 went out and back at 0: its plate as it was; marker 1's
    // turned a quarter turn clockwise (within 3°).
    let end = [plate_yaw(&m, 0), plate_yaw(&m, 1)];
    let quarter = -std::f64::consts::FRAC_PI_2;
    assert!(
        turn(end[0], start[0]).abs() < 3f64.to_radians(),
        "{start:?} {end:?}"
    );
    assert!(
        turn(end[1], start[1] + quarter).abs() < 3f64.to_radians(),
        "{start:?} {end:?}"
    );
}

/// The planner's supply relays carried out: the wall of `tests/data/
/// far_depot.ron` built from a depot out of the markers' reach, every
/// block seated in its slot by the twin's truth and none left anywhere
/// else (a relayed block is set down on the bare foundation on its way).
/// Seed 1: before pins stopped pushing loads down (`PinsPushUp` in the
/// twin), this flight (of the 92-step plan then, markers in view out to
/// 1.1 m) failed at action 74, marker 0's plate held on the foundation's
/// pin under 35 N of lift three times running (issue 24's note has seeds
/// 1–10 before and after).
#[test]
fn a_wall_is_built_from_a_depot_out_of_reach() {
    let (s, r, blocks) = built_from_a_depot("tests/data/far_depot.ron", 1);
    assert_eq!(
        (r.blocks_planned, r.block_moves, r.blocks_seated),
        (8, 8, 8)
    );
    for b in &blocks {
        assert!(
            s.slots
                .iter()
                .any(|slot| (b - base(&s, slot)).norm() < s.acceptance),
            "a block off the wall at {b:?}"
        );
    }
}
