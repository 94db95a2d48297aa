//! The loop as a pipeline: `Mission::step` one control tick at a time, the
//! same report as running it to the end, and a manual mission driven by the
//! caller's own controller.

mod common;

use nalgebra::{UnitQuaternion, Vector3};
use tidemark::control::Phase;
use tidemark::localization::SourceKind;
use tidemark::mission::{
    Command, ControlNoise, Driver, Event, Mission, MissionConfig, Observer, Report, Tick,
};
use tidemark::physics::Wrench;
use tidemark::planning::{Action, Plan};

use common::scene;

fn config(spec: &str, seed: u64) -> MissionConfig {
    MissionConfig::new(
        SourceKind::Projected,
        ControlNoise::parse(spec).unwrap(),
        seed,
    )
}

fn one_move() -> Plan {
    Plan {
        actions: vec![Action::MoveMarker {
            marker: 0,
            from: [-1, 0, 0],
            to: [-1, 1, 0],
            yaw: None,
        }],
        summary: Default::default(),
    }
}

#[test]
fn stepping_a_marker_move_shows_its_phases_in_order() {
    let s = scene("wall.ron");
    let plan = one_move();
    let mut m = Mission::new(&s, Some(&plan), &config("realistic", 2)).unwrap();
    let mut phases: Vec<Phase> = Vec::new();
    let mut events: Vec<Event> = Vec::new();
    let mut last_time = m.time();
    let mut ticks = 0;
    while !m.finished() {
        let tick = m.step().unwrap();
        ticks += 1;
        // One control period (30 ms) a step, give or take a physics step.
        assert!(
            tick.time > last_time && tick.time - last_time < 0.04,
            "{tick:?}"
        );
        last_time = tick.time;
        if tick.action.is_some() && phases.last() != Some(&tick.phase) {
            phases.push(tick.phase);
        }
        events.extend(tick.events);
    }
    // The executor's MOVEMARKER: over the plate, down, grip, trim for the
    // load, up; over the drop, down, let go, trim back, up, verify.
    use Phase::*;
    let expected = [
        Transit, Settle, Plunge, Grasp, Trim, Ascend, Transit, Settle, Plunge, Release, Trim,
        Ascend, Verify,
    ];
    let seen: Vec<Phase> = phases.iter().copied().filter(|p| *p != Hold).collect();
    assert_eq!(seen, expected, "{phases:?}");
    // Events: started, finished well, then the end.
    assert!(matches!(
        &events[0],
        Event::ActionStarted { index: 0, action } if *action == plan.actions[0]
    ));
    let finished: Vec<&Event> = events
        .iter()
        .filter(|e| matches!(e, Event::ActionFinished(_)))
        .collect();
    assert_eq!(finished.len(), 1);
    assert!(matches!(finished[0], Event::ActionFinished(o) if o.success));
    assert_eq!(events.last(), Some(&Event::Finished { success: true }));
    // A step after the end changes nothing.
    let t = m.time();
    let after = m.step().unwrap();
    assert_eq!(after.time, t);
    assert!(after.events.is_empty());
    let r = m.report();
    assert!(r.success && r.actions_done == 1, "{:?}", r.failure);
    assert!(ticks as f64 * 0.03 >= r.actions[0].duration);
}

fn strip(r: &Report) -> String {
    let mut r = r.clone();
    r.timing = Default::default();
    r.to_json()
}

#[test]
fn stepping_to_the_end_reports_what_running_does() {
    let s = scene("wall.ron");
    let plan = one_move();
    let c = config("realistic", 5);
    let ran = Mission::new(&s, Some(&plan), &c).unwrap().run().unwrap();
    let mut m = Mission::new(&s, Some(&plan), &c).unwrap();
    m.run_until(20.0, &mut []).unwrap();
    assert!(!m.finished() && m.time() >= 20.0 && m.time() < 20.04);
    // A report mid-way counts what happened so far.
    let part = m.report();
    assert!(part.camera_ticks > 0 && part.actions.is_empty());
    while !m.finished() {
        m.step().unwrap();
    }
    assert_eq!(strip(&m.report()), strip(&ran));
    // And what `mission::run` gives.
    let run = tidemark::mission::run(&s, Some(&plan), &c, &mut |_| {}).unwrap();
    assert_eq!(strip(&run), strip(&ran));
}

/// Counts what an observer is told.
#[derive(Default)]
struct Counter {
    exposed: Vec<u64>,
    fixed: Vec<u64>,
    ticks: usize,
    finished: usize,
}

impl Observer for Counter {
    fn exposed(&mut self, _: &Mission, frame: u64) -> Result<(), tidemark::mission::MissionError> {
        self.exposed.push(frame);
        Ok(())
    }
    fn fixed(
        &mut self,
        _: &Mission,
        frame: u64,
        image: Option<&tidemark::render::Frame>,
    ) -> Result<(), tidemark::mission::MissionError> {
        assert!(image.is_none(), "the projected source renders no frame");
        self.fixed.push(frame);
        Ok(())
    }
    fn tick(&mut self, _: &Mission, _: &Tick) -> Result<(), tidemark::mission::MissionError> {
        self.ticks += 1;
        Ok(())
    }
    fn finished(&mut self, _: &Mission, r: &Report) -> Result<(), tidemark::mission::MissionError> {
        assert!(r.success);
        self.finished += 1;
        Ok(())
    }
}

