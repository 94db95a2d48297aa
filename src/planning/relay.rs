//! Supply relays: where a placement finds no block of the supply within
//! the markers' reach, blocks are brought from the supply leg by leg. The
//! markers walk out as the formation they stand in, shifted towards the
//! supply; from each formation every block of the batch is taken and set
//! down on the free foundation nearest home that the formation covers;
//! the formation then steps back towards home, and the markers end where
//! they stood, the batch within their reach.

use super::{Action, Planner, xy};
use crate::scene::Cell;
use nalgebra::Vector2;
use std::collections::HashSet;

/// The most legs a relay flies before it gives up.
const MAX_LEGS: usize = 48;

/// The formation's positions tried between home and the supply: the way
/// split in this many steps.
const STEPS: usize = 24;

/// Sideways shifts (cells, across the way) tried where a formation's cell
/// is taken.
const SIDESTEPS: [i32; 5] = [0, 1, -1, 2, -2];

/// What a relay must leave as it is: cells that later marker drops land in
/// (the blocks they rest on stay, the cells stay free).
pub(super) struct Keep<'x> {
    pub drops: &'x [Cell],
}

impl Keep<'_> {
    /// Whether a supply block must stay: a later drop rests on it.
    pub(super) fn holds(&self, c: &Cell) -> bool {
        self.drops.contains(&[c[0], c[1], c[2] + 1])
    }

    /// Whether a column must stay free of blocks: a later drop lands in it.
    fn column(&self, i: i32, j: i32) -> bool {
        self.drops.iter().any(|d| d[0] == i && d[1] == j)
    }
}

