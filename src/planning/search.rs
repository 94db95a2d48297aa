//! The planned walk: a best-first (A*) search over the markers'
//! configurations for the fewest, safest hops that bring the markers from
//! where they rest to a cluster's destinations.
//!
//! The paper's gait (`gait.rs`) first lifts each marker of a finished
//! cluster onto one of its blocks and then walks the markers over, one
//! greedy hop at a time. Here a marker standing in a slot of the finished
//! cluster (`leaving`) hops straight on, wherever the search takes it, and
//! its slot gets its block as soon as it has left; so the lift is the walk's
//! first hop instead of an extra one.
//!
//! A state is the cell of every marker; the world it stands for is the one
//! the search started from, with a block in every leaving slot its marker
//! has left. A hop of marker k to cell c is an edge when
//! - the others cover its pickup: two of them in view (one with two
//!   markers) and C* at least the scene's certainty;
//! - they cover its drop at c, seen past the plate in the jaws;
//! - where k left a slot of the finished cluster, the block then placed
//!   there is covered (two markers in view, C* at least the certainty);
//! - and, on the first try, the plate can be flown across with two markers
//!   in view past it ([`World::crossing`]): first tried straight
//!   ([`World::straight_crossing`], cheap); a hop whose plate must
//!   side-step costs `SIDESTEP` more and has its crossing checked in full
//!   only when the search comes back to it.
//!
//! Its cost is one step plus a weight (`TRIES`) × the risk it adds to the
//! plan (−ln C* of each of those steps), so that of walks with as many
//! steps the one with the surest ends is found, and a step is spent where
//! it takes off more than 1/weight of risk. The heuristic counts the
//! markers that stand on no destination (each needs a hop at least), and
//! those too far from theirs for one hop twice (a hop never spans more
//! than the rest spots it is drawn from), plus a small tie-break on the
//! distance still to go; so A* finds a walk of least cost, up to that
//! tie-break, among the hops it considers: for each marker, the hops that
//! bring the markers nearest their destinations (`TRIES`). The heuristic
//! carries no risk, so a high weight widens the search: that is what the
//! budgets bound.

use super::assign::{SMALL, assign, distances, least_order};
use super::{Planner, xy};
use crate::scene::Cell;
use nalgebra::Vector2;
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

/// How each try at a walk searches: what one unit of risk (−ln C*) costs,
/// in steps, and how many hops it queues for each marker from a
/// configuration (the rest spots that leave the markers nearest their
/// destinations). First a step is worth taking where it saves 1/300 of
/// risk, over many hops. Where that runs out of budget (the costlier risk
/// is against a step, the more walks tie with the best; so it goes in small
/// scenes whose every hop is near the certainty required), a step is worth
/// 1% of risk and fewer hops are weighed.
pub(super) const TRIES: [Try; 2] = [
    Try {
        weight: 300.0,
        hops: 48,
    },
    Try {
        weight: 100.0,
        hops: 8,
    },
];

/// One try of `TRIES`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Try {
    pub weight: f64,
    pub hops: usize,
}

/// Configurations expanded, and hops checked, before the search gives up
/// (the caller then falls back on the gait): these for a layer of up to
/// `BUDGET_SLOTS` slots, as many again for each `BUDGET_SLOTS` more (a
/// wider layer has longer walks between its clusters: Table I's 100-slot
/// layers at r = 2.0 need twice the budget for their walk of 237 steps).
/// Half these found no walk in view off `dave_slab`'s first cluster of
/// its second layer once its plates were as wide as their print (a
/// carried plate hides more), and it flew that hop blind.
const EXPANSIONS: usize = 1000;
const CHECKS: usize = 4000;
const BUDGET_SLOTS: usize = 64;

/// What a hop costs extra, in steps, whose plate must side-step to be
/// flown across in view: the longer flight, and the costlier check left to
/// the hops still worth it.
const SIDESTEP: f64 = 0.5;

/// Tie-break weight of the distance still to go, per metre: among walks of
/// equal cost, the one that has come nearer.
const DISTANCE_TIE: f64 = 1e-3;

/// One configuration reached.
struct Node {
    cells: Vec<Cell>,
    cost: f64,
    parent: Option<usize>,
    /// The hop that led here: marker and cell.
    hop: Option<(usize, Cell)>,
    /// How far the hop that led here has been checked.
    stage: Stage,
}

/// How far a queued hop has been checked.
#[derive(Clone, Copy, PartialEq)]
enum Stage {
    /// Its pickup only: its cost is a lower bound.
    Queued,
    /// Its ends are covered but the plate cannot be flown straight across
    /// in view; the side-stepping crossing is still to be checked.
    Sideways,
    /// All of it: its cost is its own.
    Checked,
}

