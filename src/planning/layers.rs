//! Algorithm 3, layer by layer: each layer's slots split into clusters of
//! width ≤ r, toured from the markers; the markers walked into each cluster
//! by the gait, its free slots filled, and the markers lifted onto its
//! blocks, one layer up.

use super::cluster::{self, cluster_until_radius, farthest_members};
use super::relay::Keep;
use super::search::TRIES;
use super::tour::find_tour;
use super::{Action, Plan, Planner, Summary, World, check_start, components, plan_error};
use super::{unfilled, xy};
use crate::error::{Error, require_positive};
use crate::scene::{Cell, Destinations, Scene, Walk};
use nalgebra::Vector2;
use std::collections::HashSet;

/// Plans the scene's structure with cluster radius `radius` (Algorithm 3).
pub fn plan(scene: &Scene, radius: f64) -> Result<Plan, Error> {
    require_positive("radius", radius)?;
    // Algorithm 3 lifts every marker onto each layer in turn: each must
    // hold them all. (A plan file for another structure is checked and
    // run all the same.)
    let markers = scene.markers.len();
    for k in 0..scene.layer_count() as i32 {
        let n = scene.slots.iter().filter(|s| s[2] == k).count();
        if n < markers {
            return Err(plan_error(
                scene,
                "structure",
                format!(
                    "layer {} has {n} slot(s), fewer than the {markers} markers",
                    k + 1
                ),
            ));
        }
    }
    let mut planner = Planner {
        scene,
        world: World::new(scene),
        actions: Vec::new(),
        radius,
        cross: false,
        layer_slots: 0,
    };
    check_start(scene)?;
    let layers = scene.layer_count() as i32;
    let mut clusters = 0;
    let mut finished = None;
    // A layer's clusters depend on its slots alone: they are worked out on
    // a thread of their own, layer after layer, while the markers walk the
    // layers below. A failed layer stops it after the layer in hand.
    std::thread::scope(|s| -> Result<(), Error> {
        let (tx, rx) = std::sync::mpsc::channel();
        s.spawn(move || {
            for layer in 0..layers {
                if tx.send(layer_clusters(scene, radius, layer)).is_err() {
                    break;
                }
            }
        });
        for layer in 0..layers {
            let split = rx.recv().expect("the clustering thread sends every layer");
            clusters += planner.plan_layer(layer, split, &mut finished)?;
        }
        if let Some(f) = finished {
            planner.lift_markers(&f)?;
        }
        Ok(())
    })?;
    let actions = if scene.supply.is_empty() {
        planner.actions
    } else {
        supply_trips(scene, planner.actions, radius)?
    };
    let count = |f: fn(&Action) -> bool| actions.iter().filter(|a| f(a)).count();
    Ok(Plan {
        summary: Summary {
            scene: scene.name.clone(),
            cluster_radius: radius,
            steps: actions.len(),
            blocks: count(|a| matches!(a, Action::PlaceBlock { .. })),
            marker_moves: count(|a| matches!(a, Action::MoveMarker { .. })),
            block_moves: count(|a| matches!(a, Action::MoveBlock { .. })),
            layers: scene.layer_count(),
            clusters,
        },
        actions,
    })
}