impl Planner<'_> {
    /// Whether a block in `c` can be taken (`hang` none: it stands there)
    /// or set down (`hang` the block's) with the markers where they stand:
    /// the scene's `markers.in_view` of them in view at C* ≥ its certainty,
    /// from the working altitude and with the jaws on the pin.
    pub(super) fn block_reach(&self, c: &Cell, hang: Option<f64>) -> bool {
        let (view, _) = self
            .world
            .worst_view(&self.world.block_cameras(c), None, hang);
        view.visible.len() >= self.scene.markers_needed && view.certainty >= self.scene.certainty
    }

    /// Evaluates `f` as if the markers stood in `cells` (marker k in
    /// `cells[k]`), then puts them back.
    fn with_markers<T>(&mut self, cells: &[Cell], f: impl FnOnce(&Self) -> T) -> T {
        let back = self.world.markers.clone();
        for k in 0..back.len() {
            self.world.lift(k);
        }
        for (k, c) in cells.iter().enumerate() {
            self.world.drop_marker(k, *c);
        }
        let out = f(self);
        for k in 0..back.len() {
            self.world.lift(k);
        }
        for (k, c) in back.iter().enumerate() {
            if let Some(c) = c {
                self.world.drop_marker(k, *c);
            }
        }
        out
    }

    /// The markers' cells `home` shifted by `d` cells, each on the top of
    /// its new column; none where a cell is off the foundation, on a
    /// supply's or a set-down block's column (its block is taken away), or
    /// where two would share a column.
    fn shifted(&self, home: &[Cell], d: (i32, i32)) -> Option<Vec<Cell>> {
        let s = self.scene;
        let mut columns = HashSet::new();
        home.iter()
            .map(|c| {
                let (i, j) = (c[0] + d.0, c[1] + d.1);
                let h = self.world.height(i, j);
                let ok =
                    s.on_foundation(i, j) && !self.taken_away(i, j, h) && columns.insert((i, j));
                ok.then_some([i, j, h])
            })
            .collect()
    }

    /// Brings up to `want` blocks of `left` (the supply's, as it stands)
    /// within reach of the markers where they stand, for the placement at
    /// `slot`: the column nearest it and those nearest that, each from its
    /// top. A batch that cannot be brought is tried again at half its size. On
    /// success `left` holds the blocks where they were set down and the
    /// markers stand in the cells they started from (not necessarily each
    /// in its own); on failure the world and the plan are as they were.
    pub(super) fn relay(
        &mut self,
        left: &mut Vec<Cell>,
        slot: &Cell,
        want: usize,
        keep: &Keep<'_>,
    ) -> Result<(), String> {
        let batch = self.batch(left, slot, want, keep);
        if batch.is_empty() {
            return Err("no block of the supply stands free to be taken".into());
        }
        let mut n = batch.len();
        let mut why = String::new();
        let home: Vec<Option<Cell>> = self.world.markers.clone();
        while n > 0 {
            let (world, done) = (self.world.clone(), self.actions.len());
            let ferried = self.ferry(&batch[..n], keep).and_then(|set| {
                // Home again, each marker in one of the cells they left.
                let back = home
                    .iter()
                    .flatten()
                    .all(|c| self.world.marker_at(c).is_some());
                if back {
                    Ok(set)
                } else {
                    Err("the markers could not walk back to where they stood".into())
                }
            });
            match ferried {
                Ok(set) => {
                    left.retain(|c| !batch[..n].contains(c));
                    left.extend(set);
                    return Ok(());
                }
                Err(e) => {
                    why = e;
                    self.world = world;
                    self.actions.truncate(done);
                }
            }
            n /= 2;
        }
        Err(why)
    }

    /// Up to `want` blocks of `left` in the order they can be taken: the
    /// column nearest `slot`, then the columns nearest that one, each from
    /// its top down to a block a later drop rests on.
    fn batch(&self, left: &[Cell], slot: &Cell, want: usize, keep: &Keep<'_>) -> Vec<Cell> {
        let s = self.scene;
        let mut columns: Vec<(i32, i32)> = left.iter().map(|c| (c[0], c[1])).collect();
        columns.sort();
        columns.dedup();
        // The column nearest the slot, then those nearest it: a batch
        // that one formation can reach.
        let at = |c: &(i32, i32)| xy(s, &[c.0, c.1, 0]);
        let to = xy(s, slot);
        let Some(first) = columns.iter().copied().min_by(|a, b| {
            (at(a) - to)
                .norm()
                .total_cmp(&(at(b) - to).norm())
                .then(a.cmp(b))
        }) else {
            return Vec::new();
        };
        let d = |c: &(i32, i32)| (at(c) - at(&first)).norm();
        columns.sort_by(|a, b| d(a).total_cmp(&d(b)).then(a.cmp(b)));
        let mut out = Vec::new();
        for (i, j) in columns {
            let mut column: Vec<Cell> = left
                .iter()
                .filter(|c| c[0] == i && c[1] == j)
                .copied()
                .collect();
            column.sort_by_key(|c| std::cmp::Reverse(c[2]));
            // Only a column's top blocks, down to a gap or a kept block.
            let mut top = self.world.height(i, j);
            for c in column {
                if out.len() == want || c[2] + 1 != top || keep.holds(&c) {
                    break;
                }
                out.push(c);
                top = c[2];
            }
        }
        out
    }

    /// Flies `blocks` (in the order they can be taken) leg by leg to within
    /// reach of the markers' cells now; the cells they are set down in.
    fn ferry(&mut self, blocks: &[Cell], keep: &Keep<'_>) -> Result<Vec<Cell>, String> {
        let s = self.scene;
        let home: Vec<Cell> = self
            .world
            .markers
            .iter()
            .map(|m| m.expect("the markers rest between actions"))
            .collect();
        let mean = |cells: &[Cell]| {
            cells.iter().map(|c| xy(s, c)).sum::<Vector2<f64>>() / cells.len() as f64
        };
        let home_at = mean(&home);
        let way = mean(blocks) - home_at;
        let across = Vector2::new(-way.y, way.x).normalize();
        let slots: HashSet<(i32, i32)> = s.slots.iter().map(|c| (c[0], c[1])).collect();
        let hang = self.world.block_hang();
        let mut blocks = blocks.to_vec();
        let mut last = usize::MAX;
        for _ in 0..MAX_LEGS {
            // The formation nearest home from which every block can be
            // taken.
            let mut found = None;
            'steps: for step in 0..=STEPS.min(last) {
                let along = way * (step as f64 / STEPS as f64);
                for side in SIDESTEPS {
                    let off = along + across * (side as f64 * s.grid.pitch);
                    let d = (
                        (off.x / s.grid.pitch).round() as i32,
                        (off.y / s.grid.pitch).round() as i32,
                    );
                    let Some(cells) = self.shifted(&home, d) else {
                        continue;
                    };
                    let reached = self
                        .with_markers(&cells, |p| blocks.iter().all(|b| p.block_reach(b, None)));
                    if reached {
                        found = Some((step, cells));
                        break 'steps;
                    }
                }
            }
            let Some((step, cells)) = found else {
                return Err(format!(
                    "no formation of the markers between home and the supply reaches all {} \
                     block(s) of the batch",
                    blocks.len()
                ));
            };
            if step >= last && step > 0 {
                return Err("the batch comes no nearer home".into());
            }
            self.walk_cautiously(&cells)?;
            if step == 0 {
                return Ok(blocks);
            }
            last = step;
            // Each block to the free foundation cell nearest home that it
            // can be set down in from here, where that is nearer home.
            let (lo, hi) = window(&cells, self.hop_cells());
            for b in blocks.iter_mut() {
                let from = *b;
                let gap = (xy(s, &from) - home_at).norm() - 0.5 * s.grid.pitch;
                self.world.unplace(from);
                let mut best: Option<(f64, Cell)> = None;
                for j in lo[1].max(s.foundation_min[1])..=hi[1].min(s.foundation_max[1]) {
                    for i in lo[0].max(s.foundation_min[0])..=hi[0].min(s.foundation_max[0]) {
                        let c = [i, j, 0];
                        let d = (xy(s, &c) - home_at).norm();
                        if d >= gap
                            || best.is_some_and(|(bd, _)| bd <= d)
                            || !s.on_foundation(i, j)
                            || self.world.height(i, j) != 0
                            || self.world.marker_at(&c).is_some()
                            || slots.contains(&(i, j))
                            || self.taken_away(i, j, 0)
                            || keep.column(i, j)
                            || home.iter().any(|h| h[0] == i && h[1] == j)
                            || !self.block_reach(&c, Some(hang))
                        {
                            continue;
                        }
                        best = Some((d, c));
                    }
                }
                let to = best.map_or(from, |(_, c)| c);
                self.world.place(to);
                if to != from {
                    self.actions.push(Action::MoveBlock {
                        from,
                        to,
                        yaw: None,
                    });
                    *b = to;
                }
            }
        }
        Err(format!("the batch was not home in {MAX_LEGS} legs"))
    }
}

/// The cells within `reach` cells of any of `cells`, as inclusive corners.
fn window(cells: &[Cell], reach: i32) -> ([i32; 2], [i32; 2]) {
    let lo = [0, 1].map(|a| cells.iter().map(|c| c[a]).min().unwrap_or(0) - reach);
    let hi = [0, 1].map(|a| cells.iter().map(|c| c[a]).max().unwrap_or(0) + reach);
    (lo, hi)
}
