//! Readers for fisheye calibration files: OpenCV FileStorage YAML
//! (`%YAML:1.0`, `!!opencv-matrix`), ROS `camera_info` YAML with
//! `distortion_model: equidistant`, Kalibr camchains (`pinhole` +
//! `equidistant`), and the parameter files of the Spinnaker camera driver
//! the authors' stack runs (`cam_ids`, `intrinsic_coeffs`,
//! `distortion_coeffs`, one row a camera; see `Reader::driver` for how
//! its `distortion_model` label is read). Every missing or malformed field is an error that names the
//! file and the field; a calibration in another lens model is refused rather
//! than misread as Kannala–Brandt.

use super::kb::KannalaBrandt;
use super::yaml::{self, Yaml};
use crate::error::Error;
use std::path::Path;

/// The authors' camera under water (Blackfly S + Senko fisheye, their 2024
/// tank calibration), as shipped in
/// `assets/cameras/blackfly_senko_tank_spinnaker.yaml`: the default of
/// every scene, since every scene is under water.
pub const DEFAULT_CAMERA_YAML: &str =
    include_str!("../../assets/cameras/blackfly_senko_tank_spinnaker.yaml");

/// The same camera calibrated in air, as shipped in
/// `assets/cameras/blackfly_senko.yaml`.
pub const LAND_CAMERA_YAML: &str = include_str!("../../assets/cameras/blackfly_senko.yaml");

/// The default camera: the authors' FLIR Blackfly S with the Senko
/// fisheye in its housing, calibrated under water. A calibration made
/// through the housing's port in water holds the port's refraction (the
/// tank's focal length is 12.5% longer than the land one's); the twin
/// renders and localizes in water, so it uses this one.
pub fn default_camera() -> KannalaBrandt {
    parse_camera(
        DEFAULT_CAMERA_YAML,
        Path::new("assets/cameras/blackfly_senko_tank_spinnaker.yaml"),
    )
    .expect("the bundled camera file is valid (tested)")
}

/// The same camera calibrated in air (DESIGN.md's defaults): right for
/// frames taken out of the water, wrong under it.
pub fn land_camera() -> KannalaBrandt {
    parse_camera(
        LAND_CAMERA_YAML,
        Path::new("assets/cameras/blackfly_senko.yaml"),
    )
    .expect("the bundled camera file is valid (tested)")
}

/// Reads a calibration file in any of the supported formats.
pub fn load_camera(path: &Path) -> Result<KannalaBrandt, Error> {
    let text = crate::io::read_text(path)?;
    parse_camera(&text, path)
}

/// Parses calibration text; `file` names it in errors.
pub fn parse_camera(text: &str, file: &Path) -> Result<KannalaBrandt, Error> {
    let doc = yaml::parse(text).map_err(|e| Error::Syntax {
        file: file.to_path_buf(),
        line: e.line,
        reason: e.reason,
    })?;
    let Yaml::Map(entries) = &doc else {
        return Err(Error::field(
            file,
            "(top level)",
            "expected a mapping of calibration fields",
        ));
    };
    let reader = Reader { file };
    if let Some((name, cam)) = entries
        .iter()
        .find(|(k, v)| k.starts_with("cam") && v.get("camera_model").is_some())
    {
        return reader.kalibr(cam, name);
    }
    if doc.get("camera_matrix").is_some() || doc.get("K").is_some() {
        return reader.opencv_or_ros(&doc);
    }
    if doc.get("intrinsic_coeffs").is_some() {
        return reader.driver(&doc);
    }
    Err(Error::field(
        file,
        "camera_matrix",
        "missing: expected an OpenCV FileStorage or ROS camera_info file (camera_matrix, distortion_coefficients, image_width, image_height), a Kalibr camchain (cam0: camera_model, intrinsics, distortion_model, distortion_coeffs, resolution) or a Spinnaker driver file (cam_ids, intrinsic_coeffs, distortion_coeffs, image_width, image_height)",
    ))
}

