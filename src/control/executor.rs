//! The executor: each planned action as a queue of motion primitives run
//! on the believed state only.
//!
//! MOVEMARKER: transit at altitude over the marker, settle until the fused
//! C* meets the scene's requirement, plunge to the plate's face, close the
//! gripper on it (holding), trim the ballast for the load, ascend, transit
//! over the destination, settle again (the carried marker masked), plunge
//! until the plate's socket hangs just above the pin, open the gripper,
//! trim back, ascend, and take the marker's new place into the map.
//! PLACEBLOCK: a block is handed to the gripper where the vehicle is (the
//! authors fed blocks by hand), then the same transit, settle, plunge,
//! release and ascent over the slot.
//!
//! When no fix has arrived for 2 s outside a plunge, the vehicle stops and
//! holds where it believes it is (the authors' rule), rising slowly after
//! 10 s to widen its view, until a fix re-acquires it; 60 s without one
//! fails the action.

use super::{Controller, Goal, Nav};
use crate::localization::{Estimate, MarkerMap};
use crate::physics::{BlockGeometry, BlockId, BodyKind, PlacementError, Twin, Wrench};
use crate::planning::{Action, World};
use crate::scene::{Cell, Scene};
use nalgebra::{Vector2, Vector3};
use std::collections::VecDeque;

/// The executor's settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ExecutorConfig {
    /// Act only when the fused C* meets this (the scene's requirement).
    pub certainty: f64,
    /// Settling before a plunge: believed horizontal error and speed below
    /// these (m, m/s), for `settle_time` s.
    pub settle_error: f64,
    pub settle_speed: f64,
    pub settle_time: f64,
    /// Vertical speed of a plunge or an ascent over a target, m/s.
    pub plunge_speed: f64,
    /// A block or plate is pressed onto its seat before it is let go: the
    /// plunge aims this far below the seated height (m), so the vehicle
    /// pushes the load down the cones, which centre it, while the gripper
    /// opens (the authors' "plunge while the gripper works").
    pub press: f64,
    /// No fix for this long (s) outside a plunge: stop and hold.
    pub fix_timeout: f64,
    /// Holding without a fix for this long fails the action, s.
    pub lost_timeout: f64,
    /// A transit or settle taking longer than this fails the action, s.
    pub step_timeout: f64,
    /// Transits with a load cross at most this high above the higher of
    /// their two ends (m): what hangs from the jaws reaches below the
    /// working height. Lower where the route found keeps the load clear.
    pub transit_clearance: f64,
}

impl ExecutorConfig {
    pub fn for_scene(scene: &Scene) -> ExecutorConfig {
        ExecutorConfig {
            certainty: scene.certainty,
            settle_error: 0.5 * scene.acceptance,
            settle_speed: 0.03,
            settle_time: 1.0,
            plunge_speed: 0.1,
            press: -0.01,
            fix_timeout: 2.0,
            lost_timeout: 60.0,
            step_timeout: 180.0,
            transit_clearance: World::transit_rise(scene),
        }
    }
}

/// What the vehicle is doing, for reports and progress lines.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Transit,
    Settle,
    Plunge,
    Grasp,
    Trim,
    Ascend,
    Release,
    Verify,
    Hold,
    Idle,
}

/// How one action went.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ActionOutcome {
    pub index: usize,
    pub action: Action,
    pub success: bool,
    /// Why it failed, if it did.
    pub reason: Option<String>,
    /// Simulated seconds it took.
    pub duration: f64,
    /// The true error of the block or plate against its slot, once let go.
    pub placement_error: Option<PlacementErrorRecord>,
    /// C* of the fused estimate when the vehicle committed to the plunge
    /// (pickup and drop for a move: the smaller).
    pub certainty: Option<f64>,
    /// Markers in view per camera tick during the action: mean and least.
    pub markers_in_view_mean: f64,
    pub markers_in_view_min: usize,
    /// Camera ticks during the action and how many had two markers or more.
    pub ticks: u64,
    pub ticks_two_in_view: u64,
    /// Seconds spent holding without a fix.
    pub hold_time: f64,
    /// The block or plate let go, in the twin.
    #[serde(skip)]
    pub body: Option<BlockId>,
}

