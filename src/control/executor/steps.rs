//! The executor's motion primitives: each `Step` and what one control
//! period of it does on the believed state.

use super::route::{Route, loaded_route};
use super::{Executor, PlacementErrorRecord, RetryCause, Status};
use crate::control::{Goal, Nav, Phase};
use crate::localization::{Estimate, MarkerMap};
use crate::physics::{BlockGeometry, Twin};
use crate::scene::{Cell, Scene};
use nalgebra::Vector3;

#[derive(Clone, Debug, PartialEq)]
pub(super) enum Step {
    /// Fly to a goal (climbing first to the cruise height if higher, then
    /// across, then down), done when the belief is within the controller's
    /// tolerance. Legs: 0 climb (and shift aside), 1 cross, 2 descend.
    Transit {
        goal: Vector3<f64>,
        /// Where the plan has the transit start (over a pickup), if it
        /// starts at a working pose: a loaded route is chosen from there.
        start: Option<Vector3<f64>>,
        leg: u8,
        cruise: Option<f64>,
        route: Option<Route>,
    },
    /// Hold the goal until C* and the believed error and speed allow the
    /// plunge, for the settle time. Held still over the goal with C* short
    /// of the requirement for `REACQUIRE_WAIT`, the vehicle comes down a
    /// step towards the plunge (`lowered` so far, since `short` s).
    Settle {
        goal: Vector3<f64>,
        since: Option<f64>,
        short: Option<f64>,
        lowered: f64,
    },
    /// Move straight down (or up) to z at the plunge speed, blind if need
    /// be, then dwell 1 s.
    Plunge { z: f64, bottom: Option<f64> },
    /// Close (or open) the gripper and hold while it works.
    Gripper { close: bool, until: Option<f64> },
    /// A block handed to the gripper, which then closes on it.
    Handover { until: Option<f64> },
    /// Trim the ballast: neutral plus what the load needs.
    Trim { until: Option<f64> },
    /// Marker `m` taken off the map.
    Mask(usize),
    /// The block in cell `c` taken up: the believed world has it no more
    /// (a MOVEBLOCK's pickup).
    Took(Cell),
    /// Turn to this heading (rad): the goal's yaw from now on.
    Heading(f64),
    /// Marker `m` back in the map at cell `c` with the face and the
    /// uncertainty the map had for it (a grasp of it missed).
    Unmask(usize, Cell, Vector3<f64>, Option<nalgebra::Matrix3<f64>>),
    /// At the bottom of a release plunge (`z`: the jaws' height with the
    /// load seated): the load is on its pin when the vehicle comes to rest
    /// within `seat_margin` of `z`; if it rests higher, the socket sits on
    /// something, and the drop is tried again (`felt`: a block felt for
    /// after it was let go, `RetryCause::Unseated`).
    Seat { z: f64, felt: bool },
    /// The load, checked on its pin, set down onto its seat (the jaws at
    /// `z`, its seated height) and the ballast trimmed back to the bare
    /// vehicle's while the jaws still hold it: its weight passes to the
    /// seat a little at a time, and letting go then changes nothing the
    /// vehicle feels (let go at once, the vehicle, lighter by the load's
    /// weight in water, bobs centimetres up and down).
    SetDown { z: f64, until: Option<f64> },
    /// Open the jaws just far enough to let go of the load.
    LetGo { until: Option<f64> },
    /// Close the jaws again on what was let go: a gripper knows whether it
    /// closed on something. Nothing where it was let go: once more a pin's
    /// height up (`rose`), where a block pushed onto its pin's tip would
    /// hang; nothing there either, up, settle over the slot again and feel
    /// once more (`RetryCause::NotFelt`), within the retries.
    Feel {
        z: f64,
        until: Option<f64>,
        rose: bool,
    },
    /// Close the jaws at `goal` (the vehicle held still there first) to
    /// find a block let go that was not where it was let go: found at its
    /// seat, the probes left are skipped and the seat judged again
    /// (`Step::Seat`); found on the ring around it (`ring`), it is off its
    /// pin and taken up and put down again (`RetryCause::Unseated`); not
    /// found, the next probe; not found by the `last`, the action fails.
    Probe {
        goal: Vector3<f64>,
        until: Option<f64>,
        ring: bool,
        last: bool,
    },
    /// A retried step is done (the retry's cost is taken).
    Resumed,
    /// Marker `m` put in the map at cell `c`, and the true placement of
    /// what was let go recorded against `slot`.
    Verify { marker: Option<usize>, slot: Cell },
}

