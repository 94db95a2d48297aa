//! The paper's Fig. 3(b) as SVG: predicted (along r) against measured
//! largest-eigenvector directions over the held-out field, in a top view at
//! one depth and a side view through the camera's axis.

use super::model::Case;
use nalgebra::Vector3;
use std::fmt::Write;

struct Panel {
    title: String,
    /// Which coordinates are drawn (0 = x, 1 = y, 2 = z) and their ranges.
    axes: (usize, usize),
    range: ((f64, f64), (f64, f64)),
    cases: Vec<(Vector3<f64>, Vector3<f64>)>,
}

fn nearest_layer(values: impl Iterator<Item = f64>, target: f64) -> f64 {
    values.fold(f64::NAN, |best, v| {
        if best.is_nan() || (v - target).abs() < (best - target).abs() {
            v
        } else {
            best
        }
    })
}

/// Draws the two views of the held-out cases.
pub fn eigenvector_svg(cases: &[Case]) -> String {
    let z_layer = nearest_layer(cases.iter().map(|c| c.stats.position.z), 1.0);
    let y_layer = nearest_layer(cases.iter().map(|c| c.stats.position.y), 0.0);
    let pick = |keep: &dyn Fn(&Vector3<f64>) -> bool| -> Vec<(Vector3<f64>, Vector3<f64>)> {
        cases
            .iter()
            .filter(|c| keep(&c.stats.position))
            .map(|c| {
                let r = c.stats.position;
                let v = c.stats.largest_eigenvector;
                // Eigenvectors have no sign: draw the measured one pointing
                // the way r does.
                let v = if v.dot(&r) < 0.0 { -v } else { v };
                (r, v)
            })
            .collect()
    };
    let panels = [
        Panel {
            title: format!("top view, depth z = {z_layer:.3} m"),
            axes: (0, 1),
            range: ((-1.6, 1.6), (-1.6, 1.6)),
            cases: pick(&|p| (p.z - z_layer).abs() < 1e-9),
        },
        Panel {
            title: format!("side view, y = {y_layer:.3} m"),
            axes: (0, 2),
            range: ((-1.6, 1.6), (0.0, 2.1)),
            cases: pick(&|p| (p.y - y_layer).abs() < 1e-9),
        },
    ];
    let (pw, ph, margin) = (520.0, 520.0, 40.0);
    let width = 2.0 * pw + 3.0 * margin;
    let height = ph + 2.0 * margin + 30.0;
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="13">"#
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        svg,
        r#"<text x="{margin}" y="22">Largest eigenvector at each held-out marker position: predicted along r (wide, blue) and measured (thin, red); camera at the black cross</text>"#
    );
    for (k, panel) in panels.iter().enumerate() {
        let ox = margin + k as f64 * (pw + margin);
        let oy = margin + 20.0;
        let ((x0, x1), (y0, y1)) = panel.range;
        let sx = pw / (x1 - x0);
        let sy = ph / (y1 - y0);
        let s = sx.min(sy);
        let map = |a: f64, b: f64| (ox + (a - x0) * s, oy + (b - y0) * s);
        let _ = writeln!(
            svg,
            r#"<rect x="{ox}" y="{oy}" width="{}" height="{}" fill="none" stroke="grey"/>"#,
            (x1 - x0) * s,
            (y1 - y0) * s
        );
        let _ = writeln!(
            svg,
            r#"<text x="{ox}" y="{}">{}</text>"#,
            oy - 6.0,
            panel.title
        );
        let (cx, cy) = map(0.0, 0.0);
        let _ = writeln!(
            svg,
            r#"<path d="M{} {cy}h12M{cx} {}v12" stroke="black" stroke-width="2"/>"#,
            cx - 6.0,
            cy - 6.0
        );
        let len = 0.09;
        for (r, v) in &panel.cases {
            let (a, b) = panel.axes;
            let (px, py) = map(r[a], r[b]);
            // Both arrows point from the marker towards the camera.
            let pred = -r.normalize();
            let meas = -v;
            // Predicted wide and pale underneath, measured thin on top, so
            // that both show where they agree.
            for (dir, colour, width) in [
                (pred, "rgb(120,160,235)", 4.0),
                (meas, "rgb(200,30,20)", 1.2),
            ] {
                let (qx, qy) = map(r[a] + len * dir[a], r[b] + len * dir[b]);
                let _ = writeln!(
                    svg,
                    r#"<line x1="{px:.2}" y1="{py:.2}" x2="{qx:.2}" y2="{qy:.2}" stroke="{colour}" stroke-width="{width}" stroke-linecap="round"/>"#
                );
            }
            let _ = writeln!(
                svg,
                r#"<circle cx="{px:.2}" cy="{py:.2}" r="1.8" fill="dimgrey"/>"#
            );
        }
    }
    svg.push_str("</svg>\n");
    svg
}
