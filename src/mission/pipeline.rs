//! `Mission`: the closed loop as a pipeline the caller steps, one control
//! tick at a time (as rapier's `PhysicsPipeline::step`). Each physics step
//! the twin advances; each camera tick the source exposes a frame, and a
//! camera latency later the localizer fuses the markers made out in it;
//! each control period the executor (or the caller, driving by hand)
//! commands the thrusters through the control noise. See ARCHITECTURE.md,
//! "The loop".

use super::faults::{Injector, SensorWatch, ThrusterMonitor};
use super::observe::Observer;
use super::report::{ErrorStats, Report, Timing, describe, hover_stats};
use super::setup::{build_twin, hover_station, renderer_for, source_for};
use super::{Driver, MissionConfig, MissionError};
use crate::control::{
    ActionOutcome, Controller, ControllerConfig, Executor, ExecutorConfig, Goal, Nav, Phase, Status,
};
use crate::error::{Error, require_positive};
use crate::localization::{
    AttitudeSensor, DepthSensor, Estimate, Localizer, MarkerMap, MarkerWatch, Prior, Source,
    WatchEvent, gate,
};
use crate::physics::{BlockId, Twin, Wrench};
use crate::planning::{Action, Plan};
use crate::render::{Frame, RenderError, Renderer};
use crate::rng::{SimRng, gaussian, stream};
use crate::scene::{Cell, FaultKind, Scene};
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::VecDeque;
use std::time::Instant;

/// How far a velocity command's moving reference may run ahead of the
/// belief, m (the thrusters' limit reached, it waits).
const VELOCITY_REACH: f64 = 0.3;

/// The belief at an exposure witnesses that frame's readings at the gate
/// while the last fix is this fresh (s): after a longer gap the vehicle
/// may have drifted further than it knows.
const PRIOR_FRESH: f64 = 0.5;
/// How far the belief may be off beyond the last fix's covariance: a
/// floor (m) and what a speed error of this much (m/s) adds over the time
/// since (the α–β belief's velocity is good to a few cm/s).
const PRIOR_FLOOR: f64 = 0.005;
const PRIOR_SPEED: f64 = 0.05;

/// A rigid pose in the world frame (z up), and the velocity of its
/// origin (m/s, world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub position: Vector3<f64>,
    pub attitude: UnitQuaternion<f64>,
    pub velocity: Vector3<f64>,
}

/// Something that happened in a tick. As JSON (the Python module's
/// dictionaries), tagged by `event`: `{"event": "fix_lost"}`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// The executor started action `index`.
    ActionStarted {
        index: usize,
        action: Action,
    },
    /// An action ended, well or not (`outcome.success`).
    ActionFinished(ActionOutcome),
    /// No fix for the executor's fix timeout (2 s): the vehicle holds.
    FixLost,
    /// A fix arrived after a loss.
    FixRegained,
    /// Fault `index` of the mission (`Report::faults`) struck.
    FaultStruck {
        index: usize,
        fault: String,
    },
    /// The consistency gate left out these markers' readings (χ² each).
    Rejected {
        markers: Vec<(usize, f64)>,
    },
    /// A marker kept failing the gate: taken out of the map to be
    /// re-surveyed; and back in, `shift` m from where it was.
    MarkerMoved {
        marker: usize,
    },
    MarkerResurveyed {
        marker: usize,
        shift: f64,
    },
    /// The thrust allocation re-solved for the thrusters' health as the
    /// telemetry has it.
    Reallocated {
        health: Vec<f64>,
    },
    /// A sensor found frozen (`frozen`), or back.
    SensorFault {
        sensor: &'static str,
        frozen: bool,
    },
    /// The mission is over: every action done, the hover held, a failed
    /// action or the time limit.
    Finished {
        success: bool,
    },
}

/// What the caller commands in a manual mission, each control tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// A body-frame wrench (N, N·m: force x, y, z, torque x, y, z),
    /// allocated to the thrusters and passed through the control noise.
    Wrench(Wrench),
    /// A position (the vehicle's centre, world frame) and yaw for the
    /// built-in position controller.
    Setpoint { position: Vector3<f64>, yaw: f64 },
    /// A velocity (world frame, m/s) and yaw for the built-in controller:
    /// its goal a reference moving at that velocity from where the vehicle
    /// believed it was when the command began.
    Velocity { velocity: Vector3<f64>, yaw: f64 },
}

/// What one control tick did.
#[derive(Clone, Debug, PartialEq)]
pub struct Tick {
    /// Simulated time at the end of the tick, s.
    pub time: f64,
    /// The running action's index, if one runs.
    pub action: Option<usize>,
    pub phase: Phase,
    /// The vehicle's true pose and what it believes.
    pub truth: Pose,
    pub belief: Pose,
    /// The last fused estimate (its covariance and C*), if any yet.
    pub estimate: Option<Estimate>,
    /// What the depth sensor (the vehicle centre's height z, world frame,
    /// m) and the attitude sensor read at the last control step, faults
    /// put in included.
    pub depth: f64,
    pub attitude: UnitQuaternion<f64>,
    /// Markers in view and used in the last fix.
    pub markers_in_view: usize,
    /// The camera frame exposed in this tick, and the frame whose fix
    /// arrived in it (`Mission::frame` holds its image where the source
    /// renders).
    pub exposed: Option<u64>,
    pub fixed: Option<u64>,
    pub events: Vec<Event>,
}