impl Step {
    pub(super) fn settle(goal: Vector3<f64>) -> Step {
        Step::Settle {
            goal,
            since: None,
            short: None,
            lowered: 0.0,
        }
    }
}

/// Re-acquisition over a goal: held still there this long (s) with C* short
/// of the requirement, the vehicle comes down `REACQUIRE_STEP` m towards
/// the plunge that follows, at most `REACQUIRE_DEPTH` m in all, and never
/// so far that a load's socket reaches its pin (the load stays a pin's
/// height and `REACQUIRE_CLEAR` m above that plunge's bottom). Lower, a
/// marker off to the side lies further from the axis: out of the cone
/// that a hanging load hides (which keeps its angle, hanging at a fixed
/// depth below the camera), and clear of the edge of a block that stands
/// between. A marker the plan sees with millimetres to spare, which the
/// vehicle's few millimetres off the goal or a fraction of a degree of
/// tilt hides, comes back.
pub(super) const REACQUIRE_WAIT: f64 = 6.0;
pub(super) const REACQUIRE_STEP: f64 = 0.01;
pub(super) const REACQUIRE_DEPTH: f64 = 0.1;
pub(super) const REACQUIRE_CLEAR: f64 = 0.015;

/// Down from a loaded crossing onto the hover point `goal`, where what
/// hangs from the jaws is lower than the tops of the slot's neighbours: the
/// load comes below a layer over the hover point only once the vehicle's
/// (half-second) belief is over the goal within half the gap between
/// neighbouring blocks (a tenth of a pitch, `BLOCK_HALF_SIDE`). A crossing
/// ends within the goal tolerance (5 cm), and straight down from there the
/// load's edge lands on a neighbour's top and rests on it; until then the
/// vehicle closes sideways at that height (and climbs back to it if it
/// drifts off lower down).
pub(super) fn funnel(c: &Period, goal: &Vector3<f64>, cruise: f64) -> Vector3<f64> {
    let g = BlockGeometry::for_grid(&c.scene.grid);
    let gap = c.scene.grid.pitch - 2.0 * g.half_side;
    if (goal.xy() - c.nav.mean_position.xy()).norm() <= 0.5 * gap {
        return *goal;
    }
    let above = (goal.z + c.scene.grid.layer).min(cruise.max(goal.z));
    Vector3::new(goal.x, goal.y, above)
}

/// An ascent with a load that has not risen `STUCK_RISE` m in `STUCK_TIME`
/// s (at the plunge speed it takes a second) binds on its pin.
pub(super) const STUCK_RISE: f64 = 0.02;
pub(super) const STUCK_TIME: f64 = 10.0;

/// At the bottom of a release plunge, the longest the vehicle waits to
/// come to rest before it judges the seat, s.
pub(super) const SEAT_WAIT: f64 = 6.0;

/// The jaws close to feel for a load let go once the vehicle is back
/// within this of the height it let go at, m.
pub(super) const FEEL_HEIGHT: f64 = 0.005;
/// …and not before this long after letting go (s), the rise's time.
pub(super) const FEEL_WAIT: f64 = 2.0;

/// How far past letting go the jaws open before they close again to feel
/// for the load (of a full closure).
pub(super) const LET_GO_MARGIN: f64 = 0.02;

/// Where the jaws probe for a block that was let go and then not felt:
/// once at its seat, then on a ring of `PROBES` points around the slot
/// where the handle of a block knocked beyond its pin's capture comes to
/// rest (`BlockGeometry::knocked_handle`: 130 mm out and 15 mm up at
/// 0.205 m pitch). The jaws take a handle within 30 mm
/// (`gripper_range`): sixteen probes on that ring lie 51 mm apart, so a
/// handle anywhere on it is within 26 mm of one.
pub(super) const PROBES: usize = 16;
/// The vehicle closes the jaws at a probe once within this of it (m)…
pub(super) const PROBE_NEAR: f64 = 0.006;

