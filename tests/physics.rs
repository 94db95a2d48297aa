//! The vehicle in the twin against the physics it must obey: terminal
//! velocity from the damping law, first acceleration from the added mass,
//! hydrostatic righting and trim, long random runs, determinism.

use nalgebra::{UnitQuaternion, Vector3};
use tidemark::physics::{Twin, Wrench};
use tidemark::rng::{stream, uniform};
use tidemark::scene::{VehicleParams, WaterParams};

const RATE: f64 = 200.0;

fn twin() -> Twin {
    let mut t = Twin::new(
        &VehicleParams::default(),
        &WaterParams::default(),
        RATE,
        Vector3::new(0.0, 0.0, 2.0),
    );
    // Trimmed neutral, as the ballast would hold it.
    t.volume = t.hydro.neutral_volume();
    t
}

/// The positive root of d_l v + d_q v² = F.
fn terminal(d_l: f64, d_q: f64, f: f64) -> f64 {
    (-d_l + (d_l * d_l + 4.0 * d_q * f).sqrt()) / (2.0 * d_q)
}

fn run(t: &mut Twin, seconds: f64) {
    for _ in 0..(seconds * RATE).round() as usize {
        t.step();
    }
}

#[test]
fn terminal_velocity_follows_the_damping_law() {
    let p = VehicleParams::default();
    for (axis, force) in [(0usize, 20.0), (2, 20.0), (0, 40.0)] {
        let mut t = twin();
        t.external[axis] = force;
        run(&mut t, 40.0);
        let v = t.body_velocity()[axis];
        let expected = terminal(p.linear_damping[axis], p.quadratic_damping[axis], force);
        assert!(
            (v / expected - 1.0).abs() < 0.02,
            "axis {axis}, {force} N: {v} m/s, expected {expected}"
        );
    }
    // The same through the thrusters' allocation and dynamics.
    let mut t = twin();
    t.command_wrench(&Wrench::new(20.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    run(&mut t, 40.0);
    let v = t.body_velocity()[0];
    let expected = terminal(p.linear_damping[0], p.quadratic_damping[0], 20.0);
    assert!((v / expected - 1.0).abs() < 0.02, "{v} vs {expected}");
}

#[test]
fn first_acceleration_sees_the_added_mass_per_axis() {
    let p = VehicleParams::default();
    let mut accel = [0.0; 2];
    for (n, axis) in [0usize, 2].into_iter().enumerate() {
        let mut t = twin();
        t.external[axis] = 10.0;
        t.step();
        let a = t.body_velocity()[axis] * RATE;
        let expected = 10.0 / (p.mass + p.added_mass[axis]);
        assert!(
            (a / expected - 1.0).abs() < 0.05,
            "axis {axis}: {a} vs {expected}"
        );
        accel[n] = a;
    }
    // Heave carries three times the added mass of surge: it accelerates less.
    assert!(accel[1] < 0.75 * accel[0]);
}

fn roll(t: &Twin) -> f64 {
    t.pose().1.euler_angles().0
}

#[test]
fn a_tilted_vehicle_rights_itself() {
    let mut t = twin();
    t.set_orientation(&UnitQuaternion::from_euler_angles(
        30f64.to_radians(),
        0.0,
        0.0,
    ));
    assert!((roll(&t) - 30f64.to_radians()).abs() < 1e-6);
    let mut peak_late: f64 = 0.0;
    for i in 0..(120.0 * RATE) as usize {
        t.step();
        if i as f64 >= 110.0 * RATE {
            peak_late = peak_late.max(roll(&t).abs());
        }
    }
    assert!(
        peak_late < 3f64.to_radians(),
        "still rolling {:.1}° after two minutes",
        peak_late.to_degrees()
    );
}

#[test]
fn a_trimmed_vehicle_holds_still() {
    let mut t = twin();
    let (start, _) = t.pose();
    run(&mut t, 60.0);
    let (end, _) = t.pose();
    assert!(
        (end - start).norm() < 0.01,
        "drifted {:.4} m in a minute",
        (end - start).norm()
    );
    // Heavy by 100 g it sinks, at the heave terminal velocity for 0.98 N.
    let mut t = twin();
    t.volume -= 0.1 / 1000.0;
    run(&mut t, 30.0);
    let p = VehicleParams::default();
    let expected = terminal(
        p.linear_damping[2],
        p.quadratic_damping[2],
        0.1 * tidemark::physics::GRAVITY,
    );
    let w = t.body_velocity()[2];
    assert!((w / -expected - 1.0).abs() < 0.02, "{w} vs −{expected}");
}

#[test]
fn the_same_inputs_give_the_same_trajectory() {
    let trajectory = || {
        let mut t = twin();
        let mut rng = stream(3, 0);
        let mut out = Vec::new();
        for s in 0..2000 {
            if s % 100 == 0 {
                t.command_wrench(&Wrench::from_fn(|_, _| 40.0 * uniform(&mut rng) - 20.0));
            }
            t.step();
            let (p, q) = t.pose();
            out.push((p, q));
        }
        out
    };
    assert_eq!(trajectory(), trajectory());
}

#[test]
fn an_hour_of_random_thrust_stays_finite() {
    let mut t = twin();
    t.add_seabed(0.0);
    // Blocks standing about where the vehicle roams.
    let grid = GridSpec::default();
    let columns: Vec<[i32; 2]> = (0..4).map(|i| [i, 0]).collect();
    t.add_foundation(&grid, &columns);
    let blocks: Vec<_> = columns
        .iter()
        .map(|c| t.spawn_block(&grid, Vector3::new(c[0] as f64 * grid.pitch, 0.0, 0.0)))
        .collect();
    let mut rng = stream(8, 0);
    for s in 0..(3600.0 * RATE) as usize {
        if s % (RATE as usize) == 0 {
            let mut w = Wrench::from_fn(|_, _| 60.0 * uniform(&mut rng) - 30.0);
            w[3] *= 0.1;
            w[4] *= 0.1;
            t.command_wrench(&w);
        }
        t.step();
        let nu = t.body_velocity();
        assert!(
            nu.iter().all(|x| x.is_finite()),
            "non-finite velocity at step {s}"
        );
        // The hull's centre never sinks into the seabed, nor into a block;
        // no block falls through the foundation.
        let (p, _) = t.pose();
        assert!(p.z > 0.0, "through the seabed at step {s}: {p:?}");
        if s % 200 == 0 {
            for &b in &blocks {
                let (q, _) = t.body_pose(b);
                assert!(
                    q.z > -0.01,
                    "a block through the foundation at step {s}: {q:?}"
                );
                let inside = (p.x - q.x).abs() < 0.09
                    && (p.y - q.y).abs() < 0.09
                    && p.z > q.z
                    && p.z < q.z + 0.22;
                assert!(!inside, "the vehicle inside a block at step {s}");
            }
        }
    }
    let (p, _) = t.pose();
    assert!(p.iter().all(|x| x.is_finite()));
}

use tidemark::physics::{BlockGeometry, PlacementError};
use tidemark::scene::GridSpec;

/// A block let go with its socket `offset` m from slot (5, 0, 0), just above
/// the pin's tip; what the twin says after `seconds`.
fn drop_block(offset: f64, azimuth: f64, seconds: f64) -> (PlacementError, PlacementError) {
    let grid = GridSpec::default();
    let mut t = twin();
    t.add_foundation(&grid, &[[5, 0], [6, 0], [5, 1]]);
    let g = BlockGeometry::for_grid(&grid);
    let start = Vector3::new(
        5.0 * grid.pitch + offset * azimuth.cos(),
        offset * azimuth.sin(),
        g.pin_height + 0.005,
    );
    let b = t.spawn_block(&grid, start);
    run(&mut t, seconds);
    let first = t.placement_error(b, &grid, &[5, 0, 0]);
    run(&mut t, 10.0);
    (first, t.placement_error(b, &grid, &[5, 0, 0]))
}

#[test]
fn a_block_within_alpha_seats_and_stays() {
    let alpha = 0.02;
    for (offset, azimuth) in [
        (0.0, 0.0),
        (0.5 * alpha, 0.3),
        (alpha, 0.0),
        (alpha, 1.2),
        (alpha, 2.5),
        (alpha, -0.8),
    ] {
        let (first, later) = drop_block(offset, azimuth, 4.0);
        assert!(
            first.within(0.002, 0.002, 0.01),
            "offset {offset} at {azimuth} rad: {first:?}"
        );
        assert!(
            later.within(0.002, 0.002, 0.01),
            "offset {offset} at {azimuth} rad, 10 s later: {later:?}"
        );
    }
}

#[test]
fn a_block_two_alpha_off_does_not_seat() {
    let alpha = 0.02;
    for azimuth in [0.0, 0.9, 2.0] {
        let (first, _) = drop_block(2.0 * alpha, azimuth, 4.0);
        assert!(
            !first.within(0.002, 0.002, 0.01),
            "at 2α, {azimuth} rad: {first:?}"
        );
    }
}

#[test]
fn ballast_trims_the_vehicle_to_neutral() {
    let mut t = Twin::new(
        &VehicleParams::default(),
        &WaterParams::default(),
        RATE,
        Vector3::new(0.0, 0.0, 2.0),
    );
    // Dry mass 13.5 kg against 13.4 kg of displaced water: it sinks.
    run(&mut t, 10.0);
    assert!(t.body_velocity()[2] < -0.01);
    let need = t.hydro.neutral_volume() - t.volume;
    t.set_ballast(need);
    run(&mut t, 30.0);
    assert!((t.ballast - need).abs() < 1e-12);
    assert!(
        t.body_velocity()[2].abs() < 1e-3,
        "{}",
        t.body_velocity()[2]
    );
    // It fills at its rate: 0.1 L takes 0.2 s at 0.5 L/s, not one step.
    let mut t = twin();
    t.set_ballast(0.001);
    t.step();
    assert!((t.ballast - 0.0005 / RATE).abs() < 1e-15);
}

#[test]
fn the_gripper_takes_a_block_after_its_actuation_time_and_lets_go() {
    let grid = GridSpec::default();
    let g = BlockGeometry::for_grid(&grid);
    let p = VehicleParams::default();
    let slot_x = 5.0 * grid.pitch;
    let grasp = Vector3::new(slot_x, 0.0, g.seated_gap() + g.height + g.pin_height);
    let jaws = Vector3::new(0.0, 0.0, -0.5 * p.size[2] - p.gripper_reach);
    let mut t = Twin::new(
        &p,
        &WaterParams::default(),
        RATE,
        grasp - jaws + Vector3::new(0.0, 0.0, 0.01),
    );
    t.volume = t.hydro.neutral_volume();
    t.add_foundation(&grid, &[[5, 0]]);
    let block = t.spawn_block(&grid, Vector3::new(slot_x, 0.0, g.seated_gap()));
    // Hold position while the jaws close.
    t.command_gripper(true);
    run(&mut t, 0.5 * p.gripper_time);
    assert!(t.held().is_none(), "holding before the jaws closed");
    run(&mut t, 0.5 * p.gripper_time + 0.1);
    assert_eq!(t.gripper_closure(), 1.0);
    assert_eq!(t.held(), Some(block));
    // Lift: the block comes along.
    t.external[2] = 150.0;
    run(&mut t, 4.0);
    let (lifted, _) = t.body_pose(block);
    assert!(lifted.z > 0.2, "block at {lifted:?}");
    t.external[2] = 0.0;
    t.set_ballast(0.0);
    t.command_gripper(false);
    run(&mut t, 0.5 * p.gripper_time + 0.1);
    assert!(t.held().is_none());
    run(&mut t, 5.0);
    let (dropped, _) = t.body_pose(block);
    assert!(dropped.z < lifted.z - 0.1, "released block at {dropped:?}");
}

#[test]
fn a_marker_plate_seats_on_a_block() {
    let grid = GridSpec::default();
    let g = BlockGeometry::for_grid(&grid);
    let mut t = twin();
    t.add_foundation(&grid, &[[5, 0]]);
    let block = t.spawn_block(&grid, Vector3::new(5.0 * grid.pitch, 0.0, g.seated_gap()));
    let top = g.seated_gap() + g.height;
    let plate = t.spawn_plate(
        &grid,
        Vector3::new(5.0 * grid.pitch + 0.015, -0.01, top + g.pin_height + 0.005),
        0.25,
    );
    run(&mut t, 10.0);
    let e = t.placement_error(plate, &grid, &[5, 0, 1]);
    assert!(
        e.lateral < 0.002 && e.tilt < 0.01 && (e.vertical - 2.0 * g.seated_gap()).abs() < 0.002,
        "{e:?}"
    );
    assert!(
        t.placement_error(block, &grid, &[5, 0, 0])
            .within(0.002, 0.002, 0.01)
    );
}

#[test]
fn a_scene_makes_a_trimmed_twin_on_its_foundation() {
    let scene = tidemark::scene::Scene::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/wall.ron"),
    )
    .unwrap();
    let mut t = Twin::from_scene(&scene, Vector3::new(0.5, 0.5, 1.5));
    assert!((t.dt - 1.0 / scene.physics_rate).abs() < 1e-15);
    run(&mut t, 20.0);
    assert!(
        t.body_velocity()[2].abs() < 1e-3,
        "trimmed: {}",
        t.body_velocity()[2]
    );
    let g = BlockGeometry::for_grid(&scene.grid);
    let b = t.spawn_block(
        &scene.grid,
        Vector3::new(3.0 * scene.grid.pitch + 0.01, 0.0, g.pin_height + 0.005),
    );
    run(&mut t, 4.0);
    assert!(
        t.placement_error(b, &scene.grid, &[3, 0, 0])
            .within(0.002, 0.002, 0.01)
    );
}

#[test]
fn a_block_seats_on_the_block_below() {
    let grid = GridSpec::default();
    let g = BlockGeometry::for_grid(&grid);
    for azimuth in [0.0, 0.7, 2.0, 4.0] {
        let mut t = twin();
        t.add_foundation(&grid, &[[5, 0]]);
        let lower = t.spawn_block(&grid, Vector3::new(5.0 * grid.pitch, 0.0, 0.0));
        let off = 0.02;
        let upper = t.spawn_block(
            &grid,
            Vector3::new(
                5.0 * grid.pitch + off * f64::cos(azimuth),
                off * f64::sin(azimuth),
                g.height + g.pin_height + 0.005,
            ),
        );
        run(&mut t, 6.0);
        let e = t.placement_error(upper, &grid, &[5, 0, 1]);
        assert!(e.within(0.002, 0.002, 0.01), "{azimuth} rad: {e:?}");
        assert!(
            t.placement_error(lower, &grid, &[5, 0, 0])
                .within(0.002, 0.002, 0.01)
        );
    }
}

#[test]
fn the_current_drifts_as_a_gauss_markov_process() {
    let water = WaterParams {
        current: [0.1, 0.0, 0.0],
        current_drift: 0.05,
        current_drift_time: 5.0,
        ..WaterParams::default()
    };
    let make = || {
        let mut t = Twin::new(
            &VehicleParams::default(),
            &water,
            RATE,
            Vector3::new(0.0, 0.0, 2.0),
        );
        t.seed(12);
        t
    };
    let mut t = make();
    let (mut sum, mut sum2, mut lag) = (0.0, 0.0, 0.0);
    let n = (2000.0 * RATE) as usize;
    let mut prev = 0.0;
    for i in 0..n {
        t.step();
        let d = t.water_velocity().y;
        sum += d;
        sum2 += d * d;
        if i > 0 {
            lag += d * prev;
        }
        prev = d;
    }
    let mean = sum / n as f64;
    let var = sum2 / n as f64 - mean * mean;
    assert!((var.sqrt() / 0.05 - 1.0).abs() < 0.15, "σ {}", var.sqrt());
    // One-step autocorrelation e^{−dt/τ}.
    let rho = (lag / (n - 1) as f64 - mean * mean) / var;
    assert!((rho - (-1.0 / (RATE * 5.0)).exp()).abs() < 3e-4, "ρ {rho}");
    assert!((make().water_velocity() - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-12);
    // The same seed, the same drift.
    let (mut a, mut b) = (make(), make());
    for _ in 0..500 {
        a.step();
        b.step();
    }
    assert_eq!(a.water_velocity(), b.water_velocity());
}

#[test]
fn a_plate_let_go_beside_the_foundation_comes_to_rest_on_the_seabed() {
    // A plate let go 0.3 m up, a metre past the wall foundation's last
    // column, sinks with its weight in water onto the seabed that the
    // foundation lies on, 0.1 m below the foundation's top (where the
    // renderer draws the floor), and stays there, level.
    let scene = tidemark::scene::Scene::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/wall.ron"),
    )
    .unwrap();
    let mut t = Twin::from_scene(&scene, Vector3::new(0.5, 0.0, 1.5));
    let floor = -tidemark::physics::FOUNDATION_THICKNESS;
    assert_eq!(t.seabed(), Some(floor));
    let last = scene.foundation.iter().map(|p| p[2]).max().unwrap();
    let x = last as f64 * scene.grid.pitch + 1.0;
    let plate = t.spawn_plate(&scene.grid, Vector3::new(x, 0.0, 0.3), 0.25);
    run(&mut t, 15.0);
    let (p, q) = t.body_pose(plate);
    assert!((p.z - floor).abs() < 0.002, "underside at {}", p.z);
    assert!((p.x - x).abs() < 0.01 && p.y.abs() < 0.01, "{p:?}");
    let up = q * Vector3::z();
    assert!(up.z > 0.999, "tilted: {up:?}");
    let before = p;
    run(&mut t, 5.0);
    let (after, _) = t.body_pose(plate);
    assert!(
        (after - before).norm() < 1e-4,
        "still moving: {}",
        (after - before).norm()
    );
}

#[test]
fn every_shipped_scene_backs_its_markers_printed_squares_with_their_plates() {
    // The renderer prints each marker's whole square, quiet zone included
    // (the dictionary's printed cells, one white cell beyond the black
    // border on each side), on its plate's face. A print wider than the
    // plate would stand out past the plate's collider: an occluder of the
    // lower markers that neither the planner's nor the truth's shapes
    // have. So a vertical line down through each corner of every printed
    // square, just inside it, meets the plate it rests on.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut scenes = 0;
    for entry in std::fs::read_dir(&root).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("ron") {
            continue;
        }
        let scene = tidemark::scene::Scene::load(&path).unwrap();
        let dict = tidemark::fiducial::Dictionary::of(scene.family);
        let half = 0.5 * scene.marker_size * dict.printed_cells() as f64
            / dict.marker_cells() as f64
            - 5e-4;
        let mut t = Twin::from_scene(&scene, Vector3::new(0.0, 0.0, 5.0));
        let mut plates = Vec::new();
        for (i, m) in scene.markers.iter().enumerate() {
            let base = scene.marker_face(&m.start) - Vector3::new(0.0, 0.0, scene.plate_height);
            plates.push((
                t.spawn_marker(&scene.grid, base, scene.plate_height, i),
                base,
            ));
        }
        t.step();
        for (k, (plate, base)) in plates.iter().enumerate() {
            let others: Vec<_> = plates
                .iter()
                .filter(|(p, _)| p != plate)
                .map(|(p, _)| *p)
                .collect();
            for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let corner = base + Vector3::new(sx * half, sy * half, 0.0);
                let above = corner + Vector3::new(0.0, 0.0, 0.5);
                let under = corner + Vector3::new(0.0, 0.0, 0.002);
                assert!(
                    t.line_blocked(&above, &under, &others),
                    "{}: marker {k}'s printed corner ({sx}, {sy}) overhangs its plate",
                    path.display()
                );
            }
        }
        scenes += 1;
    }
    assert!(scenes >= 7, "{scenes} scenes");
}

