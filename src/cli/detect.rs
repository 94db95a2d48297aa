//! `tidemark detect`: markers in images, with positions and covariances.

use super::{Family, say};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use tidemark::camera::{default_camera, load_camera};
use tidemark::error::Error;
use tidemark::fiducial::{Detector, DetectorConfig, Dictionary, Gray};
use tidemark::localization::{DetectedMarker, detect_markers};
use tidemark::uncertainty::NoiseModel;

#[derive(Args)]
pub struct DetectArgs {
    /// Mono or colour images (PNG).
    #[arg(required = true)]
    images: Vec<PathBuf>,
    /// Camera calibration (OpenCV, ROS, Kalibr or Spinnaker driver YAML);
    /// default: the bundled Blackfly S with the Senko fisheye, calibrated
    /// under water (assets/cameras/blackfly_senko.yaml is its land
    /// calibration).
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Marker family.
    #[arg(long, value_enum, default_value_t = Family::ArucoOriginal)]
    family: Family,
    /// Side of the markers between the outer corners of the black border, m.
    #[arg(long, default_value_t = 0.1143, allow_negative_numbers = true)]
    marker_size: f64,
    /// Print one JSON object per image instead of text.
    #[arg(long)]
    json: bool,
}

/// One image's markers.
#[derive(serde::Serialize)]
struct ImageReport {
    image: String,
    detections: Vec<DetectedMarker>,
}

pub fn run(args: &DetectArgs) -> Result<ExitCode> {
    if !(args.marker_size.is_finite() && args.marker_size > 0.0) {
        return Err(Error::value("--marker-size", args.marker_size, "must be positive").into());
    }
    let camera = match &args.camera {
        Some(path) => load_camera(path)?,
        None => default_camera(),
    };
    let model = NoiseModel::default_model();
    let detector = Detector::new(
        Dictionary::of(args.family.into()),
        DetectorConfig::default(),
    );
    // Every image is read and searched before anything is printed.
    let mut reports = Vec::new();
    for path in &args.images {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let img = image::load_from_memory(&bytes)
            .map_err(|e| Error::io(path, format!("not a readable image: {e}")))?
            .to_luma8();
        if (img.width(), img.height()) != (camera.width, camera.height) {
            return Err(Error::io(
                path,
                format!(
                    "the image is {}x{} but the camera is calibrated for {}x{}",
                    img.width(),
                    img.height(),
                    camera.width,
                    camera.height
                ),
            )
            .into());
        }
        let gray = Gray {
            width: img.width(),
            height: img.height(),
            pixels: img.as_raw(),
        };
        reports.push(ImageReport {
            image: path.display().to_string(),
            detections: detect_markers(&detector, &gray, &camera, args.marker_size, &model),
        });
    }
    for r in &reports {
        if args.json {
            say!("{}", serde_json::to_string(r)?);
        } else {
            print_image(r);
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn print_image(r: &ImageReport) {
    say!("{}: {} marker(s)", r.image, r.detections.len());
    for d in &r.detections {
        let pos = match d.position {
            Some(p) => format!("at ({:.4}, {:.4}, {:.4}) m", p[0], p[1], p[2]),
            None => "no pose".to_string(),
        };
        let sd = d
            .covariance
            .map(|s| {
                format!(
                    ", σ diag ({:.2e}, {:.2e}, {:.2e}) m²",
                    s[0][0], s[1][1], s[2][2]
                )
            })
            .unwrap_or_default();
        let c = &d.corners;
        say!(
            "  id {} corners ({:.2}, {:.2}) ({:.2}, {:.2}) ({:.2}, {:.2}) ({:.2}, {:.2}) {pos}{sd}",
            d.id,
            c[0][0],
            c[0][1],
            c[1][0],
            c[1][1],
            c[2][0],
            c[2][1],
            c[3][0],
            c[3][1],
        );
    }
}