/// What a control period knows, for the running primitive.
pub(super) struct Period<'a> {
    pub(super) now: f64,
    /// Seconds since the primitive started.
    pub(super) elapsed: f64,
    pub(super) nav: &'a Nav,
    pub(super) estimate: Option<&'a Estimate>,
    pub(super) scene: &'a Scene,
}

/// A transit's state (`Step::Transit`).
struct Leg {
    goal: Vector3<f64>,
    start: Option<Vector3<f64>>,
    leg: u8,
    cruise: Option<f64>,
    route: Option<Route>,
}

impl Executor {
    /// One control period of `step`, the running primitive.
    pub(super) fn run_step(
        &mut self,
        step: Step,
        c: &Period,
        twin: &mut Twin,
        map: &mut MarkerMap,
    ) -> Status {
        match step {
            Step::Transit {
                goal,
                start,
                leg,
                cruise,
                route,
            } => self.transit(
                c,
                twin,
                map,
                Leg {
                    goal,
                    start,
                    leg,
                    cruise,
                    route,
                },
            ),
            Step::Settle {
                goal,
                since,
                short,
                lowered,
            } => self.settle(c, goal, since, short, lowered),
            Step::Plunge { z, bottom } => self.plunge(c, z, bottom),
            Step::Gripper { close, until } => self.gripper(c, twin, close, until),
            Step::Handover { until } => self.handover(c, twin, until),
            Step::Trim { until } => self.trim(c, twin, until),
            Step::Mask(m) => {
                map.mask(m);
                self.next_step(c.now);
                Status::Running
            }
            Step::Took(cell) => {
                self.changes.push((cell, false));
                self.next_step(c.now);
                Status::Running
            }
            Step::Heading(yaw) => {
                self.goal.yaw = yaw;
                self.next_step(c.now);
                Status::Running
            }
            Step::Unmask(m, cell, face, uncertainty) => {
                map.restore(m, cell, face, uncertainty);
                self.next_step(c.now);
                Status::Running
            }
            Step::Seat { z, felt } => self.seat(c, z, felt),
            Step::LetGo { until } => self.let_go(c, twin, until),
            Step::SetDown { z, until } => self.set_down(c, twin, z, until),
            Step::Feel { z, until, rose } => self.feel(c, twin, z, until, rose),
            Step::Probe {
                goal,
                until,
                ring,
                last,
            } => self.probe(c, twin, goal, until, ring, last),
            Step::Resumed => {
                self.resumed(c.now);
                Status::Running
            }
            Step::Verify { marker, slot } => self.verify(c, twin, map, marker, slot),
        }
    }