/// A placement error for reports (metres, radians).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PlacementErrorRecord {
    pub lateral: f64,
    pub vertical: f64,
    pub tilt: f64,
    pub seated: bool,
}

impl PlacementErrorRecord {
    fn new(e: PlacementError) -> Self {
        PlacementErrorRecord {
            lateral: e.lateral,
            vertical: e.vertical,
            tilt: e.tilt,
            seated: e.seated(),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
enum Step {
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
    /// Marker `m` put in the map at cell `c`, and the true placement of
    /// what was let go recorded against `slot`.
    Verify { marker: Option<usize>, slot: Cell },
}

impl Step {
    fn settle(goal: Vector3<f64>) -> Step {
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
const REACQUIRE_WAIT: f64 = 6.0;
const REACQUIRE_STEP: f64 = 0.01;
const REACQUIRE_DEPTH: f64 = 0.1;
const REACQUIRE_CLEAR: f64 = 0.015;

/// Where a transit crosses: it climbs from where it starts to `shift`
/// beside `from` (x, y) at cruise height, crosses to `land` beside the goal
/// and comes down to the goal from there.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Route {
    from: Vector2<f64>,
    shift: Vector2<f64>,
    land: Vector2<f64>,
}

impl Route {
    fn straight(from: Vector2<f64>) -> Route {
        Route {
            from,
            shift: Vector2::zeros(),
            land: Vector2::zeros(),
        }
    }

    fn is_straight(&self) -> bool {
        self.shift.norm() < 1e-12 && self.land.norm() < 1e-12
    }
}

/// A loaded transit's cruise height and route from `from` to `goal`
/// (vehicle positions; the camera sits `mount` from the vehicle's centre),
/// by [`World::crossing`] in `world`, the world as the vehicle believes it;
/// failing that, straight across `max_rise` above `base`, the higher end. A
/// resumed transit (`max_rise` 0) keeps its height.
fn loaded_route(
    world: &World<'_>,
    mount: &Vector3<f64>,
    hang: f64,
    from: &Vector3<f64>,
    base: f64,
    max_rise: f64,
    goal: &Vector3<f64>,
) -> (f64, Route) {
    let crossing = (max_rise > 0.0)
        .then(|| world.crossing(&(from + mount), &(goal + mount), hang))
        .flatten();
    match crossing {
        Some(c) => (
            c.cruise - mount.z,
            Route {
                from: from.xy(),
                shift: c.shift,
                land: c.land,
            },
        ),
        None => (base + max_rise, Route::straight(from.xy())),
    }
}

/// Runs one action at a time.
pub struct Executor {
    pub config: ExecutorConfig,
    pub controller: Controller,
    steps: VecDeque<Step>,
    started: f64,
    step_started: f64,
    goal: Goal,
    phase: Phase,
    outcome: Option<ActionOutcome>,
    /// What the gripper let go of last (to verify) and what it holds.
    released: Option<BlockId>,
    holding: Option<BlockId>,
    hold_since: Option<f64>,
    hold_origin: Option<Vector3<f64>>,
    markers_sum: u64,
    /// Whether the running primitive has had its first period.
    step_begun: bool,
    /// The slots the vehicle has seated blocks in, its record of the build.
    built: Vec<Cell>,
}

/// The result of one control period.
pub enum Status {
    Running,
    Done(ActionOutcome),
}

/// How much higher than its working height the vehicle takes a block
/// handed over, m.
const HANDOVER_LIFT: f64 = 0.1;

/// The vehicle's centre that puts the camera `altitude` above `target`
/// (the camera at the middle of the hull's underside, level).
fn hover(twin: &Twin, target: &Vector3<f64>, altitude: f64) -> Vector3<f64> {
    let (mount, _) = twin.camera_mount();
    target + Vector3::new(0.0, 0.0, altitude) - mount
}

/// A transit to `goal` and a settle there.
fn arrive(steps: &mut VecDeque<Step>, start: Option<Vector3<f64>>, goal: Vector3<f64>) {
    steps.push_back(Step::Transit {
        goal,
        start,
        leg: 0,
        cruise: None,
        route: None,
    });
    steps.push_back(Step::settle(goal));
}

/// The vehicle's centre height that puts the jaws at height `z`.
fn jaws_at(twin: &Twin, z: f64) -> f64 {
    z - twin.jaws().z
}

impl Executor {
    pub fn new(config: ExecutorConfig, controller: Controller, start: Vector3<f64>) -> Executor {
        Executor {
            config,
            controller,
            steps: VecDeque::new(),
            started: 0.0,
            step_started: 0.0,
            goal: Goal {
                position: start,
                yaw: 0.0,
            },
            phase: Phase::Idle,
            outcome: None,
            released: None,
            holding: None,
            hold_since: None,
            hold_origin: None,
            markers_sum: 0,
            step_begun: false,
            built: Vec::new(),
        }
    }

    /// The running primitive, for traces.
    pub fn describe_step(&self) -> String {
        format!("{:?}", self.steps.front())
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn goal(&self) -> &Goal {
        &self.goal
    }

    /// Holds still at `position` (a hover mission, or between actions).
    pub fn hold_at(&mut self, position: Vector3<f64>) {
        self.goal.position = position;
    }

    /// Starts action `index` at time `now`.
    pub fn start(&mut self, index: usize, action: &Action, scene: &Scene, twin: &Twin, now: f64) {
        let g = BlockGeometry::for_grid(&scene.grid);
        let alt = scene.altitude;
        let layer = scene.grid.layer;
        let mut steps = VecDeque::new();
        match action {
            Action::MoveMarker { marker, from, to } => {
                let face = scene.marker_face(from);
                let over = hover(twin, &face, alt);
                arrive(&mut steps, None, over);
                steps.push_back(Step::Plunge {
                    z: jaws_at(twin, face.z),
                    bottom: None,
                });
                // The marker stops localizing once the jaws start to take it:
                // from then on it moves with them.
                steps.push_back(Step::Mask(*marker));
                steps.push_back(Step::Gripper {
                    close: true,
                    until: None,
                });
                steps.push_back(Step::Trim { until: None });
                steps.push_back(Step::Plunge {
                    z: over.z,
                    bottom: None,
                });
                let dest = hover(twin, &scene.marker_face(to), alt);
                arrive(&mut steps, Some(over), dest);
                let seat = to[2] as f64 * layer + g.plate_top(scene.plate_height);
                self.release(&mut steps, jaws_at(twin, seat), dest.z, Some(*marker), *to);
            }
            Action::PlaceBlock { slot } => {
                // Empty over the slot, then the block is handed to the
                // gripper there: it hangs into its own slot's column, clear
                // of the neighbours once the vehicle has settled.
                // The hand-over happens a little higher, so that the
                // block, whose weight the vehicle feels all at once when
                // the jaws close, does not sag onto its pin.
                let top = scene.slot_center(slot) + Vector3::new(0.0, 0.0, 0.5 * layer);
                let over = hover(twin, &top, alt);
                let up = over + Vector3::new(0.0, 0.0, HANDOVER_LIFT);
                arrive(&mut steps, None, up);
                steps.push_back(Step::Handover { until: None });
                steps.push_back(Step::Trim { until: None });
                steps.push_back(Step::Plunge {
                    z: over.z,
                    bottom: None,
                });
                steps.push_back(Step::settle(over));
                let seat = slot[2] as f64 * layer + g.height + g.pin_height;
                self.release(&mut steps, jaws_at(twin, seat), over.z, None, *slot);
            }
        }
        self.steps = steps;
        self.started = now;
        self.step_started = now;
        self.step_begun = false;
        self.released = None;
        self.hold_since = None;
        self.markers_sum = 0;
        self.outcome = Some(ActionOutcome {
            index,
            action: action.clone(),
            success: false,
            reason: None,
            duration: 0.0,
            placement_error: None,
            certainty: None,
            markers_in_view_mean: 0.0,
            markers_in_view_min: usize::MAX,
            ticks: 0,
            ticks_two_in_view: 0,
            hold_time: 0.0,
            body: None,
        });
    }

    /// The end of every action: down until the load's jaws are at
    /// `seated_jaws` (less the press), open the gripper while holding, trim
    /// back, up to `back_z`, verify what was let go against `slot`.
    fn release(
        &self,
        steps: &mut VecDeque<Step>,
        seated_jaws: f64,
        back_z: f64,
        marker: Option<usize>,
        slot: Cell,
    ) {
        steps.push_back(Step::Plunge {
            z: seated_jaws - self.config.press,
            bottom: None,
        });
        steps.push_back(Step::Gripper {
            close: false,
            until: None,
        });
        steps.push_back(Step::Trim { until: None });
        steps.push_back(Step::Plunge {
            z: back_z,
            bottom: None,
        });
        steps.push_back(Step::Verify { marker, slot });
    }

    /// Counts a camera tick's markers in view for the running action.
    pub fn camera_tick(&mut self, markers: usize) {
        if let Some(o) = self.outcome.as_mut() {
            o.ticks += 1;
            if markers >= 2 {
                o.ticks_two_in_view += 1;
            }
            o.markers_in_view_min = o.markers_in_view_min.min(markers);
            self.markers_sum += markers as u64;
        }
    }

    fn finish(&mut self, now: f64, reason: Option<String>) -> Status {
        let mut o = self.outcome.take().expect("an action is running");
        o.duration = now - self.started;
        o.success = reason.is_none();
        o.reason = reason;
        if o.ticks > 0 {
            o.markers_in_view_mean = self.markers_sum as f64 / o.ticks as f64;
        } else {
            o.markers_in_view_min = 0;
        }
        self.steps.clear();
        self.phase = Phase::Idle;
        Status::Done(o)
    }

    fn next_step(&mut self, now: f64) {
        self.steps.pop_front();
        self.step_started = now;
        self.step_begun = false;
    }

    /// One control period at `now`: advances the running action and
    /// returns the wrench to command. `estimate` is the last fused fix.
    #[allow(clippy::too_many_arguments)]
    pub fn tick(
        &mut self,
        now: f64,
        nav: &Nav,
        estimate: Option<&Estimate>,
        scene: &Scene,
        twin: &mut Twin,
        map: &mut MarkerMap,
    ) -> (Wrench, Status) {
        let status = self.advance(now, nav, estimate, scene, twin, map);
        let seeing = nav.fix_age() < 0.5;
        let wrench = self.controller.wrench(nav, &self.goal, seeing);
        (wrench, status)
    }

    fn advance(
        &mut self,
        now: f64,
        nav: &Nav,
        estimate: Option<&Estimate>,
        scene: &Scene,
        twin: &mut Twin,
        map: &mut MarkerMap,
    ) -> Status {
        let Some(step) = self.steps.front().cloned() else {
            return if self.outcome.is_some() {
                self.finish(now, None)
            } else {
                Status::Running
            };
        };
        let blind_ok = matches!(
            step,
            Step::Plunge { .. } | Step::Gripper { .. } | Step::Handover { .. } | Step::Trim { .. }
        );
        // The authors' rule: no fix for 2 s, stop and hold.
        if !blind_ok && nav.fix_age() > self.config.fix_timeout {
            let since = *self.hold_since.get_or_insert(now);
            let origin = *self.hold_origin.get_or_insert(nav.position);
            self.phase = Phase::Hold;
            let rise = ((now - since - 10.0) * 0.02).clamp(0.0, 0.5);
            self.goal.position = origin + Vector3::new(0.0, 0.0, rise);
            if now - since > self.config.lost_timeout {
                return self.finish(
                    now,
                    Some(format!(
                        "lost: no marker fix for {:.0} s",
                        self.config.lost_timeout
                    )),
                );
            }
            return Status::Running;
        }
        if let Some(since) = self.hold_since.take() {
            if let Some(o) = self.outcome.as_mut() {
                o.hold_time += now - since;
            }
            self.hold_origin = None;
            // Resume: the step's clock restarts.
            self.step_started = now;
            if let Some(Step::Transit { leg, route, .. }) = self.steps.front_mut() {
                *leg = 0;
                *route = None;
            }
        }
        let elapsed = now - self.step_started;
        let first = !self.step_begun;
        let status = self.run_step(step, now, elapsed, nav, estimate, scene, twin, map);
        if first && self.outcome.is_some() {
            self.step_begun = true;
        }
        status
    }

    #[allow(clippy::too_many_arguments)]
    fn run_step(
        &mut self,
        step: Step,
        now: f64,
        elapsed: f64,
        nav: &Nav,
        estimate: Option<&Estimate>,
        scene: &Scene,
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
            } => {
                self.phase = Phase::Transit;
                if elapsed > self.config.step_timeout {
                    return self.finish(now, Some("transit timed out".into()));
                }
                // Across at altitude, clear of what stands between with
                // whatever hangs from the jaws, by a route that keeps two
                // markers in view past it; fixed when the leg starts.
                let (cruise, route) = match (cruise, route) {
                    (Some(c), Some(r)) => (c, r),
                    _ => {
                        // Resumed after a hold: at the height chosen before.
                        let (base, rise) = match cruise {
                            Some(c) => (c, 0.0),
                            None => (
                                goal.z.max(self.goal.position.z),
                                self.config.transit_clearance,
                            ),
                        };
                        let (c, r) = match self.held_plate(twin) {
                            Some(plate) => {
                                // From the planned start on a first try
                                // (the vehicle is within centimetres of it),
                                // from where it is after a hold.
                                let from = match (start, cruise) {
                                    (Some(s), None) => s,
                                    _ => nav.position,
                                };
                                let world = self.believed_world(scene, map);
                                let hang = if plate {
                                    world.plate_hang()
                                } else {
                                    world.block_hang()
                                };
                                let (mount, _) = twin.camera_mount();
                                loaded_route(&world, &mount, hang, &from, base, rise, &goal)
                            }
                            None => (base, Route::straight(nav.position.xy())),
                        };
                        if let Some(Step::Transit { cruise, route, .. }) = self.steps.front_mut() {
                            *cruise = Some(c);
                            *route = Some(r);
                        }
                        (c, r)
                    }
                };
                let target = match leg {
                    0 => Vector3::new(
                        route.from.x + route.shift.x,
                        route.from.y + route.shift.y,
                        cruise,
                    ),
                    1 => Vector3::new(goal.x + route.land.x, goal.y + route.land.y, cruise),
                    _ => goal,
                };
                if leg == 0 && (goal.xy() - nav.position.xy()).norm() < 0.05 && route.is_straight()
                {
                    // Already over the goal: straight there.
                    self.set_leg(2);
                    return Status::Running;
                }
                self.goal.position = self.approach(&target, nav);
                // A loaded crossing holds to its height before it goes on
                // (the goal tolerance allows 15 cm in heave): lower, the
                // load hides what its route was chosen to keep in view.
                let level = self.holding.is_none() || (nav.position.z - target.z).abs() < 0.03;
                if self.controller.reached(
                    nav,
                    &Goal {
                        position: target,
                        yaw: 0.0,
                    },
                ) && level
                    && (self.goal.position - target).norm() < 1e-9
                {
                    if leg >= 2 {
                        self.next_step(now);
                    } else {
                        self.set_leg(leg + 1);
                    }
                }
                Status::Running
            }
            Step::Settle {
                goal,
                since,
                short,
                lowered,
            } => {
                self.phase = Phase::Settle;
                self.goal.position = goal;
                // On the half-second averages of the belief: the estimate's
                // own jitter is not motion.
                let e = goal - nav.mean_position;
                let fresh = estimate.filter(|e| now - e.time < 0.5);
                let certain = fresh.is_some_and(|est| est.certainty >= self.config.certainty);
                let still = e.xy().norm() < self.config.settle_error
                    && e.z.abs() < 0.03
                    && nav.mean_velocity.norm() < self.config.settle_speed;
                if elapsed > self.config.step_timeout {
                    let c = estimate.map_or(0.0, |e| e.certainty);
                    let why = if !certain {
                        format!(
                            "the certainty never reached {:.3} (last C* {c:.3}, {} marker(s))",
                            self.config.certainty,
                            estimate.map_or(0, |e| e.markers.len())
                        )
                    } else {
                        format!(
                            "the vehicle never settled over its goal (believed {:.1} mm off, {:.1} mm/s)",
                            1e3 * e.norm(),
                            1e3 * nav.velocity.norm()
                        )
                    };
                    return self.finish(now, Some(why));
                }
                let ok = certain && still;
                match (still && !certain, short) {
                    (true, None) => self.set_short(Some(now)),
                    (true, Some(t)) if now - t >= REACQUIRE_WAIT => {
                        let pin = BlockGeometry::for_grid(&scene.grid).pin_height;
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
                    (true, None) => self.set_since(Some(now)),
                    (true, Some(t)) if now - t >= self.config.settle_time => {
                        let c = fresh.map_or(0.0, |e| e.certainty);
                        if let Some(o) = self.outcome.as_mut() {
                            o.certainty = Some(o.certainty.map_or(c, |old: f64| old.min(c)));
                        }
                        self.next_step(now);
                    }
                    (false, Some(_)) => self.set_since(None),
                    _ => {}
                }
                Status::Running
            }
            Step::Plunge { z, bottom } => {
                if z < self.goal.position.z - 1e-9 {
                    self.phase = Phase::Plunge;
                } else if z > self.goal.position.z + 1e-9 {
                    self.phase = Phase::Ascend;
                }
                if !self.step_begun && z > self.goal.position.z {
                    // Straight up from where the vehicle is: a sideways tug
                    // while a socket is still on its pin would jam it.
                    self.goal.position.x = nav.mean_position.x;
                    self.goal.position.y = nav.mean_position.y;
                }
                let dz = z - self.goal.position.z;
                let stepz = self.config.plunge_speed * self.controller.config.period;
                self.goal.position.z += dz.clamp(-stepz, stepz);
                if (self.goal.position.z - z).abs() < 1e-9 {
                    // There when the believed height is, or when the
                    // vehicle has come to rest on what it presses.
                    let arrived = (nav.position.z - z).abs() < 0.02
                        || (elapsed > 2.0 && nav.velocity.z.abs() < 0.005 && nav.position.z > z);
                    match bottom {
                        None if arrived => {
                            if let Some(Step::Plunge { bottom, .. }) = self.steps.front_mut() {
                                *bottom = Some(now);
                            }
                        }
                        Some(t) if now - t >= 1.0 => self.next_step(now),
                        _ => {}
                    }
                }
                if elapsed > self.config.step_timeout {
                    return self.finish(now, Some("plunge timed out".into()));
                }
                Status::Running
            }
            Step::Gripper { close, until } => {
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
                        self.set_until(now + wait);
                    }
                    Some(t) if now >= t => {
                        if close {
                            match twin.held() {
                                Some(b) => self.holding = Some(b),
                                None => {
                                    twin.command_gripper(false);
                                    return self
                                        .finish(now, Some("the gripper closed on nothing".into()));
                                }
                            }
                        } else {
                            self.released = self.holding.take();
                        }
                        self.next_step(now);
                    }
                    _ => {}
                }
                Status::Running
            }
            Step::Handover { until } => {
                self.phase = Phase::Grasp;
                match until {
                    None => {
                        if twin.hand_block(&scene.grid).is_none() {
                            return self.finish(
                                now,
                                Some(
                                    "a block was to be handed over, but the gripper holds one"
                                        .into(),
                                ),
                            );
                        }
                        self.set_until(now + twin.hydro.params.gripper_time + 0.5);
                    }
                    Some(t) if now >= t => {
                        match twin.held() {
                            Some(b) => self.holding = Some(b),
                            None => {
                                return self
                                    .finish(now, Some("the handed block was not held".into()));
                            }
                        }
                        self.next_step(now);
                    }
                    _ => {}
                }
                Status::Running
            }
            Step::Trim { until } => {
                self.phase = Phase::Trim;
                let target = twin.neutral_ballast() + twin.load_air();
                match until {
                    None => {
                        twin.set_ballast(target);
                        let cap = twin.hydro.params.ballast_capacity;
                        let need = (target.min(cap) - twin.ballast).abs();
                        let rate = twin.hydro.params.ballast_rate;
                        self.set_until(now + need / rate + 0.5);
                    }
                    Some(t) if now >= t => self.next_step(now),
                    _ => {}
                }
                Status::Running
            }
            Step::Mask(m) => {
                map.mask(m);
                self.next_step(now);
                Status::Running
            }
            Step::Verify { marker, slot } => {
                self.phase = Phase::Verify;
                if elapsed < 1.0 {
                    return Status::Running;
                }
                let Some(id) = self.released.take() else {
                    return self.finish(now, Some("nothing was let go".into()));
                };
                let e = PlacementErrorRecord::new(twin.placement_error(id, &scene.grid, &slot));
                if let Some(o) = self.outcome.as_mut() {
                    o.placement_error = Some(e);
                    o.body = Some(id);
                }
                if let Some(m) = marker {
                    map.set(scene, m, slot);
                } else if e.seated {
                    self.built.push(slot);
                }
                self.next_step(now);
                if !e.seated {
                    let what = match marker {
                        Some(m) => format!("marker {m}"),
                        None => "the block".to_string(),
                    };
                    return self.finish(
                        now,
                        Some(format!(
                            "{what} did not seat at {slot:?}: {:.1} mm off, {:.1} mm high",
                            1e3 * e.lateral,
                            1e3 * e.vertical
                        )),
                    );
                }
                Status::Running
            }
        }
    }

    /// Whether what the jaws hold is a marker plate (or else a block);
    /// `None` when they hold nothing. The vehicle knows what it took.
    fn held_plate(&self, twin: &Twin) -> Option<bool> {
        let held = self.holding?;
        Some(
            twin.bodies()
                .iter()
                .any(|b| b.id == held && matches!(b.kind, BodyKind::Plate { .. })),
        )
    }

    /// The world as the vehicle believes it: the blocks it has seated and
    /// the markers where its map has them (a carried one nowhere).
    fn believed_world<'s>(&self, scene: &'s Scene, map: &MarkerMap) -> World<'s> {
        let mut world = World::new(scene);
        for (k, cell) in map.cells.iter().enumerate() {
            world.lift(k);
            if let Some(c) = cell {
                world.drop_marker(k, *c);
            }
        }
        for slot in &self.built {
            world.place(*slot);
        }
        world
    }

