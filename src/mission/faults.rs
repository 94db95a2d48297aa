//! Faults put into a running mission (`scene::Fault`), and what the
//! vehicle has to find them with: the injector changes the truth or what a
//! sensor reads; the monitors (`SensorWatch`, `ThrusterMonitor`) are the
//! vehicle's, and see only what its sensors give. Each fault's record says
//! when it struck, when the vehicle noticed and when it had recovered.

use crate::localization::Observation;
use crate::physics::{BlockId, BodyKind, Twin};
use crate::rng::{SimRng, uniform};
use crate::scene::{Fault, FaultKind, SensorName, When};
use nalgebra::{UnitQuaternion, Vector3};

/// What a fault did and what the vehicle made of it (times in simulated
/// seconds).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FaultRecord {
    /// The fault, as the command line spells it.
    pub fault: String,
    /// When it struck (`None`: its time or action never came).
    pub struck: Option<f64>,
    /// When the vehicle first sensed it, and how.
    pub detected: Option<f64>,
    pub detected_by: Option<String>,
    /// When the vehicle was back to work (its fix regained, the
    /// thrusters reallocated, the marker re-surveyed, the block seated).
    pub recovered: Option<f64>,
    /// Simulated seconds it cost: holding, retrying, surveying.
    pub cost: f64,
}

/// Where a phantom marker appears: straight ahead of the camera within
/// this angle of its axis, rad…
const PHANTOM_CONE: f64 = 0.6;
/// …and this far from it, m.
const PHANTOM_RANGE: (f64, f64) = (0.7, 1.4);

/// Injects a mission's faults.
pub struct Injector {
    faults: Vec<Fault>,
    pub records: Vec<FaultRecord>,
    /// Whether each fault's lasting effect is over (or a one-shot was
    /// applied).
    ended: Vec<bool>,
    rng: SimRng,
    frozen_depth: Option<f64>,
    frozen_attitude: Option<UnitQuaternion<f64>>,
    /// What the gripper held at the last control tick.
    held: Option<BlockId>,
}

