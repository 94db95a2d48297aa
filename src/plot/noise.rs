//! The paper's Fig. 3(b) (the largest eigenvector predicted along r
//! against the measured one over the held-out field) as figures, for PNG;
//! `uncertainty::eigenvector_svg` draws the same two views as SVG.

use super::{Figure, Line};
use crate::uncertainty::Case;

/// A top view at the depth nearest 1 m and a side view through y ≈ 0: from
/// each held-out position a short segment along −r (predicted) and one
/// along the measured eigenvector, both pointing towards the camera.
pub fn eigenvector_figures(cases: &[Case]) -> Vec<Figure> {
    let nearest = |values: &mut dyn Iterator<Item = f64>, target: f64| {
        values.fold(f64::NAN, |best, v| {
            if best.is_nan() || (v - target).abs() < (best - target).abs() {
                v
            } else {
                best
            }
        })
    };
    let z = nearest(&mut cases.iter().map(|c| c.stats.position.z), 1.0);
    let y = nearest(&mut cases.iter().map(|c| c.stats.position.y), 0.0);
    let len = 0.09;
    let view = |title: String, axes: (usize, usize), keep: &dyn Fn(&Case) -> bool| {
        let (mut predicted, mut measured) = (Vec::new(), Vec::new());
        for c in cases.iter().filter(|c| keep(c)) {
            let r = c.stats.position;
            let v = c.stats.largest_eigenvector;
            // Eigenvectors have no sign: the measured one drawn the way
            // −r points.
            let v = if v.dot(&r) < 0.0 { v } else { -v };
            let p = -r.normalize();
            for (out, d) in [(&mut predicted, p), (&mut measured, v)] {
                out.push(Some((r[axes.0], r[axes.1])));
                out.push(Some((
                    r[axes.0] + len * d[axes.0],
                    r[axes.1] + len * d[axes.1],
                )));
                out.push(None);
            }
        }
        let name = |k: usize| ["x, m", "y, m", "z (depth), m"][k].to_string();
        Figure {
            title,
            x_label: name(axes.0),
            y_label: name(axes.1),
            lines: vec![
                Line {
                    label: "predicted, along r".into(),
                    points: predicted,
                },
                Line {
                    label: "measured".into(),
                    points: measured,
                },
            ],
            equal_aspect: true,
            ..Default::default()
        }
    };
    vec![
        view(
            format!("largest eigenvector, top view at depth z = {z:.3} m"),
            (0, 1),
            &|c| (c.stats.position.z - z).abs() < 1e-9,
        ),
        view(
            format!("largest eigenvector, side view at y = {y:.3} m"),
            (0, 2),
            &|c| (c.stats.position.y - y).abs() < 1e-9,
        ),
    ]
}
