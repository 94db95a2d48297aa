//! Figures as PNG and SVG (the `plotters` crate): a `Figure` is what one
//! panel shows — lines, points with error bars, shaded spans of x,
//! horizontal reference levels, footprints — and `render` draws one or
//! more panels stacked into one file. `mission.rs` makes a mission's
//! figures from its report or its recording, `sweep.rs` a sweep's and
//! Table I's, `noise.rs` the paper's Fig. 3(b).

mod mission;
mod noise;
mod sweep;

pub use mission::{MissionSeries, mission_figures, read_recording, read_report};
pub use noise::eigenvector_figures;
pub use sweep::{read_sweep, sweep_figure, table_one_figure};

use plotters::coord::Shift;
use plotters::prelude::*;
use std::sync::Once;

/// The colours of a figure's series, in order (Okabe & Ito's palette for
/// colour-blind readers, "Color Universal Design", 2008).
pub const PALETTE: [(u8, u8, u8); 7] = [
    (0, 114, 178),
    (213, 94, 0),
    (0, 158, 115),
    (204, 121, 167),
    (230, 159, 0),
    (86, 180, 233),
    (0, 0, 0),
];

/// A connected line (a gap where consecutive points are `None`).
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    pub label: String,
    pub points: Vec<Option<(f64, f64)>>,
}

/// Points with an error bar each (low, high), e.g. rates with their
/// Wilson intervals.
#[derive(Clone, Debug, PartialEq)]
pub struct Points {
    pub label: String,
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// One panel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Figure {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub lines: Vec<Line>,
    pub points: Vec<Points>,
    /// Spans of x shaded behind the series, alternating two greys, with a
    /// label each (e.g. the actions).
    pub spans: Vec<(f64, f64, String)>,
    /// Horizontal lines across the panel, with a label.
    pub levels: Vec<(String, f64)>,
    /// Rectangles (x0, y0, x1, y1) drawn as outlines, e.g. blocks' footprints.
    pub rects: Vec<[f64; 4]>,
    /// Names for x = 0, 1, … instead of numbers.
    pub x_names: Option<Vec<String>>,
    /// Fixed y range; default: the data's, padded.
    pub y_range: Option<(f64, f64)>,
    /// One metre on x as long as one on y (a map).
    pub equal_aspect: bool,
    /// The legend in the lower right corner instead of the upper right
    /// (for series that run along the top).
    pub legend_below: bool,
}

/// The file formats `render` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Png,
    Svg,
}

impl Format {
    /// The format of a file name's extension.
    pub fn of(path: &std::path::Path) -> Option<Format> {
        match path.extension()?.to_str()? {
            "png" => Some(Format::Png),
            "svg" => Some(Format::Svg),
            _ => None,
        }
    }
}

/// Width of a panel and height of each, pixels.
pub const SIZE: (u32, u32) = (1000, 420);

static FONT: Once = Once::new();

/// The bundled DejaVu Sans (`assets/fonts`): the PNG backend draws its
/// text with it, and both backends measure text with it.
fn font() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The bundled file is a valid font; a failure would leave the
            // text out, not the figure.
            let _ = plotters::style::register_font("sans-serif", style, bytes);
        }
    });
}

/// Draws `figures` stacked top to bottom, each `SIZE`.
pub fn render(figures: &[Figure], format: Format) -> Result<Vec<u8>, String> {
    let (w, h) = (SIZE.0, SIZE.1 * figures.len().max(1) as u32);
    // Both backends measure text with it.
    font();
    match format {
        Format::Svg => {
            let mut svg = String::new();
            {
                let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
                draw_all(&root, figures)?;
                root.present().map_err(|e| e.to_string())?;
            }
            Ok(svg.into_bytes())
        }
        Format::Png => {
            let mut rgb = vec![0u8; (w * h * 3) as usize];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
                draw_all(&root, figures)?;
                root.present().map_err(|e| e.to_string())?;
            }
            let mut png = Vec::new();
            use image::ImageEncoder;
            image::codecs::png::PngEncoder::new(&mut png)
                .write_image(&rgb, w, h, image::ExtendedColorType::Rgb8)
                .map_err(|e| e.to_string())?;
            Ok(png)
        }
    }
}

fn draw_all<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    figures: &[Figure],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((figures.len().max(1), 1));
    for (f, area) in figures.iter().zip(panels.iter()) {
        draw(area, f).map_err(|e| format!("{}: {e}", f.title))?;
    }
    Ok(())
}

fn colour(k: usize) -> RGBColor {
    let (r, g, b) = PALETTE[k % PALETTE.len()];
    RGBColor(r, g, b)
}