impl Injector {
    pub fn new(faults: Vec<Fault>, rng: SimRng) -> Injector {
        let records = faults
            .iter()
            .map(|f| FaultRecord {
                fault: f.to_string(),
                struck: None,
                detected: None,
                detected_by: None,
                recovered: None,
                cost: 0.0,
            })
            .collect();
        Injector {
            ended: vec![false; faults.len()],
            faults,
            records,
            rng,
            frozen_depth: None,
            frozen_attitude: None,
            held: None,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// Whether fault `k` is in force at `now`.
    fn active(&self, k: usize, now: f64) -> bool {
        match self.records[k].struck {
            Some(t) => now < t + self.faults[k].duration() && !self.ended[k],
            None => false,
        }
    }

    /// The faults whose kind matches `f` and are in force at `now`.
    fn in_force<'a>(
        &'a self,
        now: f64,
        f: impl Fn(&FaultKind) -> bool + 'a,
    ) -> impl Iterator<Item = (usize, &'a Fault)> + 'a {
        self.faults
            .iter()
            .enumerate()
            .filter(move |(k, x)| f(&x.kind) && self.active(*k, now))
    }

    /// One physics step at `now` with `action` running: faults whose time
    /// or action has come strike, lasting ones end, and those that change
    /// the truth change it. Returns the faults that struck.
    pub fn step(&mut self, now: f64, action: Option<usize>, twin: &mut Twin) -> Vec<usize> {
        let mut struck = Vec::new();
        for k in 0..self.faults.len() {
            let f = &self.faults[k];
            if self.records[k].struck.is_none() {
                let due = match f.at {
                    When::Time(t) => now >= t,
                    When::Action(a) => action == Some(a),
                };
                if !due {
                    continue;
                }
                self.records[k].struck = Some(now);
                struck.push(k);
                match &f.kind {
                    FaultKind::Thruster { thruster, fraction } => {
                        if let Some(e) = twin.thrusters.efficiency.get_mut(*thruster) {
                            *e = *fraction;
                        }
                    }
                    FaultKind::Gust { velocity, .. } => twin.current += Vector3::from(*velocity),
                    _ => {}
                }
            }
            if self.ended[k] {
                continue;
            }
            let t0 = self.records[k].struck.unwrap_or(now);
            match &self.faults[k].kind {
                FaultKind::Displace {
                    marker,
                    dx,
                    dy,
                    turn,
                } => {
                    // Waits while the plate is carried.
                    if let Some(id) = twin.marker_plate(*marker)
                        && twin.knock_body(id, *dx, *dy, *turn)
                    {
                        self.ended[k] = true;
                    }
                }
                FaultKind::Gust { velocity, duration } if now >= t0 + duration => {
                    twin.current -= Vector3::from(*velocity);
                    self.ended[k] = true;
                }
                _ => {}
            }
        }
        struck
    }

    /// A control tick: a knock waiting for a block to be let go knocks it
    /// as the jaws open.
    pub fn control(&mut self, now: f64, twin: &mut Twin) {
        let held = twin.held();
        if let (Some(was), None) = (self.held, held) {
            let block = twin
                .bodies()
                .iter()
                .any(|b| b.id == was && b.kind == BodyKind::Block);
            let waiting = (0..self.faults.len()).find(|&k| {
                matches!(self.faults[k].kind, FaultKind::Knock { .. })
                    && self.records[k].struck.is_some()
                    && !self.ended[k]
            });
            if block && let Some(k) = waiting {
                if let FaultKind::Knock { dx, dy } = self.faults[k].kind {
                    twin.knock_body(was, dx, dy, 0.0);
                }
                self.ended[k] = true;
                self.records[k].struck = Some(now);
            }
        }
        self.held = held;
    }

    /// Whether the camera is blacked out at `now`.
    pub fn blackout(&self, now: f64) -> bool {
        self.in_force(now, |k| matches!(k, FaultKind::Blackout { .. }))
            .next()
            .is_some()
    }

    /// A frame's observations as the faulty camera hands them over: real
    /// markers misread, phantoms decoded where there is none. A marker
    /// read twice in one frame is not trusted (the detector's own rule).
    /// Returns them and the markers faked.
    pub fn observations(
        &mut self,
        mut observations: Vec<Observation>,
        now: f64,
    ) -> (Vec<Observation>, Vec<usize>) {
        let mut faked = Vec::new();
        let misreads: Vec<(usize, usize)> = self
            .in_force(now, |k| matches!(k, FaultKind::Misread { .. }))
            .filter_map(|(_, f)| match f.kind {
                FaultKind::Misread {
                    marker, reads_as, ..
                } => Some((marker, reads_as)),
                _ => None,
            })
            .collect();
        for o in observations.iter_mut() {
            if let Some(&(_, to)) = misreads.iter().find(|(m, _)| *m == o.marker) {
                o.marker = to;
                faked.push(to);
            }
        }
        let phantoms: Vec<usize> = self
            .in_force(now, |k| matches!(k, FaultKind::Phantom { .. }))
            .filter_map(|(_, f)| match f.kind {
                FaultKind::Phantom { marker, .. } => Some(marker),
                _ => None,
            })
            .collect();
        for m in phantoms {
            if observations.iter().any(|o| o.marker == m) {
                continue;
            }
            let tilt = PHANTOM_CONE * uniform(&mut self.rng).sqrt();
            let turn = std::f64::consts::TAU * uniform(&mut self.rng);
            let range =
                PHANTOM_RANGE.0 + (PHANTOM_RANGE.1 - PHANTOM_RANGE.0) * uniform(&mut self.rng);
            let direction =
                Vector3::new(tilt.sin() * turn.cos(), tilt.sin() * turn.sin(), tilt.cos());
            observations.push(Observation {
                marker: m,
                relative: direction * range,
                normal: None,
                alternative: None,
            });
            faked.push(m);
        }
        let twice =
            |m: usize, list: &[Observation]| list.iter().filter(|o| o.marker == m).count() > 1;
        let kept: Vec<Observation> = observations
            .iter()
            .filter(|o| !twice(o.marker, &observations))
            .cloned()
            .collect();
        (kept, faked)
    }

    /// The depth sensor's reading as the fault leaves it.
    pub fn depth(&mut self, reading: f64, now: f64) -> f64 {
        let mut out = reading;
        let mut frozen = false;
        for (_, f) in self.in_force(now, |k| {
            matches!(
                k,
                FaultKind::Freeze {
                    sensor: SensorName::Depth,
                    ..
                } | FaultKind::Bias {
                    sensor: SensorName::Depth,
                    ..
                }
            )
        }) {
            match f.kind {
                FaultKind::Bias { bias, .. } => out += bias,
                _ => frozen = true,
            }
        }
        if frozen {
            *self.frozen_depth.get_or_insert(out)
        } else {
            self.frozen_depth = None;
            out
        }
    }

    /// The attitude sensor's reading as the fault leaves it.
    pub fn attitude(&mut self, reading: UnitQuaternion<f64>, now: f64) -> UnitQuaternion<f64> {
        let mut out = reading;
        let mut frozen = false;
        for (_, f) in self.in_force(now, |k| {
            matches!(
                k,
                FaultKind::Freeze {
                    sensor: SensorName::Attitude,
                    ..
                } | FaultKind::Bias {
                    sensor: SensorName::Attitude,
                    ..
                }
            )
        }) {
            match f.kind {
                FaultKind::Bias { bias, .. } => {
                    out *= UnitQuaternion::from_scaled_axis(Vector3::x() * bias)
                }
                _ => frozen = true,
            }
        }
        if frozen {
            *self.frozen_attitude.get_or_insert(out)
        } else {
            self.frozen_attitude = None;
            out
        }
    }

    /// The faults of a kind in force at `now` or since struck and not yet
    /// recovered from: what a sign of trouble the vehicle sensed is
    /// counted against.
    pub fn open(&self, now: f64, f: impl Fn(&FaultKind) -> bool) -> Vec<usize> {
        (0..self.faults.len())
            .filter(|&k| {
                let kind = &self.faults[k].kind;
                // What lasts only while in force (a phantom, a misread, a
                // bias, a gust) is not open once it is over.
                let passing = matches!(
                    kind,
                    FaultKind::Phantom { .. }
                        | FaultKind::Misread { .. }
                        | FaultKind::Bias { .. }
                        | FaultKind::Gust { .. }
                );
                f(kind)
                    && self.records[k].struck.is_some_and(|t| t <= now)
                    && self.records[k].recovered.is_none()
                    && (!passing || self.active(k, now))
            })
            .collect()
    }

    /// Fault `k` sensed at `now`, by `how` (the first sign counts).
    pub fn detected(&mut self, k: usize, now: f64, how: &str) {
        let r = &mut self.records[k];
        if r.detected.is_none() {
            r.detected = Some(now);
            r.detected_by = Some(how.to_string());
        }
    }

    /// The vehicle is back to work after fault `k`, at `now`; `cost` s.
    pub fn recovered(&mut self, k: usize, now: f64, cost: f64) {
        let r = &mut self.records[k];
        if r.recovered.is_none() {
            r.recovered = Some(now);
            r.cost += cost;
        }
    }

    pub fn fault(&self, k: usize) -> &Fault {
        &self.faults[k]
    }

    /// Whether fault `k` has struck and its lasting effect is over.
    pub fn over(&self, k: usize, now: f64) -> bool {
        self.records[k].struck.is_some() && !self.active(k, now)
    }
}

/// The vehicle's watch on its depth and attitude sensors: each reads with
/// noise, so a reading repeated exactly `FROZEN_AFTER` times running is a
/// sensor that has stopped (a hung driver, a dead link), and the belief
/// stops taking it until it changes. A noiseless sensor cannot be told
/// from a still vehicle and is not watched.
#[derive(Clone, Debug, Default)]
pub struct SensorWatch {
    depth: Option<f64>,
    depth_repeats: u32,
    attitude: Option<UnitQuaternion<f64>>,
    attitude_repeats: u32,
}

/// Exact repeats that make a noisy sensor frozen (90 ms at the 30 ms
/// control period).
pub const FROZEN_AFTER: u32 = 3;

impl SensorWatch {
    /// A depth reading: whether the sensor is taken for frozen.
    pub fn depth(&mut self, z: f64, noisy: bool) -> bool {
        if self.depth == Some(z) {
            self.depth_repeats += 1;
        } else {
            self.depth_repeats = 0;
        }
        self.depth = Some(z);
        noisy && self.depth_repeats >= FROZEN_AFTER
    }

    /// An attitude reading: whether the sensor is taken for frozen.
    pub fn attitude(&mut self, q: &UnitQuaternion<f64>, noisy: bool) -> bool {
        if self.attitude == Some(*q) {
            self.attitude_repeats += 1;
        } else {
            self.attitude_repeats = 0;
        }
        self.attitude = Some(*q);
        noisy && self.attitude_repeats >= FROZEN_AFTER
    }
}

/// The vehicle's watch on its thrusters, from each ESC's speed telemetry
/// (a T200's thrust goes with the square of its speed, so the telemetry
/// gives the thrust a thruster makes): the ratio of the thrust made to
/// what a sound thruster would make of the commands sent (their first-
/// order response, which the vehicle knows), averaged over about a second
/// while that is firm; a thruster making less than `WEAK` of it is taken
/// to give what it makes.
#[derive(Clone, Debug)]
pub struct ThrusterMonitor {
    ratio: Vec<f64>,
    /// What each would make if sound, N.
    expected: Vec<f64>,
    /// The health the allocation was last solved for.
    pub health: Vec<f64>,
}

/// Below this share of its command, a thruster is weak (or dead).
pub const WEAK: f64 = 0.7;
/// A command this firm (N) or more says something of the thruster.
const FIRM: f64 = 4.0;

impl ThrusterMonitor {
    pub fn new(n: usize) -> ThrusterMonitor {
        ThrusterMonitor {
            ratio: vec![1.0; n],
            expected: vec![0.0; n],
            health: vec![1.0; n],
        }
    }

    /// A control period of `period` s: the thrust each made (`thrust`,
    /// the telemetry) against what a sound one would have made, then the
    /// new command, which a sound thruster follows with time constant
    /// `lag` s. The health the allocation should be solved for when it
    /// changed.
    pub fn tick(
        &mut self,
        thrust: &[f64],
        command: &[f64],
        limits: (f64, f64),
        lag: f64,
        period: f64,
    ) -> Option<Vec<f64>> {
        let k = 1.0 - (-period / 1.0f64).exp();
        for ((ratio, &e), &made) in self.ratio.iter_mut().zip(&self.expected).zip(thrust) {
            if e.abs() >= FIRM {
                let r = (made / e).clamp(0.0, 1.5);
                *ratio += (r - *ratio) * k;
            }
        }
        let follow = 1.0 - (-period / lag.max(1e-6)).exp();
        for (e, c) in self.expected.iter_mut().zip(command) {
            *e += (c.clamp(limits.1, limits.0) - *e) * follow;
        }
        let health: Vec<f64> = self
            .ratio
            .iter()
            .map(|&r| {
                if r < WEAK {
                    (r * 20.0).round() / 20.0
                } else {
                    1.0
                }
            })
            .collect();
        let changed = health
            .iter()
            .zip(&self.health)
            .any(|(a, b)| (a - b).abs() > 0.1 || (*a == 0.0) != (*b == 0.0));
        if changed {
            self.health = health.clone();
            Some(health)
        } else {
            None
        }
    }
}

/// Zero-mean noise for tests of the watch (a noisy reading never repeats).
#[cfg(test)]
fn noisy(rng: &mut SimRng) -> f64 {
    1.0 + 1e-3 * crate::rng::gaussian(rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    #[test]
    fn a_noisy_sensor_that_repeats_itself_is_frozen_and_one_that_moves_again_is_not() {
        let mut w = SensorWatch::default();
        let mut rng = stream(1, 2);
        for _ in 0..100 {
            assert!(!w.depth(noisy(&mut rng), true));
        }
        let stuck = noisy(&mut rng);
        let flags: Vec<bool> = (0..5).map(|_| w.depth(stuck, true)).collect();
        assert_eq!(flags, [false, false, false, true, true]);
        assert!(!w.depth(noisy(&mut rng), true));
        // A noiseless sensor is never called frozen.
        for _ in 0..10 {
            assert!(!w.depth(1.0, false));
        }
    }

    #[test]
    fn a_dead_thruster_is_found_from_its_telemetry_within_seconds() {
        let mut m = ThrusterMonitor::new(2);
        // A sound thruster 0 following its command with a 0.1 s lag, a
        // command flipping sign every second; thruster 1 is dead.
        let (period, lag) = (0.03, 0.1);
        let mut thrust = [0.0, 0.0];
        let mut changes = Vec::new();
        for tick in 0..300 {
            let sign = if (tick / 33) % 2 == 0 { 1.0 } else { -1.0 };
            let command = [10.0 * sign, -10.0 * sign];
            if let Some(h) = m.tick(&thrust, &command, (50.0, -40.0), lag, period) {
                changes.push((tick as f64 * period, h));
            }
            thrust[0] += (command[0] - thrust[0]) * (1.0 - (-period / lag).exp());
        }
        // Under the threshold after ln(1/0.7)·1 s ≈ 0.36 s (and the first
        // firm expectation); the ratio must fall to 0.025 to round to 0:
        // ln(40) ≈ 3.7 s. The sound one is never touched.
        let (first, h) = &changes[0];
        assert!((0.3..0.5).contains(first), "{first}");
        assert_eq!(h[0], 1.0);
        assert!((h[1] - 0.7).abs() < 1e-9, "{h:?}");
        let (last, h) = changes.last().unwrap();
        assert_eq!(h, &vec![1.0, 0.0]);
        assert!((3.5..4.0).contains(last), "{last}");
    }
}
