//! The consistency gate on every fix: each marker's reading is tested
//! against the fused estimate of the others (and the vehicle's own belief,
//! while it is fresh) by a χ² test on the innovation, with the readings'
//! covariances from Algorithm 2 (needles included) and the attitude error
//! they share; the worst inconsistent reading is left out and the test run
//! again on the rest. A marker whose readings keep failing while the
//! others agree has moved: it is taken out of the map and re-surveyed from
//! the others (`MarkerWatch`).

use super::{MarkerMap, MarkerReading, Observation};
use crate::uncertainty::{Reading, fuse};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// χ² with 3 degrees of freedom at 0.999: a good reading fails the test
/// once in a thousand (the 0.999 quantile, 16.266; Abramowitz & Stegun,
/// Table 26.8).
pub const GATE_CHI2: f64 = 16.266;

/// Consecutive camera ticks a marker's reading fails the gate, with other
/// markers agreeing, before the vehicle takes it for moved (about 1 s at
/// 14 Hz): a phantom or a misread comes and goes, a knocked plate stays.
pub const MOVED_AFTER: u32 = 14;

/// Readings of a moved marker's face, each from the fused estimate of the
/// others, averaged before it goes back into the map (about 2 s of view).
pub const SURVEY_READINGS: usize = 28;

/// The vehicle's own belief as a witness: the position it predicted for a
/// frame's exposure and how far it may be off.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prior {
    pub position: Vector3<f64>,
    pub covariance: Matrix3<f64>,
}

/// What the gate did with one tick's readings.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Gated {
    /// The readings it let through.
    pub kept: Vec<MarkerReading>,
    /// The markers whose readings it left out, worst first, with their
    /// normalized innovation (χ², 3 degrees of freedom).
    pub rejected: Vec<(usize, f64)>,
}

/// The normalized innovation (χ²) of reading `i` against the fused
/// estimate of `others` and the prior: d = rᵢ − x, S = Σᵢ + P + σ² B Bᵀ,
/// where B = [aᵢ]ₓ − Σ_k P Σ_k⁻¹ [a_k]ₓ takes the common attitude error
/// δθ to the innovation (each reading moves by δθ × its lever arm; the
/// prior, from earlier ticks' attitude readings, does not).
fn innovation(
    reading: &MarkerReading,
    others: &[&MarkerReading],
    prior: Option<&Prior>,
    attitude: f64,
) -> Option<f64> {
    let mut list: Vec<Reading> = others.iter().map(|r| r.reading).collect();
    if let Some(p) = prior {
        list.push(Reading {
            position: p.position,
            covariance: p.covariance,
        });
    }
    let fused = fuse(&list).ok()?;
    let mut b = reading.arm.cross_matrix();
    for r in others {
        let info = r.reading.covariance.try_inverse()?;
        b -= fused.covariance * info * r.arm.cross_matrix();
    }
    let s = reading.reading.covariance + fused.covariance + attitude * attitude * b * b.transpose();
    let d = reading.reading.position - fused.position;
    let m = d.dot(&(s.try_inverse()? * d));
    m.is_finite().then_some(m)
}

/// Gates one tick's readings: while two witnesses or more remain (readings
/// and the prior), the reading with the largest χ² against the rest is
/// left out if it passes `GATE_CHI2`. Two readings that disagree with no
/// prior to tell them apart are both left out.
pub fn gate(readings: &[MarkerReading], prior: Option<&Prior>, attitude: f64) -> Gated {
    let mut kept: Vec<MarkerReading> = readings.to_vec();
    let mut rejected = Vec::new();
    loop {
        let witnesses = kept.len() + prior.is_some() as usize;
        if kept.is_empty() || witnesses < 2 {
            break;
        }
        let mut worst: Option<(usize, f64)> = None;
        for i in 0..kept.len() {
            let others: Vec<&MarkerReading> = kept
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, r)| r)
                .collect();
            let Some(m) = innovation(&kept[i], &others, prior, attitude) else {
                continue;
            };
            if worst.is_none_or(|(_, w)| m > w) {
                worst = Some((i, m));
            }
        }
        match worst {
            Some((i, m)) if m > GATE_CHI2 => {
                if witnesses == 2 && prior.is_none() {
                    // Two that disagree: neither can be trusted.
                    for r in kept.drain(..) {
                        rejected.push((r.marker, m));
                    }
                } else {
                    let r = kept.remove(i);
                    rejected.push((r.marker, m));
                }
            }
            _ => break,
        }
    }
    Gated { kept, rejected }
}