/// Where the scene has a supply, each placement of the plan made a supply
/// trip: the block is taken from the top of a supply column (free, with
/// the scene's markers in view there and C* at least its certainty, as
/// the markers stand at that point of the plan) and set down in the slot,
/// a column whose loaded crossing keeps two markers in view preferred,
/// then the nearest, and none that a later marker drop rests on. Where no
/// block of the supply is within the markers' reach, a relay
/// (`Planner::relay`) first brings as many as the structure still needs
/// (or half as many, …) within it and walks the markers back; a
/// placement that no relay can serve is the planner's refusal, naming the
/// slot.
fn supply_trips(scene: &Scene, actions: Vec<Action>, radius: f64) -> Result<Vec<Action>, Error> {
    let needed = actions
        .iter()
        .filter(|a| matches!(a, Action::PlaceBlock { .. }))
        .count();
    if scene.supply.len() < needed {
        return Err(plan_error(
            scene,
            "supply",
            format!(
                "{} block(s), fewer than the {needed} the structure needs",
                scene.supply.len()
            ),
        ));
    }
    let mut p = Planner {
        scene,
        world: World::new(scene),
        actions: Vec::with_capacity(actions.len()),
        radius,
        cross: false,
        layer_slots: 0,
    };
    let mut left: Vec<Cell> = scene.supply.clone();
    // Where the walk sets markers down, and when: a supply block that a
    // later drop rests on stays where it is.
    let drops: Vec<(usize, Cell)> = actions
        .iter()
        .enumerate()
        .filter_map(|(i, a)| match a {
            Action::MoveMarker { to, .. } => Some((i, *to)),
            _ => None,
        })
        .collect();
    // The plan's marker k is marker `rename[k]`: a relay's walk home may
    // leave the markers in each other's cells.
    let mut rename: Vec<usize> = (0..scene.markers.len()).collect();
    let mut to_place = needed;
    for (i, a) in actions.into_iter().enumerate() {
        match a {
            Action::MoveMarker {
                marker,
                from,
                to,
                yaw,
            } => {
                let marker = rename[marker];
                p.world.lift(marker);
                p.world.drop_marker(marker, to);
                p.actions.push(Action::MoveMarker {
                    marker,
                    from,
                    to,
                    yaw,
                });
            }
            Action::PlaceBlock { slot } => {
                let later: Vec<Cell> = drops
                    .iter()
                    .filter(|&&(j, _)| j > i)
                    .map(|&(_, c)| c)
                    .collect();
                let keep = Keep { drops: &later };
                let from = match p.supply_block(&left, &slot, &keep) {
                    Some(c) => c,
                    None => {
                        let cells: Vec<Cell> = rename
                            .iter()
                            .map(|&k| p.world.markers[k].expect("resting"))
                            .collect();
                        // A relay that brought its blocks walked the
                        // markers back to these cells (`relay` sees to it).
                        let relayed = p.relay(&mut left, &slot, to_place, &keep).is_ok();
                        if relayed {
                            for (k, c) in cells.iter().enumerate() {
                                rename[k] = p.world.marker_at(c).unwrap_or(rename[k]);
                            }
                        }
                        relayed
                            .then_some(())
                            .and_then(|()| p.supply_block(&left, &slot, &keep))
                            .ok_or_else(|| {
                                plan_error(
                                    scene,
                                    "supply",
                                    format!(
                                        "no block of the supply can be taken for the placement at \
                                         {slot:?}: none left stands free on its column with {} \
                                         marker(s) in view and C* ≥ {} where the markers then are, \
                                         and no relay brings one within their reach",
                                        scene.markers_needed, scene.certainty
                                    ),
                                )
                            })?
                    }
                };
                p.world.unplace(from);
                p.world.place(slot);
                left.retain(|c| *c != from);
                to_place -= 1;
                p.actions.push(Action::MoveBlock {
                    from,
                    to: slot,
                    yaw: None,
                });
            }
            Action::MoveBlock { .. } => p.actions.push(a),
        }
    }
    Ok(p.actions)
}

impl Planner<'_> {
    /// The block of `left` that the placement at `slot` takes: the top of
    /// its column, nothing a later drop (`keep`) rests on, within the
    /// markers' reach; one whose loaded crossing to the slot keeps two
    /// markers in view first, then the nearest.
    fn supply_block(&mut self, left: &[Cell], slot: &Cell, keep: &Keep<'_>) -> Option<Cell> {
        let scene = self.scene;
        let goal = self.world.camera_for_slot(slot);
        let hang = self.world.block_hang();
        let mut best: Option<(bool, f64, Cell)> = None;
        for c in left {
            let above = [c[0], c[1], c[2] + 1];
            if self.world.height(c[0], c[1]) != c[2] + 1
                || self.world.marker_at(&above).is_some()
                || keep.holds(c)
                || !self.block_reach(c, None)
            {
                continue;
            }
            let camera = self.world.camera_for_slot(c);
            self.world.unplace(*c);
            let crossed = self.world.can_cross(&camera, &goal, hang);
            self.world.place(*c);
            let d = (xy(scene, c) - xy(scene, slot)).norm();
            let better = match best {
                None => true,
                Some((bc, bd, _)) => (crossed, -d) > (bc, -bd),
            };
            if better {
                best = Some((crossed, d, *c));
            }
        }
        best.map(|(_, _, c)| c)
    }
}