/// A camera frame exposed whose fix has not arrived: what the vehicle and
/// the truth were then.
struct Exposure {
    frame: u64,
    time: f64,
    truth: Vector3<f64>,
    attitude: UnitQuaternion<f64>,
}

/// What the loop has counted so far, for the report.
#[derive(Default)]
struct Tally {
    ticks: u64,
    two: u64,
    two_used: u64,
    none: u64,
    errors: Vec<Vector3<f64>>,
    hover_single: Vec<(usize, Vector3<f64>)>,
    hover_fused: Vec<Vector3<f64>>,
    outcomes: Vec<ActionOutcome>,
    blocks: Vec<(BlockId, Cell)>,
    gate: super::report::GateStats,
    series: super::report::Series,
}

/// The vehicle's sensors and their belief.
struct Sensors {
    nav: Nav,
    attitude: AttitudeSensor,
    depth: DepthSensor,
    thrust_rng: SimRng,
    watch: SensorWatch,
    thrusters: ThrusterMonitor,
    /// The last control step's readings.
    depth_reading: f64,
    attitude_reading: UnitQuaternion<f64>,
    /// The true attitude at the last control step, from which the gyros'
    /// turn over the step is taken (`None` before the first).
    gyro_last: Option<UnitQuaternion<f64>>,
    /// The gyros' turn since the attitude sensor's reading last changed
    /// (body frame).
    turn_since_fresh: UnitQuaternion<f64>,
}

impl Sensors {
    fn new(noise: &super::ControlNoise, seed: u64, thrusters: usize) -> Sensors {
        Sensors {
            nav: Nav::new(),
            attitude: AttitudeSensor::new(
                noise.attitude,
                noise.attitude_bias,
                stream(seed, 0x6168_7273),
            ),
            depth: DepthSensor::new(noise.depth, stream(seed, 0x6465_7074)),
            thrust_rng: stream(seed, 0x7468_7275),
            watch: SensorWatch::default(),
            thrusters: ThrusterMonitor::new(thrusters),
            depth_reading: 0.0,
            attitude_reading: UnitQuaternion::identity(),
            gyro_last: None,
            turn_since_fresh: UnitQuaternion::identity(),
        }
    }
}

/// A mission in the twin, stepped by its caller.
pub struct Mission {
    scene: Scene,
    config: MissionConfig,
    latency: f64,
    actions: Vec<Action>,
    twin: Twin,
    source: Box<dyn Source + Send>,
    localizer: Localizer,
    map: MarkerMap,
    /// The gate's record of each marker, and the faults put in.
    watch: MarkerWatch,
    injector: Injector,
    /// When each marker was taken for moved, while it is surveyed.
    moved_at: Vec<Option<f64>>,
    sensors: Sensors,
    executor: Executor,
    /// Room for this many bodies in a renderer of this mission.
    capacity: usize,
    limit: f64,
    end_hover: Option<f64>,
    exposures: VecDeque<Exposure>,
    next_camera: f64,
    next_control: f64,
    frame: u64,
    current: usize,
    started_action: bool,
    failure: Option<String>,
    estimate: Option<Estimate>,
    in_view: usize,
    tally: Tally,
    command: Option<Command>,
    /// Where a velocity command's reference has got to.
    velocity_reference: Option<Vector3<f64>>,
    fix_lost: bool,
    /// When the fix was lost, and a sensor found frozen (for the faults'
    /// costs).
    lost_since: Option<f64>,
    frozen_since: Option<f64>,
    finished: bool,
    started: Instant,
    wall: Option<f64>,
}

impl Mission {
    /// A mission of `plan` (or the scene's own plan, or its hover) in the
    /// twin. Every check of the input comes before the renderer starts.
    pub fn new(
        scene: &Scene,
        plan: Option<&Plan>,
        config: &MissionConfig,
    ) -> Result<Mission, MissionError> {
        let started = Instant::now();
        require_positive("camera rate", config.camera_rate)?;
        let latency = config.latency()?;
        if let Some(t) = config.time_limit {
            require_positive("time limit", t)?;
        }
        let actions: Vec<Action> = match (config.driver, scene.hover, plan) {
            (Driver::Manual, _, _) | (_, Some(_), _) => Vec::new(),
            (_, None, Some(p)) => {
                crate::planning::check_start(scene)?;
                p.actions.clone()
            }
            (_, None, None) => crate::planning::plan(scene, scene.cluster_radius)?.actions,
        };
        let noise = &config.noise;
        let seed = config.seed;
        let mut twin = build_twin(scene, noise, seed);
        let capacity = twin.bodies().len() + actions.len() + 1;
        let source = source_for(scene, &twin, config, capacity)?;
        let (mount, body_from_camera) = twin.camera_mount();
        let localizer = Localizer::new(scene, mount, body_from_camera);
        let map = MarkerMap::new(scene);
        let thrusters = twin.thrusters.efficiency.len();
        let mut sensors = Sensors::new(noise, seed, thrusters);
        let controller = Controller::new(ControllerConfig::default(), &twin.thrusters);
        let (start, _) = twin.pose();
        let mut executor_config = ExecutorConfig::for_scene(scene);
        executor_config.feel = config.responses.feel;
        executor_config.hold = config.responses.hold;
        let mut executor = Executor::new(executor_config, controller, start);
        let mut faults = scene.faults.clone();
        for (k, f) in config.faults.iter().enumerate() {
            f.check(scene.markers.len(), thrusters)
                .map_err(|reason| Error::value("fault", f, format!("fault {}: {reason}", k + 1)))?;
            faults.push(f.clone());
        }
        let injector = Injector::new(faults, stream(seed, 0x6661_756c));
        if let Some(station) = hover_station(scene, &twin) {
            executor.hold_at(station);
        }
        // One step so the broad phase knows every body before the first look.
        twin.step();
        sensors.nav.position.z = twin.pose().0.z;
        sensors.nav.time = twin.time;
        let limit = config
            .time_limit
            .unwrap_or(300.0 + 300.0 * actions.len() as f64);
        let end_hover = match config.driver {
            Driver::Executor => scene.hover.map(|h| h + 5.0),
            Driver::Manual => None,
        };
        let now = twin.time;
        Ok(Mission {
            scene: scene.clone(),
            config: config.clone(),
            latency,
            actions,
            twin,
            source,
            localizer,
            map,
            watch: MarkerWatch::new(scene.markers.len()),
            injector,
            moved_at: vec![None; scene.markers.len()],
            sensors,
            executor,
            capacity,
            limit,
            end_hover,
            exposures: VecDeque::new(),
            next_camera: now,
            next_control: now,
            frame: 0,
            current: 0,
            started_action: false,
            failure: None,
            estimate: None,
            in_view: 0,
            tally: Tally {
                series: super::report::Series::new(),
                ..Default::default()
            },
            command: None,
            velocity_reference: None,
            fix_lost: false,
            lost_since: None,
            frozen_since: None,
            finished: false,
            started,
            wall: None,
        })
    }