    /// Across at altitude, clear of what stands between with whatever
    /// hangs from the jaws, by a route that keeps two markers in view past
    /// it; fixed when the leg starts. Legs: 0 climb (and shift aside), 1
    /// cross, 2 descend.
    fn transit(&mut self, c: &Period, twin: &Twin, map: &MarkerMap, t: Leg) -> Status {
        let Leg {
            goal,
            start,
            leg,
            cruise,
            route,
        } = t;
        self.phase = Phase::Transit;
        if self.holding.is_some() {
            // Off its pin and on its way: a bind is no longer the
            // pickup's to undo.
            self.unstick.clear();
        }
        if c.elapsed > self.config.step_timeout {
            return self.finish(c.now, Some("transit timed out".into()));
        }
        // Across at altitude, clear of what stands between with
        // whatever hangs from the jaws, by a route that keeps two
        // markers in view past it; fixed when the leg starts.
        let (cruise, route) = match (cruise, route) {
            (Some(height), Some(r)) => (height, r),
            _ => {
                // Resumed after a hold: at the height chosen before.
                let (base, rise) = match cruise {
                    Some(height) => (height, 0.0),
                    None => (
                        goal.z.max(self.goal.position.z),
                        self.config.transit_clearance,
                    ),
                };
                let (height, r) = match self.held_plate(twin) {
                    Some(plate) => {
                        // From the planned start on a first try
                        // (the vehicle is within centimetres of it),
                        // from where it is after a hold.
                        let from = match (start, cruise) {
                            (Some(s), None) => s,
                            _ => c.nav.position,
                        };
                        // The load turned with the vehicle to the heading
                        // it is carried at (the move's set-down yaw).
                        let mut world = self.believed_world(c.scene, map);
                        world.heading = self.goal.yaw;
                        let hang = if plate {
                            world.plate_hang()
                        } else {
                            world.block_hang()
                        };
                        let (mount, _) = twin.camera_mount();
                        loaded_route(&world, &mount, hang, &from, base, rise, &goal)
                    }
                    None => (base, Route::straight(c.nav.position.xy())),
                };
                if let Some(Step::Transit { cruise, route, .. }) = self.steps.front_mut() {
                    *cruise = Some(height);
                    *route = Some(r);
                }
                (height, r)
            }
        };
        let target = match leg {
            0 => Vector3::new(
                route.from.x + route.shift.x,
                route.from.y + route.shift.y,
                cruise,
            ),
            1 => Vector3::new(goal.x + route.land.x, goal.y + route.land.y, cruise),
            // Straight down onto the goal with a block; a route that lands
            // beside it comes across and down as it was planned to.
            _ if self.held_plate(twin) == Some(false) && route.land.norm() < 1e-9 => {
                funnel(c, &goal, cruise)
            }
            _ => goal,
        };
        if leg == 0 && (goal.xy() - c.nav.position.xy()).norm() < 0.05 && route.is_straight() {
            // Already over the goal: straight there.
            self.set_leg(2);
            return Status::Running;
        }
        self.goal.position = self.approach(&target, c.nav);
        // A loaded crossing holds to its height before it goes on
        // (the goal tolerance allows 15 cm in heave): lower, the
        // load hides what its route was chosen to keep in view.
        let level = self.holding.is_none() || (c.nav.position.z - target.z).abs() < 0.03;
        if self.controller.reached(
            c.nav,
            &Goal {
                position: target,
                yaw: self.goal.yaw,
            },
        ) && level
            && (self.goal.position - target).norm() < 1e-9
        {
            if leg >= 2 {
                // Held over the funnel, not yet down: not there yet.
                if target == goal {
                    self.next_step(c.now);
                }
            } else {
                self.set_leg(leg + 1);
            }
        }
        Status::Running
    }