/// The slots of layer `layer` and their positions.
fn layer_slots(scene: &Scene, layer: i32) -> (Vec<Cell>, Vec<Vector2<f64>>) {
    let cells: Vec<Cell> = scene
        .slots
        .iter()
        .filter(|s| s[2] == layer)
        .copied()
        .collect();
    let pts = cells.iter().map(|c| xy(scene, c)).collect();
    (cells, pts)
}

/// Layer `layer` split into clusters of radius ≤ `radius` (CLUSTERUNTILRADIUS)
/// of at least m + 1 slots: Algorithm 3 ends a cluster by lifting each
/// marker onto a placed block of it, so one block must be there besides the
/// m marker destinations. `None` where it cannot be.
fn layer_clusters(scene: &Scene, radius: f64, layer: i32) -> Option<Vec<Vec<usize>>> {
    let (_, pts) = layer_slots(scene, layer);
    cluster_until_radius(
        &pts,
        radius,
        scene.markers.len() + 1,
        scene.seed.wrapping_add(layer as u64),
    )
}

/// A cluster whose free slots are filled, its markers still standing in
/// the rest: they leave on the walk to the next cluster, or are lifted onto
/// its blocks.
pub(super) struct Finished {
    layer: i32,
    /// The slots the markers stand in.
    dest: Vec<Cell>,
    /// The cells on top of the cluster's blocks.
    on_top: HashSet<Cell>,
}

/// One marker's lift from a finished cluster of `layer` (the cells on its
/// blocks `in_cluster`): marker `mk` at its destination `d`, the markers
/// still `waiting` there and those already `lifted`.
#[derive(Clone, Copy)]
struct Lift<'a> {
    layer: i32,
    d: Cell,
    mk: usize,
    waiting: &'a [Cell],
    lifted: &'a [usize],
    in_cluster: &'a HashSet<Cell>,
}

/// The best spots `lift_search` tries for each marker it lifts.
const LIFT_TRIES: usize = 6;

/// A lift spot's tier (lower is preferred): the top of a block of the
/// finished cluster, of any other block, the foundation.
fn lift_tier(in_cluster: &HashSet<Cell>, c: &Cell) -> u8 {
    if in_cluster.contains(c) {
        0
    } else if c[2] > 0 {
        1
    } else {
        2
    }
}