    /// Advances one control tick.
    pub fn step(&mut self) -> Result<Tick, MissionError> {
        self.step_with(&mut [])
    }

    /// Advances one control tick, telling `observers` what happens.
    pub fn step_with(&mut self, observers: &mut [&mut dyn Observer]) -> Result<Tick, MissionError> {
        let mut tick = TickLog::default();
        if !self.finished {
            while !self.physics_step(observers, &mut tick)? && !self.finished {}
        }
        let tick = self.tick(tick);
        let error = self.last_fix_error();
        self.tally.series.sample(&tick, error);
        for o in observers.iter_mut() {
            o.tick(self, &tick)?;
        }
        let finished = tick
            .events
            .iter()
            .any(|e| matches!(e, Event::Finished { .. }));
        if finished && !observers.is_empty() {
            let report = self.report();
            for o in observers.iter_mut() {
                o.finished(self, &report)?;
            }
        }
        Ok(tick)
    }

    /// Runs to the end and reports.
    pub fn run(&mut self) -> Result<Report, MissionError> {
        self.run_with(&mut [])
    }

    /// Runs to the end, telling `observers`, and reports.
    pub fn run_with(
        &mut self,
        observers: &mut [&mut dyn Observer],
    ) -> Result<Report, MissionError> {
        while !self.finished {
            self.step_with(observers)?;
        }
        Ok(self.report())
    }

    /// Steps until simulated time `t` (or the end).
    pub fn run_until(
        &mut self,
        t: f64,
        observers: &mut [&mut dyn Observer],
    ) -> Result<(), MissionError> {
        while !self.finished && self.twin.time < t {
            self.step_with(observers)?;
        }
        Ok(())
    }

    /// Sets what a manual mission commands from the next control tick on
    /// (it stays until replaced). Without one the thrusters are idle.
    pub fn command(&mut self, command: Command) -> Result<(), Error> {
        if self.config.driver != Driver::Manual {
            return Err(Error::value(
                "command",
                format!("{command:?}"),
                "only a manual mission takes commands (Driver::Manual)",
            ));
        }
        let finite = match &command {
            Command::Wrench(w) => w.iter().all(|v| v.is_finite()),
            Command::Setpoint { position: v, yaw } | Command::Velocity { velocity: v, yaw } => {
                v.iter().all(|x| x.is_finite()) && yaw.is_finite()
            }
        };
        if !finite {
            return Err(Error::value(
                "command",
                format!("{command:?}"),
                "must be finite",
            ));
        }
        if !matches!(self.command, Some(Command::Velocity { .. })) {
            self.velocity_reference = None;
        }
        self.command = Some(command);
        Ok(())
    }

    /// One physics step of the loop; whether a control tick ran in it.
    fn physics_step(
        &mut self,
        observers: &mut [&mut dyn Observer],
        log: &mut TickLog,
    ) -> Result<bool, MissionError> {
        let now = self.twin.time;
        if !self.injector.is_empty() {
            let running = self.running_action();
            for k in self.injector.step(now, running, &mut self.twin) {
                log.events.push(Event::FaultStruck {
                    index: k,
                    fault: self.injector.fault(k).to_string(),
                });
            }
        }
        if now >= self.next_camera - 1e-9 {
            if self.injector.blackout(now) {
                self.next_camera += 1.0 / self.config.camera_rate;
            } else {
                self.expose(now, observers, log)?;
            }
        }
        while let Some(exposed) = self.exposures.front()
            && now >= exposed.time + self.latency - 1e-9
        {
            let exposed = self.exposures.pop_front().expect("an exposure is out");
            self.fix(now, &exposed, log)?;
            log.fixed = Some(exposed.frame);
            let image = self.source.frame();
            for o in observers.iter_mut() {
                o.fixed(self, exposed.frame, image)?;
            }
        }
        let control = now >= self.next_control - 1e-9;
        if control {
            self.control(now, log);
            if self.finished {
                return Ok(true);
            }
        }
        let done = match self.end_hover {
            Some(end) => now >= end,
            None => {
                self.config.driver == Driver::Executor
                    && self.current >= self.actions.len()
                    && !self.started_action
            }
        };
        if done {
            self.finish(log);
            return Ok(control);
        }
        if now > self.limit {
            if self.config.driver == Driver::Executor {
                self.failure = Some(format!(
                    "time limit: {:.0} s simulated with {} of {} actions done",
                    self.limit,
                    self.tally.outcomes.len(),
                    self.actions.len()
                ));
            }
            self.finish(log);
            return Ok(control);
        }
        self.twin.step();
        Ok(control)
    }