/// An entry of the open list: lowest estimate first, then the earliest
/// reached (deterministic).
#[derive(PartialEq)]
struct Open {
    estimate: f64,
    order: usize,
    node: usize,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .estimate
            .total_cmp(&self.estimate)
            .then(other.order.cmp(&self.order))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Planner<'_> {
    /// Puts the world in configuration `cells`: the markers there, a block
    /// in every leaving slot that no marker stands in, none in the others.
    fn enter(&mut self, leaving: &[Cell], cells: &[Cell]) {
        for k in 0..cells.len() {
            self.world.lift(k);
        }
        for s in leaving {
            let vacated = !cells.contains(s);
            if vacated && !self.world.placed.contains(s) {
                self.world.place(*s);
            } else if !vacated && self.world.placed.contains(s) {
                self.world.unplace(*s);
            }
        }
        for (k, c) in cells.iter().enumerate() {
            self.world.drop_marker(k, *c);
        }
    }

    /// The longest hop the rest spots allow, m (see `hop_cells`).
    fn longest_hop(&self) -> f64 {
        std::f64::consts::SQRT_2 * self.hop_cells() as f64 * self.scene.grid.pitch
    }

    /// The heuristic: hops still needed at least (markers on no
    /// destination, once more for each too far from its assigned one for
    /// one hop), and the distance still to go for ties.
    fn to_go(&self, cells: &[Cell], destinations: &[Cell], longest: f64) -> f64 {
        let m = cells.len();
        if m > SMALL {
            let pos: Vec<Vector2<f64>> = cells.iter().map(|c| xy(self.scene, c)).collect();
            let targets: Vec<Vector2<f64>> =
                destinations.iter().map(|c| xy(self.scene, c)).collect();
            let goal = assign(&pos, &targets);
            return self.to_go_by(cells, destinations, longest, |k| {
                (pos[k] - targets[goal[k]]).norm()
            });
        }
        // Without allocating: the distances once, the assignment over them.
        let (mut pos, mut targets) = ([Vector2::zeros(); SMALL], [Vector2::zeros(); SMALL]);
        for (p, c) in pos.iter_mut().zip(cells) {
            *p = xy(self.scene, c);
        }
        for (t, c) in targets.iter_mut().zip(destinations) {
            *t = xy(self.scene, c);
        }
        let dist = distances(&pos[..m], &targets[..m]);
        let goal = least_order(&dist, m);
        self.to_go_by(cells, destinations, longest, |k| dist[k][goal[k] as usize])
    }

    /// `to_go` with marker k's distance to its assigned destination
    /// `assigned(k)`.
    fn to_go_by(
        &self,
        cells: &[Cell],
        destinations: &[Cell],
        longest: f64,
        assigned: impl Fn(usize) -> f64,
    ) -> f64 {
        let mut hops = 0.0;
        let mut dist = 0.0;
        for (k, c) in cells.iter().enumerate() {
            let d = assigned(k);
            dist += d;
            if !destinations.contains(c) {
                hops += if d > longest { 2.0 } else { 1.0 };
            }
        }
        hops + DISTANCE_TIE * dist
    }

    /// The hops worth trying out of configuration `cells` (the world
    /// entered in it): for each marker whose pickup is covered, the `tries`
    /// rest spots that leave the markers nearest their destinations, with
    /// the pickup's risk. Their other ends are checked when the search
    /// reaches them (`hop_risk`).
    fn hops_from(
        &mut self,
        cells: &[Cell],
        destinations: &[Cell],
        longest: f64,
        tries: usize,
    ) -> Vec<(usize, Cell, f64)> {
        let need = self.scene.certainty;
        let two = 2.min(cells.len() - 1);
        let mut out = Vec::new();
        for k in 0..cells.len() {
            let from = cells[k];
            let pickup = self.world.pickup_view(&from, k);
            if pickup.visible.len() < two || pickup.certainty < need {
                continue;
            }
            let mut spots: Vec<(f64, Cell)> = self
                .rest_spots(&from)
                .into_iter()
                .filter(|c| *c != from)
                .map(|c| {
                    let mut next = cells.to_vec();
                    next[k] = c;
                    (self.to_go(&next, destinations, longest), c)
                })
                .collect();
            // The `tries` nearest, in order (the order is total: cells
            // differ), without sorting the rest.
            let order = |a: &(f64, Cell), b: &(f64, Cell)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
            if spots.len() > tries {
                spots.select_nth_unstable_by(tries, order);
                spots.truncate(tries);
            }
            spots.sort_by(order);
            let risk = -pickup.certainty.ln();
            out.extend(spots.into_iter().map(|(_, c)| (k, c, risk)));
        }
        out
    }

