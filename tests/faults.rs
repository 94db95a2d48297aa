//! Faults put into missions, and what the vehicle does about them with
//! its own sensors: each test runs the fault with the response on, where
//! the mission must come through, and with it switched off, where it must
//! not — so that each response is shown to be what carries the mission.
//! The projected source at realistic noise, `two_hop`, seed 1 unless said.

mod common;

use common::scene;
use tidemark::control::{Phase, RetryCause};
use tidemark::localization::SourceKind;
use tidemark::mission::{ControlNoise, MissionConfig, Report, Responses, run};
use tidemark::scene::{Fault, Scene};

fn config(faults: &[&str], responses: Responses) -> MissionConfig {
    let mut c = MissionConfig::new(
        SourceKind::Projected,
        ControlNoise::parse("realistic").unwrap(),
        1,
    );
    c.faults = faults.iter().map(|f| Fault::parse(f).unwrap()).collect();
    c.responses = responses;
    c
}

fn mission(s: &Scene, faults: &[&str], responses: Responses) -> Report {
    run(s, None, &config(faults, responses), &mut |_| {}).unwrap()
}

fn all_on() -> Responses {
    Responses::default()
}

/// Every response but what `change` switches off.
fn with(change: impl FnOnce(&mut Responses)) -> Responses {
    let mut r = all_on();
    change(&mut r);
    r
}

/// Every block the plan has seated within α of its slot, by the truth.
fn built_within_alpha(r: &Report, s: &Scene) {
    assert!(r.success, "{:?}", r.failure);
    assert_eq!(r.blocks_seated, r.blocks_planned);
    assert!(
        r.max_placement_error < s.acceptance,
        "{}",
        r.max_placement_error
    );
}

/// Marker 2's plate, resting at [2, 0, 0] from action 2 to action 10, is
/// knocked one cell sideways as action 5 begins (onto the free pin at
/// [2, −1, 0], where it seats: a clean, lasting displacement of 0.205 m).
const DISPLACE: &str = "displace,action=5,marker=2,dy=-0.205";

#[test]
fn a_displaced_marker_is_taken_for_moved_resurveyed_and_the_mission_finishes() {
    let s = scene("two_hop.ron");
    let r = mission(&s, &[DISPLACE], all_on());
    built_within_alpha(&r, &s);
    assert!(
        r.gate.markers_moved >= 1 && r.gate.markers_resurveyed >= 1,
        "{:?}",
        r.gate
    );
    let f = &r.faults[0];
    let (struck, detected, recovered) =
        (f.struck.unwrap(), f.detected.unwrap(), f.recovered.unwrap());
    // The gate's first rejection within a few camera ticks; taken for
    // moved after 14 strikes, back in the map after 28 readings.
    assert!(detected - struck < 1.0, "{f:?}");
    assert!(recovered > detected && recovered - struck < 10.0, "{f:?}");
    // The fused estimate never strays further than the mission without
    // faults does (its worst fix, 33 mm, in a marker hop's crossing).
    assert!(
        r.localization_error.max < 0.04,
        "{:?}",
        r.localization_error
    );
}

#[test]
fn without_the_gate_a_displaced_marker_drags_the_belief_off_while_it_claims_certainty() {
    use tidemark::mission::Mission;
    let s = scene("two_hop.ron");
    let c = config(&[DISPLACE], with(|r| r.gate = false));
    let mut m = Mission::new(&s, None, &c).unwrap();
    // Fixes far more than α off the truth that claim the certainty the
    // plan requires: pulled between the plate's old place and the others,
    // the fused estimate jumps by decimetres, and the vehicle, chasing it,
    // never settles over its goal; no block is left off its slot.
    let mut sure_and_wrong = 0;
    while !m.finished() {
        m.step().unwrap();
        if let (Some(e), Some(off)) = (m.estimate(), m.last_fix_error())
            && e.certainty >= s.certainty
            && off > 2.0 * s.acceptance
        {
            sure_and_wrong += 1;
        }
    }
    let r = m.report();
    assert!(!r.success);
    assert!(sure_and_wrong > 10, "{sure_and_wrong}");
    assert!(
        r.localization_error.max > 2.0 * s.acceptance,
        "{:?}",
        r.localization_error
    );
    assert!(r.actions.iter().all(|a| {
        a.placement_error
            .is_none_or(|e| !e.seated || e.lateral < s.acceptance)
    }));
    assert!(r.faults[0].detected.is_none());
}

