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

mod route;
mod steps;

use super::{Controller, Goal, Nav};
use crate::localization::{Estimate, MarkerMap};
use crate::physics::{BlockGeometry, BlockId, BodyKind, PlacementError, Twin, Wrench};
use crate::planning::{Action, World};
use crate::scene::{Cell, Scene};
use nalgebra::Vector3;
use std::collections::VecDeque;
use steps::{Period, Step};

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
    /// How far below the seated height the release plunge aims (m): a
    /// positive press pushes the load down the cones while the gripper
    /// opens (the authors' "plunge while the gripper works"); the default,
    /// −0.01, stops 1 cm over the seat and lets the load drop onto it, so
    /// that a load on its pin is not jammed in its socket by the
    /// vehicle's heave. (Held 1.2 s into the opening, a plate can still be
    /// tipped by that heave: see the five-seed test at twice realistic
    /// noise.)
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
    /// Retries an action may take (a missed grasp, a load that did not
    /// seat) before it fails.
    pub max_retries: usize,
    /// A load brought down onto its seat is sitting on something, not on
    /// its pin, when the vehicle comes to rest this much above the height
    /// at which the load is seated (m): half a pin's height (a socket's rim
    /// on a pin's tip holds the load up by the whole of it; a load on its
    /// pin hangs the press above, 1 cm) (`Step::Seat`).
    pub seat_margin: f64,
    /// Feel for a block after letting it go (`Step::Feel`).
    pub feel: bool,
    /// Hold while the fix is lost (the authors' rule) or a sensor the
    /// vehicle relies on is faulted (`Nav::sensor_fault`); off, the
    /// vehicle goes on on what it last believed (to measure what holding
    /// is worth).
    pub hold: bool,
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
            max_retries: 3,
            seat_margin: 0.5 * BlockGeometry::for_grid(&scene.grid).pin_height,
            feel: true,
            hold: true,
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
    /// Holding without a fix (the authors' rule), or a sensor faulted.
    Hold,
    /// Keeping station over a goal with nothing to do (a hover mission).
    Station,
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
    /// What the vehicle tried again, and why.
    pub retries: Vec<Retry>,
    /// The block or plate let go, in the twin.
    #[serde(skip)]
    pub body: Option<BlockId>,
}

/// What made the vehicle try a step of an action again; each is sensed,
/// never read from the truth.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RetryCause {
    /// The gripper closed fully on nothing: its jaws met no handle (a
    /// gripper knows its own closure and whether it closed on a load).
    GraspMissed,
    /// A block handed over was not held when the jaws had closed.
    HandoverMissed,
    /// Brought down onto its seat, the load stood higher than a load on
    /// its pin does (the depth sensor): the socket sits on something. The
    /// load is still held: up, settle, down again.
    NotSeated,
    /// A plate taken off centre would not come up off its pin: the
    /// vehicle, thrusting up, stayed where it was (the depth sensor).
    /// Open, and the grasp again.
    Stuck,
    /// Felt for after it was let go (the jaws closed on it again), the
    /// block stood higher than a seated one (the depth sensor), or was
    /// found only a pin's height up: it was pushed off its pin. Taken up
    /// and put down again.
    Unseated,
    /// Felt for after it was let go, the block was under the jaws neither
    /// where it was let go nor a pin's height up: the vehicle is not where
    /// it believes, or the block was pushed off its pin. Open, up, settle
    /// over the slot again, down, and probe with the jaws at the seat and
    /// on a ring around it (`Step::Probe`).
    NotFelt,
}

