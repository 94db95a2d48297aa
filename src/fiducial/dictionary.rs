//! Marker dictionaries, read from the codeword tables under
//! `assets/dictionaries/` (their origin and licence are in the files' heads
//! and that folder's README). The tables are compiled into the binary so a
//! marker's picture never depends on the working directory.
//!
//! Layout of every marker, in cells: `bits × bits` data cells inside a black
//! border one cell wide (the marker proper, whose outer corners are the
//! corners a detector reports and whose side is the scene's marker size),
//! inside a white quiet zone one cell wide.

use serde::{Deserialize, Serialize};

/// Marker families tidemark knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Family {
    /// ArUco "original" (5×5 bits, 1024 ids): the authors' markers.
    ArucoOriginal,
    /// AprilTag 36h11 (587 ids).
    AprilTag36h11,
}

impl Family {
    /// Every family, in the order the command line lists them.
    pub const ALL: [Family; 2] = [Family::ArucoOriginal, Family::AprilTag36h11];

    /// The family's name in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Family::ArucoOriginal => "aruco-original",
            Family::AprilTag36h11 => "apriltag-36h11",
        }
    }

    /// Data cells along a side.
    pub fn bits(self) -> usize {
        match self {
            Family::ArucoOriginal => 5,
            Family::AprilTag36h11 => 6,
        }
    }

    /// Side of the whole printed square (the quiet zone included) of a
    /// marker whose black square is `side` m: one white cell beyond each
    /// border cell, `bits + 4` cells where the marker proper has `bits + 2`.
    pub fn printed_side(self, side: f64) -> f64 {
        side * (self.bits() + 4) as f64 / (self.bits() + 2) as f64
    }

    pub fn id_count(self) -> u32 {
        match self {
            Family::ArucoOriginal => 1024,
            Family::AprilTag36h11 => 587,
        }
    }
}

const ARUCO_ORIGINAL: &str = include_str!("../../assets/dictionaries/aruco_original.txt");
const APRILTAG_36H11: &str = include_str!("../../assets/dictionaries/apriltag_36h11.txt");

/// The codewords of one family, in id order.
#[derive(Clone, Debug)]
pub struct Dictionary {
    pub family: Family,
    /// Data cells along a side (5 for ArUco original, 6 for AprilTag 36h11).
    pub bits: usize,
    /// Row-major data bits from the top-left cell, most significant first;
    /// 1 is white.
    codes: Vec<u64>,
}

impl Dictionary {
    /// The dictionary of a family.
    pub fn of(family: Family) -> Dictionary {
        let text = match family {
            Family::ArucoOriginal => ARUCO_ORIGINAL,
            Family::AprilTag36h11 => APRILTAG_36H11,
        };
        let bits = family.bits();
        let codes: Vec<u64> = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .map(|l| u64::from_str_radix(l, 16).expect("the shipped tables are hexadecimal"))
            .collect();
        debug_assert_eq!(codes.len() as u32, family.id_count());
        Dictionary {
            family,
            bits,
            codes,
        }
    }

    pub fn len(&self) -> usize {
        self.codes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.codes.is_empty()
    }

    /// The codeword of marker `id`, or `None` past the dictionary's end.
    pub fn code(&self, id: u32) -> Option<u64> {
        self.codes.get(id as usize).copied()
    }

    /// Cells along the side of the marker proper (data and black border).
    pub fn marker_cells(&self) -> usize {
        self.bits + 2
    }

    /// Cells along the side of the whole printed square, quiet zone included.
    pub fn printed_cells(&self) -> usize {
        self.bits + 4
    }

    /// The printed square of marker `id`, row-major from the top-left,
    /// `printed_cells()²` cells, `true` where white: quiet zone, black
    /// border, data.
    pub fn cells(&self, id: u32) -> Option<Vec<bool>> {
        let code = self.code(id)?;
        let n = self.printed_cells();
        let nbits = self.bits * self.bits;
        let mut cells = vec![true; n * n];
        for row in 1..n - 1 {
            for col in 1..n - 1 {
                let (r, c) = (row as isize - 2, col as isize - 2);
                let inside =
                    (0..self.bits as isize).contains(&r) && (0..self.bits as isize).contains(&c);
                cells[row * n + col] = inside && {
                    let index = r as usize * self.bits + c as usize;
                    (code >> (nbits - 1 - index)) & 1 == 1
                };
            }
        }
        Some(cells)
    }
}