    /// A camera tick: the source exposes frame `self.frame`.
    fn expose(
        &mut self,
        now: f64,
        observers: &mut [&mut dyn Observer],
        log: &mut TickLog,
    ) -> Result<(), MissionError> {
        self.next_camera += 1.0 / self.config.camera_rate;
        self.source.expose(&self.twin, self.frame, now)?;
        let (truth, q) = self.twin.pose();
        let attitude = self.sensors.attitude.read(&q);
        let attitude = self.injector.attitude(attitude, now);
        self.exposures.push_back(Exposure {
            frame: self.frame,
            time: now,
            truth,
            attitude,
        });
        self.sensors.nav.expose(now);
        log.exposed = Some(self.frame);
        for o in observers.iter_mut() {
            o.exposed(self, self.frame)?;
        }
        self.frame += 1;
        Ok(())
    }

    /// An exposure's fix arrives: its markers read, gated and fused.
    fn fix(&mut self, now: f64, exposed: &Exposure, log: &mut TickLog) -> Result<(), RenderError> {
        let observations = self.source.process()?;
        let (observations, faked) = if self.injector.is_empty() {
            (observations, Vec::new())
        } else {
            self.injector.observations(observations, exposed.time)
        };
        let all = self
            .localizer
            .readings(&self.scene, &self.map, &observations, &exposed.attitude);
        // In view: the markers of the map decoded in the frame, whatever
        // the gate makes of them (what it leaves out, it counts).
        let seen = all.len();
        let readings = if self.config.responses.gate {
            self.gate(now, exposed, all, &faked, log)
        } else {
            all
        };
        self.in_view = seen;
        self.executor.camera_tick(seen);
        let tally = &mut self.tally;
        tally.ticks += 1;
        if seen >= 2 {
            tally.two += 1;
        }
        if readings.len() >= 2 {
            tally.two_used += 1;
        }
        let fused = self.localizer.fuse(exposed.time, &readings);
        self.sensors
            .nav
            .fix_exposed(fused.as_ref().map(|e| &e.position), now);
        let Some(e) = fused else {
            tally.none += 1;
            return Ok(());
        };
        tally.errors.push(e.position - exposed.truth);
        if let Some(h) = self.scene.hover
            && exposed.time > 5.0
            && exposed.time <= h + 5.0
        {
            for r in &readings {
                tally
                    .hover_single
                    .push((r.marker, r.reading.position - exposed.truth));
            }
            if readings.len() >= 2 {
                tally.hover_fused.push(e.position - exposed.truth);
            }
        }
        if self.config.responses.gate {
            let events = self.watch.survey(
                &observations,
                &e.position,
                &e.covariance,
                &exposed.attitude,
                &self.localizer,
                &self.scene,
                &mut self.map,
            );
            self.watched(now, events, log);
        }
        self.estimate = Some(e);
        Ok(())
    }

    /// The consistency gate on a fix's readings, against each other and
    /// the belief at the exposure while it is fresh; the watch on the
    /// markers that keep failing it.
    fn gate(
        &mut self,
        now: f64,
        exposed: &Exposure,
        readings: Vec<crate::localization::MarkerReading>,
        faked: &[usize],
        log: &mut TickLog,
    ) -> Vec<crate::localization::MarkerReading> {
        let nav = &self.sensors.nav;
        let prior = match (&self.estimate, nav.pending_exposure()) {
            (Some(last), Some(then)) if nav.fix_age() < PRIOR_FRESH => {
                let age = (exposed.time - last.time).max(0.0);
                let grow = PRIOR_FLOOR * PRIOR_FLOOR + (PRIOR_SPEED * age).powi(2);
                Some(Prior {
                    position: Vector3::new(then.x, then.y, last.position.z),
                    covariance: last.covariance + nalgebra::Matrix3::identity() * grow,
                })
            }
            _ => None,
        };
        let gated = gate(&readings, prior.as_ref(), self.localizer.attitude_sigma());
        let good = gated
            .rejected
            .iter()
            .filter(|(m, _)| !faked.contains(m) && self.marker_where_mapped(*m))
            .count();
        let stats = &mut self.tally.gate;
        stats.readings += readings.len() as u64;
        stats.rejected += gated.rejected.len() as u64;
        stats.rejected_good += good as u64;
        if !gated.rejected.is_empty() {
            for &(m, _) in &gated.rejected {
                let open = self.injector.open(now, |k| match k {
                    FaultKind::Displace { marker, .. } => *marker == m,
                    FaultKind::Phantom { marker, .. } => *marker == m,
                    FaultKind::Misread { reads_as, .. } => *reads_as == m,
                    _ => false,
                });
                for k in open {
                    self.injector
                        .detected(k, now, "the consistency gate (χ² of its reading)");
                }
            }
            log.events.push(Event::Rejected {
                markers: gated.rejected.clone(),
            });
        }
        let events = self.watch.gated(&gated, &mut self.map);
        self.watched(now, events, log);
        gated.kept
    }

