//! The detection field: where the detector finds a marker, measured. Over
//! the noise model's grid of relative positions (camera frame, z along the
//! optical axis), how many of the rendered trials found the marker there
//! with its id and corners right. "In view" for the planner, the checker
//! and the vehicle's executor is where the recall, interpolated between the
//! grid's points, is at least the field's threshold (99 %): what the
//! detector achieves, not a range set by hand. `tidemark noise field`
//! measures one (`render::measure_field`); `assets/` holds one a family for
//! the default camera, lamp and water.

use super::model::{Grid, check_tag};
use crate::camera::KannalaBrandt;
use crate::error::Error;
use crate::fiducial::Family;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The `format` tag of a detection-field file.
pub const FIELD_FORMAT: &str = "tidemark-detection-field";
/// The version of its layout this build reads and writes.
pub const FIELD_VERSION: u32 = 1;

const ARUCO_FIELD_JSON: &str = include_str!("../../assets/detection_field_aruco_original.json");
const APRILTAG_FIELD_JSON: &str = include_str!("../../assets/detection_field_apriltag_36h11.json");

/// How a field was measured: what varied from trial to trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldTrials {
    /// Trials a grid point (each a rendered frame with the marker there).
    pub per_point: u32,
    /// Largest tilt of a plate from level, degrees (a plate seated on a
    /// block and the vehicle's roll and pitch), drawn uniformly in angle;
    /// the plates' yaw is drawn uniformly over a quarter turn (a square
    /// marker repeats every quarter turn).
    pub max_tilt_deg: f64,
    /// Seed of the draws and of the sensor noise.
    pub seed: u64,
    /// The seabed the frames were drawn over.
    pub seabed: String,
    /// Exposure of the frames (the scene's working altitude's, m).
    pub altitude: f64,
    /// Frames rendered in all.
    pub frames: u64,
    /// Detections with an id that was not at that place (misreads).
    pub misreads: u64,
}

/// Measured recall over a grid of relative positions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionField {
    pub format: String,
    pub version: u32,
    pub family: Family,
    /// Side of the markers measured, m.
    pub marker_size: f64,
    pub camera: KannalaBrandt,
    /// Recall needed for "in view" (0…1).
    pub threshold: f64,
    pub grid: Grid,
    pub trials: FieldTrials,
    /// Trials that found the marker, one a grid point, x fastest.
    pub found: Vec<u32>,
}

impl DetectionField {
    /// A field of the given counts (every check `load` makes).
    pub fn new(
        family: Family,
        marker_size: f64,
        camera: KannalaBrandt,
        grid: Grid,
        trials: FieldTrials,
        found: Vec<u32>,
    ) -> DetectionField {
        DetectionField {
            format: FIELD_FORMAT.into(),
            version: FIELD_VERSION,
            family,
            marker_size,
            camera,
            threshold: 0.99,
            grid,
            trials,
            found,
        }
    }

    /// The bundled field of a family: 0.1143 m markers, the default camera,
    /// lamp and water, measured by `tidemark noise field` on the rendered
    /// frames (see `assets/README.md`).
    pub fn default_for(family: Family) -> DetectionField {
        let (name, text) = match family {
            Family::ArucoOriginal => ("detection_field_aruco_original.json", ARUCO_FIELD_JSON),
            Family::AprilTag36h11 => ("detection_field_apriltag_36h11.json", APRILTAG_FIELD_JSON),
        };
        DetectionField::parse(text, Path::new(name))
            .unwrap_or_else(|e| panic!("the bundled detection field is valid: {e}"))
    }

    /// Reads a field file.
    pub fn load(path: &Path) -> Result<DetectionField, Error> {
        let text = crate::io::read_text(path)?;
        DetectionField::parse(&text, path)
    }