/// Phantoms of every marker while action 39 runs (the block at
/// [10, 0, 0], marker 0 at [12, 0, 0] out of view; a marker decoded where
/// there is none; only an unseen marker's can be told from the real one,
/// so only that one appears): random readings 0.7–1.4 m from the camera.
const PHANTOMS: [&str; 3] = [
    "phantom,action=39,marker=0,for=90",
    "phantom,action=39,marker=1,for=90",
    "phantom,action=39,marker=2,for=90",
];

#[test]
fn phantom_markers_are_left_out_by_the_gate_and_without_it_drag_the_belief_off() {
    let s = scene("two_hop.ron");
    let r = mission(&s, &PHANTOMS, all_on());
    built_within_alpha(&r, &s);
    assert!(
        r.faults.iter().any(|f| f.detected.is_some()),
        "{:?}",
        r.faults
    );
    assert!(r.gate.rejected > r.gate.rejected_good, "{:?}", r.gate);
    // The fused estimate never strays further than the mission without
    // faults does (its worst fix, 33 mm, in a marker hop's crossing).
    assert!(
        r.localization_error.max < 0.04,
        "{:?}",
        r.localization_error
    );
    let r = mission(&s, &PHANTOMS, with(|r| r.gate = false));
    // Fused in, the phantoms pull the estimate decimetres off.
    assert!(r.localization_error.max > 0.1, "{:?}", r.localization_error);
}

/// Marker 1 (on the block at [11, 0, 1]) read with marker 0's id while
/// action 39 (the block at [10, 0, 0]) runs, when marker 0 itself, at
/// [12, 0, 0], is out of view: a lasting, wrong reading of a real marker.
const MISREAD: &str = "misread,action=39,marker=1,as=0,for=60";

#[test]
fn a_misread_marker_is_left_out_by_the_gate_and_without_it_the_drop_misses() {
    let s = scene("two_hop.ron");
    let r = mission(&s, &[MISREAD], all_on());
    built_within_alpha(&r, &s);
    assert_eq!(
        r.faults[0].detected_by.as_deref(),
        Some("the consistency gate (χ² of its reading)")
    );
    assert!(
        r.localization_error.max < 0.04,
        "{:?}",
        r.localization_error
    );
    let r = mission(&s, &[MISREAD], with(|r| r.gate = false));
    // The estimate decimetres off while C* stood above the requirement:
    // the block is brought down beside its pin and stands on it, or the
    // vehicle, chasing a belief that jumps with each misread fix, never
    // holds still over the drop.
    assert!(!r.success);
    assert!(r.localization_error.max > 0.1, "{:?}", r.localization_error);
    let failed = r.actions.last().unwrap();
    assert!(failed.certainty.unwrap() >= s.certainty, "{failed:?}");
    let why = failed.reason.as_deref().unwrap();
    assert!(
        why.starts_with("brought down onto its seat, the load stood ")
            || why.starts_with("the vehicle never settled over its goal"),
        "{failed:?}"
    );
}

/// Seed 1's action 6 (marker 0 from [0, 0, 0]) begins at 378.4 s with a
/// transit of 0.6 m: the camera goes dark at 379.5 s for 20 s. Returns the
/// report and the executor's phase once a second from 2 s into the
/// blackout (the fix then lost) to its end.
fn blackout(hold: bool) -> (Report, Vec<Phase>) {
    use tidemark::mission::Mission;
    let s = scene("two_hop.ron");
    let c = config(
        &["blackout,at=379.5,for=20"],
        Responses { hold, ..all_on() },
    );
    let mut m = Mission::new(&s, None, &c).unwrap();
    let mut phases = Vec::new();
    for k in 0..18 {
        while m.time() < 382.0 + k as f64 {
            m.step().unwrap();
        }
        phases.push(m.executor().phase());
    }
    (m.run().unwrap(), phases)
}

#[test]
fn through_a_blackout_the_vehicle_holds_and_goes_on_and_without_the_hold_acts_blind() {
    let (r, phases) = blackout(true);
    assert!(r.success, "{:?}", r.failure);
    assert!(phases.iter().all(|p| *p == Phase::Hold), "{phases:?}");
    let f = &r.faults[0];
    // Lost 2 s after the frames stopped, regained as they came back.
    assert!((f.detected.unwrap() - 381.5).abs() < 0.2, "{f:?}");
    assert!((f.recovered.unwrap() - 399.5).abs() < 0.5, "{f:?}");
    assert!((f.cost - 18.0).abs() < 0.5, "{f:?}");
    // Without the hold the transit goes on, on dead reckoning, and the
    // vehicle waits over its goal for a certain fix.
    let (_, phases) = blackout(false);
    assert!(
        phases
            .iter()
            .all(|p| matches!(p, Phase::Transit | Phase::Settle))
            && phases[phases.len() - 12..]
                .iter()
                .all(|p| *p == Phase::Settle),
        "{phases:?}"
    );
}