    /// Whether marker `m`'s plate truly lies where the map has its face
    /// (within a centimetre sideways): its readings are then good ones.
    fn marker_where_mapped(&self, m: usize) -> bool {
        let (Some(face), Some(id)) = (self.map.faces[m], self.twin.marker_plate(m)) else {
            return false;
        };
        let (p, _) = self.twin.body_pose(id);
        (p.xy() - face.xy()).norm() < 0.01
    }

    /// What the marker watch did, into the faults' records and the events.
    fn watched(&mut self, now: f64, events: Vec<WatchEvent>, log: &mut TickLog) {
        for e in events {
            match e {
                WatchEvent::Moved { marker } => {
                    self.tally.gate.markers_moved += 1;
                    self.moved_at[marker] = Some(now);
                    for k in self.injector.open(
                        now,
                        |f| matches!(f, FaultKind::Displace { marker: m, .. } if *m == marker),
                    ) {
                        self.injector.detected(
                            k,
                            now,
                            "the consistency gate: marker taken for moved",
                        );
                    }
                    log.events.push(Event::MarkerMoved { marker });
                }
                WatchEvent::Resurveyed { marker, shift, .. } => {
                    self.tally.gate.markers_resurveyed += 1;
                    let since = self.moved_at[marker].take().unwrap_or(now);
                    for k in self.injector.open(
                        now,
                        |f| matches!(f, FaultKind::Displace { marker: m, .. } if *m == marker),
                    ) {
                        self.injector.recovered(k, now, now - since);
                    }
                    log.events.push(Event::MarkerResurveyed { marker, shift });
                }
            }
        }
    }