struct Reader<'a> {
    file: &'a Path,
}

const FISHEYE_NAMES: [&str; 6] = [
    "equidistant",
    "fisheye",
    "kannala_brandt",
    "kannala-brandt",
    "kannalabrandt",
    "kb4",
];

impl Reader<'_> {
    fn err(&self, field: &str, reason: impl Into<String>) -> Error {
        Error::field(self.file, field, reason)
    }

    fn required<'y>(&self, doc: &'y Yaml, key: &str, path: &str) -> Result<&'y Yaml, Error> {
        match doc.get(key) {
            Some(Yaml::Null) | None => Err(self.err(path, "missing")),
            Some(v) => Ok(v),
        }
    }

    fn number(&self, v: &Yaml, field: &str) -> Result<f64, Error> {
        v.as_f64()
            .ok_or_else(|| self.err(field, format!("expected a number, found {}", describe(v))))
    }

    fn numbers(&self, v: &Yaml, field: &str) -> Result<Vec<f64>, Error> {
        let items = v.as_seq().ok_or_else(|| {
            self.err(
                field,
                format!("expected a list of numbers, found {}", describe(v)),
            )
        })?;
        let mut out = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            match item {
                // Kalibr and some writers nest rows.
                Yaml::Seq(_) => out.extend(self.numbers(item, &format!("{field}[{i}]"))?),
                _ => out.push(self.number(item, &format!("{field}[{i}]"))?),
            }
        }
        Ok(out)
    }

    fn dimension(&self, v: &Yaml, field: &str) -> Result<u32, Error> {
        let x = self.number(v, field)?;
        if (1.0..=1e6).contains(&x) && x.fract() == 0.0 {
            Ok(x as u32)
        } else {
            Err(self.err(
                field,
                format!("{x} is not a positive whole number of pixels"),
            ))
        }
    }

    /// A matrix given as `{rows, cols, data}` (OpenCV, ROS) or as a list.
    fn matrix(&self, doc: &Yaml, key: &str) -> Result<Vec<f64>, Error> {
        let v = self.required(doc, key, key)?;
        match v {
            Yaml::Map(_) => {
                let data = self.numbers(
                    self.required(v, "data", &format!("{key}.data"))?,
                    &format!("{key}.data"),
                )?;
                if let (Some(r), Some(c)) = (v.get("rows"), v.get("cols")) {
                    let rows = self.number(r, &format!("{key}.rows"))?;
                    let cols = self.number(c, &format!("{key}.cols"))?;
                    if (rows * cols) as usize != data.len() {
                        return Err(self.err(
                            &format!("{key}.data"),
                            format!(
                                "has {} values but rows x cols = {rows} x {cols}",
                                data.len()
                            ),
                        ));
                    }
                }
                Ok(data)
            }
            _ => self.numbers(v, key),
        }
    }

    /// A camera from [fx, fy, cx, cy], k1..k4 and (width, height).
    fn build(
        &self,
        intrinsics: [f64; 4],
        k: [f64; 4],
        size: (u32, u32),
        prefix: &str,
    ) -> Result<KannalaBrandt, Error> {
        let [fx, fy, cx, cy] = intrinsics;
        KannalaBrandt::new(fx, fy, cx, cy, k, size.0, size.1).map_err(|e| self.rename(e, prefix))
    }

    fn rename(&self, e: Error, prefix: &str) -> Error {
        match e {
            Error::Value {
                name,
                value,
                reason,
            } => self.err(&format!("{prefix}{name}"), format!("{value}: {reason}")),
            other => other,
        }
    }

    fn max_field(
        &self,
        cam: KannalaBrandt,
        doc: &Yaml,
        prefix: &str,
    ) -> Result<KannalaBrandt, Error> {
        match doc.get("max_field_angle_deg") {
            None | Some(Yaml::Null) => Ok(cam),
            Some(v) => {
                let field = format!("{prefix}max_field_angle_deg");
                let deg = self.number(v, &field)?;
                cam.with_max_theta(deg.to_radians()).map_err(|e| match e {
                    Error::Value { reason, .. } => self.err(&field, format!("{deg}°: {reason}")),
                    other => other,
                })
            }
        }
    }

    fn opencv_or_ros(&self, doc: &Yaml) -> Result<KannalaBrandt, Error> {
        let kkey = if doc.get("camera_matrix").is_some() {
            "camera_matrix"
        } else {
            "K"
        };
        let dkey = if doc.get("distortion_coefficients").is_some() || doc.get("D").is_none() {
            "distortion_coefficients"
        } else {
            "D"
        };
        // The lens model must be stated: four coefficients alone could be
        // the pinhole model's k1, k2, p1, p2.
        match doc.get("distortion_model").and_then(Yaml::as_str) {
            Some(m) if FISHEYE_NAMES.contains(&m.to_ascii_lowercase().as_str()) => {}
            Some(m) => {
                return Err(self.err("distortion_model", format!("`{m}` is not the fisheye (Kannala–Brandt) model; tidemark needs `equidistant` or `fisheye`")));
            }
            None => {
                let flagged = doc.get("fisheye_model").and_then(Yaml::as_f64) == Some(1.0);
                if !flagged {
                    return Err(self.err(
                        "distortion_model",
                        "missing: the file does not say it is a fisheye calibration; add `distortion_model: fisheye` (or `equidistant`) if its coefficients are Kannala–Brandt k1..k4",
                    ));
                }
            }
        }
        let kmat = self.matrix(doc, kkey)?;
        if kmat.len() != 9 {
            return Err(self.err(
                kkey,
                format!("expected a 3x3 matrix, found {} values", kmat.len()),
            ));
        }
        self.intrinsic_matrix(&kmat, kkey)?;
        let d = self.matrix(doc, dkey)?;
        if d.len() != 4 {
            return Err(self.err(
                dkey,
                format!(
                    "the fisheye model has 4 coefficients k1..k4, found {}",
                    d.len()
                ),
            ));
        }
        let (width, height) = self.image_size(doc)?;
        let cam = self.build(
            [kmat[0], kmat[4], kmat[2], kmat[5]],
            [d[0], d[1], d[2], d[3]],
            (width, height),
            &format!("{kkey}."),
        )?;
        let cam = self.skewed(cam, kmat[1], kkey)?;
        self.max_field(cam, doc, "")
    }

    /// `image_width` and `image_height`.
    fn image_size(&self, doc: &Yaml) -> Result<(u32, u32), Error> {
        let dim = |key: &str| self.dimension(self.required(doc, key, key)?, key);
        Ok((dim("image_width")?, dim("image_height")?))
    }

    /// Checks a row-major 3×3 intrinsic matrix [fx s cx; 0 fy cy; 0 0 1].
    fn intrinsic_matrix(&self, kmat: &[f64], key: &str) -> Result<(), Error> {
        if kmat[3] != 0.0 || kmat[6] != 0.0 || kmat[7] != 0.0 || kmat[8] != 1.0 {
            return Err(self.err(key, "is not an intrinsic matrix [fx s cx; 0 fy cy; 0 0 1]"));
        }
        Ok(())
    }

    fn skewed(&self, cam: KannalaBrandt, skew: f64, key: &str) -> Result<KannalaBrandt, Error> {
        cam.with_skew(skew).map_err(|e| match e {
            Error::Value { value, reason, .. } => {
                self.err(&format!("{key}[0][1]"), format!("skew {value}: {reason}"))
            }
            other => other,
        })
    }

    /// A Spinnaker camera-driver file (`spinnaker_sdk_camera_driver`'s
    /// parameters, as the authors' `param/flir_senko_*.yaml`): `cam_ids`,
    /// one row a camera in `intrinsic_coeffs` (row-major 3×3, skew
    /// included) and `distortion_coeffs`, `image_width`, `image_height`.
    /// The camera read is `master_cam`'s row where the file names one, or
    /// the only one.
    ///
    /// The label rule: the driver copies `distortion_model` into the ROS
    /// `camera_info` it publishes, and the authors' files say `plumb_bob`
    /// while their localization reads the coefficients with OpenCV's
    /// fisheye model. ROS's `plumb_bob` has five coefficients (k1, k2, p1,
    /// p2, k3), so a file labelled `plumb_bob` with exactly four cannot be
    /// it and is read as Kannala–Brandt k1..k4 (their tank calibration).
    /// Five under `plumb_bob` are the pinhole model's as far as the file
    /// can say (their land calibration's fifth is 0, as a pinhole k3 often
    /// is), so they are refused unless the file adds `lens_model: fisheye`,
    /// tidemark's override, which reads the first four (the fifth must be
    /// 0). The fisheye names as the label read as fisheye too; any other
    /// label is refused.
    fn driver(&self, doc: &Yaml) -> Result<KannalaBrandt, Error> {
        let ids = self
            .required(doc, "cam_ids", "cam_ids")?
            .as_seq()
            .ok_or_else(|| self.err("cam_ids", "expected a list of camera serial numbers"))?;
        let row = match doc.get("master_cam") {
            Some(Yaml::Null) | None if ids.len() == 1 => 0,
            Some(Yaml::Null) | None => {
                return Err(self.err(
                    "master_cam",
                    format!(
                        "missing: the file holds {} cameras; name the one to read",
                        ids.len()
                    ),
                ));
            }
            Some(m) => {
                let want = m.as_str().unwrap_or("");
                ids.iter()
                    .position(|id| id.as_str() == Some(want))
                    .ok_or_else(|| {
                        self.err("master_cam", format!("`{want}` is not one of cam_ids"))
                    })?
            }
        };
        let rows = |key: &str, width: usize| -> Result<Vec<f64>, Error> {
            let v = self.required(doc, key, key)?;
            let list = v.as_seq().ok_or_else(|| {
                self.err(
                    key,
                    format!("expected one row a camera, found {}", describe(v)),
                )
            })?;
            let field = format!("{key}[{row}]");
            let r = list.get(row).ok_or_else(|| {
                self.err(
                    &field,
                    format!("missing: {} row(s) for {} camera(s)", list.len(), ids.len()),
                )
            })?;
            let r = self.numbers(r, &field)?;
            if r.len() != width {
                return Err(self.err(
                    &field,
                    format!("expected {width} values, found {}", r.len()),
                ));
            }
            Ok(r)
        };
        let kmat = rows("intrinsic_coeffs", 9)?;
        let field = format!("intrinsic_coeffs[{row}]");
        self.intrinsic_matrix(&kmat, &field)?;
        let d = {
            let v = self.required(doc, "distortion_coeffs", "distortion_coeffs")?;
            let r = v
                .as_seq()
                .and_then(|l| l.get(row))
                .ok_or_else(|| self.err(&format!("distortion_coeffs[{row}]"), "missing"))?;
            self.numbers(r, &format!("distortion_coeffs[{row}]"))?
        };
        let label = doc
            .get("distortion_model")
            .and_then(Yaml::as_str)
            .unwrap_or("")
            .to_ascii_lowercase();
        let fisheye_name = |l: &str| FISHEYE_NAMES.contains(&l.to_ascii_lowercase().as_str());
        let forced = match doc.get("lens_model") {
            None | Some(Yaml::Null) => false,
            Some(v) => match v.as_str() {
                Some(m) if fisheye_name(m) => true,
                _ => {
                    return Err(self.err(
                        "lens_model",
                        format!("{}: tidemark reads only `fisheye` here", describe(v)),
                    ));
                }
            },
        };
        let dfield = format!("distortion_coeffs[{row}]");
        // A fifth coefficient of 0 (a plumb_bob k3 slot left empty) is
        // dropped where the file is read as fisheye.
        let four = d.len() == 4 || (d.len() == 5 && d[4] == 0.0);
        match (label.as_str(), d.len()) {
            _ if forced || fisheye_name(&label) => {
                if !four {
                    return Err(self.err(
                        &dfield,
                        format!(
                            "the fisheye model has 4 coefficients k1..k4, found {}",
                            d.len()
                        ),
                    ));
                }
            }
            ("plumb_bob", 4) => {}
            ("plumb_bob", n) => {
                return Err(self.err(
                    &dfield,
                    format!("{n} coefficients labelled `plumb_bob`: the pinhole model (k1, k2, p1, p2, k3), which tidemark does not read; if they are the fisheye model's k1..k4 (and a 0), as in the authors' land calibration, add `lens_model: fisheye` to the file"),
                ));
            }
            ("", _) => {
                return Err(self.err(
                    "distortion_model",
                    "missing: the file does not say which lens model its coefficients are for (add `lens_model: fisheye` if they are Kannala–Brandt k1..k4)",
                ));
            }
            (other, _) => {
                return Err(self.err(
                    "distortion_model",
                    format!("`{other}` is not the fisheye (Kannala–Brandt) model"),
                ));
            }
        }
        let (width, height) = self.image_size(doc)?;
        let cam = self.build(
            [kmat[0], kmat[4], kmat[2], kmat[5]],
            [d[0], d[1], d[2], d[3]],
            (width, height),
            &format!("{field}."),
        )?;
        let cam = self.skewed(cam, kmat[1], &field)?;
        self.max_field(cam, doc, "")
    }

    fn kalibr(&self, cam: &Yaml, name: &str) -> Result<KannalaBrandt, Error> {
        let f = |k: &str| format!("{name}.{k}");
        let model = self
            .required(cam, "camera_model", &f("camera_model"))?
            .as_str()
            .unwrap_or("");
        if model != "pinhole" {
            return Err(self.err(&f("camera_model"), format!("`{model}` is not supported; tidemark reads `pinhole` with `equidistant` distortion")));
        }
        let dist = self
            .required(cam, "distortion_model", &f("distortion_model"))?
            .as_str()
            .unwrap_or("");
        if dist != "equidistant" {
            return Err(self.err(&f("distortion_model"), format!("`{dist}` is not the fisheye (Kannala–Brandt) model; tidemark needs `equidistant`")));
        }
        let intr = self.numbers(
            self.required(cam, "intrinsics", &f("intrinsics"))?,
            &f("intrinsics"),
        )?;
        if intr.len() != 4 {
            return Err(self.err(
                &f("intrinsics"),
                format!("expected [fu, fv, pu, pv], found {} values", intr.len()),
            ));
        }
        let d = self.numbers(
            self.required(cam, "distortion_coeffs", &f("distortion_coeffs"))?,
            &f("distortion_coeffs"),
        )?;
        if d.len() != 4 {
            return Err(self.err(
                &f("distortion_coeffs"),
                format!(
                    "the equidistant model has 4 coefficients, found {}",
                    d.len()
                ),
            ));
        }
        let res = self.required(cam, "resolution", &f("resolution"))?;
        let items = res
            .as_seq()
            .filter(|s| s.len() == 2)
            .ok_or_else(|| self.err(&f("resolution"), "expected [width, height]"))?;
        let width = self.dimension(&items[0], &f("resolution[0]"))?;
        let height = self.dimension(&items[1], &f("resolution[1]"))?;
        let camera = self.build(
            [intr[0], intr[1], intr[2], intr[3]],
            [d[0], d[1], d[2], d[3]],
            (width, height),
            &f("intrinsics."),
        )?;
        self.max_field(camera, cam, &f(""))
    }
}

fn describe(v: &Yaml) -> String {
    match v {
        Yaml::Scalar(s) => format!("`{s}`"),
        Yaml::Seq(_) => "a list".into(),
        Yaml::Map(_) => "a mapping".into(),
        Yaml::Null => "nothing".into(),
    }
}