#[test]
fn a_dead_thruster_is_found_and_allocated_around_and_without_that_the_mission_fails() {
    // Thruster 1, a front horizontal one (with thruster 0 dead instead,
    // the plan of plates as wide as their print still comes through
    // without the reallocation, 230 s slower).
    let s = scene("two_hop.ron");
    let dead = ["thruster,at=100,index=1,fraction=0"];
    let r = mission(&s, &dead, all_on());
    built_within_alpha(&r, &s);
    let f = &r.faults[0];
    assert_eq!(
        f.detected_by.as_deref(),
        Some("the thrusters' speed telemetry")
    );
    // The monitor judges a thruster only while it is asked for firm
    // thrust: thruster 1 dies as the vehicle trims over a plate it has
    // set down and is found 32.6 s later (seed 1), as it climbs off the
    // next plate; the short hop and the grasp between ask too little of
    // it.
    assert!(f.detected.unwrap() - 100.0 < 40.0, "{f:?}");
    // Without it the vehicle cannot hold itself where it means to be: a
    // transit runs out of time, it never settles over a goal, off where
    // it meant to be it never sees the markers it needs (or none for a
    // minute), or it closes its jaws beside the load, try after try.
    let r = mission(&s, &dead, with(|r| r.reallocate = false));
    assert!(!r.success);
    let why = r.failure.as_deref().unwrap();
    assert!(
        why.ends_with("transit timed out")
            || why.contains("the vehicle never settled over its goal")
            || why.contains("the certainty never reached")
            || why.contains("lost: no marker fix for 60 s")
            || why.contains("the gripper closed on nothing (after 3 retries)"),
        "{why}"
    );
}

#[test]
fn with_both_front_horizontal_thrusters_dead_the_mission_stops_and_says_why() {
    let s = scene("two_hop.ron");
    let r = mission(
        &s,
        &[
            "thruster,at=100,index=0,fraction=0",
            "thruster,at=100,index=1,fraction=0",
        ],
        all_on(),
    );
    assert!(!r.success);
    let why = r.failure.unwrap();
    assert!(
        why.starts_with("thrusters lost: the layout of 6 working thruster(s) cannot produce "),
        "{why}"
    );
    assert!(r.simulated_time < 130.0, "{}", r.simulated_time);
}

/// The first block (action 4, slot [1, 0, 0]) knocked 40 mm sideways as
/// the jaws let it go, away from its neighbours: it lands leaning on its
/// pin's side, not seated, its handle some 130 mm out — beyond the jaws'
/// 30 mm reach where it was let go.
const KNOCK: &str = "knock,action=4,dy=0.04";

#[test]
fn a_block_knocked_off_its_pin_is_felt_for_found_beside_it_and_put_down_again() {
    let s = scene("two_hop.ron");
    let r = mission(&s, &[KNOCK], all_on());
    built_within_alpha(&r, &s);
    // Not felt where it was let go (nor a pin's height up); found by the
    // probes around the slot, taken up, levelled and seated.
    let causes: Vec<RetryCause> = r.actions[4].retries.iter().map(|t| t.cause).collect();
    assert_eq!(causes, [RetryCause::NotFelt, RetryCause::Unseated]);
    assert_eq!(
        r.actions[4].retries[1].reason,
        "felt for after it was let go, the block was found off its seat, beside its pin"
    );
    let f = &r.faults[0];
    assert_eq!(
        f.detected_by.as_deref(),
        Some("felt for after it was let go")
    );
    let (detected, recovered) = (f.detected.unwrap(), f.recovered.unwrap());
    // The search and the second drop: minutes, not hours.
    assert!(
        recovered > detected && recovered - detected < 300.0,
        "{f:?}"
    );
    assert!((f.cost - (recovered - detected)).abs() < 1.0, "{f:?}");
    // Without feeling for it the vehicle goes on believing the block
    // seated: only the twin's own check of the truth finds it.
    let r = mission(&s, &[KNOCK], with(|r| r.feel = false));
    assert!(!r.success);
    assert!(r.faults[0].detected.is_none());
    assert!(
        r.failure
            .as_deref()
            .unwrap()
            .contains("the block did not seat at [1, 0, 0]"),
        "{:?}",
        r.failure
    );
}