    /// Hold the goal until C* and the believed error and speed allow the
    /// plunge, for the settle time.
    fn settle(
        &mut self,
        c: &Period,
        goal: Vector3<f64>,
        since: Option<f64>,
        short: Option<f64>,
        lowered: f64,
    ) -> Status {
        self.phase = Phase::Settle;
        self.goal.position = goal;
        // On the half-second averages of the belief: the c.estimate's
        // own jitter is not motion.
        let e = goal - c.nav.mean_position;
        let fresh = c.estimate.filter(|e| c.now - e.time < 0.5);
        let certain = fresh.is_some_and(|est| est.certainty >= self.config.certainty);
        let still = e.xy().norm() < self.config.settle_error
            && e.z.abs() < 0.03
            && c.nav.mean_velocity.norm() < self.config.settle_speed;
        if c.elapsed > self.config.step_timeout {
            let last = c.estimate.map_or(0.0, |e| e.certainty);
            let why = if !certain {
                format!(
                    "the certainty never reached {:.3} (last C* {last:.3}, {} marker(s))",
                    self.config.certainty,
                    c.estimate.map_or(0, |e| e.markers.len())
                )
            } else {
                format!(
                    "the vehicle never settled over its goal (believed {:.1} mm off, {:.1} mm/s)",
                    1e3 * e.norm(),
                    1e3 * c.nav.velocity.norm()
                )
            };
            return self.finish(c.now, Some(why));
        }
        let ok = certain && still;
        match (still && !certain, short) {
            (true, None) => self.set_short(Some(c.now)),
            (true, Some(t)) if c.now - t >= REACQUIRE_WAIT => {
                let pin = BlockGeometry::for_grid(&c.scene.grid).pin_height;
                let floor = match self.steps.get(1) {
                    Some(Step::Plunge { z, .. }) => *z + pin + REACQUIRE_CLEAR,
                    _ => f64::INFINITY,
                };
                let down = REACQUIRE_STEP
                    .min(REACQUIRE_DEPTH - lowered)
                    .min(goal.z - floor);
                if down > 1e-6
                    && let Some(Step::Settle {
                        goal,
                        lowered,
                        short,
                        ..
                    }) = self.steps.front_mut()
                {
                    goal.z -= down;
                    *lowered += down;
                    *short = None;
                }
            }
            (false, Some(_)) => self.set_short(None),
            _ => {}
        }
        match (ok, since) {
            (true, None) => self.set_since(Some(c.now)),
            (true, Some(t)) if c.now - t >= self.config.settle_time => {
                let now_c = fresh.map_or(0.0, |e| e.certainty);
                if let Some(o) = self.outcome.as_mut() {
                    o.certainty = Some(o.certainty.map_or(now_c, |old: f64| old.min(now_c)));
                }
                self.next_step(c.now);
            }
            (false, Some(_)) => self.set_since(None),
            _ => {}
        }
        Status::Running
    }

    /// Straight down (or up) to `z` at the plunge speed, then dwell 1 s.
    fn plunge(&mut self, c: &Period, z: f64, bottom: Option<f64>) -> Status {
        if z < self.goal.position.z - 1e-9 {
            self.phase = Phase::Plunge;
        } else if z > self.goal.position.z + 1e-9 {
            self.phase = Phase::Ascend;
        }
        if !self.step_begun && z > self.goal.position.z {
            // Straight up from where the vehicle is: a sideways tug
            // while a socket is still on its pin would jam it.
            self.goal.position.x = c.nav.mean_position.x;
            self.goal.position.y = c.nav.mean_position.y;
            self.ascent_from = c.nav.position.z;
            self.moored = false;
        }
        // Lifting a plate off its pin, and not rising: it binds.
        if z > self.ascent_from + STUCK_RISE
            && c.elapsed > STUCK_TIME
            && c.nav.mean_position.z < self.ascent_from + STUCK_RISE
            && self.holding.is_some()
            && !self.unstick.is_empty()
        {
            let again = self.unstick.clone();
            let why = format!(
                "the load would not come up: {:.0} mm in {STUCK_TIME:.0} s",
                1e3 * (c.nav.mean_position.z - self.ascent_from)
            );
            return self.retry(c.now, RetryCause::Stuck, &why, again);
        }
        let dz = z - self.goal.position.z;
        let stepz = self.config.plunge_speed * self.controller.config.period;
        self.goal.position.z += dz.clamp(-stepz, stepz);
        if (self.goal.position.z - z).abs() < 1e-9 {
            // There when the believed height is, or when the
            // vehicle has come to rest on what it presses.
            let arrived = (c.nav.position.z - z).abs() < 0.02
                || (c.elapsed > 2.0 && c.nav.velocity.z.abs() < 0.005 && c.nav.position.z > z);
            match bottom {
                None if arrived => {
                    if let Some(Step::Plunge { bottom, .. }) = self.steps.front_mut() {
                        *bottom = Some(c.now);
                    }
                }
                Some(t) if c.now - t >= 1.0 => self.next_step(c.now),
                _ => {}
            }
        }
        if c.elapsed > self.config.step_timeout {
            return self.finish(c.now, Some("plunge timed out".into()));
        }
        Status::Running
    }