    /// A control tick: the sensors read, the executor (or the caller's
    /// command) gives a wrench, the thrusters take it through the noise.
    fn control(&mut self, now: f64, log: &mut TickLog) {
        let period = self.executor.controller.config.period;
        self.next_control += period;
        let (p, q) = self.twin.pose();
        let (_, rates) = self.twin.velocities();
        let s = &mut self.sensors;
        s.nav.predict(now);
        let depth = self.injector.depth(s.depth.read(p.z), now);
        let attitude = self.injector.attitude(s.attitude.read(&q), now);
        let repeated = attitude == s.attitude_reading;
        s.depth_reading = depth;
        s.attitude_reading = attitude;
        let depth_frozen = s.watch.depth(depth, s.depth.sigma > 0.0);
        let attitude_frozen = s.watch.attitude(&attitude, s.attitude.sigma > 0.0);
        if !depth_frozen {
            s.nav.depth(depth, period);
        }
        // The attitude believed: the sensor's reading carried on by the
        // gyros' turn since it last changed (body frame, q·Δq): nothing
        // while it reads afresh, and the whole turn while its output
        // repeats, as an AHRS's own filter carries it between corrections,
        // from the first repeat on (the freeze is found three repeats in).
        // The freeze is the AHRS's fused output repeating (a filter or a
        // driver fault); the IMU's gyro stream goes on. The turn is what a
        // rate-integrating IMU gives as its delta angle, sampled at a
        // kilohertz and integrated inside it (the rates at the control
        // step alone would alias the hull's fast wobble under a contact):
        // the twin's, exact. The Navigator's ICM-20602 (4 mdps/√Hz,
        // `ControlNoise::realistic`) would walk it by 4 mdps·√30 s ≈ 0.02°
        // over a 30 s freeze, a tenth of the AHRS's own 0.2° offset, which
        // the belief keeps from the last reading.
        let turn = s
            .gyro_last
            .map_or_else(UnitQuaternion::identity, |last| last.inverse() * q);
        s.gyro_last = Some(q);
        s.turn_since_fresh = if repeated {
            s.turn_since_fresh * turn
        } else {
            UnitQuaternion::identity()
        };
        s.nav.attitude(&(attitude * s.turn_since_fresh), &rates);
        let fault = match (depth_frozen, attitude_frozen) {
            (true, _) => Some("depth"),
            (_, true) => Some("attitude"),
            _ => None,
        };
        if fault != s.nav.sensor_fault {
            let (sensor, frozen) = match (fault, s.nav.sensor_fault) {
                (Some(f), _) => (f, true),
                (None, Some(f)) => (f, false),
                (None, None) => unreachable!("the fault changed"),
            };
            s.nav.sensor_fault = fault;
            log.events.push(Event::SensorFault { sensor, frozen });
            let name = match sensor {
                "depth" => crate::scene::SensorName::Depth,
                _ => crate::scene::SensorName::Attitude,
            };
            let open = self.injector.open(
                now,
                |k| matches!(k, FaultKind::Freeze { sensor, .. } if *sensor == name),
            );
            for k in open {
                if frozen {
                    self.injector
                        .detected(k, now, "the sensor repeated its reading exactly");
                    self.frozen_since = Some(now);
                } else {
                    let since = self.frozen_since.take().unwrap_or(now);
                    self.injector.recovered(k, now, now - since);
                }
            }
        }
        if !self.injector.is_empty() {
            self.injector.control(now, &mut self.twin);
        }
        // Never a fix since the start, for as long as a lost one is held.
        let wait = self.executor.config.lost_timeout;
        if self.config.driver == Driver::Executor && !self.sensors.nav.has_fix() && now > wait {
            let g = &self.tally.gate;
            let why = if g.readings > 0 && g.rejected == g.readings {
                format!(
                    "no marker fix in the first {wait:.0} s: the markers' {} readings all disagreed with each other (the consistency gate)",
                    g.readings
                )
            } else {
                format!("no marker fix in the first {wait:.0} s")
            };
            self.failure.get_or_insert(why);
            self.finish(log);
            return;
        }
        if self.config.driver == Driver::Executor
            && !self.started_action
            && self.current < self.actions.len()
            && self.sensors.nav.has_fix()
        {
            let action = &self.actions[self.current];
            self.executor.start(
                self.current,
                action,
                &self.scene,
                &self.twin,
                &self.map,
                now,
            );
            self.started_action = true;
            log.events.push(Event::ActionStarted {
                index: self.current,
                action: action.clone(),
            });
        }
        // The vehicle knows its ballast and what it carries: the net
        // weight left over is fed forward to the heave thrust. While a load
        // held in the jaws rests on its seat, the seat takes whatever the
        // ballast's surplus does not hold up (it passes there a little at a
        // time as the ballast is trimmed): nothing is fed forward, so the
        // jaws neither press the load harder nor lift it.
        let surplus = if self.executor.load_rests() {
            0.0
        } else {
            self.twin.ballast - self.twin.neutral_ballast() - self.twin.load_air()
        };
        self.executor.controller.heave_feedforward =
            -surplus * self.scene.water.density * crate::physics::GRAVITY;
        let (wrench, status) = match self.config.driver {
            Driver::Executor => self.executor.tick(
                now,
                &self.sensors.nav,
                self.estimate.as_ref(),
                &self.scene,
                &mut self.twin,
                &mut self.map,
            ),
            Driver::Manual => (self.manual_wrench(), Status::Running),
        };
        let noise = &self.config.noise;
        let rng = &mut self.sensors.thrust_rng;
        let command: Vec<f64> = self
            .twin
            .thrusters
            .allocate(&wrench)
            .into_iter()
            .map(|u| u * (1.0 + noise.thrust * gaussian(rng)) + noise.thrust_add * gaussian(rng))
            .collect();
        let t = &self.twin.thrusters;
        let telemetry = self.sensors.thrusters.tick(
            &t.thrust,
            &command,
            (t.max, t.min),
            t.time_constant,
            period,
        );
        self.twin.command_thrusters(command);
        if let Some(health) = telemetry {
            self.thrusters_changed(now, health, log);
        }
        self.sensors
            .nav
            .model_acceleration(&self.twin.hydro, &wrench);
        self.watch_fix(log);
        if let Status::Done(outcome) = status {
            self.action_done(*outcome, log);
        }
    }

    /// The thrusters' telemetry says their health changed: the allocation
    /// re-solved for it (where the responses allow), or the mission stops
    /// where those left cannot move the vehicle on every axis.
    fn thrusters_changed(&mut self, now: f64, health: Vec<f64>, log: &mut TickLog) {
        let open = self
            .injector
            .open(now, |k| matches!(k, FaultKind::Thruster { .. }));
        for &k in &open {
            self.injector
                .detected(k, now, "the thrusters' speed telemetry");
        }
        if !self.config.responses.reallocate {
            return;
        }
        match self.twin.thrusters.reallocate(&health) {
            Ok(()) => {
                for &k in &open {
                    self.injector.recovered(k, now, 0.0);
                }
                log.events.push(Event::Reallocated { health });
            }
            Err(why) => {
                if self.failure.is_none() {
                    self.failure = Some(format!("thrusters lost: {why}"));
                }
                self.finish(log);
            }
        }
    }

    /// The wrench of the caller's command.
    fn manual_wrench(&mut self) -> Wrench {
        match self.command {
            None => Wrench::zeros(),
            Some(Command::Wrench(w)) => w,
            Some(Command::Setpoint { position, yaw }) => {
                let nav = &self.sensors.nav;
                let seeing = nav.fix_age() < 0.5;
                self.executor
                    .controller
                    .wrench(nav, &Goal { position, yaw }, seeing)
            }
            Some(Command::Velocity { velocity, yaw }) => {
                // A reference that moves at the velocity asked for, held
                // within reach of the belief, and the position controller
                // on it, led by v·D/P so that the rate term does not brake.
                let nav = &self.sensors.nav;
                let c = &self.executor.controller.config;
                let reference = self.velocity_reference.get_or_insert(nav.position);
                *reference += velocity * c.period;
                let behind = *reference - nav.position;
                if behind.norm() > VELOCITY_REACH {
                    *reference = nav.position + behind * (VELOCITY_REACH / behind.norm());
                }
                let lead = Vector3::new(c.xy.d / c.xy.p, c.xy.d / c.xy.p, c.z.d / c.z.p);
                let position = *reference + velocity.component_mul(&lead);
                let seeing = nav.fix_age() < 0.5;
                self.executor
                    .controller
                    .wrench(nav, &Goal { position, yaw }, seeing)
            }
        }
    }