/// The range of `values` padded by 5% (a unit range round a single value).
fn padded(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    f: &Figure,
) -> Result<(), Box<dyn std::error::Error + 'static>>
where
    DB::ErrorType: 'static,
{
    let xs = f
        .lines
        .iter()
        .flat_map(|l| l.points.iter().flatten().map(|p| p.0))
        .chain(f.points.iter().flat_map(|p| p.points.iter().map(|q| q.0)))
        .chain(f.spans.iter().flat_map(|s| [s.0, s.1]))
        .chain(f.rects.iter().flat_map(|r| [r[0], r[2]]));
    let ys = f
        .lines
        .iter()
        .flat_map(|l| l.points.iter().flatten().map(|p| p.1))
        .chain(
            f.points
                .iter()
                .flat_map(|p| p.points.iter().flat_map(|q| [q.1, q.2, q.3])),
        )
        .chain(f.levels.iter().map(|l| l.1))
        .chain(f.rects.iter().flat_map(|r| [r[1], r[3]]));
    let (mut x, mut y) = (padded(xs), f.y_range.unwrap_or_else(|| padded(ys)));
    if let Some(names) = &f.x_names {
        x = (-0.5, names.len() as f64 - 0.5);
    }
    if f.equal_aspect {
        // The plotting area is about (SIZE.0 − 90) × (SIZE.1 − 80) px.
        let ratio = (SIZE.0 as f64 - 90.0) / (SIZE.1 as f64 - 80.0);
        let (w, h) = (x.1 - x.0, y.1 - y.0);
        if w / h < ratio {
            let grow = 0.5 * (h * ratio - w);
            x = (x.0 - grow, x.1 + grow);
        } else {
            let grow = 0.5 * (w / ratio - h);
            y = (y.0 - grow, y.1 + grow);
        }
    }
    let mut chart = ChartBuilder::on(area)
        .caption(&f.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    let names = f.x_names.clone();
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(f.x_label.as_str())
        .y_desc(f.y_label.as_str())
        .light_line_style(WHITE.mix(0.0));
    let label = move |v: &f64| match &names {
        Some(n) => {
            let k = v.round();
            if (v - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < n.len() {
                n[k as usize].clone()
            } else {
                String::new()
            }
        }
        None => tick(*v),
    };
    if let Some(n) = &f.x_names {
        mesh.x_labels(n.len() * 2 + 1);
    }
    mesh.x_label_formatter(&label).draw()?;
    for (k, s) in f.spans.iter().enumerate() {
        let shade = if k % 2 == 0 {
            RGBColor(225, 225, 225)
        } else {
            RGBColor(242, 242, 242)
        };
        chart.draw_series(std::iter::once(Rectangle::new(
            [(s.0, y.0), (s.1, y.1)],
            shade.filled(),
        )))?;
    }
    for (k, (name, level)) in f.levels.iter().enumerate() {
        let c = RGBColor(120, 120, 120);
        let style = c.stroke_width(1);
        chart
            .draw_series(DashedLineSeries::new(
                [(x.0, *level), (x.1, *level)],
                8,
                5,
                style,
            ))?
            .label(format!("{name} ({level:.3})"))
            .legend(move |(px, py)| {
                PathElement::new(vec![(px, py), (px + 20, py)], c.stroke_width(1 + k as u32))
            });
    }
    for r in &f.rects {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(r[0], r[1]), (r[2], r[3])],
            RGBColor(150, 150, 150).stroke_width(1),
        )))?;
    }
    let mut k = 0;
    for l in &f.lines {
        let c = colour(k);
        k += 1;
        let mut first = true;
        for run in l.points.split(|p| p.is_none()) {
            let run: Vec<(f64, f64)> = run.iter().flatten().copied().collect();
            if run.is_empty() {
                continue;
            }
            let s = chart.draw_series(LineSeries::new(run, c.stroke_width(2)))?;
            if first {
                s.label(l.label.as_str())
                    .legend(move |(px, py)| PathElement::new(vec![(px, py), (px + 20, py)], c));
                first = false;
            }
        }
    }
    for p in &f.points {
        let c = colour(k);
        k += 1;
        chart.draw_series(
            p.points
                .iter()
                .map(|q| ErrorBar::new_vertical(q.0, q.2, q.1, q.3, c.filled(), 10)),
        )?;
        chart
            .draw_series(
                p.points
                    .iter()
                    .map(|q| Circle::new((q.0, q.1), 4, c.filled())),
            )?
            .label(p.label.as_str())
            .legend(move |(px, py)| Circle::new((px + 10, py), 4, c.filled()));
    }
    if !(f.lines.is_empty() && f.points.is_empty() && f.levels.is_empty()) {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(if f.legend_below {
                SeriesLabelPosition::LowerRight
            } else {
                SeriesLabelPosition::UpperRight
            })
            .draw()?;
    }
    Ok(())
}

/// A tick's value as a label: six decimals at most, trailing zeros cut,
/// so that a tick the axis reaches by adding steps (1.7999999999999998)
/// reads as the number it stands for (1.8).
fn tick(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

#[cfg(test)]
mod tests {
    use super::tick;

    #[test]
    fn ticks_read_as_the_numbers_they_stand_for() {
        assert_eq!(tick(1.7999999999999998), "1.8");
        assert_eq!(tick(0.1 + 0.2), "0.3");
        assert_eq!(tick(3600.0), "3600");
        assert_eq!(tick(-0.25), "-0.25");
        assert_eq!(tick(-1e-9), "0");
        assert_eq!(tick(0.0), "0");
    }
}