    /// Close (or open) the gripper and hold while it works.
    fn gripper(&mut self, c: &Period, twin: &mut Twin, close: bool, until: Option<f64>) -> Status {
        self.phase = if close { Phase::Grasp } else { Phase::Release };
        let gripper = twin.hydro.params.gripper_time;
        match until {
            None => {
                twin.command_gripper(close);
                let wait = if close {
                    gripper + 0.5
                } else {
                    0.5 * gripper + 2.0
                };
                self.set_until(c.now + wait);
            }
            Some(t) if c.now >= t => {
                if close {
                    match twin.held() {
                        Some(b) => {
                            self.holding = Some(b);
                            self.moored = true;
                        }
                        None => {
                            let again = self.regrasp.clone();
                            return self.retry(
                                c.now,
                                RetryCause::GraspMissed,
                                "the gripper closed on nothing",
                                again,
                            );
                        }
                    }
                } else {
                    self.released = self.holding.take();
                    self.moored = false;
                }
                self.next_step(c.now);
            }
            _ => {}
        }
        Status::Running
    }

    /// A block handed to the gripper, which closes on it.
    fn handover(&mut self, c: &Period, twin: &mut Twin, until: Option<f64>) -> Status {
        self.phase = Phase::Grasp;
        match until {
            None => {
                if twin.hand_block(&c.scene.grid).is_none() {
                    return self.finish(
                        c.now,
                        Some("a block was to be handed over, but the gripper holds one".into()),
                    );
                }
                self.set_until(c.now + twin.hydro.params.gripper_time + 0.5);
            }
            Some(t) if c.now >= t => {
                match twin.held() {
                    Some(b) => {
                        self.holding = Some(b);
                        self.moored = false;
                    }
                    None => {
                        let again = self.regrasp.clone();
                        return self.retry(
                            c.now,
                            RetryCause::HandoverMissed,
                            "the handed block was not held",
                            again,
                        );
                    }
                }
                self.next_step(c.now);
            }
            _ => {}
        }
        Status::Running
    }

    /// At the bottom of a release plunge, where the load hangs its press
    /// above `z`, the height at which it is seated: once the vehicle has
    /// come to rest (or `SEAT_WAIT` s), its believed (half-second) height
    /// within the margin of `z` says the load hangs over its seat, its pin
    /// in the socket; higher, it sits on something, and the drop is tried
    /// again. The goal stays where the plunge put it: brought lower, the
    /// vehicle would press a seated load onto what it stands on through
    /// the rigid grasp, and wedge it.
    fn seat(&mut self, c: &Period, z: f64, felt: bool) -> Status {
        self.phase = if felt { Phase::Verify } else { Phase::Plunge };
        let resting = c.nav.mean_velocity.z.abs() < 0.003 && c.elapsed >= 1.0;
        if !resting && c.elapsed < SEAT_WAIT {
            return Status::Running;
        }
        let above = c.nav.mean_position.z - z;
        if above > self.config.seat_margin {
            return if felt {
                let again = self.refeel.clone();
                let why = format!(
                    "felt for after it was let go, the block stood {:.0} mm above its seat",
                    1e3 * above
                );
                self.retry(c.now, RetryCause::Unseated, &why, again)
            } else {
                let again = self.reseat.clone();
                let why = format!(
                    "brought down onto its seat, the load stood {:.0} mm above it",
                    1e3 * above
                );
                self.retry(c.now, RetryCause::NotSeated, &why, again)
            };
        }
        self.next_step(c.now);
        Status::Running
    }

    /// See `Step::SetDown`.
    fn set_down(&mut self, c: &Period, twin: &mut Twin, z: f64, until: Option<f64>) -> Status {
        self.phase = Phase::Release;
        self.resting = true;
        self.goal.position.z = z;
        match until {
            None => {
                let target = twin.neutral_ballast();
                twin.set_ballast(target);
                let need = (target - twin.ballast).abs();
                let rate = twin.hydro.params.ballast_rate;
                self.set_until(c.now + need / rate + 0.5);
            }
            Some(t) if c.now >= t => self.next_step(c.now),
            _ => {}
        }
        Status::Running
    }