    /// Loss and return of the fix, as the executor's rule sees them.
    fn watch_fix(&mut self, log: &mut TickLog) {
        let nav = &self.sensors.nav;
        let now = nav.time;
        let lost = nav.has_fix() && nav.fix_age() > self.executor.config.fix_timeout;
        if lost != self.fix_lost {
            self.fix_lost = lost;
            let open = self
                .injector
                .open(now, |k| matches!(k, FaultKind::Blackout { .. }));
            for k in open {
                if lost {
                    self.injector
                        .detected(k, now, "no marker fix for 2 s: holding");
                    self.lost_since = Some(now);
                } else {
                    let since = self.lost_since.take().unwrap_or(now);
                    self.injector.recovered(k, now, now - since);
                }
            }
            log.events.push(if lost {
                Event::FixLost
            } else {
                Event::FixRegained
            });
        }
    }

    fn action_done(&mut self, outcome: ActionOutcome, log: &mut TickLog) {
        self.started_action = false;
        self.current += 1;
        let ok = outcome.success;
        if let Action::MoveMarker { marker, .. } = &outcome.action {
            self.watch.reset(*marker);
            self.moved_at[*marker] = None;
        }
        // A block felt off its pin (or not felt) after it was let go: the
        // knock found at the first such retry, and recovered from at the
        // end of the last where the action then went well.
        let felt: Vec<&crate::control::Retry> = outcome
            .retries
            .iter()
            .filter(|r| {
                matches!(
                    r.cause,
                    crate::control::RetryCause::Unseated | crate::control::RetryCause::NotFelt
                )
            })
            .collect();
        if let (Some(first), Some(last)) = (felt.first(), felt.last()) {
            let knocks = self
                .injector
                .open(first.time, |f| matches!(f, FaultKind::Knock { .. }));
            for k in knocks {
                self.injector
                    .detected(k, first.time, "felt for after it was let go");
                if ok {
                    let cost = felt.iter().map(|r| r.cost).sum();
                    self.injector.recovered(k, last.time + last.cost, cost);
                }
            }
        }
        match (&outcome.action, outcome.body) {
            (Action::PlaceBlock { slot }, Some(id)) => self.tally.blocks.push((id, *slot)),
            // A block moved is judged where it was set down, not where it
            // stood.
            (Action::MoveBlock { to, .. }, Some(id)) => {
                self.tally.blocks.retain(|(b, _)| *b != id);
                self.tally.blocks.push((id, *to));
            }
            _ => {}
        }
        if !ok {
            self.failure = Some(format!(
                "action {} ({}): {}",
                outcome.index,
                describe(&outcome.action),
                outcome.reason.clone().unwrap_or_default()
            ));
        }
        self.tally.outcomes.push(outcome.clone());
        log.events.push(Event::ActionFinished(outcome));
        if !ok {
            self.finish(log);
        }
    }

    fn finish(&mut self, log: &mut TickLog) {
        self.finished = true;
        self.wall = Some(self.started.elapsed().as_secs_f64());
        log.events.push(Event::Finished {
            success: self.failure.is_none(),
        });
    }

    fn tick(&self, log: TickLog) -> Tick {
        let (position, attitude) = self.twin.pose();
        let nav = &self.sensors.nav;
        Tick {
            time: self.twin.time,
            action: self.running_action(),
            phase: self.executor.phase(),
            truth: Pose {
                position,
                attitude,
                velocity: self.twin.velocities().0,
            },
            belief: Pose {
                position: nav.position,
                attitude: nav.attitude,
                velocity: nav.velocity,
            },
            estimate: self.estimate.clone(),
            depth: self.sensors.depth_reading,
            attitude: self.sensors.attitude_reading,
            markers_in_view: self.in_view,
            exposed: log.exposed,
            fixed: log.fixed,
            events: log.events,
        }
    }