/// Knocked 45 mm along the row (−x, away from the plates beside the
/// slot), the block comes to rest where neither the jaws where it was let
/// go nor the probes around its slot find it: the action fails, saying
/// so. (Knocked 42 mm diagonally, as this test had it under the land
/// calibration's plan, the probes now find it and the block is seated.)
#[test]
fn a_knocked_block_the_probes_do_not_find_fails_its_action_saying_so() {
    let s = scene("two_hop.ron");
    let r = mission(&s, &["knock,action=4,dx=-0.045"], all_on());
    assert!(!r.success);
    assert!(
        r.failure.as_deref().unwrap().ends_with(
            "the block let go was not found: not under the jaws where it was let go, nor around its slot"
        ),
        "{:?}",
        r.failure
    );
    assert!(r.faults[0].detected.is_some() && r.faults[0].recovered.is_none());
}

#[test]
fn a_frozen_depth_sensor_is_found_held_through_and_the_mission_finishes() {
    let s = scene("two_hop.ron");
    let r = mission(&s, &["freeze,sensor=depth,at=300,for=30"], all_on());
    built_within_alpha(&r, &s);
    let f = &r.faults[0];
    assert_eq!(
        f.detected_by.as_deref(),
        Some("the sensor repeated its reading exactly")
    );
    // Three identical readings: three control ticks.
    assert!(f.detected.unwrap() - 300.0 < 0.2, "{f:?}");
    assert!((f.recovered.unwrap() - 330.0).abs() < 0.2, "{f:?}");
}

/// The depth sensor freezing at `at` in scene `s`, the mission run with
/// `seed`: through the freeze, the largest distance of the true depth
/// from where it was when the sensor froze, and of the believed depth
/// from the truth (m), with the report.
fn depth_freeze(s: &Scene, at: f64, seed: u64) -> (f64, f64, Report) {
    use tidemark::mission::{Every, Mission};
    let mut c = config(&[&format!("freeze,sensor=depth,at={at},for=30")], all_on());
    c.seed = seed;
    let mut m = Mission::new(s, None, &c).unwrap();
    let (mut start, mut strayed, mut believed) = (None, 0.0f64, 0.0f64);
    let mut watch = Every::new(0.1, |m: &Mission| {
        let t = m.time();
        if t < at || t > at + 30.0 {
            return;
        }
        let z = m.twin().pose().0.z;
        let z0 = *start.get_or_insert(z);
        strayed = strayed.max((z - z0).abs());
        believed = believed.max((m.nav().position.z - z).abs());
    });
    let r = m.run_with(&mut [&mut watch]).unwrap();
    (strayed, believed, r)
}

/// The depth sensor freezes as action 5 takes its block from the hand
/// (at 300 s, seed 10: the handover under way goes on; at 309 s, seed 4:
/// the jaws close on the block in the freeze), so the load's weight comes
/// on while the vehicle cannot measure its depth. The heave is flown
/// open-loop (the z integrator held, the load's known weight fed
/// forward) and the believed depth is not carried on a stale velocity.
/// Before, the belief ran 1.4 m above the truth while the vehicle sank
/// 0.6 m under its load, and the plunge timed out when the sensor came
/// back (seed 10; at 309 s, five seeds in ten failed). Measured now:
/// the truth within 0.146 m and 0.156 m of its depth, the belief within
/// 0.211 m and 0.173 m of the truth.
#[test]
fn a_depth_freeze_while_a_load_comes_on_is_flown_open_loop_in_heave() {
    let s = scene("two_hop.ron");
    for (at, seed) in [(300.0, 10), (309.0, 4)] {
        let (strayed, believed, r) = depth_freeze(&s, at, seed);
        built_within_alpha(&r, &s);
        assert!(strayed < 0.3, "at {at}, seed {seed}: {strayed} m");
        assert!(believed < 0.3, "at {at}, seed {seed}: {believed} m");
    }
}