/// A moved marker's survey: its face's position from each tick's fused
/// estimate of the others, information-weighted.
#[derive(Clone, Debug, Default, PartialEq)]
struct Survey {
    information: Matrix3<f64>,
    weighted: Vector3<f64>,
    readings: usize,
}

impl Survey {
    /// One reading of the face with its covariance (the reading's and the
    /// fix's it was placed by). Each must agree with the survey's own
    /// estimate so far: a marker still moving, or readings that are not of
    /// a marker at all (a phantom decoded at random places), start the
    /// survey again and never complete it. Complete after
    /// `SURVEY_READINGS` agreeing readings: the face and its covariance.
    fn add(
        &mut self,
        face: Vector3<f64>,
        spread: Matrix3<f64>,
    ) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let info = spread.try_inverse()?;
        if self.readings > 0
            && let Some(c) = self.information.try_inverse()
        {
            let d = face - c * self.weighted;
            let far = (spread + c)
                .try_inverse()
                .is_none_or(|w| (d.transpose() * w * d)[(0, 0)] > GATE_CHI2);
            if far {
                *self = Survey::default();
            }
        }
        self.information += info;
        self.weighted += info * face;
        self.readings += 1;
        if self.readings < SURVEY_READINGS {
            return None;
        }
        let c = self.information.try_inverse()?;
        Some((c * self.weighted, c))
    }
}

/// What the watch did in a tick.
#[derive(Clone, Debug, PartialEq)]
pub enum WatchEvent {
    /// Marker `marker` kept failing the gate while the others agreed: taken
    /// out of the map, to be re-surveyed.
    Moved { marker: usize },
    /// Marker `marker` back in the map where the survey puts it, `shift`
    /// from where the map had it (m).
    Resurveyed {
        marker: usize,
        face: Vector3<f64>,
        shift: f64,
    },
}

/// Watches each marker's gate results over ticks: a marker failing
/// `MOVED_AFTER` ticks in a row while others pass is taken for moved and
/// re-surveyed from the others: re-surveyed rather than dropped from the
/// plan, because the plan's later actions carry and localize on every
/// marker (a plan checked again without it would have no cover where it
/// was), and its new place is measurable to the others' certainty: its
/// face at the fused position plus the camera's mount and the solved
/// relative position, the covariance the fix's plus the reading's.
#[derive(Clone, Debug, Default)]
pub struct MarkerWatch {
    strikes: Vec<u32>,
    was: Vec<Option<Vector3<f64>>>,
    surveys: Vec<Option<Survey>>,
}

impl MarkerWatch {
    pub fn new(markers: usize) -> MarkerWatch {
        MarkerWatch {
            strikes: vec![0; markers],
            was: vec![None; markers],
            surveys: vec![None; markers],
        }
    }

    /// Whether marker `m` is being surveyed.
    pub fn surveying(&self, m: usize) -> bool {
        self.surveys.get(m).is_some_and(|s| s.is_some())
    }

    /// Marker `m` was picked up or put down by the vehicle: its record
    /// starts again.
    pub fn reset(&mut self, m: usize) {
        if m < self.strikes.len() {
            self.strikes[m] = 0;
            self.surveys[m] = None;
            self.was[m] = None;
        }
    }

    /// One tick's gate result: strikes counted, moved markers taken out of
    /// `map`.
    pub fn gated(&mut self, gated: &Gated, map: &mut MarkerMap) -> Vec<WatchEvent> {
        let mut events = Vec::new();
        let agreeing = !gated.kept.is_empty();
        for r in &gated.kept {
            self.strikes[r.marker] = 0;
        }
        for &(m, _) in &gated.rejected {
            if !agreeing {
                continue;
            }
            self.strikes[m] += 1;
            if self.strikes[m] >= MOVED_AFTER && map.faces[m].is_some() {
                self.was[m] = map.faces[m];
                map.faces[m] = None;
                self.surveys[m] = Some(Survey::default());
                self.strikes[m] = 0;
                events.push(WatchEvent::Moved { marker: m });
            }
        }
        events
    }

