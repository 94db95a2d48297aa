//! Structures: explicit slot lists, generators (wall, slab, box, stairs,
//! pyramid) and the authors' structure JSON format.

use crate::error::Error;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A slot on the foundation grid: (i, j) column, k layer (0 = the first
/// layer of blocks, resting on the foundation).
pub type Cell = [i32; 3];

/// How a scene file describes its structure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum StructureSpec {
    /// Explicit slots (i, j, k).
    Slots(Vec<(i32, i32, i32)>),
    /// A straight wall along x, `length` blocks long and `height` high.
    Wall { length: u32, height: u32 },
    /// A rectangular slab `x` × `y` blocks, `layers` deep (default 1).
    Slab {
        x: u32,
        y: u32,
        #[serde(default = "one")]
        layers: u32,
    },
    /// The four walls of a rectangular box, `height` layers high.
    Box { x: u32, y: u32, height: u32 },
    /// A staircase along x, `steps` steps (step s is s + 1 blocks high),
    /// `width` blocks wide along y.
    Stairs { width: u32, steps: u32 },
    /// A stepped pyramid on an `x` × `y` base; each layer is one block in
    /// from the one below on every side; at most `height` layers.
    Pyramid { x: u32, y: u32, height: u32 },
    /// The authors' structure JSON file (path relative to the scene file).
    Json(String),
}

fn one() -> u32 {
    1
}

/// A resolved structure: its slots and, from the authors' format, the
/// markers' start cells.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Structure {
    pub slots: Vec<Cell>,
    pub marker_starts: Vec<Cell>,
    /// Grid pitch given by the file (the authors' `cell_side_length`).
    pub pitch: Option<f64>,
}

const MAX_SLOTS: usize = 1_000_000;

impl StructureSpec {
    /// Expands the description of the scene file's `field` (`structure`,
    /// or `supply`); `scene` names the file in errors and anchors relative
    /// paths.
    pub fn resolve(&self, scene: &Path, field: &str) -> Result<Structure, Error> {
        let size_err =
            |what: &str| Error::field(scene, field, format!("{what} must be at least 1"));
        let check = |v: u32, what: &str| {
            if v == 0 {
                Err(size_err(what))
            } else {
                Ok(v as i32)
            }
        };
        let mut slots = Vec::new();
        let too_big = |n: u64| n > MAX_SLOTS as u64;
        match self {
            StructureSpec::Slots(list) => slots.extend(list.iter().map(|&(i, j, k)| [i, j, k])),
            StructureSpec::Wall { length, height } => {
                let (l, h) = (check(*length, "length")?, check(*height, "height")?);
                if too_big(l as u64 * h as u64) {
                    return Err(Error::field(scene, field, "more than a million slots"));
                }
                for k in 0..h {
                    for i in 0..l {
                        slots.push([i, 0, k]);
                    }
                }
            }
            StructureSpec::Slab { x, y, layers } => {
                let (x, y, h) = (check(*x, "x")?, check(*y, "y")?, check(*layers, "layers")?);
                if too_big(x as u64 * y as u64 * h as u64) {
                    return Err(Error::field(scene, field, "more than a million slots"));
                }
                for k in 0..h {
                    for j in 0..y {
                        for i in 0..x {
                            slots.push([i, j, k]);
                        }
                    }
                }
            }
            StructureSpec::Box { x, y, height } => {
                let (x, y, h) = (check(*x, "x")?, check(*y, "y")?, check(*height, "height")?);
                if too_big(2 * (x as u64 + y as u64) * h as u64) {
                    return Err(Error::field(scene, field, "more than a million slots"));
                }
                for k in 0..h {
                    for j in 0..y {
                        for i in 0..x {
                            if i == 0 || j == 0 || i == x - 1 || j == y - 1 {
                                slots.push([i, j, k]);
                            }
                        }
                    }
                }
            }
            StructureSpec::Stairs { width, steps } => {
                let (w, s) = (check(*width, "width")?, check(*steps, "steps")?);
                if too_big(w as u64 * s as u64 * (s as u64 + 1) / 2) {
                    return Err(Error::field(scene, field, "more than a million slots"));
                }
                for k in 0..s {
                    for j in 0..w {
                        for i in k..s {
                            slots.push([i, j, k]);
                        }
                    }
                }
            }
            StructureSpec::Pyramid { x, y, height } => {
                let (x, y, h) = (check(*x, "x")?, check(*y, "y")?, check(*height, "height")?);
                if too_big(x as u64 * y as u64 * h as u64) {
                    return Err(Error::field(scene, field, "more than a million slots"));
                }
                for k in 0..h {
                    if x - 2 * k <= 0 || y - 2 * k <= 0 {
                        break;
                    }
                    for j in k..y - k {
                        for i in k..x - k {
                            slots.push([i, j, k]);
                        }
                    }
                }
            }
            StructureSpec::Json(rel) => {
                let path = scene.parent().unwrap_or(Path::new(".")).join(rel);
                return read_authors_json(&path);
            }
        }
        Ok(Structure {
            slots,
            marker_starts: Vec::new(),
            pitch: None,
        })
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AuthorsFile {
    dimension_x: u32,
    dimension_y: u32,
    dimension_z: u32,
    cell_side_length: f64,
    structure: Vec<AuthorsCell>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AuthorsCell {
    x: f64,
    y: f64,
    z: f64,
    block_type: String,
}

/// Reads the authors' structure format: `{dimension_x, dimension_y,
/// dimension_z, cell_side_length, structure: [{x, y, z, block_type}]}` with
/// cell indices and `block_type` either `normal` (a block) or
/// `localization` (a marker's start).
pub fn read_authors_json(path: &Path) -> Result<Structure, Error> {
    let text = crate::io::read_text(path)?;
    let file: AuthorsFile = serde_json::from_str(&text).map_err(|e| Error::Syntax {
        file: path.to_path_buf(),
        line: e.line(),
        reason: format!("column {}: {e}", e.column()),
    })?;
    if !(file.cell_side_length.is_finite() && file.cell_side_length > 0.0) {
        return Err(Error::field(
            path,
            "cell_side_length",
            format!("{}: must be positive", file.cell_side_length),
        ));
    }
    let dims = [file.dimension_x, file.dimension_y, file.dimension_z];
    let mut out = Structure {
        pitch: Some(file.cell_side_length),
        ..Structure::default()
    };
    for (n, c) in file.structure.iter().enumerate() {
        let mut cell = [0i32; 3];
        for (a, (name, v)) in [("x", c.x), ("y", c.y), ("z", c.z)].into_iter().enumerate() {
            if !(v.is_finite() && v.fract() == 0.0 && v >= 0.0 && v < dims[a] as f64) {
                return Err(Error::field(
                    path,
                    format!("structure[{n}].{name}"),
                    format!(
                        "{v} is not a cell index in 0..{} (dimension_{name})",
                        dims[a]
                    ),
                ));
            }
            cell[a] = v as i32;
        }
        match c.block_type.as_str() {
            "normal" => out.slots.push(cell),
            "localization" => out.marker_starts.push(cell),
            other => {
                return Err(Error::field(
                    path,
                    format!("structure[{n}].block_type"),
                    format!("`{other}`: expected \"normal\" or \"localization\""),
                ));
            }
        }
    }
    Ok(out)
}