    /// The risk the rest of marker k's hop to `c` adds (the world entered
    /// in the configuration it leaves): its drop, and the block placed
    /// where it stood if it leaves a slot; `None` when a step is not
    /// covered; and, with `cross`, whether the plate can be flown straight
    /// across in view.
    fn hop_risk(&mut self, k: usize, c: Cell, vacates: bool, cross: bool) -> Option<(f64, bool)> {
        let need = self.scene.certainty;
        let two = 2.min(self.world.markers.len() - 1);
        let from = self.world.markers[k].expect("a resting marker");
        self.world.lift(k);
        let drop = self.world.drop_view(&c, k);
        let covered = drop.visible.len() >= two && drop.certainty >= need;
        let place = (covered && vacates).then(|| {
            self.world.drop_marker(k, c);
            let view = self.world.place_view(&from);
            self.world.lift(k);
            view
        });
        self.world.drop_marker(k, from);
        if !covered
            || place
                .as_ref()
                .is_some_and(|p| p.visible.len() < 2 || p.certainty < need)
        {
            return None;
        }
        let risk = -drop.certainty.ln() - place.map_or(0.0, |p| p.certainty.ln());
        Some((risk, !cross || self.flown(k, &c, true)))
    }

    /// The least-cost walk (see the module) from where the markers rest to
    /// `destinations`, markers interchangeable, vacating every `leaving`
    /// slot, every pickup and drop at C* ≥ the scene's certainty, risk
    /// weighed at `how.weight` steps a unit and, with `cross`, every plate flown across in view; the
    /// hops in order, or `None` when the search finds none within its
    /// budget. The world is left as it was.
    ///
    /// A* with lazy edges: a hop is queued at the cost of its pickup alone
    /// (a lower bound), and its drop, its placement and its straight
    /// crossing are checked when it comes off the queue; it goes back on at
    /// its true cost (and a side-stepping crossing is checked when it comes
    /// off again), and its configuration is expanded when it comes off
    /// checked.
    pub(super) fn planned_walk(
        &mut self,
        leaving: &[Cell],
        destinations: &[Cell],
        cross: bool,
        how: Try,
    ) -> Option<Vec<(usize, Cell)>> {
        let weight = how.weight;
        let start: Vec<Cell> = self
            .world
            .markers
            .iter()
            .map(|c| c.expect("resting"))
            .collect();
        let longest = self.longest_hop();
        let mut nodes = vec![Node {
            cells: start.clone(),
            cost: 0.0,
            parent: None,
            hop: None,
            stage: Stage::Checked,
        }];
        let mut best: HashMap<Vec<Cell>, f64> = HashMap::new();
        best.insert(start.clone(), 0.0);
        let mut open = BinaryHeap::new();
        let mut order = 0;
        open.push(Open {
            estimate: self.to_go(&start, destinations, longest),
            order,
            node: 0,
        });
        let is_goal = |cells: &[Cell]| cells.iter().all(|c| destinations.contains(c));
        let (mut expanded, mut checks) = (0, 0);
        let budget = 1 + self.layer_slots.saturating_sub(1) / BUDGET_SLOTS;
        let mut found = None;
        while let Some(Open { node, .. }) = open.pop() {
            let (cost, parent) = (nodes[node].cost, nodes[node].parent);
            if best
                .get(&nodes[node].cells)
                .is_some_and(|&b| b < cost - 1e-12)
            {
                continue;
            }
            if nodes[node].stage != Stage::Checked {
                checks += 1;
                if checks > CHECKS * budget {
                    break;
                }
                let (Some(p), Some((k, c))) = (parent, nodes[node].hop) else {
                    continue;
                };
                let from = nodes[p].cells.clone();
                self.enter(leaving, &from);
                if nodes[node].stage == Stage::Sideways {
                    if self.crossable(k, &c) {
                        nodes[node].stage = Stage::Checked;
                        order += 1;
                        let estimate = cost + self.to_go(&nodes[node].cells, destinations, longest);
                        open.push(Open {
                            estimate,
                            order,
                            node,
                        });
                    }
                    continue;
                }
                let Some((risk, straight)) = self.hop_risk(k, c, leaving.contains(&from[k]), cross)
                else {
                    continue;
                };
                let cost = cost + weight * risk + if straight { 0.0 } else { SIDESTEP };
                if best
                    .get(&nodes[node].cells)
                    .is_some_and(|&b| b <= cost + 1e-12)
                {
                    continue;
                }
                best.insert(nodes[node].cells.clone(), cost);
                nodes[node].cost = cost;
                nodes[node].stage = if straight {
                    Stage::Checked
                } else {
                    Stage::Sideways
                };
                order += 1;
                open.push(Open {
                    estimate: cost + self.to_go(&nodes[node].cells, destinations, longest),
                    order,
                    node,
                });
                continue;
            }
            let cells = nodes[node].cells.clone();
            if is_goal(&cells) {
                found = Some(node);
                break;
            }
            expanded += 1;
            if expanded > EXPANSIONS * budget {
                break;
            }
            self.enter(leaving, &cells);
            for (k, c, risk) in self.hops_from(&cells, destinations, longest, how.hops) {
                let mut next = cells.clone();
                next[k] = c;
                let g = cost + 1.0 + weight * risk;
                if best.get(&next).is_some_and(|&b| b <= g + 1e-12) {
                    continue;
                }
                let estimate = g + self.to_go(&next, destinations, longest);
                nodes.push(Node {
                    cells: next,
                    cost: g,
                    parent: Some(node),
                    hop: Some((k, c)),
                    stage: Stage::Queued,
                });
                order += 1;
                open.push(Open {
                    estimate,
                    order,
                    node: nodes.len() - 1,
                });
            }
        }
        self.enter(leaving, &start);
        let mut hops = Vec::new();
        let mut at = found?;
        while let (Some(p), Some(hop)) = (nodes[at].parent, nodes[at].hop) {
            hops.push(hop);
            at = p;
        }
        hops.reverse();
        Some(hops)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Planner, World};
    use super::TRIES;
    use crate::scene::{Cell, Scene};