/// One retry: its cause in words, when it was sensed, and the seconds it
/// cost (until the retried step was done, or the next retry began).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Retry {
    pub cause: RetryCause,
    pub reason: String,
    pub time: f64,
    pub cost: f64,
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
    /// The jaws took what they hold by its handle where it stood on its
    /// pin, and the vehicle has not yet risen with it.
    moored: bool,
    hold_since: Option<f64>,
    hold_origin: Option<Vector3<f64>>,
    markers_sum: u64,
    /// Whether the running primitive has had its first period.
    step_begun: bool,
    /// The vehicle's record of the build, in order: the cells it has
    /// seated blocks in (`true`) and taken blocks up from (`false`).
    changes: Vec<(Cell, bool)>,
    /// The running action's ways back: the steps that take it from a
    /// missed grasp (or hand-over) to a fresh one, and from a load that
    /// did not seat to a fresh press.
    regrasp: Vec<Step>,
    reseat: Vec<Step>,
    /// The steps from a block felt off its pin after it was let go (and
    /// taken again) to a fresh drop.
    refeel: Vec<Step>,
    /// Found beside its pin by a probe: up clear, level, and down again.
    relift: Vec<Step>,
    /// Felt for and not found: up, settle, down, and probe with the jaws
    /// at the seat and around it.
    refind: Vec<Step>,
    /// Whether what the jaws hold rests on its seat (`Step::SetDown`), so
    /// that the vehicle does not carry its weight.
    resting: bool,
    /// The steps from a load that will not come up off its pin to a
    /// fresh grasp (a pickup only; empty otherwise), and where the
    /// running ascent began (the believed height).
    unstick: Vec<Step>,
    ascent_from: f64,
}

/// The result of one control period.
pub enum Status {
    Running,
    Done(Box<ActionOutcome>),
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
            moored: false,
            hold_since: None,
            hold_origin: None,
            markers_sum: 0,
            step_begun: false,
            changes: Vec::new(),
            regrasp: Vec::new(),
            reseat: Vec::new(),
            refeel: Vec::new(),
            refind: Vec::new(),
            relift: Vec::new(),
            resting: false,
            unstick: Vec::new(),
            ascent_from: 0.0,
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

    /// Where the running action goes from here: the goals of its transits,
    /// settles and probes still to come, in order (the vehicle's centre,
    /// world frame). Empty between actions.
    pub fn waypoints(&self) -> Vec<Vector3<f64>> {
        self.steps
            .iter()
            .filter_map(|s| match s {
                Step::Transit { goal, .. } | Step::Settle { goal, .. } => Some(*goal),
                Step::Probe { goal, .. } => Some(*goal),
                _ => None,
            })
            .collect()
    }

    /// Keeps station at `position` (a hover mission).
    pub fn hold_at(&mut self, position: Vector3<f64>) {
        self.goal.position = position;
        self.phase = Phase::Station;
    }