impl Planner<'_> {
    /// One layer: its clusters toured from the markers' centroid, each
    /// walked to and filled; how many clusters it took. The markers leave
    /// each finished cluster on the walk to the next, this layer's or the
    /// next layer's (`finished` carries the last one over).
    fn plan_layer(
        &mut self,
        layer: i32,
        split: Option<Vec<Vec<usize>>>,
        finished: &mut Option<Finished>,
    ) -> Result<usize, Error> {
        let scene = self.scene;
        let (m, radius) = (scene.markers.len(), self.radius);
        let (cells, pts) = layer_slots(scene, layer);
        self.layer_slots = cells.len();
        let comp = components(&cells);
        let clusters = split
            .ok_or_else(|| plan_error(scene, "cluster_radius", format!("{radius}: layer {} cannot be split into clusters of radius ≤ {radius} m with at least {} slots each", layer + 1, m + 1)))?;
        let centres = cluster::centers(&pts, &clusters);
        let here: Vec<Vector2<f64>> = self
            .world
            .markers
            .iter()
            .map(|c| xy(scene, &c.expect("resting")))
            .collect();
        let start = here.iter().sum::<Vector2<f64>>() / m as f64;
        for ci in find_tour(&centres, &start) {
            let members = &clusters[ci];
            let mut chosen = farthest_members(&pts, members, m);
            if scene.destinations == Destinations::Surest {
                chosen = self.surest_destinations(chosen, members, &cells);
            }
            let dest: Vec<Cell> = chosen.iter().map(|&i| cells[i]).collect();
            if let Err(why) = self.arrive(&dest, finished) {
                let c = cells[members[0]];
                let component = comp[members[0]];
                let n = comp.iter().filter(|&&x| x == component).count();
                return Err(plan_error(
                    scene,
                    "structure",
                    format!(
                        "layer {}: the markers cannot reach the component of {n} slot(s) containing ({}, {}, {}): {why}",
                        layer + 1,
                        c[0],
                        c[1],
                        c[2]
                    ),
                ));
            }
            self.place_free(&dest, members, &cells, &pts);
            *finished = Some(Finished {
                layer,
                on_top: members
                    .iter()
                    .map(|&i| [cells[i][0], cells[i][1], cells[i][2] + 1])
                    .collect(),
                dest,
            });
        }
        Ok(clusters.len())
    }

    /// Brings the markers to `dest`, out of the `finished` cluster's
    /// slots if there is one (each slot filled as its marker leaves): the
    /// planned walk with crossings in view, failing that (or with
    /// `Walk::Gait`) the markers lifted and the gait, failing that the
    /// planned walk with blind crossings allowed.
    fn arrive(&mut self, dest: &[Cell], finished: &mut Option<Finished>) -> Result<(), String> {
        let leaving: Vec<Cell> = finished
            .as_ref()
            .map(|f| f.dest.clone())
            .unwrap_or_default();
        let planned = self.scene.walk == Walk::Planned;
        if planned && self.walk_planned(&leaving, dest, true) {
            *finished = None;
            return Ok(());
        }
        let (world, done) = (self.world.clone(), self.actions.len());
        let gait = match finished.take() {
            Some(f) => self
                .lift_markers(&f)
                .map_err(|e| e.to_string())
                .and_then(|()| self.walk_cautiously(dest)),
            None => self.walk_cautiously(dest),
        };
        match gait {
            Err(_) if planned => {
                self.world = world;
                self.actions.truncate(done);
                if self.walk_planned(&leaving, dest, false) {
                    Ok(())
                } else {
                    gait
                }
            }
            _ => gait,
        }
    }

    /// The planned walk's hops carried out, each slot of `leaving` filled
    /// once its marker has left; whether the search found a walk.
    fn walk_planned(&mut self, leaving: &[Cell], dest: &[Cell], cross: bool) -> bool {
        let Some(hops) = TRIES
            .into_iter()
            .find_map(|how| self.planned_walk(leaving, dest, cross, how))
        else {
            return false;
        };
        for (k, c) in hops {
            let from = self.world.markers[k].expect("a resting marker");
            self.move_marker(k, c);
            if leaving.contains(&from) {
                self.place(from);
            }
        }
        true
    }

    /// PLACEBLOCK for a cluster's free slots, farthest from the markers
    /// first so that new blocks do not hide markers from later placements.
    fn place_free(
        &mut self,
        dest: &[Cell],
        members: &[usize],
        cells: &[Cell],
        pts: &[Vector2<f64>],
    ) {
        let marker_pts: Vec<Vector2<f64>> = dest.iter().map(|c| xy(self.scene, c)).collect();
        let mut free: Vec<usize> = members
            .iter()
            .copied()
            .filter(|&i| !dest.contains(&cells[i]))
            .collect();
        let near = |i: usize| {
            marker_pts
                .iter()
                .map(|p| (p - pts[i]).norm())
                .fold(f64::INFINITY, f64::min)
        };
        free.sort_by(|&a, &b| near(b).total_cmp(&near(a)).then(cells[a].cmp(&cells[b])));
        for i in free {
            self.place(cells[i]);
        }
    }

    /// Each marker onto a placed block of the cluster, one layer up, and a
    /// block where it stood; first a marker whose pickup the others cover.
    /// Where that greedy order leaves a step uncovered, or a plate that
    /// cannot be flown up with two markers in view past it, a search over
    /// the orders and the best few spots of each (`lift_search`) takes its
    /// place if it finds every step covered and every plate flown in view;
    /// failing that, the greedy order if its steps are covered, else a
    /// search for covered steps alone.
    fn lift_markers(&mut self, finished: &Finished) -> Result<(), Error> {
        let (world, done) = (self.world.clone(), self.actions.len());
        let (covered, flown) = self.lift_greedily(finished)?;
        if covered && flown {
            return Ok(());
        }
        let greedy = (
            std::mem::replace(&mut self.world, world),
            self.actions.split_off(done),
        );
        let tries: &[bool] = if covered { &[true] } else { &[true, false] };
        for &cross in tries {
            let mut waiting = finished.dest.clone();
            if self.lift_search(finished, &mut waiting, &mut Vec::new(), cross) {
                return Ok(());
            }
        }
        // The greedy's, the checker says what it costs.
        self.world = greedy.0;
        self.actions.truncate(done);
        self.actions.extend(greedy.1);
        Ok(())
    }

    /// `lift_markers`' greedy order; whether every pickup, drop and
    /// placement it made is covered, and whether every plate can be flown
    /// up with two markers in view past it.
    fn lift_greedily(&mut self, finished: &Finished) -> Result<(bool, bool), Error> {
        let (layer, in_cluster) = (finished.layer, &finished.on_top);
        let mut waiting = finished.dest.clone();
        let mut lifted: Vec<usize> = Vec::new();
        let (mut covered, mut flown) = (true, true);
        while !waiting.is_empty() {
            let pick = (0..waiting.len()).find(|&w| {
                let mk = self
                    .world
                    .marker_at(&waiting[w])
                    .expect("a marker at its destination");
                self.covered(&waiting[w], mk)
            });
            covered &= pick.is_some();
            let d = waiting.remove(pick.unwrap_or(0));
            let mk = self
                .world
                .marker_at(&d)
                .expect("a marker at its destination");
            let lift = Lift {
                layer,
                d,
                mk,
                waiting: &waiting,
                lifted: &lifted,
                in_cluster,
            };
            let Some((up, valid, crossed)) = self.lift_spot(&lift) else {
                return Err(plan_error(
                    self.scene,
                    "foundation",
                    format!("layer {}: nowhere to set marker {mk} down", layer + 1),
                ));
            };
            covered &= valid;
            flown &= crossed;
            self.move_marker(mk, up);
            lifted.push(mk);
            self.place(d);
        }
        Ok((covered, flown))
    }

    /// A depth-first search for a lift of the markers still `waiting`
    /// (`lifted` those already up) in which every pickup, drop and the
    /// placement after it is covered (and, with `cross`, every plate flown
    /// up with two markers in view past it): any marker whose pickup the
    /// others cover, to any of the `LIFT_TRIES` best spots `lift_spot`
    /// would take with the same rules. Whether it found one (its actions
    /// pushed); the world and the actions are as they were if not.
    fn lift_search(
        &mut self,
        finished: &Finished,
        waiting: &mut Vec<Cell>,
        lifted: &mut Vec<usize>,
        cross: bool,
    ) -> bool {
        if waiting.is_empty() {
            return true;
        }
        for w in 0..waiting.len() {
            let d = waiting[w];
            let mk = self
                .world
                .marker_at(&d)
                .expect("a marker at its destination");
            if !self.covered(&d, mk) {
                continue;
            }
            waiting.remove(w);
            let lift = Lift {
                layer: finished.layer,
                d,
                mk,
                waiting,
                lifted,
                in_cluster: &finished.on_top,
            };
            let spots = if cross {
                // Asked lazily, as in `lift_spot`: the first that can be
                // flown to.
                let (_, order) = self.lift_order(&lift);
                order
                    .into_iter()
                    .filter(|c| self.crossable(mk, c))
                    .take(LIFT_TRIES)
                    .collect()
            } else {
                self.lift_options(&lift)
            };
            for up in spots.into_iter().take(LIFT_TRIES) {
                let (world, done) = (self.world.clone(), self.actions.len());
                self.move_marker(mk, up);
                self.place(d);
                lifted.push(mk);
                if self.lift_search(finished, waiting, lifted, cross) {
                    return true;
                }
                lifted.pop();
                self.world = world;
                self.actions.truncate(done);
            }
            waiting.insert(w, d);
        }
        false
    }

    /// Where marker `mk`, at its destination `d`, goes up to: the top of a
    /// block of this cluster, then of any block placed so far, then any
    /// spot that is not an empty slot of this layer; of those, the best
    /// covered that leaves the markers still `waiting` covered and the
    /// block then placed at `d` covered (`lift_options`' first), with
    /// whether it is such a spot and whether the plate can be flown there
    /// in view: the first such spot it can, else the first such spot,
    /// failing any, the first covered spot, failing that the first at all
    /// (the checker will say what it costs).
    fn lift_spot(&mut self, lift: &Lift<'_>) -> Option<(Cell, bool, bool)> {
        let (spots, order) = self.lift_order(lift);
        let mk = lift.mk;
        // Asked lazily: whether a plate can be flown somewhere is a search.
        if let Some(c) = order.iter().copied().find(|c| self.crossable(mk, c)) {
            return Some((c, true, true));
        }
        if let Some(c) = order.first().copied() {
            return Some((c, true, false));
        }
        spots
            .iter()
            .copied()
            .find(|c| self.drop_covered(c, mk))
            .or(spots.first().copied())
            .map(|c| (c, false, false))
    }

    /// The spots that keep `lift_spot`'s rules in its order of preference:
    /// those the plate can be flown to with two markers in view first,
    /// each part in `lift_order`'s order.
    fn lift_options(&mut self, lift: &Lift<'_>) -> Vec<Cell> {
        let (_, order) = self.lift_order(lift);
        let mk = lift.mk;
        let (mut flown, blind): (Vec<Cell>, Vec<Cell>) =
            order.into_iter().partition(|c| self.crossable(mk, c));
        flown.extend(blind);
        flown
    }

    /// The spots marker `mk` at `d` could go up to (`lift_candidates`), and
    /// those that keep the rules: the best tier's as `score_lifts` scores
    /// them, then the other tiers'.
    fn lift_order(&mut self, lift: &Lift<'_>) -> (Vec<Cell>, Vec<Cell>) {
        let (spots, valid) = self.lift_candidates(lift);
        let (mk, in_cluster) = (lift.mk, lift.in_cluster);
        let tier = |c: &Cell| lift_tier(in_cluster, c);
        let best_tier = valid.first().map(tier);
        let scored = self.score_lifts(&valid, best_tier, &tier, mk, lift.lifted);
        let order = scored
            .into_iter()
            .map(|(_, c)| c)
            .chain(valid.iter().copied().filter(|c| Some(tier(c)) != best_tier))
            .collect();
        (spots, order)
    }

    /// The spots marker `mk` at `d` could go up to, by tier then distance,
    /// and those of them whose drop is covered, that leave the markers
    /// still `waiting` covered for their pickups and the block then placed
    /// at `d` covered.
    fn lift_candidates(&mut self, lift: &Lift<'_>) -> (Vec<Cell>, Vec<Cell>) {
        let scene = self.scene;
        let Lift {
            layer,
            d,
            mk,
            waiting,
            in_cluster,
            ..
        } = *lift;
        let d = &d;
        let mut spots: Vec<Cell> = self
            .rest_spots(d)
            .into_iter()
            .filter(|c| !(c[2] == layer && unfilled(&self.world, c)) && c != d)
            .collect();
        let tier = |c: &Cell| lift_tier(in_cluster, c);
        spots.sort_by(|a, b| {
            let da = (xy(scene, a) - xy(scene, d)).norm();
            let db = (xy(scene, b) - xy(scene, d)).norm();
            tier(a).cmp(&tier(b)).then(da.total_cmp(&db)).then(a.cmp(b))
        });
        let keeps_waiting = |planner: &mut Planner<'_>, c: &Cell| {
            planner.as_if(mk, *c, |p| {
                waiting
                    .iter()
                    .all(|w| p.world.marker_at(w).is_none_or(|other| p.covered(w, other)))
            })
        };
        let valid: Vec<Cell> = spots
            .iter()
            .copied()
            .filter(|c| {
                self.drop_covered(c, mk)
                    && keeps_waiting(self, c)
                    && self.as_if(mk, *c, |p| p.place_covered(d))
            })
            .collect();
        (spots, valid)
    }

    /// The valid spots of the best tier, best first (a stable sort: ties
    /// stay nearest first), scored by the least C* of the drop there (seen
    /// past the plate in the jaws) and of the next pickups of the markers
    /// lifted so far and this one, the walk's first hops: the nearest block
    /// may leave the three in a line, whose bearings fuse poorly.
    fn score_lifts(
        &mut self,
        valid: &[Cell],
        best_tier: Option<u8>,
        tier: &dyn Fn(&Cell) -> u8,
        mk: usize,
        lifted: &[usize],
    ) -> Vec<(f64, Cell)> {
        let mut scored: Vec<(f64, Cell)> = Vec::new();
        for c in valid.iter().filter(|c| Some(tier(c)) == best_tier) {
            let drop = self.world.drop_view(c, mk).certainty;
            let score = drop.min(self.as_if(mk, *c, |p| {
                lifted
                    .iter()
                    .chain(std::iter::once(&mk))
                    .map(|&q| {
                        let at = p.world.markers[q].expect("resting");
                        p.world.pickup_view(&at, q).certainty
                    })
                    .fold(f64::INFINITY, f64::min)
            }));
            scored.push((score, *c));
        }
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        scored
    }
}