    /// The goal moved towards `target` no faster than the cruise speed
    /// allows (a carrot ahead of the believed position), so long transits
    /// do not saturate into overshoot.
    fn approach(&self, target: &Vector3<f64>, nav: &Nav) -> Vector3<f64> {
        let d = target - nav.position;
        let reach = 0.1;
        if d.norm() <= reach {
            *target
        } else {
            nav.position + d * (reach / d.norm())
        }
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
            | Some(Step::Trim { until }) => *until = Some(t),
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ControllerConfig;
    use nalgebra::Matrix3;

    /// A marker's pickup on the wall scene driven tick by tick, the belief
    /// on the goal and still, every fix of C* `certainty`: the goal's height
    /// and the phase over time, and how the action ended (within `seconds`).
    /// Also the lowest the settle may come down to: the pickup plunge's
    /// bottom (the jaws at the plate's face) and a pin's height and the
    /// clearance above it.
    fn pickup(
        certainty: f64,
        seconds: f64,
    ) -> (Vec<(f64, f64, Phase)>, Option<ActionOutcome>, f64) {
        let scene =
            Scene::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/wall.ron"))
                .expect("the bundled scene loads");
        let mut twin = Twin::from_scene(&scene, Vector3::zeros());
        let controller = Controller::new(ControllerConfig::default(), &twin.thrusters);
        let from = scene.markers[0].start;
        let start = hover(&twin, &scene.marker_face(&from), scene.altitude);
        let mut ex = Executor::new(ExecutorConfig::for_scene(&scene), controller, start);
        let action = Action::MoveMarker {
            marker: 0,
            from,
            to: [from[0], from[1] + 1, from[2]],
        };
        ex.start(0, &action, &scene, &twin, 0.0);
        let floor = jaws_at(&twin, scene.marker_face(&from).z)
            + BlockGeometry::for_grid(&scene.grid).pin_height
            + REACQUIRE_CLEAR;
        let mut map = MarkerMap::new(&scene);
        let mut nav = Nav::new();
        let mut trace = Vec::new();
        let period = ex.controller.config.period;
        let mut t = 0.0;
        while t < seconds {
            nav.position = ex.goal().position;
            nav.mean_position = nav.position;
            nav.time = t;
            nav.last_fix = t;
            let fix = Estimate {
                time: t,
                position: nav.position,
                covariance: Matrix3::identity() * 1e-6,
                certainty,
                markers: vec![1],
            };
            let (_, status) = ex.tick(t, &nav, Some(&fix), &scene, &mut twin, &mut map);
            trace.push((t, ex.goal().position.z, ex.phase()));
            if let Status::Done(outcome) = status {
                return (trace, Some(outcome), floor);
            }
            t += period;
        }
        (trace, None, floor)
    }

    fn settle_heights(trace: &[(f64, f64, Phase)]) -> Vec<(f64, f64)> {
        trace
            .iter()
            .filter(|s| s.2 == Phase::Settle)
            .map(|s| (s.0, s.1))
            .collect()
    }

    #[test]
    fn certain_over_its_goal_the_vehicle_plunges_from_where_it_settled() {
        let (trace, _, _) = pickup(0.99, 30.0);
        let settle = settle_heights(&trace);
        assert!(!settle.is_empty());
        let z0 = settle[0].1;
        assert!(settle.iter().all(|s| s.1 == z0), "the goal stays put");
        // The settle time (1 s), then down.
        let settled = settle.last().unwrap().0 - settle[0].0;
        assert!((0.9..1.2).contains(&settled), "{settled}");
        assert!(trace.iter().any(|s| s.2 == Phase::Plunge));
    }

    #[test]
    fn short_of_certainty_over_its_goal_the_vehicle_comes_down_a_little_then_gives_up() {
        let (trace, outcome, floor) = pickup(0.5, 400.0);
        let settle = settle_heights(&trace);
        let z0 = settle[0].1;
        // The jaws hang 0.1 m above the plate's face at the working
        // altitude: 4 cm to come down before the clearance, in steps of a
        // centimetre, the first after the re-acquisition wait, each after
        // the vehicle has held the step before that long.
        assert!((z0 - floor - 0.04).abs() < 0.002, "{}", z0 - floor);
        let mut steps: Vec<(f64, f64)> = Vec::new();
        for w in settle.windows(2) {
            if w[1].1 < w[0].1 {
                steps.push((w[1].0, w[0].1 - w[1].1));
            }
        }
        assert_eq!(steps.len(), 4, "{steps:?}");
        assert!(steps.iter().all(|s| s.1 <= REACQUIRE_STEP + 1e-9));
        assert!(steps[0].0 - settle[0].0 >= REACQUIRE_WAIT);
        for w in steps.windows(2) {
            assert!(w[1].0 - w[0].0 >= REACQUIRE_WAIT - 1e-9, "{steps:?}");
        }
        // Down to the clearance and no further, and never a plunge.
        let lowest = settle.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
        assert!((lowest - floor).abs() < 1e-9, "{lowest} {floor}");
        assert!(!trace.iter().any(|s| s.2 == Phase::Plunge));
        let outcome = outcome.expect("the action ends");
        assert!(!outcome.success);
        let why = outcome.reason.unwrap();
        assert!(why.contains("certainty never reached"), "{why}");
    }
}