    /// Open the jaws until they have let go (the gripper's own encoder
    /// past `GRIPPER_LETS_GO`), no further: closed again at once, they take
    /// what they let go where it came to rest.
    fn let_go(&mut self, c: &Period, twin: &mut Twin, until: Option<f64>) -> Status {
        self.phase = Phase::Release;
        if until.is_none() {
            twin.command_gripper(false);
            self.set_until(c.now);
        }
        if twin.gripper_closure() < crate::physics::GRIPPER_LETS_GO - LET_GO_MARGIN {
            self.released = self.holding.take().or(self.released);
            self.next_step(c.now);
        }
        Status::Running
    }

    /// Close the jaws on what was let go; see `Step::Feel`.
    fn feel(
        &mut self,
        c: &Period,
        twin: &mut Twin,
        z: f64,
        until: Option<f64>,
        rose: bool,
    ) -> Status {
        self.phase = Phase::Verify;
        match until {
            None => {
                // Lighter by the load, the vehicle rises a little until the
                // controller catches up: back where it let go (the goal),
                // within FEEL_HEIGHT, before the jaws close.
                let off = (c.nav.position.z - self.goal.position.z).abs();
                let back = off < FEEL_HEIGHT && c.nav.velocity.z.abs() < 0.01;
                if (back && c.elapsed > FEEL_WAIT) || c.elapsed > SEAT_WAIT + FEEL_WAIT {
                    self.close_to_feel(c, twin);
                }
            }
            Some(t) if c.now >= t => {
                if let Some(b) = twin.held() {
                    self.holding = Some(b);
                    self.released = None;
                    if rose {
                        let again = self.refeel.clone();
                        return self.retry(
                            c.now,
                            RetryCause::Unseated,
                            "felt for after it was let go, the block was found a pin's height up",
                            again,
                        );
                    }
                    self.next_step(c.now);
                } else if !rose {
                    // Open, up a pin's height (and the press), close again.
                    let pin = BlockGeometry::for_grid(&c.scene.grid).pin_height;
                    let up = z + pin - self.config.press;
                    let again = [
                        Step::LetGo { until: None },
                        Step::Plunge {
                            z: up,
                            bottom: None,
                        },
                        Step::Feel {
                            z,
                            until: None,
                            rose: true,
                        },
                    ];
                    self.steps.pop_front();
                    for s in again.into_iter().rev() {
                        self.steps.push_front(s);
                    }
                    self.step_started = c.now;
                    self.step_begun = false;
                } else {
                    let again = self.refind.clone();
                    return self.retry(
                        c.now,
                        RetryCause::NotFelt,
                        "felt for after it was let go, the block was not under the jaws",
                        again,
                    );
                }
            }
            _ => {}
        }
        Status::Running
    }

    /// Close the jaws from where they are (opened just past letting go)
    /// and wait out their travel and half a second: the running `Feel` or
    /// `Probe` then asks whether they hold anything.
    fn close_to_feel(&mut self, c: &Period, twin: &mut Twin) {
        twin.command_gripper(true);
        let shut = (1.0 - twin.gripper_closure()) * twin.hydro.params.gripper_time;
        self.set_until(c.now + shut + 0.5);
    }

    /// See `Step::Probe`.
    fn probe(
        &mut self,
        c: &Period,
        twin: &mut Twin,
        goal: Vector3<f64>,
        until: Option<f64>,
        ring: bool,
        last: bool,
    ) -> Status {
        self.phase = Phase::Verify;
        self.goal.position = goal;
        match until {
            None => {
                let near = (c.nav.mean_position - goal).norm() < PROBE_NEAR
                    && c.nav.mean_velocity.norm() < 0.01;
                if (near && c.elapsed > FEEL_WAIT) || c.elapsed > SEAT_WAIT + FEEL_WAIT {
                    self.close_to_feel(c, twin);
                }
            }
            Some(t) if c.now >= t => {
                if let Some(b) = twin.held() {
                    self.holding = Some(b);
                    self.released = None;
                    let this = self.steps.pop_front();
                    while matches!(
                        self.steps.front(),
                        Some(Step::Probe { .. }) | Some(Step::LetGo { .. })
                    ) {
                        self.steps.pop_front();
                    }
                    if ring {
                        if let Some(step) = this {
                            self.steps.push_front(step);
                        }
                        let again = self.relift.clone();
                        return self.retry(
                            c.now,
                            RetryCause::Unseated,
                            "felt for after it was let go, the block was found off its seat, beside its pin",
                            again,
                        );
                    }
                    self.step_started = c.now;
                    self.step_begun = false;
                } else if last {
                    return self.finish(
                        c.now,
                        Some(
                            "the block let go was not found: not under the jaws where it was let go, nor around its slot"
                                .into(),
                        ),
                    );
                } else {
                    self.next_step(c.now);
                }
            }
            _ => {}
        }
        Status::Running
    }