/// A block set down against its pin's side, its socket's rim pressed onto
/// the pin's foot (0.3–1.2 mm beyond the clearance, towards each of the
/// pin's 16 corners, 0.05–0.4 mm into the seat, tilted up to 0.9°): its
/// weight and the contacts never drive it into the foundation. Before pins
/// stopped pushing down (the twin's `PinsPushUp`), 2 of these 1024 sank
/// 1.2 mm in 0.2 s, pushed under the pin's flat foot; the same contact held
/// plates and blocks on their pins under 35 N of lift in missions.
#[test]
fn a_socket_pressed_onto_a_pins_foot_is_never_pushed_into_its_seat() {
    let grid = GridSpec::default();
    let g = BlockGeometry::for_grid(&grid);
    let mut lowest = f64::INFINITY;
    for k in 0..16 {
        let a = std::f64::consts::TAU * k as f64 / 16.0 + std::f64::consts::FRAC_PI_4;
        let towards = Vector3::new(a.cos(), a.sin(), 0.0);
        for beyond in [0.0003, 0.0006, 0.0009, 0.0012] {
            for sink in [0.00005, 0.0001, 0.0002, 0.0004] {
                for tilt in [0.0, 0.005, 0.01, 0.015] {
                    let mut t = Twin::new(
                        &VehicleParams::default(),
                        &WaterParams::default(),
                        RATE,
                        Vector3::new(5.0, 5.0, 2.0),
                    );
                    t.add_foundation(&grid, &[[0, 0]]);
                    let b = t.spawn_block(&grid, Vector3::zeros());
                    // Moved away from `towards`: the rim on that side comes
                    // in over the pin's foot.
                    let at = -towards * (g.play() + beyond) - Vector3::new(0.0, 0.0, sink);
                    let axis =
                        nalgebra::Unit::new_normalize(Vector3::new(-towards.y, towards.x, 0.0));
                    t.set_body_pose(b, &at, &UnitQuaternion::from_axis_angle(&axis, tilt));
                    run(&mut t, 0.2);
                    lowest = lowest.min(t.body_pose(b).0.z);
                }
            }
        }
    }
    // The contacts' own slop (a tenth of a millimetre), never more.
    assert!(lowest > -1e-4, "a block sank {:.2} mm", -1e3 * lowest);
}