/// An angle wrapped to [−π, π).
fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// The attitude sensor freezing at `at` in scene `s`, the mission run
/// with `seed`: through the freeze, how far the believed heading's error
/// moved from what it was when the sensor froze (the AHRS's own offset,
/// which the belief keeps), the largest turn of the true heading from where
/// it was then (rad), and the largest distance of the believed position
/// from the truth (m), with the report. Headings, not the whole attitude:
/// the belief is a control step's, the truth the moment's, and the hull's
/// fast roll wobble under a contact turns it by tenths of a degree within
/// a step.
fn attitude_freeze(s: &Scene, at: f64, seed: u64) -> (f64, f64, f64, Report) {
    use tidemark::mission::{Every, Mission};
    let mut c = config(
        &[&format!("freeze,sensor=attitude,at={at},for=30")],
        all_on(),
    );
    c.seed = seed;
    let mut m = Mission::new(s, None, &c).unwrap();
    let (mut start, mut off, mut turned, mut strayed) = (None, 0.0f64, 0.0f64, 0.0f64);
    let mut off0 = None;
    let mut watch = Every::new(0.1, |m: &Mission| {
        let t = m.time();
        if t < at || t > at + 30.0 {
            return;
        }
        let (p, q) = m.twin().pose();
        let yaw = q.euler_angles().2;
        let yaw0 = *start.get_or_insert(yaw);
        turned = turned.max(wrap(yaw - yaw0).abs());
        let error = wrap(m.nav().yaw() - yaw);
        off = off.max(wrap(error - *off0.get_or_insert(error)).abs());
        strayed = strayed.max((m.nav().position.xy() - p.xy()).norm());
    });
    let r = m.run_with(&mut [&mut watch]).unwrap();
    (off, turned, strayed, r)
}

/// The attitude sensor freezes as action 5 takes its block from the hand.
/// The gyros go on: the believed attitude is the last fresh reading
/// carried on by their turn since (the mission's control step). Measured:
/// the believed heading's error moves by 0.019° and 0.017° through the
/// freeze, the true heading by 0.19° and 0.17°, the belief within 18 and
/// 21 mm of the truth. Before, the belief kept the sensor's
/// last attitude and the gyros' last rates alike, and the yaw controller's
/// rate term, fed a rate the vehicle no longer had, turned it: seed 1
/// lost its fix for 60 s, seed 3's gripper closed on nothing three times
/// (six of eight seeds failed).
#[test]
fn an_attitude_freeze_is_flown_on_the_gyros() {
    let s = scene("two_hop.ron");
    for seed in [1, 3] {
        let (off, turned, strayed, r) = attitude_freeze(&s, 300.0, seed);
        eprintln!("seed {seed}: off {off} turned {turned} strayed {strayed}");
        built_within_alpha(&r, &s);
        assert!(off < 0.1f64.to_radians(), "seed {seed}: {off} rad");
        assert!(turned < 0.05, "seed {seed}: {turned} rad");
        assert!(strayed < 0.05, "seed {seed}: {strayed} m");
    }
}

/// A short sweep with a seeded fault (the phantoms' places are drawn from
/// the mission's seed): the same result on one rayon thread as on two.
#[test]
fn the_same_sweep_gives_the_same_result_on_one_thread_and_on_two() {
    use tidemark::mission::{SweepConfig, sweep};
    let s = scene("hover_fusion.ron");
    let p = tidemark::planning::Plan {
        actions: Vec::new(),
        summary: Default::default(),
    };
    let c = SweepConfig {
        levels: vec![ControlNoise::parse("realistic").unwrap()],
        seeds: 4,
        first_seed: 1,
        localization: SourceKind::Projected,
        camera_latency: None,
        faults: vec![Fault::parse("phantom,at=10,marker=0,for=20").unwrap()],
        responses: all_on(),
        record: None,
    };
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| sweep(&s, &p, &c, &|| {}).unwrap().to_json())
    };
    assert_eq!(on(1), on(2));
}

/// A mission alone and the same mission while a sweep runs beside it on
/// the other core: the same report.
#[test]
fn a_mission_beside_a_running_sweep_gives_the_same_report() {
    use tidemark::mission::{SweepConfig, sweep};
    let s = scene("hover_fusion.ron");
    let strip = |mut r: Report| {
        r.timing = Default::default();
        r.to_json()
    };
    let alone = strip(mission(&s, &["blackout,at=20,for=5"], all_on()));
    let p = tidemark::planning::Plan {
        actions: Vec::new(),
        summary: Default::default(),
    };
    let c = SweepConfig {
        levels: vec![ControlNoise::parse("realistic*2").unwrap()],
        seeds: 4,
        first_seed: 7,
        localization: SourceKind::Projected,
        camera_latency: None,
        faults: Vec::new(),
        responses: all_on(),
        record: None,
    };
    let beside = std::thread::scope(|scope| {
        let load = scope.spawn(|| sweep(&s, &p, &c, &|| {}).unwrap());
        let r = strip(mission(&s, &["blackout,at=20,for=5"], all_on()));
        load.join().unwrap();
        r
    });
    assert_eq!(alone, beside);
}