    /// Trim the ballast: neutral plus what the load needs.
    fn trim(&mut self, c: &Period, twin: &mut Twin, until: Option<f64>) -> Status {
        self.phase = Phase::Trim;
        self.resting = false;
        if self.moored && self.held_plate(twin) == Some(false) {
            // The jaws hold a block still on its pin: the vehicle is moored
            // to the foundation through it. It keeps station where it
            // stands, not where it believes the cell is: held to the cell
            // while the belief moves by a centimetre over the trim's 19 s,
            // it dragged the socket against its pin's cone until it jammed
            // (friction the lift cannot break).
            self.goal.position.x = c.nav.mean_position.x;
            self.goal.position.y = c.nav.mean_position.y;
        }
        let target = twin.neutral_ballast() + twin.load_air();
        match until {
            None => {
                twin.set_ballast(target);
                let cap = twin.hydro.params.ballast_capacity;
                let need = (target.min(cap) - twin.ballast).abs();
                let rate = twin.hydro.params.ballast_rate;
                self.set_until(c.now + need / rate + 0.5);
            }
            Some(t) if c.now >= t => self.next_step(c.now),
            _ => {}
        }
        Status::Running
    }

    /// The true placement of what was let go, recorded against `slot`;
    /// a marker's new place taken into the map.
    fn verify(
        &mut self,
        c: &Period,
        twin: &Twin,
        map: &mut MarkerMap,
        marker: Option<usize>,
        slot: Cell,
    ) -> Status {
        self.phase = Phase::Verify;
        if c.elapsed < 1.0 {
            return Status::Running;
        }
        let Some(id) = self.released.take() else {
            return self.finish(c.now, Some("nothing was let go".into()));
        };
        let e = PlacementErrorRecord::new(twin.placement_error(id, &c.scene.grid, &slot));
        if let Some(o) = self.outcome.as_mut() {
            o.placement_error = Some(e);
            o.body = Some(id);
        }
        if let Some(m) = marker {
            map.set(c.scene, m, slot);
        } else if e.seated {
            self.changes.push((slot, true));
        }
        self.next_step(c.now);
        if !e.seated {
            let what = match marker {
                Some(m) => format!("marker {m}"),
                None => "the block".to_string(),
            };
            return self.finish(
                c.now,
                Some(format!(
                    "{what} did not seat at {slot:?}: {:.1} mm off, {:.1} mm high",
                    1e3 * e.lateral,
                    1e3 * e.vertical
                )),
            );
        }
        Status::Running
    }

    fn set_leg(&mut self, l: u8) {
        if let Some(Step::Transit { leg, .. }) = self.steps.front_mut() {
            *leg = l;
        }
    }

    fn set_since(&mut self, t: Option<f64>) {
        if let Some(Step::Settle { since, .. }) = self.steps.front_mut() {
            *since = t;
        }
    }

    fn set_short(&mut self, t: Option<f64>) {
        if let Some(Step::Settle { short, .. }) = self.steps.front_mut() {
            *short = t;
        }
    }

    fn set_until(&mut self, t: f64) {
        match self.steps.front_mut() {
            Some(Step::Gripper { until, .. })
            | Some(Step::Handover { until })
            | Some(Step::LetGo { until })
            | Some(Step::SetDown { until, .. })
            | Some(Step::Feel { until, .. })
            | Some(Step::Probe { until, .. })
            | Some(Step::Trim { until }) => *until = Some(t),
            _ => {}
        }
    }
}