#[test]
fn observers_see_every_frame_and_its_fix_once_in_order() {
    let s = scene("wall.ron");
    let mut m = Mission::new(&s, Some(&one_move()), &config("realistic", 3)).unwrap();
    let mut c = Counter::default();
    let r = m.run_with(&mut [&mut c]).unwrap();
    let n = c.exposed.len() as u64;
    assert_eq!(c.exposed, (0..n).collect::<Vec<_>>());
    // Each fix a camera period after its exposure: all but the last.
    assert_eq!(c.fixed, (0..n - 1).collect::<Vec<_>>());
    assert_eq!(r.camera_ticks, n - 1);
    assert_eq!(c.finished, 1);
    // 14 Hz camera, 30 ms control.
    let t = r.simulated_time;
    assert!((n as f64 - 14.0 * t).abs() < 2.0, "{n} frames in {t} s");
    assert!((c.ticks as f64 - t / 0.03).abs() < 2.0, "{} ticks", c.ticks);
}

/// The caller's own station keeper: PID on the believed position in the
/// world, PD on attitude, turned into a body wrench by the belief's
/// attitude.
struct Keeper {
    goal: Vector3<f64>,
    integral: Vector3<f64>,
}

impl Keeper {
    fn wrench(&mut self, tick: &Tick, velocity: Vector3<f64>, rates: Vector3<f64>) -> Wrench {
        // About 0.35 Hz on the hull's 20 kg with added mass, near critical
        // damping: stiff enough to ride the current, slow against the
        // estimate's 14 Hz jitter.
        let (kp, ki, kd) = (100.0, 25.0, 100.0);
        let e = self.goal - tick.belief.position;
        self.integral += e * 0.03;
        let f_world = e * kp + self.integral * ki - velocity * kd;
        let q: UnitQuaternion<f64> = tick.belief.attitude;
        let f = q.inverse() * f_world;
        let (roll, pitch, yaw) = q.euler_angles();
        let t = Vector3::new(
            -8.0 * roll - 2.0 * rates.x,
            -8.0 * pitch - 2.0 * rates.y,
            -4.0 * yaw - 2.0 * rates.z,
        );
        Wrench::new(f.x, f.y, f.z, t.x, t.y, t.z)
    }
}

/// The vehicle's centre that puts the camera the scene's altitude over
/// marker `k`.
fn over_marker(m: &Mission, k: usize) -> Vector3<f64> {
    let s = m.scene();
    let (mount, _) = m.twin().camera_mount();
    s.marker_face(&s.markers[k].start) + Vector3::new(0.0, 0.0, s.altitude) - mount
}

#[test]
fn a_manual_mission_holds_over_a_marker_with_the_callers_controller() {
    let s = scene("wall.ron");
    for seed in 1..=4 {
        let mut c = config("realistic", seed);
        c.driver = Driver::Manual;
        c.time_limit = Some(40.0);
        let mut m = Mission::new(&s, None, &c).unwrap();
        assert!(m.actions().is_empty());
        let goal = over_marker(&m, 0);
        let mut keeper = Keeper {
            goal,
            integral: Vector3::zeros(),
        };
        let mut tick = m.step().unwrap();
        let mut worst: f64 = 0.0;
        let mut fixes = 0;
        while !m.finished() {
            let w = keeper.wrench(&tick, m.nav().velocity, m.nav().rates);
            m.command(Command::Wrench(w)).unwrap();
            tick = m.step().unwrap();
            // The caller sees what the vehicle's own executor would.
            if tick.fixed.is_some() {
                fixes += 1;
            }
            if tick.time >= 10.0 {
                worst = worst.max((tick.truth.position - goal).norm());
                assert!(tick.estimate.is_some() && tick.markers_in_view >= 2);
            }
        }
        // 30 s held within 2 cm of the goal, by the truth (the estimate's
        // own error is about 12 mm at worst of that).
        eprintln!(
            "manual wrench, seed {seed}: worst error over 30 s {:.1} mm",
            1e3 * worst
        );
        assert!(m.time() >= 40.0);
        assert!(worst < 0.02, "seed {seed}: worst error {worst} m");
        assert!(fixes as f64 > 13.0 * 40.0, "{fixes} fixes");
        let r = m.report();
        assert!(r.success && r.actions_planned == 0, "{:?}", r.failure);
    }
}