    /// Parses and checks field text; `file` names it in errors.
    pub fn parse(text: &str, file: &Path) -> Result<DetectionField, Error> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| Error::field(file, "(json)", e.to_string()))?;
        check_tag(
            &value,
            file,
            FIELD_FORMAT,
            FIELD_VERSION,
            "a tidemark detection field",
            "measure again with `tidemark noise field`",
        )?;
        let field: DetectionField = serde_json::from_value(value)
            .map_err(|e| Error::field(file, "(field)", e.to_string()))?;
        field.check(file)?;
        Ok(field)
    }

    fn check(&self, file: &Path) -> Result<(), Error> {
        self.camera
            .validate()
            .map_err(|e| Error::field(file, "camera", e.to_string()))?;
        if !(self.marker_size.is_finite() && self.marker_size > 0.0) {
            return Err(Error::field(
                file,
                "marker_size",
                format!("{}: must be positive", self.marker_size),
            ));
        }
        if !(self.threshold > 0.0 && self.threshold <= 1.0) {
            return Err(Error::field(
                file,
                "threshold",
                format!("{}: must lie in (0, 1]", self.threshold),
            ));
        }
        let g = &self.grid;
        if g.midpoints
            || g.counts.iter().any(|&n| n < 2)
            || (0..3).any(|a| !(g.lo[a].is_finite() && g.hi[a].is_finite() && g.lo[a] < g.hi[a]))
        {
            return Err(Error::field(
                file,
                "grid",
                "needs at least 2 points an axis, end points included, and lo < hi",
            ));
        }
        if self.trials.per_point == 0 {
            return Err(Error::field(file, "trials.per_point", "must be at least 1"));
        }
        if self.found.len() != g.len() {
            return Err(Error::field(
                file,
                "found",
                format!(
                    "{} counts for a grid of {} points",
                    self.found.len(),
                    g.len()
                ),
            ));
        }
        if let Some(k) = self.found.iter().position(|&n| n > self.trials.per_point) {
            return Err(Error::field(
                file,
                format!("found[{k}]"),
                format!(
                    "{} found in {} trials",
                    self.found[k], self.trials.per_point
                ),
            ));
        }
        Ok(())
    }

    /// The recall measured at grid point (i, j, k).
    pub fn recall_at(&self, i: usize, j: usize, k: usize) -> f64 {
        self.found[self.index(i, j, k)] as f64 / self.trials.per_point as f64
    }

    fn index(&self, i: usize, j: usize, k: usize) -> usize {
        let [nx, ny, _] = self.grid.counts;
        (k * ny + j) * nx + i
    }

    /// Whether grid point (i, j, k)'s trials are consistent with a recall
    /// of at least the threshold: its misses are not too many for that
    /// recall at 5 % significance (a one-sided binomial test). With 64
    /// trials and 99 %, up to 2 misses pass: one miss in 64 (98.4 %) is
    /// what a 99 % detector shows nearly half the time.
    pub fn accepted_at(&self, i: usize, j: usize, k: usize) -> bool {
        let misses = self.trials.per_point - self.found[self.index(i, j, k)];
        misses <= self.allowed_misses()
    }

    /// The most misses a grid point may show and pass `accepted_at`.
    pub fn allowed_misses(&self) -> u32 {
        let n = self.trials.per_point;
        let q = 1.0 - self.threshold;
        // P(X ≥ m) for X ~ Binomial(n, q), summed from the bottom.
        let mut below = 0.0;
        let mut term = (1.0 - q).powi(n as i32);
        for m in 0..=n {
            // `below` is P(X < m); m misses pass while P(X ≥ m) ≥ 5 %.
            if 1.0 - below < 0.05 {
                return m.saturating_sub(1);
            }
            below += term;
            term *= (n - m) as f64 / (m + 1) as f64 * q / (1.0 - q).max(1e-300);
        }
        n
    }

    /// A per-point value `v` at relative position `r`: bilinear within the
    /// two depth layers around r.z, each taken where the ray from the
    /// camera through `r` crosses it, then linear between them (the lamp's
    /// beam and the lens depend on the angle off the axis, so along a ray
    /// only the distance changes: interpolating along rays keeps the
    /// field's cone sharp near the camera). 0 outside the grid's box.
    fn along_rays(&self, r: &Vector3<f64>, v: impl Fn(usize, usize, usize) -> f64) -> f64 {
        let g = &self.grid;
        if !(r.z >= g.lo[2] && r.z <= g.hi[2]) {
            return 0.0;
        }
        let cell = |a: usize, x: f64| -> Option<(usize, f64)> {
            let n = g.counts[a];
            let t = (x - g.lo[a]) / (g.hi[a] - g.lo[a]) * (n - 1) as f64;
            if !(t >= -1e-9 && t <= (n - 1) as f64 + 1e-9) {
                return None;
            }
            let t = t.clamp(0.0, (n - 1) as f64);
            let i = (t.floor() as usize).min(n - 2);
            Some((i, t - i as f64))
        };
        let Some((k, tz)) = cell(2, r.z) else {
            return 0.0;
        };
        let mut sum = 0.0;
        for (dk, wz) in [(0, 1.0 - tz), (1, tz)] {
            if wz <= 0.0 {
                continue;
            }
            let kk = k + dk;
            let s = g.coord(2, kk) / r.z;
            let (Some((i, tx)), Some((j, ty))) = (cell(0, r.x * s), cell(1, r.y * s)) else {
                continue;
            };
            for (di, wx) in [(0, 1.0 - tx), (1, tx)] {
                for (dj, wy) in [(0, 1.0 - ty), (1, ty)] {
                    let w = wz * wx * wy;
                    if w > 0.0 {
                        sum += w * v(i + di, j + dj, kk);
                    }
                }
            }
        }
        sum
    }

    /// The recall at a relative position of a marker of the field's size,
    /// interpolated along rays between the grid's points; 0 outside the
    /// grid's box (no evidence there).
    pub fn recall(&self, r: &Vector3<f64>) -> f64 {
        self.along_rays(r, |i, j, k| self.recall_at(i, j, k))
    }

    /// Whether a marker of side `side` at relative position `r` is in view:
    /// at the position where a marker of the field's size makes the same
    /// image (r scaled by the sizes' ratio, as the noise model is), every
    /// grid point the interpolation along the ray draws on passed
    /// `accepted_at`. Between a passing and a failing point the recall is
    /// not known to reach the threshold (the lamp's edge falls from all
    /// found to none within one cell: 64 of 64 at 64.6° off the axis, 1 of
    /// 64 at 67.9°, 0.36 m deep), so there it is not in view.
    pub fn in_view(&self, r: &Vector3<f64>, side: f64) -> bool {
        let r = self.same_image(r, side);
        self.along_rays(&r, |i, j, k| f64::from(u8::from(self.accepted_at(i, j, k)))) >= 1.0 - 1e-9
    }

    /// The recall of a marker of side `side` at `r`, as `in_view` scales it.
    pub fn recall_of(&self, r: &Vector3<f64>, side: f64) -> f64 {
        self.recall(&self.same_image(r, side))
    }

    /// Where a marker of the field's size makes the image a marker of side
    /// `side` makes at `r`.
    fn same_image(&self, r: &Vector3<f64>, side: f64) -> Vector3<f64> {
        r * (self.marker_size / side)
    }

    /// The largest distance from the camera at which a marker straight
    /// below (on the axis) is in view, m: a summary for people.
    pub fn reach_on_axis(&self) -> f64 {
        let (lo, hi) = (self.grid.lo[2], self.grid.hi[2]);
        let steps = 400;
        (0..=steps)
            .map(|s| lo + (hi - lo) * s as f64 / steps as f64)
            .filter(|&z| self.in_view(&Vector3::new(0.0, 0.0, z), self.marker_size))
            .fold(0.0, f64::max)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a field serializes") + "\n"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::default_camera;

    fn field(found: impl Fn(usize, usize, usize) -> u32) -> DetectionField {
        let grid = Grid {
            lo: [-1.0, -1.0, 0.5],
            hi: [1.0, 1.0, 1.5],
            counts: [3, 3, 3],
            midpoints: false,
        };
        let mut counts = Vec::new();
        for k in 0..3 {
            for j in 0..3 {
                for i in 0..3 {
                    counts.push(found(i, j, k));
                }
            }
        }
        let trials = FieldTrials {
            per_point: 10,
            max_tilt_deg: 0.0,
            seed: 1,
            seabed: "Flat".into(),
            altitude: 0.6,
            frames: 0,
            misreads: 0,
        };
        DetectionField::new(
            Family::ArucoOriginal,
            0.1,
            default_camera(),
            grid,
            trials,
            counts,
        )
    }

    #[test]
    fn recall_is_the_count_at_grid_points_and_linear_between() {
        // found = 10 − 5k: recall 1, 0.5, 0 at z = 0.5, 1.0, 1.5.
        let f = field(|_, _, k| 10 - 5 * k as u32);
        for (z, want) in [(0.5, 1.0), (1.0, 0.5), (1.5, 0.0), (0.75, 0.75), (1.2, 0.3)] {
            let got = f.recall(&Vector3::new(0.3, -0.7, z));
            assert!((got - want).abs() < 1e-12, "z {z}: {got} against {want}");
        }
        // Outside the box there is no evidence.
        assert_eq!(f.recall(&Vector3::new(0.0, 0.0, 1.6)), 0.0);
        assert_eq!(f.recall(&Vector3::new(1.01, 0.0, 1.0)), 0.0);
        // 99 % in 10 trials lets one miss pass (P = 9.6 % of one or
        // more), not two (P = 0.43 %): only the first layer passes, and
        // nothing beyond it is known to be seen.
        assert_eq!(f.allowed_misses(), 1);
        assert!(f.in_view(&Vector3::new(0.0, 0.0, 0.5), 0.1));
        assert!(!f.in_view(&Vector3::new(0.0, 0.0, 0.51), 0.1));
        // A marker twice the size makes the image of one at half the
        // distance.
        assert!(f.in_view(&Vector3::new(0.0, 0.0, 1.0), 0.2));
        assert!((f.reach_on_axis() - 0.5).abs() < 0.01);
    }

    #[test]
    fn between_layers_the_field_is_followed_along_the_ray_from_the_camera() {
        // Recall a function of the angle off the axis alone, linear in
        // x/z: (x/z + 2)/4 at every grid point (12 trials: 3·(x/z + 2)
        // found). Along the ray through r, x/z does not change, so the
        // interpolated recall is exact anywhere the ray stays in the box;
        // plain trilinear interpolation would not be.
        let mut f = field(|i, _, k| {
            let (x, z) = (i as f64 - 1.0, 0.5 + 0.5 * k as f64);
            (3.0 * (x / z + 2.0)).round() as u32
        });
        f.trials.per_point = 12;
        for r in [
            Vector3::new(0.3, 0.2, 0.8),
            Vector3::new(-0.45, 0.5, 0.6),
            Vector3::new(0.7, -0.3, 1.4),
        ] {
            let want = (r.x / r.z + 2.0) / 4.0;
            assert!(
                (f.recall(&r) - want).abs() < 1e-12,
                "{r:?}: {} against {want}",
                f.recall(&r)
            );
        }
    }

    #[test]
    fn allowed_misses_follow_the_binomial_tail() {
        let mut f = field(|_, _, _| 0);
        // Worked with exact binomial tails: the largest m with P(X ≥ m) ≥ 5 %.
        for (n, want) in [(10, 1), (64, 2), (200, 5), (1, 0)] {
            f.trials.per_point = n;
            assert_eq!(f.allowed_misses(), want, "{n} trials");
        }
    }

    #[test]
    fn a_file_round_trips_and_bad_counts_name_their_field() {
        let f = field(|i, j, _| (i + j) as u32);
        let back = DetectionField::parse(&f.to_json(), Path::new("f.json")).unwrap();
        assert_eq!(back, f);
        let mut bad = f.clone();
        bad.found[4] = 11;
        let e = DetectionField::parse(&bad.to_json(), Path::new("f.json")).unwrap_err();
        assert!(e.to_string().contains("f.json: field `found[4]`"), "{e}");
        let mut short = f.clone();
        short.found.pop();
        let e = DetectionField::parse(&short.to_json(), Path::new("f.json")).unwrap_err();
        assert!(e.to_string().contains("field `found`"), "{e}");
        let e = DetectionField::parse("{\"format\": \"x\"}", Path::new("f.json")).unwrap_err();
        assert!(e.to_string().contains("field `format`"), "{e}");
    }

    #[test]
    fn the_bundled_fields_reach_past_the_working_altitude_on_the_axis() {
        // The shipped scenes work 0.6 m above their markers; every bundled
        // field must find a marker straight below from there.
        for family in Family::ALL {
            let f = DetectionField::default_for(family);
            assert_eq!(f.family, family);
            assert!(f.reach_on_axis() > 0.6, "{family:?}: {}", f.reach_on_axis());
        }
    }
}