    /// Starts action `index` at time `now`; a marker is taken from where
    /// `map` has it (its cell's face, or where it was re-surveyed).
    pub fn start(
        &mut self,
        index: usize,
        action: &Action,
        scene: &Scene,
        twin: &Twin,
        map: &MarkerMap,
        now: f64,
    ) {
        let g = BlockGeometry::for_grid(&scene.grid);
        let alt = scene.altitude;
        let layer = scene.grid.layer;
        let mut steps = VecDeque::new();
        self.unstick.clear();
        // The heading it comes down on the load at (0 but where the plan
        // says: the authors' plans give a yaw at each end), and, once it
        // has lifted the load, the heading it carries it at.
        self.goal.yaw = action.headings()[0];
        let turn = |steps: &mut VecDeque<Step>, yaw: &Option<[f64; 2]>| {
            if let Some(y) = yaw {
                steps.push_back(Step::Heading(y[1]));
            }
        };
        match action {
            Action::MoveMarker {
                marker,
                from,
                to,
                yaw,
            } => {
                let face = map
                    .faces
                    .get(*marker)
                    .copied()
                    .flatten()
                    .unwrap_or_else(|| scene.marker_face(from));
                let uncertainty = map.uncertainty.get(*marker).copied().flatten();
                let over = hover(twin, &face, alt);
                // The marker stops localizing once the jaws start to take
                // it: from then on it moves with them. A grasp that closed
                // on nothing puts it back in the map where it was.
                self.take(
                    &mut steps,
                    over,
                    jaws_at(twin, face.z),
                    &[Step::Mask(*marker)],
                    &[Step::Unmask(*marker, *from, face, uncertainty)],
                    &[],
                );
                turn(&mut steps, yaw);
                let dest = hover(twin, &scene.marker_face(to), alt);
                arrive(&mut steps, Some(over), dest);
                let seat = to[2] as f64 * layer + g.plate_top(scene.plate_height);
                self.release(
                    &mut steps,
                    jaws_at(twin, seat),
                    dest,
                    Some(*marker),
                    *to,
                    None,
                );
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
                // A block the jaws did not take: open, and another one.
                self.regrasp = vec![
                    Step::Gripper {
                        close: false,
                        until: None,
                    },
                    Step::Handover { until: None },
                    Step::Resumed,
                ];
                steps.push_back(Step::Trim { until: None });
                steps.push_back(Step::Plunge {
                    z: over.z,
                    bottom: None,
                });
                steps.push_back(Step::settle(over));
                let seat = slot[2] as f64 * layer + g.height + g.pin_height;
                let feel = self.feel_for(&g);
                self.release(&mut steps, jaws_at(twin, seat), over, None, *slot, feel);
            }
            Action::MoveBlock { from, to, yaw } => {
                // Taken by the pin on its top, as the jaws take a handed
                // block, carried over the `to` column and let go there as
                // a handed block is; the believed world has it no more
                // once the jaws hold it.
                let top = |c: &Cell| scene.slot_center(c) + Vector3::new(0.0, 0.0, 0.5 * layer);
                let over = hover(twin, &top(from), alt);
                let grip = jaws_at(twin, from[2] as f64 * layer + g.height + g.pin_height);
                self.take(&mut steps, over, grip, &[], &[], &[Step::Took(*from)]);
                turn(&mut steps, yaw);
                let dest = hover(twin, &top(to), alt);
                arrive(&mut steps, Some(over), dest);
                let seat = to[2] as f64 * layer + g.height + g.pin_height;
                let feel = self.feel_for(&g);
                self.release(&mut steps, jaws_at(twin, seat), dest, None, *to, feel);
            }
        }
        self.steps = steps;
        self.started = now;
        self.step_started = now;
        self.step_begun = false;
        self.resting = false;
        self.moored = false;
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
            retries: Vec::new(),
            body: None,
        });
    }

    /// The start of a move: to `over` and down until the jaws are at
    /// `grip`, then `before` (the marker masked), the jaws closed, and
    /// `after` (the block struck from the believed world); then the
    /// ballast trimmed for the load and up. The ways back: a grasp that
    /// closed on nothing opens, undoes `before` (`undo`), goes up, settles
    /// and comes down again; a load that will not come off its pin (taken
    /// off centre, its socket binds) is let go, the ballast trimmed back,
    /// and taken again from a fresh settle, then up.
    fn take(
        &mut self,
        steps: &mut VecDeque<Step>,
        over: Vector3<f64>,
        grip: f64,
        before: &[Step],
        undo: &[Step],
        after: &[Step],
    ) {
        let close = Step::Gripper {
            close: true,
            until: None,
        };
        let down = Step::Plunge {
            z: grip,
            bottom: None,
        };
        arrive(steps, None, over);
        steps.push_back(down.clone());
        steps.extend(before.iter().cloned());
        steps.push_back(close.clone());
        self.regrasp = [
            &[Step::Gripper {
                close: false,
                until: None,
            }][..],
            undo,
            &[
                Step::Plunge {
                    z: over.z,
                    bottom: None,
                },
                Step::settle(over),
                down,
            ],
            before,
            &[close, Step::Resumed],
        ]
        .concat();
        steps.extend(after.iter().cloned());
        let lift = [
            Step::Trim { until: None },
            Step::Plunge {
                z: over.z,
                bottom: None,
            },
        ];
        self.unstick = [
            &self.regrasp[..1],
            &lift[..1],
            &self.regrasp[1..],
            &lift[..],
        ]
        .concat();
        steps.extend(lift);
    }

    /// Where a block let go is felt for (`BlockGeometry::knocked_handle`),
    /// if the vehicle feels for it.
    fn feel_for(&self, g: &BlockGeometry) -> Option<(f64, f64, f64)> {
        self.config.feel.then(|| {
            let (out, up) = g.knocked_handle();
            (out, up, g.height + g.pin_height + 0.02)
        })
    }

    /// The end of every action: down from `over` until the load's jaws
    /// are at `seated_jaws` (less the press), check that the load is on
    /// its pin, open the gripper while holding, trim back, up to where it
    /// came down from, verify what was let go against `slot`. With `feel`
    /// (where a knocked block's handle rests: `BlockGeometry::
    /// knocked_handle`), a block let go is felt for before the vehicle
    /// leaves (`Step::Feel`):
    /// jaws opened to let it go, closed on it again, and the seat judged
    /// once more; one knocked off its pin meanwhile is taken up and put
    /// down again.
    fn release(
        &mut self,
        steps: &mut VecDeque<Step>,
        seated_jaws: f64,
        over: Vector3<f64>,
        marker: Option<usize>,
        slot: Cell,
        feel: Option<(f64, f64, f64)>,
    ) {
        let z = seated_jaws - self.config.press;
        steps.push_back(Step::Plunge { z, bottom: None });
        steps.push_back(Step::Seat {
            z: seated_jaws,
            felt: false,
        });
        let felt = [
            Step::SetDown {
                z: seated_jaws,
                until: None,
            },
            Step::LetGo { until: None },
            Step::Feel {
                z: seated_jaws,
                until: None,
                rose: false,
            },
            Step::Seat {
                z: seated_jaws,
                felt: true,
            },
        ];
        // Not on its pin: up with the load, settle over the slot again,
        // down, and check again.
        self.reseat = vec![
            Step::Plunge {
                z: over.z,
                bottom: None,
            },
            Step::settle(over),
            Step::Plunge { z, bottom: None },
            Step::Seat {
                z: seated_jaws,
                felt: false,
            },
            Step::Resumed,
        ];
        if let Some((out, up, clear)) = feel {
            steps.extend(felt.iter().cloned());
            // Felt off its pin after letting go: the ballast back for the
            // load, the same way back, then let go and feel again.
            self.refeel = [
                &[Step::Trim { until: None }][..],
                &self.reseat[..],
                &felt[..],
            ]
            .concat();
            // Found beside its pin, taken leaning: up its own height and
            // more, where the jaws draw it level clear of its neighbours,
            // then the same way down.
            self.relift = [
                &[
                    Step::Trim { until: None },
                    Step::Plunge {
                        z: over.z + clear,
                        bottom: None,
                    },
                ][..],
                &self.reseat[..],
                &felt[..],
            ]
            .concat();
            // Felt for and not found: from over the slot again, the jaws
            // close at the seat, then around it where a knocked block lies.
            let mut refind = vec![
                Step::LetGo { until: None },
                Step::Plunge {
                    z: over.z,
                    bottom: None,
                },
                Step::settle(over),
                Step::Plunge {
                    z: seated_jaws,
                    bottom: None,
                },
                Step::Probe {
                    goal: Vector3::new(over.x, over.y, seated_jaws),
                    until: None,
                    ring: false,
                    last: false,
                },
            ];
            for k in 0..steps::PROBES {
                let a = std::f64::consts::TAU * k as f64 / steps::PROBES as f64;
                refind.push(Step::LetGo { until: None });
                refind.push(Step::Probe {
                    goal: Vector3::new(
                        over.x + out * a.cos(),
                        over.y + out * a.sin(),
                        seated_jaws + up,
                    ),
                    until: None,
                    ring: true,
                    last: k + 1 == steps::PROBES,
                });
            }
            refind.push(Step::Resumed);
            self.refind = refind;
        } else {
            self.refeel = self.reseat.clone();
        }
        let back_z = over.z;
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

    /// Whether the load the jaws hold rests on its seat: the vehicle's
    /// heave feed-forward is then nothing (the seat takes what the
    /// ballast does not hold up).
    pub fn load_rests(&self) -> bool {
        self.resting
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
        Status::Done(Box::new(o))
    }

    fn next_step(&mut self, now: f64) {
        self.steps.pop_front();
        self.step_started = now;
        self.step_begun = false;
    }

    /// The running step went wrong in a way a real vehicle tries again:
    /// `again` replaces it (and then the action goes on as planned), once
    /// more than the retries allowed so far, or the action fails.
    fn retry(&mut self, now: f64, cause: RetryCause, reason: &str, again: Vec<Step>) -> Status {
        self.close_retry(now);
        let Some(o) = self.outcome.as_mut() else {
            return Status::Running;
        };
        if o.retries.len() >= self.config.max_retries {
            let n = o.retries.len();
            return self.finish(now, Some(format!("{reason} (after {n} retries)")));
        }
        o.retries.push(Retry {
            cause,
            reason: reason.to_string(),
            time: now,
            cost: 0.0,
        });
        self.steps.pop_front();
        for step in again.into_iter().rev() {
            self.steps.push_front(step);
        }
        self.step_started = now;
        self.step_begun = false;
        Status::Running
    }

    /// The retried step is done: what the last retry cost.
    fn resumed(&mut self, now: f64) {
        self.close_retry(now);
        self.next_step(now);
    }

    /// The last retry's cost, from when it was sensed until `now`, unless
    /// it has one already.
    fn close_retry(&mut self, now: f64) {
        if let Some(last) = self.outcome.as_mut().and_then(|o| o.retries.last_mut())
            && last.cost == 0.0
        {
            last.cost = now - last.time;
        }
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
            Step::Plunge { .. }
                | Step::Gripper { .. }
                | Step::Handover { .. }
                | Step::Trim { .. }
                | Step::Seat { .. }
                | Step::LetGo { .. }
                | Step::SetDown { .. }
                | Step::Feel { .. }
                | Step::Probe { .. }
                | Step::Mask(_)
                | Step::Unmask(..)
                | Step::Resumed
        );
        // The gripper's and the ballast's work under way goes on whatever
        // a sensor does; none begins while one is out (a load taken on or
        // let go is a change of weight the heave, open-loop without the
        // depth sensor, would not see), and everything that moves the
        // vehicle waits.
        let waits = match step {
            Step::Gripper { until, .. }
            | Step::Handover { until }
            | Step::Trim { until }
            | Step::LetGo { until }
            | Step::SetDown { until, .. } => until.is_some(),
            _ => false,
        };
        let sensor_out = nav.sensor_fault.is_some() && !waits;
        // The authors' rule: no fix for 2 s, stop and hold.
        let lost = !blind_ok && nav.fix_age() > self.config.fix_timeout;
        if self.config.hold && (sensor_out || lost) {
            let since = *self.hold_since.get_or_insert(now);
            let origin = *self.hold_origin.get_or_insert(nav.position);
            self.phase = Phase::Hold;
            let rise = ((now - since - 10.0) * 0.02).clamp(0.0, 0.5);
            self.goal.position = origin + Vector3::new(0.0, 0.0, rise);
            if now - since > self.config.lost_timeout {
                let why = match &nav.sensor_fault {
                    Some(sensor) if sensor_out => format!(
                        "held {:.0} s with the {sensor} sensor faulted",
                        self.config.lost_timeout
                    ),
                    _ => format!("lost: no marker fix for {:.0} s", self.config.lost_timeout),
                };
                return self.finish(now, Some(why));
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
        let period = Period {
            now,
            elapsed,
            nav,
            estimate,
            scene,
        };
        let status = self.run_step(step, &period, twin, map);
        if first && self.outcome.is_some() {
            self.step_begun = true;
        }
        status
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
        for &(cell, placed) in &self.changes {
            if placed {
                world.place(cell);
            } else {
                world.unplace(cell);
            }
        }
        world
    }

    /// The goal moved towards `target` no faster than the cruise speed
    /// allows, across and in height each (a carrot ahead of the believed
    /// position), so long transits do not saturate into overshoot, and a
    /// level crossing holds its height: one carrot along the whole
    /// difference asks for only the share of a height error that the way
    /// across has left (5 mm for a vehicle 5 cm low a metre out), and a
    /// loaded vehicle that sagged stayed low (seen: a block carried 5 cm
    /// under its cruise swept a plate off the wall).
    fn approach(&self, target: &Vector3<f64>, nav: &Nav) -> Vector3<f64> {
        let reach = 0.1;
        let across = target.xy() - nav.position.xy();
        let xy = if across.norm() <= reach {
            target.xy()
        } else {
            nav.position.xy() + across * (reach / across.norm())
        };
        let z = nav.position.z + (target.z - nav.position.z).clamp(-reach, reach);
        Vector3::new(xy.x, xy.y, z)
    }
}

#[cfg(test)]
mod tests {
    use super::steps::{REACQUIRE_CLEAR, REACQUIRE_STEP, REACQUIRE_WAIT};
    use super::*;
    use crate::control::ControllerConfig;
    use nalgebra::{Matrix3, UnitQuaternion};

    /// The bundled wall scene.
    fn wall_scene() -> Scene {
        Scene::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/wall.ron"))
            .expect("the bundled scene loads")
    }

    /// Marker 0's move one cell on in the wall scene, begun with the
    /// vehicle hovering over it: the scene, the twin (with marker 0's plate
    /// where it starts if `plate`), the executor and the marker map.
    fn marker_pickup(plate: bool) -> (Scene, Twin, Executor, MarkerMap) {
        let scene = wall_scene();
        let from = scene.markers[0].start;
        let mut twin = Twin::from_scene(&scene, Vector3::zeros());
        let face = scene.marker_face(&from);
        if plate {
            let base = face - Vector3::new(0.0, 0.0, scene.plate_height);
            twin.spawn_marker(&scene.grid, base, scene.plate_height, 0);
        }
        let start = hover(&twin, &face, scene.altitude);
        twin.place_vehicle(&start, &UnitQuaternion::identity());
        let controller = Controller::new(ControllerConfig::default(), &twin.thrusters);
        let mut ex = Executor::new(ExecutorConfig::for_scene(&scene), controller, start);
        let action = Action::MoveMarker {
            marker: 0,
            from,
            to: [from[0], from[1] + 1, from[2]],
            yaw: None,
        };
        let map = MarkerMap::new(&scene);
        ex.start(0, &action, &scene, &twin, &map, 0.0);
        (scene, twin, ex, map)
    }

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
        let (scene, mut twin, mut ex, mut map) = marker_pickup(false);
        let from = scene.markers[0].start;
        let floor = jaws_at(&twin, scene.marker_face(&from).z)
            + BlockGeometry::for_grid(&scene.grid).pin_height
            + REACQUIRE_CLEAR;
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
                return (trace, Some(*outcome), floor);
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
        // The first settle (a missed grasp settles again: see below).
        let first: Vec<(f64, f64, Phase)> = trace
            .iter()
            .copied()
            .skip_while(|s| s.2 != Phase::Settle)
            .take_while(|s| s.2 == Phase::Settle)
            .collect();
        let settle = settle_heights(&first);
        assert!(!settle.is_empty());
        let z0 = settle[0].1;
        assert!(settle.iter().all(|s| s.1 == z0), "the goal stays put");
        // The settle time (1 s), then down.
        let settled = settle.last().unwrap().0 - settle[0].0;
        assert!((0.9..1.2).contains(&settled), "{settled}");
        assert!(trace.iter().any(|s| s.2 == Phase::Plunge));
    }

    /// The twin is never stepped in `pickup`: its gripper never closes on
    /// the plate, as if every grasp missed.
    #[test]
    fn a_grasp_that_closes_on_nothing_is_tried_again_from_a_fresh_settle_a_bounded_number_of_times()
    {
        let (trace, outcome, _) = pickup(0.99, 400.0);
        let outcome = outcome.expect("the action ends");
        assert!(!outcome.success);
        let why = outcome.reason.clone().unwrap();
        assert_eq!(why, "the gripper closed on nothing (after 3 retries)");
        assert_eq!(outcome.retries.len(), 3);
        for (k, r) in outcome.retries.iter().enumerate() {
            assert_eq!(r.cause, RetryCause::GraspMissed);
            // Open, up, settle, down, close: the gripper's time twice and
            // more.
            assert!(r.cost > 2.0 * 3.0, "retry {k}: {r:?}");
        }
        // Each attempt: settle, plunge, grasp; between them the jaws open
        // and the vehicle goes back up to where it settled.
        let mut phases: Vec<Phase> = trace.iter().map(|s| s.2).collect();
        phases.dedup();
        let from_grasp: Vec<Phase> = phases
            .iter()
            .copied()
            .skip_while(|p| *p != Phase::Grasp)
            .collect();
        let attempt = [
            Phase::Grasp,
            Phase::Release,
            Phase::Ascend,
            Phase::Settle,
            Phase::Plunge,
        ];
        for k in 0..3 {
            assert_eq!(from_grasp[5 * k..5 * k + 5], attempt, "{phases:?}");
        }
        assert_eq!(from_grasp[15], Phase::Grasp);
        let settle = settle_heights(&trace);
        let heights: Vec<f64> = settle.iter().map(|s| s.1).collect();
        assert!(
            heights.iter().all(|z| (z - heights[0]).abs() < 1e-9),
            "each settle where the first was"
        );
    }

    /// A plate that will not come up, whatever binds it: the pickup on
    /// the wall scene with the twin's gripper really closing on the plate
    /// (the vehicle put where the belief is, the twin stepped), and the
    /// belief never rising above where the jaws closed. The vehicle lets
    /// go, goes back up, settles and takes it again, three times, then
    /// gives up saying why.
    #[test]
    fn a_load_that_will_not_come_up_is_let_go_and_taken_again_a_bounded_number_of_times() {
        let (scene, mut twin, mut ex, mut map) = marker_pickup(true);
        let period = ex.controller.config.period;
        let steps = (period / twin.dt).round() as usize;
        let (mut nav, mut t) = (Nav::new(), 0.0);
        let mut bound_at: Option<f64> = None;
        let mut phases = Vec::new();
        let outcome = loop {
            assert!(t < 600.0, "the action never ended: {phases:?}");
            nav.position = ex.goal().position;
            if let Some(z) = bound_at {
                nav.position.z = nav.position.z.min(z);
            }
            nav.mean_position = nav.position;
            nav.time = t;
            nav.last_fix = t;
            twin.place_vehicle(&nav.position, &UnitQuaternion::identity());
            twin.set_vehicle_velocity(&Vector3::zeros(), &Vector3::zeros());
            for _ in 0..steps {
                twin.step();
            }
            bound_at = match (twin.held(), bound_at) {
                (Some(_), None) => Some(nav.position.z),
                (None, _) => None,
                (Some(_), held) => held,
            };
            let fix = Estimate {
                time: t,
                position: nav.position,
                covariance: Matrix3::identity() * 1e-6,
                certainty: 0.99,
                markers: vec![1],
            };
            let (_, status) = ex.tick(t, &nav, Some(&fix), &scene, &mut twin, &mut map);
            if phases.last() != Some(&ex.phase()) {
                phases.push(ex.phase());
            }
            if let Status::Done(outcome) = status {
                break *outcome;
            }
            t += period;
        };
        assert!(!outcome.success);
        let why = outcome.reason.clone().unwrap();
        assert!(
            why.starts_with("the load would not come up: ") && why.ends_with("(after 3 retries)"),
            "{why}"
        );
        assert_eq!(outcome.retries.len(), 3);
        assert!(outcome.retries.iter().all(|r| r.cause == RetryCause::Stuck));
        // Four takes: each time the jaws close on the plate and the ascent
        // stalls; after each of the first three the jaws open and the
        // vehicle settles over it again.
        let attempt = [
            Phase::Settle,
            Phase::Plunge,
            Phase::Grasp,
            Phase::Trim,
            Phase::Ascend,
        ];
        let takes: Vec<&[Phase]> = phases.split(|p| *p == Phase::Release).collect();
        assert_eq!(takes.len(), 4, "{phases:?}");
        let (last, first) = takes.split_last().expect("four takes");
        assert!(first.iter().all(|t| t.ends_with(&attempt)), "{phases:?}");
        assert_eq!(last.last(), Some(&Phase::Idle), "{phases:?}");
        assert!(last[..last.len() - 1].ends_with(&attempt), "{phases:?}");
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

    /// A crossing's carrot runs ahead no faster across than in height,
    /// each on its own: a vehicle 5 cm under its cruise a metre from the end
    /// of the leg is asked for the whole 5 cm at once (one carrot along the
    /// whole difference asked for 5 mm), and more than a carrot's reach
    /// low, for the reach.
    #[test]
    fn a_crossing_that_sagged_is_asked_for_its_whole_height_back() {
        let scene = wall_scene();
        let twin = Twin::from_scene(&scene, Vector3::zeros());
        let controller = Controller::new(ControllerConfig::default(), &twin.thrusters);
        let ex = Executor::new(
            ExecutorConfig::for_scene(&scene),
            controller,
            Vector3::zeros(),
        );
        let mut nav = Nav::new();
        nav.position = Vector3::new(0.4, -0.4, 1.37);
        let target = Vector3::new(1.4, 0.0, 1.42);
        let carrot = ex.approach(&target, &nav);
        assert!((carrot.z - target.z).abs() < 1e-12, "{carrot}");
        let across = (carrot - nav.position).xy();
        assert!((across.norm() - 0.1).abs() < 1e-12, "{carrot}");
        assert!(
            across
                .normalize()
                .dot(&(target - nav.position).xy().normalize())
                > 1.0 - 1e-12
        );
        nav.position.z = 1.2;
        assert!((ex.approach(&target, &nav).z - 1.3).abs() < 1e-12);
        // Within reach each way: the target itself.
        nav.position = target + Vector3::new(0.06, -0.05, 0.08);
        assert_eq!(ex.approach(&target, &nav), target);
    }

    /// A loaded crossing's way down (`funnel`): the load stays a layer over
    /// the hover point, where it clears the slot's neighbours, until the
    /// belief is over the goal within half the 20.5 mm gap between
    /// neighbouring blocks; no higher than the crossing itself.
    #[test]
    fn a_load_comes_down_among_the_neighbours_only_once_over_its_goal() {
        let scene = wall_scene();
        let goal = Vector3::new(1.23, 0.41, 0.957);
        let cruise = goal.z + 0.3;
        let at = |dx: f64, dy: f64, cruise: f64| {
            let mut nav = Nav::new();
            nav.mean_position = goal + Vector3::new(dx, dy, 0.25);
            nav.position = nav.mean_position;
            let c = Period {
                now: 0.0,
                elapsed: 0.0,
                nav: &nav,
                estimate: None,
                scene: &scene,
            };
            steps::funnel(&c, &goal, cruise)
        };
        let gap = 0.1 * scene.grid.pitch;
        assert!((gap - 0.0205).abs() < 1e-9);
        // 5 cm off (the goal tolerance that ends a crossing): held a layer up.
        let held = at(0.0, 0.05, cruise);
        assert_eq!(held.xy(), goal.xy());
        assert!(
            (held.z - (goal.z + scene.grid.layer)).abs() < 1e-12,
            "{held}"
        );
        // Off diagonally by more than half the gap: still held.
        assert!(at(0.008, 0.008, cruise).z > goal.z);
        // Within half the gap: down onto the goal.
        assert_eq!(at(0.007, -0.006, cruise), goal);
        // A crossing lower than a layer up holds at its own height.
        let low = goal.z + 0.1;
        assert!((at(0.05, 0.0, low).z - low).abs() < 1e-12);
    }
}
