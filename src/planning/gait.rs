//! The hopping gait (WALKTOCOVERAGE): markers hopped one at a time towards
//! their destinations, each pickup and drop covered by the others, with
//! cautious tries first and blind crossings last.

use super::assign::assign;
use super::{Planner, xy};
use crate::scene::Cell;
use nalgebra::Vector2;
use std::collections::HashSet;

impl Planner<'_> {
    /// The certainties a walk's hops are held to, strictest first, for each
    /// try at a walk: a hop to the very edge of coverage risks up to
    /// 1 − requirement at both ends, and the plan's P(success) is the
    /// product over every end, so a hop is first held to a hundred, then to
    /// ten times less risk than the scene requires, where such a hop makes
    /// progress, and only then to the requirement itself. A walk that gets
    /// stuck is tried again from its start with the strictest level
    /// dropped (a cautious walk can corner itself where a bolder one gets
    /// through).
    ///
    /// Each try but the last also asks of every hop that the plate can be
    /// flown from pickup to drop with two markers in view past it
    /// ([`World::crossing`]); the last lets the vehicle fly blind stretches.
    pub(super) fn walk_tries(&self) -> [(Vec<f64>, bool); 4] {
        let c = self.scene.certainty;
        let (a, b) = (1.0 - 0.01 * (1.0 - c), 1.0 - 0.1 * (1.0 - c));
        [
            (vec![a, b, c], true),
            (vec![b, c], true),
            (vec![c], true),
            (vec![b, c], false),
        ]
    }

    /// Whether marker `k` could be flown from where it rests to `to` with
    /// two markers in view past it all the way.
    pub(super) fn crossable(&mut self, k: usize, to: &Cell) -> bool {
        self.flown(k, to, false)
    }

    /// As `crossable`, with `straight`: straight up, across and down only
    /// (`World::straight_crossing`).
    pub(super) fn flown(&mut self, k: usize, to: &Cell, straight: bool) -> bool {
        let from = self.world.markers[k].expect("a resting marker");
        let (a, b) = (
            self.world.camera_for_marker(&from),
            self.world.camera_for_marker(to),
        );
        self.world.lift(k);
        let hang = self.world.plate_hang();
        let ok = if straight {
            self.world.straight_crossing(&a, &b, hang).is_some()
        } else {
            self.world.can_cross(&a, &b, hang)
        };
        self.world.drop_marker(k, from);
        ok
    }

    /// WALKTOCOVERAGE with the tries of `walk_tries`: the first that
    /// arrives; the world and the plan are rolled back after one that fails.
    pub(super) fn walk_cautiously(&mut self, destinations: &[Cell]) -> Result<(), String> {
        let mut why = String::new();
        for (needs, cross) in self.walk_tries() {
            let (world, done) = (self.world.clone(), self.actions.len());
            self.cross = cross;
            let walked = self.walk(destinations, &needs);
            self.cross = false;
            match walked {
                Ok(()) => return Ok(()),
                Err(e) => {
                    why = e;
                    self.world = world;
                    self.actions.truncate(done);
                }
            }
        }
        Err(why)
    }

    /// Evaluates `f` as if marker `k` rested in `c`, then puts it back.
    pub(super) fn as_if<T>(&mut self, k: usize, c: Cell, f: impl FnOnce(&Self) -> T) -> T {
        let back = self.world.markers[k].expect("a resting marker");
        self.world.lift(k);
        self.world.drop_marker(k, c);
        let out = f(self);
        self.world.lift(k);
        self.world.drop_marker(k, back);
        out
    }

    /// The rest spots near marker `k` other than its own, nearest its goal
    /// first (ties broken by cell, so the order is deterministic).
    pub(super) fn spots_towards_goal(
        &self,
        k: usize,
        here: &[Cell],
        dist: &dyn Fn(usize, &Cell) -> f64,
    ) -> Vec<(f64, Cell)> {
        let mut spots: Vec<(f64, Cell)> = self
            .rest_spots(&here[k])
            .into_iter()
            .filter(|c| *c != here[k])
            .map(|c| (dist(k, &c), c))
            .collect();
        spots.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        spots
    }

    /// One hop of the rear-most marker that can make progress: to the rest
    /// spot nearest its goal whose drop is covered by the others (pickup too)
    /// and that leaves every marker still on its way covered for its next
    /// pickup, all at the first level of `needs` at which such a hop exists.
    pub(super) fn progress_move(
        &mut self,
        here: &[Cell],
        goal: &[Cell],
        dist: &dyn Fn(usize, &Cell) -> f64,
        visited: &HashSet<Vec<Cell>>,
        needs: &[f64],
    ) -> bool {
        let m = here.len();
        let mut order: Vec<usize> = (0..m).filter(|&k| here[k] != goal[k]).collect();
        order.sort_by(|&a, &b| dist(b, &here[b]).total_cmp(&dist(a, &here[a])));
        for &need in needs {
            for &k in &order {
                if !self.covered_to(&here[k], k, need) {
                    continue;
                }
                let current = dist(k, &here[k]);
                let mut spots = self.spots_towards_goal(k, here, dist);
                spots.retain(|(d, _)| *d < current - 1e-9);
                for (_, c) in spots {
                    if visited.contains(&after(here, k, c)) || !self.drop_covered_to(&c, k, need) {
                        continue;
                    }
                    let keeps = self.as_if(k, c, |p| {
                        (0..m)
                            .filter(|&q| q != k && here[q] != goal[q])
                            .all(|q| p.covered_to(&here[q], q, need))
                    });
                    if keeps && (!self.cross || self.crossable(k, &c)) {
                        self.move_marker(k, c);
                        return true;
                    }
                }
            }
        }
        false
    }

    /// When no marker can hop closer to its goal because a marker's pickup
    /// is not covered, move another (covered) marker to the spot nearest its
    /// own goal from which it covers the stuck one.
    pub(super) fn enabling_move(
        &mut self,
        here: &[Cell],
        goal: &[Cell],
        dist: &dyn Fn(usize, &Cell) -> f64,
        visited: &HashSet<Vec<Cell>>,
    ) -> bool {
        let m = here.len();
        let stuck_markers: Vec<usize> = (0..m)
            .filter(|&k| here[k] != goal[k] && !self.covered(&here[k], k))
            .collect();
        for stuck in stuck_markers {
            for helper in (0..m).filter(|&q| q != stuck) {
                if !self.covered(&here[helper], helper) {
                    continue;
                }
                let spots = self.spots_towards_goal(helper, here, dist);
                for (_, c) in spots {
                    if visited.contains(&after(here, helper, c)) || !self.drop_covered(&c, helper) {
                        continue;
                    }
                    // Would the stuck marker then be covered?
                    if self.as_if(helper, c, |p| p.covered(&here[stuck], stuck))
                        && (!self.cross || self.crossable(helper, &c))
                    {
                        self.move_marker(helper, c);
                        return true;
                    }
                }
            }
        }
        false
    }

    /// WALKTOCOVERAGE: hop markers one at a time to their destinations,
    /// each pickup and drop inside the required certainty from the others.
    pub(super) fn walk(&mut self, destinations: &[Cell], needs: &[f64]) -> Result<(), String> {
        let m = self.scene.markers.len();
        let targets: Vec<Vector2<f64>> = destinations.iter().map(|c| xy(self.scene, c)).collect();
        let budget = 50 * m + 4 * self.scene.slots.len();
        // Configurations already passed through: never return to one.
        let mut visited: HashSet<Vec<Cell>> = HashSet::new();
        for _ in 0..budget {
            let here: Vec<Cell> = (0..m)
                .map(|k| self.world.markers[k].expect("resting"))
                .collect();
            visited.insert(here.clone());
            // Markers to destinations with the least total distance, anew
            // each hop: destinations are interchangeable.
            let positions: Vec<Vector2<f64>> = here.iter().map(|c| xy(self.scene, c)).collect();
            let goal: Vec<Cell> = assign(&positions, &targets)
                .iter()
                .map(|&d| destinations[d])
                .collect();
            if here.iter().zip(&goal).all(|(a, b)| a == b) {
                return Ok(());
            }
            let scene = self.scene;
            let dist = |k: usize, c: &Cell| {
                (xy(scene, c) - xy(scene, &goal[k])).norm()
                    + (c[2] - goal[k][2]).abs() as f64 * 1e-6
            };
            let mut moved = self.progress_move(&here, &goal, &dist, &visited, needs);
            if !moved {
                moved = self.enabling_move(&here, &goal, &dist, &visited);
            }
            if !moved {
                return Err(
                    "no marker can hop closer to its destination with both ends covered".into(),
                );
            }
        }
        Err("the walk did not converge".into())
    }
}

/// The marker configuration after marker `k` moves to `c`.
fn after(here: &[Cell], k: usize, c: Cell) -> Vec<Cell> {
    let mut next = here.to_vec();
    next[k] = c;
    next
}