#[test]
fn a_manual_set_point_moves_the_vehicle_with_the_built_in_controller() {
    let s = scene("wall.ron");
    let mut c = config("realistic", 6);
    c.driver = Driver::Manual;
    c.time_limit = Some(60.0);
    let mut m = Mission::new(&s, None, &c).unwrap();
    let goal = over_marker(&m, 1);
    m.command(Command::Setpoint {
        position: goal,
        yaw: 0.0,
    })
    .unwrap();
    m.run_until(40.0, &mut []).unwrap();
    let mut worst: f64 = 0.0;
    while !m.finished() {
        let tick = m.step().unwrap();
        worst = worst.max((tick.truth.position - goal).xy().norm());
    }
    // The authors' PID holds to their goal tolerance (5 cm in x and y).
    eprintln!(
        "manual set-point: worst horizontal error {:.1} mm",
        1e3 * worst
    );
    assert!(worst < 0.05, "worst error {worst} m");
}

#[test]
fn a_manual_velocity_carries_the_vehicle_at_that_speed() {
    let s = scene("wall.ron");
    for seed in [8, 9, 10] {
        let mut c = config("realistic", seed);
        c.driver = Driver::Manual;
        c.time_limit = Some(25.0);
        let mut m = Mission::new(&s, None, &c).unwrap();
        let start = over_marker(&m, 0);
        m.command(Command::Setpoint {
            position: start,
            yaw: 0.0,
        })
        .unwrap();
        m.run_until(10.0, &mut []).unwrap();
        let from = m.twin().pose().0;
        m.command(Command::Velocity {
            velocity: Vector3::new(0.05, 0.0, 0.0),
            yaw: 0.0,
        })
        .unwrap();
        m.run_until(15.0, &mut []).unwrap();
        let half = m.twin().pose().0;
        m.run_until(20.0, &mut []).unwrap();
        // 5 cm/s for 10 s (the first second or so to speed up): about half
        // a metre along x, hardly any across; the last 5 s at 5 cm/s on
        // average (the drag and the current taken up).
        let end = m.twin().pose().0;
        let d = end - from;
        let v = (end.x - half.x) / 5.0;
        eprintln!(
            "manual velocity, seed {seed}: {:.3} m in 10 s, {v:.4} m/s over the last 5 s",
            d.x
        );
        assert!(d.x > 0.45 && d.x < 0.55, "{d:?}");
        assert!(d.y.abs() < 0.05 && d.z.abs() < 0.05, "{d:?}");
        assert!((v - 0.05).abs() < 0.005, "{v}");
    }
}

#[test]
fn commands_are_refused_where_they_cannot_apply() {
    let s = scene("wall.ron");
    let mut m = Mission::new(&s, Some(&one_move()), &config("none", 1)).unwrap();
    let e = m.command(Command::Wrench(Wrench::zeros())).unwrap_err();
    assert!(e.to_string().contains("manual"), "{e}");
    let mut c = config("none", 1);
    c.driver = Driver::Manual;
    let mut m = Mission::new(&s, None, &c).unwrap();
    let bad = Command::Setpoint {
        position: Vector3::new(f64::NAN, 0.0, 0.0),
        yaw: 0.0,
    };
    assert!(m.command(bad).unwrap_err().to_string().contains("finite"));
    // Settings are checked before anything runs.
    let mut c = config("none", 1);
    c.camera_latency = Some(1.0);
    let e = Mission::new(&s, None, &c)
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("camera latency"), "{e}");
}

/// Station keeping against a steady 15 cm/s current, the oracle's fixes
/// (no localization noise) and no other noise. The current's drag (about
/// 5 N on surge or sway, `VehicleParams`' damping) would hold the vehicle
/// 17–18 mm off its goal against the proportional term alone (P 2.5 of
/// the 113 N axis limit), and the thrust held against it, which the
/// vehicle's model of itself reads as an acceleration, would put its
/// belief 13 mm ahead of the truth (a·T²/β of the α–β filter). The
/// integrator near the goal and the navigation filter's estimate of the
/// unexplained acceleration take both out.
#[test]
fn station_keeping_holds_its_goal_against_a_steady_current() {
    let s = scene("wall.ron");
    let mut c = MissionConfig::new(
        SourceKind::Oracle,
        ControlNoise::parse("current=0.15").unwrap(),
        3,
    );
    c.driver = Driver::Manual;
    c.time_limit = Some(90.0);
    let mut m = Mission::new(&s, None, &c).unwrap();
    let goal = m.twin().pose().0;
    m.command(Command::Setpoint {
        position: goal,
        yaw: 0.0,
    })
    .unwrap();
    let mut worst: f64 = 0.0;
    let (mut late, mut n) = (0.0, 0);
    while !m.finished() {
        let tick = m.step().unwrap();
        let e = (tick.truth.position - goal).xy().norm();
        if tick.time > 20.0 {
            worst = worst.max(e);
        }
        if tick.time > 60.0 {
            late += e;
            n += 1;
        }
    }
    let late = late / n as f64;
    eprintln!(
        "station keeping in 0.15 m/s: worst {:.1} mm after 20 s, mean {:.2} mm after 60 s",
        1e3 * worst,
        1e3 * late
    );
    assert!(worst < 0.003, "worst error after 20 s: {worst} m");
    assert!(late < 0.001, "mean error after 60 s: {late} m");
}
