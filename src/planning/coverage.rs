//! The planner's state and its coverage queries: where a marker may rest,
//! and whether the others cover its pickup or its drop (seen past the
//! plate in the jaws) to a certainty.

use super::{Action, Planner};
use crate::scene::Cell;

impl Planner<'_> {
    pub(super) fn move_marker(&mut self, m: usize, to: Cell) {
        let from = self.world.markers[m].expect("a resting marker");
        self.world.lift(m);
        self.world.drop_marker(m, to);
        self.actions.push(Action::MoveMarker {
            marker: m,
            from,
            to,
            yaw: None,
        });
    }

    pub(super) fn place(&mut self, slot: Cell) {
        self.world.place(slot);
        self.actions.push(Action::PlaceBlock { slot });
    }

    /// How many cells from where it rests a marker's hop can end, along
    /// each grid axis: no marker sees another farther than the calibrated
    /// field reaches, so a hop cannot end beyond the reach of the others,
    /// which are themselves within reach of this one: twice the reach
    /// bounds it.
    pub(super) fn hop_cells(&self) -> i32 {
        let s = self.scene;
        let field = &s.noise.predictor.log_spline;
        let reach = self.world.noise().scale
            * field.hi[0]
                .abs()
                .max(field.lo[0].abs())
                .max(field.hi[1].abs())
                .max(field.lo[1].abs());
        (2.0 * reach / s.grid.pitch).ceil() as i32 + 1
    }

    /// The cells a marker could rest in now, near `near` (within
    /// `hop_cells`): the top of every foundation column that holds no
    /// marker.
    pub(super) fn rest_spots(&self, near: &Cell) -> Vec<Cell> {
        let s = self.scene;
        let cells = self.hop_cells();
        let mut out = Vec::new();
        for j in
            (near[1] - cells).max(s.foundation_min[1])..=(near[1] + cells).min(s.foundation_max[1])
        {
            for i in (near[0] - cells).max(s.foundation_min[0])
                ..=(near[0] + cells).min(s.foundation_max[0])
            {
                let c = [i, j, self.world.height(i, j)];
                if s.on_foundation(i, j)
                    && !self.taken_away(i, j, c[2])
                    && self.world.marker_at(&c).is_none()
                {
                    out.push(c);
                }
            }
        }
        out
    }

    /// Whether column (i, j), `height` blocks high, is one whose blocks are
    /// taken away, where no marker rests: a supply column, or one whose top
    /// block stands off the structure (set down by a relay).
    pub(super) fn taken_away(&self, i: i32, j: i32, height: i32) -> bool {
        self.scene.supply.iter().any(|b| b[0] == i && b[1] == j)
            || (height > 0 && !self.world.is_slot(&[i, j, height - 1]))
    }

    /// Whether marker `exclude` can be picked up from `c`: the others in
    /// view and certain enough, at the working altitude and with the jaws
    /// on the plate (`World::worst_view`).
    pub(super) fn covered(&self, c: &Cell, exclude: usize) -> bool {
        self.covered_holding(c, exclude, None, self.scene.certainty)
    }

    /// As `covered`, with C* at least `need`.
    pub(super) fn covered_to(&self, c: &Cell, exclude: usize, need: f64) -> bool {
        self.covered_holding(c, exclude, None, need)
    }

    /// Whether marker `exclude` can be dropped at `c`: as `covered`, seen
    /// past the plate hanging from the jaws.
    pub(super) fn drop_covered(&self, c: &Cell, exclude: usize) -> bool {
        self.drop_covered_to(c, exclude, self.scene.certainty)
    }

    /// As `drop_covered`, with C* at least `need`.
    pub(super) fn drop_covered_to(&self, c: &Cell, exclude: usize, need: f64) -> bool {
        self.covered_holding(c, exclude, Some(self.world.plate_hang()), need)
    }

    /// Whether a block can be placed in slot `s`: two markers in view past
    /// the block in the jaws, C* at least the scene's certainty.
    pub(super) fn place_covered(&self, s: &Cell) -> bool {
        let view = self.world.place_view(s);
        view.visible.len() >= 2.min(self.scene.markers.len())
            && view.certainty >= self.scene.certainty
    }

    pub(super) fn covered_holding(
        &self,
        c: &Cell,
        exclude: usize,
        hang: Option<f64>,
        need: f64,
    ) -> bool {
        let (view, _) = self
            .world
            .worst_view(&self.world.marker_cameras(c), Some(exclude), hang);
        view.visible.len() >= 2.min(self.scene.markers.len() - 1) && view.certainty >= need
    }
}