    fn scene() -> Scene {
        // The table's scale (0.6 m blocks, 0.275 m markers): a 6 × 3 slab.
        Scene::parse(
            "(structure: Slab(x: 6, y: 3, layers: 1), grid: (pitch: 0.6, layer: 0.673), \
             markers: (start: [(-1, 0, 0), (1, -1, 0), (0, 1, 0)], size: 0.275, plate_height: 0.6), \
             acceptance: 0.075, altitude: 1.45, vehicle: (ballast_capacity: 0.3, gripper_reach: 1.3))",
            std::path::Path::new("slab.ron"),
        )
        .unwrap()
    }

    #[test]
    fn a_walk_out_of_a_cluster_vacates_its_slots_and_leaves_the_world_as_it_was() {
        let scene = scene();
        let mut p = Planner {
            scene: &scene,
            world: World::new(&scene),
            actions: Vec::new(),
            radius: 1.0,
            cross: false,
            layer_slots: 0,
        };
        // The markers stand in three slots of a finished cluster at the
        // slab's west end, its other slots filled.
        let leaving: Vec<Cell> = vec![[0, 0, 0], [1, 2, 0], [2, 0, 0]];
        for (k, c) in leaving.iter().enumerate() {
            p.world.lift(k);
            p.world.drop_marker(k, *c);
        }
        for c in [
            [0, 1, 0],
            [0, 2, 0],
            [1, 0, 0],
            [1, 1, 0],
            [2, 1, 0],
            [2, 2, 0],
        ] {
            p.world.place(c);
        }
        let placed = p.world.placed.clone();
        let camera = p.world.camera_for_slot(&[3, 1, 0]);
        let before = p.world.view(&camera, None);
        let dest: Vec<Cell> = vec![[3, 0, 0], [5, 0, 0], [4, 2, 0]];
        let hops = p
            .planned_walk(&leaving, &dest, true, TRIES[0])
            .expect("a walk");
        // The search put the world back.
        assert_eq!(p.world.placed, placed);
        assert_eq!(p.world.view(&camera, None), before);
        // Each marker hops at least once; the walk ends with the markers on
        // the destinations, each leaving slot vacated on the way.
        assert!(hops.len() >= 3, "{hops:?}");
        let mut cells = leaving.clone();
        for &(k, c) in &hops {
            cells[k] = c;
        }
        let mut ends = cells.clone();
        ends.sort();
        let mut want = dest.clone();
        want.sort();
        assert_eq!(ends, want, "{hops:?}");
        // And World::unplace undoes World::place.
        let (spot, top) = ([3, 1, 0], [3, 1, 1]);
        assert!(p.world.can_rest(&spot) && !p.world.can_rest(&top));
        p.world.place(spot);
        assert!(!p.world.can_rest(&spot) && p.world.can_rest(&top));
        p.world.unplace(spot);
        assert!(p.world.can_rest(&spot) && !p.world.can_rest(&top));
        assert_eq!(p.world.placed, placed);
        assert_eq!(p.world.view(&camera, None), before);
    }
}
