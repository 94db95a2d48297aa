//! `Destinations::Surest`: where in a cluster the markers stand while its
//! other slots are filled.
//!
//! The paper takes "the m farthest points from each other in the cluster"
//! (§V.B, `cluster::farthest_members`). That spreads the markers over the
//! cluster's corners, so a placement at the far corner is seen from two or
//! three cluster widths away, and the common attitude error, σ times the
//! lever arm, grows with that distance. Here the farthest set is the start
//! of a descent: each round, the one swap of a marker's slot for another
//! slot of the cluster that most improves the placements is made, until
//! none does. A set is judged by how many of the cluster's other slots it
//! leaves without two markers in view at the scene's certainty (fewer is
//! better), then by the total risk (−ln C*) of placing a block in each.
//!
//! The judgement is the planner's own model ([`World::view_holding`]'s
//! fusion and attitude term) on readings taken once per cluster: each
//! slot's placement camera at the working altitude (and, where the scene
//! counts markers `Throughout`, with the jaws on the pin, the worse of the
//! two counting), a block in the jaws, looking at one marker alone in each
//! slot of the cluster, in the world as it stands when the
//! markers set off. What that leaves out (the other markers' plates, and
//! the blocks the cluster itself gains as it is filled) only steers the
//! choice: the walk to the chosen slots and every placement are then
//! planned and checked on the world as it is.

use super::Planner;
use crate::scene::Cell;
use nalgebra::{Matrix3, Vector3};

/// How a set of destinations serves its cluster's placements: slots left
/// uncovered, then total risk; lower is better.
#[derive(Clone, Copy)]
struct Score {
    uncovered: usize,
    risk: f64,
}

/// A marker's reading from a placement camera: Σ_r and the marker's
/// position, camera frame.
type Reading = (Matrix3<f64>, Vector3<f64>);

/// The rounds of swaps the descent makes at most (each strictly improves,
/// so it ends anyway; this bounds a cluster's cost).
const ROUNDS: usize = 32;