    /// What the mission did so far (all of it once finished).
    pub fn report(&self) -> Report {
        let t = &self.tally;
        let seated = t
            .blocks
            .iter()
            .filter(|(id, slot)| {
                self.twin
                    .placement_error(*id, &self.scene.grid, slot)
                    .seated()
            })
            .count();
        let wall = self
            .wall
            .unwrap_or_else(|| self.started.elapsed().as_secs_f64());
        let sim = self.twin.time;
        let share = |k: u64| {
            if t.ticks > 0 {
                k as f64 / t.ticks as f64
            } else {
                0.0
            }
        };
        let count = |f: fn(&Action) -> bool| self.actions.iter().filter(|a| f(a)).count();
        let handled = crate::planning::blocks_handled(&self.actions);
        Report {
            scene: self.scene.name.clone(),
            localization: self.config.localization,
            control_noise: self.config.noise.clone(),
            camera_latency: self.latency,
            seed: self.config.seed,
            success: self.failure.is_none(),
            failure: self.failure.clone(),
            actions_planned: self.actions.len(),
            actions_done: t.outcomes.iter().filter(|o| o.success).count(),
            blocks_planned: handled.0,
            blocks_seated: seated,
            marker_moves: count(|a| matches!(a, Action::MoveMarker { .. })),
            block_moves: handled.1,
            retries: t.outcomes.iter().map(|o| o.retries.len()).sum(),
            retry_time: t
                .outcomes
                .iter()
                .flat_map(|o| &o.retries)
                .map(|r| r.cost)
                .sum(),
            max_placement_error: t
                .outcomes
                .iter()
                // Each block where it stands at the end, placed or moved
                // there (a relayed block's set-down on the way counts
                // only as a step).
                .filter(|o| match (&o.action, o.body) {
                    (Action::PlaceBlock { slot }, Some(id))
                    | (Action::MoveBlock { to: slot, .. }, Some(id)) => {
                        t.blocks.contains(&(id, *slot))
                    }
                    _ => false,
                })
                .filter_map(|o| o.placement_error)
                .filter(|e| e.seated)
                .map(|e| e.lateral)
                .fold(0.0, f64::max),
            camera_ticks: t.ticks,
            two_in_view: share(t.two),
            two_used: share(t.two_used),
            no_fix: share(t.none),
            localization_error: ErrorStats::of(&t.errors),
            simulated_time: sim,
            hover: self
                .scene
                .hover
                .map(|seconds| hover_stats(seconds, &t.hover_single, &t.hover_fused)),
            gate: super::report::GateStats {
                enabled: self.config.responses.gate,
                ..t.gate.clone()
            },
            faults: self.fault_records(),
            actions: t.outcomes.clone(),
            required_certainty: self.scene.certainty,
            slots: self
                .actions
                .iter()
                .filter_map(|a| match a {
                    Action::PlaceBlock { slot } => {
                        let c = self.scene.slot_center(slot);
                        Some([c.x, c.y, c.z])
                    }
                    Action::MoveMarker { .. } | Action::MoveBlock { .. } => None,
                })
                .collect(),
            block_side: 2.0 * crate::physics::BlockGeometry::for_grid(&self.scene.grid).half_side,
            series: t.series.clone(),
            timing: Timing {
                wall_time: wall,
                real_time_factor: if wall > 0.0 { sim / wall } else { 0.0 },
            },
        }
    }

    /// The faults' records, those that lasted and ended meanwhile (a gust,
    /// a misread) closed at their end where the vehicle had nothing to
    /// recover from.
    fn fault_records(&self) -> Vec<super::FaultRecord> {
        let now = self.twin.time;
        let mut out = self.injector.records.clone();
        for (k, r) in out.iter_mut().enumerate() {
            let f = self.injector.fault(k);
            let lasting = matches!(
                f.kind,
                FaultKind::Gust { .. }
                    | FaultKind::Phantom { .. }
                    | FaultKind::Misread { .. }
                    | FaultKind::Bias { .. }
            );
            if lasting && r.recovered.is_none() && self.injector.over(k, now) {
                r.recovered = r.struck.map(|t| t + f.duration());
            }
        }
        out
    }

    /// A renderer of this mission's camera (for frames of a source that
    /// renders none, as `FrameWriter` makes).
    pub fn renderer(&self) -> Result<Renderer, RenderError> {
        renderer_for(&self.scene, &self.twin, &self.config, self.capacity)
    }

    fn running_action(&self) -> Option<usize> {
        self.started_action.then_some(self.current)
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn config(&self) -> &MissionConfig {
        &self.config
    }

    /// The actions the mission carries out.
    pub fn actions(&self) -> &[Action] {
        &self.actions
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.twin.time
    }

    /// Whether the mission is over.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Actions finished so far (the running one's index when one runs).
    pub fn actions_finished(&self) -> usize {
        self.current.min(self.actions.len())
    }

    /// The twin: the truth.
    pub fn twin(&self) -> &Twin {
        &self.twin
    }

    /// The vehicle's belief.
    pub fn nav(&self) -> &Nav {
        &self.sensors.nav
    }

    pub fn executor(&self) -> &Executor {
        &self.executor
    }

    /// The last fused estimate.
    pub fn estimate(&self) -> Option<&Estimate> {
        self.estimate.as_ref()
    }

    /// Markers in view and used in the last fix.
    pub fn markers_in_view(&self) -> usize {
        self.in_view
    }

    /// The image of the frame whose fix arrived last, where the source
    /// renders one.
    pub fn frame(&self) -> Option<&Frame> {
        self.source.frame()
    }

    /// The camera the mission's source sees through (scaled to the
    /// rendered frames' size).
    pub fn camera(&self) -> &crate::camera::KannalaBrandt {
        self.source.camera()
    }

    /// The last fix's error: |fused estimate − truth at its exposure| (m).
    pub fn last_fix_error(&self) -> Option<f64> {
        self.tally.errors.last().map(|e| e.norm())
    }

    /// What the detector found in that frame, where the source detects.
    pub fn detections(&self) -> &[crate::fiducial::Detection] {
        self.source.detections()
    }

    /// Seconds from a frame's exposure to its fix.
    pub fn camera_latency(&self) -> f64 {
        self.latency
    }
}

/// What a tick gathers as it runs.
#[derive(Default)]
struct TickLog {
    exposed: Option<u64>,
    fixed: Option<u64>,
    events: Vec<Event>,
}

#[cfg(test)]
mod tests {
    /// A mission can move to another thread (a sweep's worker, Python's
    /// released interpreter lock).
    #[test]
    fn a_mission_is_send() {
        fn send<T: Send>() {}
        send::<super::Mission>();
    }
}