    /// Observations of markers being surveyed, with the tick's fix from
    /// the others (`position`, `covariance`): each a reading of the face;
    /// a survey complete puts the marker back in `map`.
    #[allow(clippy::too_many_arguments)]
    pub fn survey(
        &mut self,
        observations: &[Observation],
        position: &Vector3<f64>,
        covariance: &Matrix3<f64>,
        world_from_body: &UnitQuaternion<f64>,
        localizer: &super::Localizer,
        scene: &crate::scene::Scene,
        map: &mut MarkerMap,
    ) -> Vec<WatchEvent> {
        let mut events = Vec::new();
        for o in observations {
            let Some(Some(s)) = self.surveys.get_mut(o.marker) else {
                continue;
            };
            let Some((face, sigma)) = localizer.face_of(scene, o, position, world_from_body) else {
                continue;
            };
            if let Some((face, c)) = s.add(face, sigma + covariance) {
                let shift = self.was[o.marker].map_or(0.0, |w| (face - w).norm());
                map.faces[o.marker] = Some(face);
                map.uncertainty[o.marker] = Some(c);
                self.surveys[o.marker] = None;
                events.push(WatchEvent::Resurveyed {
                    marker: o.marker,
                    face,
                    shift,
                });
            }
        }
        events
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(marker: usize, position: Vector3<f64>, sigma: f64) -> MarkerReading {
        MarkerReading {
            marker,
            relative: Vector3::new(0.0, 0.0, 1.0),
            arm: Vector3::new(0.0, 0.0, -1.0),
            reading: Reading {
                position,
                covariance: Matrix3::identity() * sigma * sigma,
            },
        }
    }

    #[test]
    fn a_reading_far_outside_the_others_is_left_out_and_the_rest_kept() {
        let good = [
            reading(0, Vector3::new(0.001, 0.0, 0.0), 0.005),
            reading(1, Vector3::new(-0.002, 0.001, 0.0), 0.005),
            reading(2, Vector3::new(0.0, -0.001, 0.001), 0.005),
        ];
        let mut all = good.to_vec();
        all.push(reading(3, Vector3::new(0.05, 0.0, 0.0), 0.005));
        let g = gate(&all, None, 0.0);
        assert_eq!(g.kept.len(), 3);
        assert_eq!(g.rejected.len(), 1);
        assert_eq!(g.rejected[0].0, 3);
        // 5 cm against σ = 5 mm on each side and the others' fused ~2.9 mm:
        // d²/(25 + 8.3 mm²) ≈ 75.
        assert!((g.rejected[0].1 - 2500.0 / (25.0 + 25.0 / 3.0)).abs() < 5.0);
        // Consistent readings all pass.
        assert!(gate(&good, None, 0.0).rejected.is_empty());
    }

    #[test]
    fn a_needle_along_the_disagreement_lets_it_pass() {
        // The same 5 cm, along a reading's long axis (σ 5 cm there).
        let mut long = reading(1, Vector3::new(0.05, 0.0, 0.0), 0.005);
        long.reading.covariance[(0, 0)] = 0.05 * 0.05;
        let g = gate(&[reading(0, Vector3::zeros(), 0.005), long], None, 0.0);
        assert!(g.rejected.is_empty(), "{g:?}");
    }

    #[test]
    fn two_that_disagree_are_both_left_out_unless_the_belief_tells_them_apart() {
        let a = reading(0, Vector3::zeros(), 0.005);
        let b = reading(1, Vector3::new(0.06, 0.0, 0.0), 0.005);
        let g = gate(&[a.clone(), b.clone()], None, 0.0);
        assert!(g.kept.is_empty());
        assert_eq!(g.rejected.len(), 2);
        let prior = Prior {
            position: Vector3::new(0.002, 0.0, 0.0),
            covariance: Matrix3::identity() * 1e-5,
        };
        let g = gate(&[a, b], Some(&prior), 0.0);
        assert_eq!(g.kept.len(), 1);
        assert_eq!(g.kept[0].marker, 0);
        assert_eq!(g.rejected[0].0, 1);
    }

    #[test]
    fn a_survey_of_agreeing_readings_completes_at_their_mean_and_random_ones_never() {
        let spread = Matrix3::identity() * 0.005f64.powi(2);
        let mut s = Survey::default();
        let mut done = None;
        for k in 0..SURVEY_READINGS {
            // ±3 mm about (1, 2, 0): within the 5 mm σ.
            let wobble = if k % 2 == 0 { 0.003 } else { -0.003 };
            let r = s.add(Vector3::new(1.0 + wobble, 2.0, 0.0), spread);
            assert_eq!(r.is_some(), k + 1 == SURVEY_READINGS);
            done = done.or(r);
        }
        let (face, c) = done.unwrap();
        assert!((face - Vector3::new(1.0, 2.0, 0.0)).norm() < 1e-9);
        // The covariance of the mean of 28 readings: σ²/28.
        assert!((c[(0, 0)] - 0.005f64.powi(2) / SURVEY_READINGS as f64).abs() < 1e-12);
        // Readings scattered by decimetres (a phantom's) restart it each
        // time they disagree: 1000 never complete a survey.
        let mut s = Survey::default();
        let mut rng = crate::rng::stream(3, 4);
        for _ in 0..1000 {
            let at = Vector3::new(
                0.3 * crate::rng::gaussian(&mut rng),
                0.3 * crate::rng::gaussian(&mut rng),
                0.0,
            );
            assert!(s.add(at, spread).is_none());
        }
    }

    #[test]
    fn a_marker_failing_the_gate_fix_after_fix_is_taken_out_of_the_map() {
        let scene = crate::scene::Scene::parse(
            "(structure: Wall(length: 3, height: 1), markers: (start: [(-1, 0, 0), (1, -1, 0), (0, 1, 0)]))",
            std::path::Path::new("watch.ron"),
        )
        .unwrap();
        let mut map = MarkerMap::new(&scene);
        let mut w = MarkerWatch::new(3);
        let good = reading(0, Vector3::zeros(), 0.005);
        let failing = Gated {
            kept: vec![good.clone()],
            rejected: vec![(2, 80.0)],
        };
        for _ in 1..MOVED_AFTER {
            assert!(w.gated(&failing, &mut map).is_empty());
        }
        // A fix it passes in between starts the count again.
        let passing = Gated {
            kept: vec![good.clone(), reading(2, Vector3::zeros(), 0.005)],
            rejected: Vec::new(),
        };
        w.gated(&passing, &mut map);
        for _ in 1..MOVED_AFTER {
            assert!(w.gated(&failing, &mut map).is_empty());
        }
        assert_eq!(
            w.gated(&failing, &mut map),
            vec![WatchEvent::Moved { marker: 2 }]
        );
        assert!(map.faces[2].is_none() && w.surveying(2));
        assert!(map.faces[0].is_some() && map.faces[1].is_some());
        // Rejected with nothing kept to say the others agree: no strike.
        let mut w = MarkerWatch::new(3);
        let alone = Gated {
            kept: Vec::new(),
            rejected: vec![(0, 50.0), (2, 50.0)],
        };
        for _ in 0..2 * MOVED_AFTER {
            assert!(w.gated(&alone, &mut map).is_empty());
        }
    }

    #[test]
    fn the_shared_attitude_error_widens_the_test_by_the_lever_arms() {
        // Arms 1 m apart sideways: a 0.5° attitude σ moves one reading
        // against the other by about 8.7 mm (σ), so 2 cm passes with it
        // and fails without.
        let mut a = reading(0, Vector3::zeros(), 0.002);
        let mut b = reading(1, Vector3::new(0.0, 0.02, 0.0), 0.002);
        a.arm = Vector3::new(0.5, 0.0, -1.0);
        b.arm = Vector3::new(-0.5, 0.0, -1.0);
        let sigma = 0.5f64.to_radians();
        assert_eq!(gate(&[a.clone(), b.clone()], None, 0.0).kept.len(), 0);
        assert_eq!(gate(&[a, b], None, sigma).kept.len(), 2);
    }
}