impl Planner<'_> {
    /// `start` (indices into `cells`, members of the cluster `members`)
    /// improved by single swaps to the surest destinations (see the
    /// module). The world is left as it was.
    pub(super) fn surest_destinations(
        &mut self,
        start: Vec<usize>,
        members: &[usize],
        cells: &[Cell],
    ) -> Vec<usize> {
        let n = members.len();
        let m = start.len();
        if m == 0 || n <= m + 1 {
            return start;
        }
        // The heights the scene counts a placement's markers at.
        let heights = self.scene.counted.heights();
        // readings[h][s][d]: a marker standing in member d, seen from the
        // camera placing a block in member s, at the working altitude
        // (h = 0) and with the jaws on the pin (h = 1; `None`: not in
        // view).
        let saved = self.world.markers.clone();
        for k in 0..saved.len() {
            self.world.lift(k);
        }
        let hang = Some(self.world.block_hang());
        let mut readings: [Vec<Vec<Option<Reading>>>; 2] =
            [vec![vec![None; n]; n], vec![vec![None; n]; n]];
        for d in 0..n {
            self.world.drop_marker(0, cells[members[d]]);
            for s in (0..n).filter(|&s| s != d) {
                let cameras = self.world.block_cameras(&cells[members[s]]);
                for (h, camera) in cameras.iter().enumerate().take(heights) {
                    readings[h][s][d] = self
                        .world
                        .sees_holding(camera, 0, hang)
                        .map(|r| (self.world.reading_covariance(&r), r));
                }
            }
            self.world.lift(0);
        }
        for (k, c) in saved.iter().enumerate() {
            if let Some(c) = c {
                self.world.drop_marker(k, *c);
            }
        }

        let need = self.scene.certainty;
        let two = 2.min(m);
        let score = |set: &[usize]| {
            let mut out = Score {
                uncovered: 0,
                risk: 0.0,
            };
            let (mut covs, mut arms) = (Vec::with_capacity(m), Vec::with_capacity(m));
            for s in (0..n).filter(|s| !set.contains(s)) {
                // The placement's worst height (`World::worst_view`).
                let mut worst = (usize::MAX, f64::INFINITY);
                for at in &readings[..heights] {
                    covs.clear();
                    arms.clear();
                    for &d in set {
                        if let Some((c, r)) = at[s][d] {
                            covs.push(c);
                            arms.push(r);
                        }
                    }
                    let (_, certainty) = self.world.fused_certainty(&covs, &arms);
                    if (covs.len(), certainty) < worst {
                        worst = (covs.len(), certainty);
                    }
                }
                let (seen, certainty) = worst;
                if seen < two || certainty < need {
                    out.uncovered += 1;
                } else {
                    out.risk -= certainty.ln();
                }
            }
            out
        };

        let index = |i: usize| members.iter().position(|&x| x == i).expect("a member");
        let mut set: Vec<usize> = start.iter().map(|&i| index(i)).collect();
        let mut best = score(&set);
        for _ in 0..ROUNDS {
            let mut step: Option<(Score, usize, usize)> = None;
            let mut trial = set.clone();
            for k in 0..m {
                for d in 0..n {
                    if set.contains(&d) {
                        continue;
                    }
                    trial[k] = d;
                    let s = score(&trial);
                    let better = |than: &Score| {
                        s.uncovered < than.uncovered
                            || (s.uncovered == than.uncovered && s.risk < than.risk - 1e-12)
                    };
                    if better(&best) && step.as_ref().is_none_or(|(b, _, _)| better(b)) {
                        step = Some((s, k, d));
                    }
                }
                trial[k] = set[k];
            }
            let Some((s, k, d)) = step else {
                break;
            };
            best = s;
            set[k] = d;
        }
        set.into_iter().map(|d| members[d]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Planner, World};
    use crate::planning::farthest_members;
    use crate::planning::xy;
    use crate::scene::{Cell, Scene};

    /// What a set of destinations costs the cluster's placements, judged
    /// directly on the world with all the markers standing there at once
    /// (their plates hiding one another): slots left uncovered, total risk.
    fn judge(p: &mut Planner<'_>, set: &[Cell], cells: &[Cell]) -> (usize, f64) {
        let saved = p.world.markers.clone();
        for k in 0..saved.len() {
            p.world.lift(k);
        }
        for (k, c) in set.iter().enumerate() {
            p.world.drop_marker(k, *c);
        }
        let (mut uncovered, mut risk) = (0, 0.0);
        for s in cells.iter().filter(|s| !set.contains(s)) {
            let view = p.world.place_view(s);
            if view.visible.len() < 2 || view.certainty < p.scene.certainty {
                uncovered += 1;
            } else {
                risk -= view.certainty.ln();
            }
        }
        for k in 0..set.len() {
            p.world.lift(k);
        }
        for (k, c) in saved.iter().enumerate() {
            p.world.drop_marker(k, c.expect("resting"));
        }
        (uncovered, risk)
    }

    #[test]
    fn the_descent_comes_near_what_an_exhaustive_search_finds_and_leaves_the_world_as_it_was() {
        // One of Table I's clusters at r = 1.5: 4 × 5 slots 0.6 m apart,
        // three 0.275 m markers resting beside it, the scene's attitude
        // sensor at the `rough` control noise's 2° (this scene's is 0.4°).
        let scene = Scene::parse(
            "(structure: Slab(x: 4, y: 5, layers: 1), grid: (pitch: 0.6, layer: 0.673), \
             markers: (start: [(-1, 0, 0), (-1, 2, 0), (-1, 4, 0)], size: 0.275, plate_height: 0.6), \
             acceptance: 0.075, altitude: 1.45, \
             vehicle: (ballast_capacity: 0.3, gripper_reach: 1.3, attitude_noise: 0.0349))",
            std::path::Path::new("cluster.ron"),
        )
        .unwrap();
        let mut p = Planner {
            scene: &scene,
            world: World::new(&scene),
            actions: Vec::new(),
            radius: 1.5,
            cross: false,
            layer_slots: 0,
        };
        let cells: Vec<Cell> = scene.slots.clone();
        let pts: Vec<_> = cells.iter().map(|c| xy(&scene, c)).collect();
        let members: Vec<usize> = (0..cells.len()).collect();
        let farthest = farthest_members(&pts, &members, 3);
        let before = p.world.clone().markers;
        let chosen = p.surest_destinations(farthest.clone(), &members, &cells);
        assert_eq!(p.world.markers, before);
        let as_cells = |set: &[usize]| set.iter().map(|&i| cells[i]).collect::<Vec<Cell>>();
        let descent = judge(&mut p, &as_cells(&chosen), &cells);
        let paper = judge(&mut p, &as_cells(&farthest), &cells);
        // Every set of three slots, judged on the world itself.
        let n = cells.len();
        let mut best = (usize::MAX, f64::INFINITY);
        for a in 0..n {
            for b in a + 1..n {
                for c in b + 1..n {
                    let j = judge(&mut p, &[cells[a], cells[b], cells[c]], &cells);
                    if (j.0, j.1) < best {
                        best = j;
                    }
                }
            }
        }
        // Measured: the farthest three (the corners) leave every slot
        // covered at a total risk of 2.0e-2; the descent, one swap at a
        // time, ends at 3.26e-5, within 9% of the best of the 1140 sets
        // (3.00e-5). (At the scene's 0.4° the risks are 1e-11 and below,
        // too small to tell the sets apart.)
        assert_eq!((descent.0, paper.0, best.0), (0, 0, 0));
        assert!(descent.1 < 0.01 * paper.1, "{descent:?} {paper:?}");
        assert!(descent.1 <= 1.25 * best.1, "{descent:?} {best:?} {paper:?}");
    }
}
