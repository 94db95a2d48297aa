//! Algorithm 3, the layer-based clustering planner: layers, clusters of
//! width ≤ r, a tour of their centres, the markers walked into each cluster
//! by the hopping gait, blocks placed, markers lifted one layer up. Plans are
//! lists of MOVEMARKER / PLACEBLOCK actions; the checker replays any plan
//! and predicts its certainty step by step.

mod check;
mod cluster;
pub mod one_d;
mod tour;
mod world;

pub use check::{Check, CheckSummary, RadiusRow, StepCheck, StepKind, check, radius_table};
pub use cluster::{cluster_until_radius, farthest_members, kmeans, spread};
pub use tour::find_tour;
pub use world::{Crossing, Unseen, View, World};

use crate::error::Error;
use crate::scene::{Cell, Scene};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::Path;

/// One action of a plan. Slots and cells are grid indices (i, j, k) of the
/// scene's foundation grid; `marker` is the marker's index in the scene.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Action {
    PlaceBlock { slot: Cell },
    MoveMarker { marker: usize, from: Cell, to: Cell },
}

/// Counts that describe a plan.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub scene: String,
    pub cluster_radius: f64,
    pub steps: usize,
    pub blocks: usize,
    pub marker_moves: usize,
    pub layers: usize,
    pub clusters: usize,
}

/// A plan as stored in its JSON file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    pub actions: Vec<Action>,
    #[serde(default)]
    pub summary: Summary,
}

impl Plan {
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a plan serializes") + "\n"
    }

    /// Reads a plan file; `scene` is checked for every marker and slot the
    /// plan names.
    pub fn load(path: &Path, scene: &Scene) -> Result<Plan, Error> {
        let text = crate::io::read_text(path)?;
        Plan::from_json(&text, path, scene)
    }

    pub fn from_json(text: &str, path: &Path, scene: &Scene) -> Result<Plan, Error> {
        let plan: Plan = serde_json::from_str(text).map_err(|e| Error::Syntax {
            file: path.to_path_buf(),
            line: e.line(),
            reason: format!("column {}: {e}", e.column()),
        })?;
        let slots: std::collections::HashSet<Cell> = scene.slots.iter().copied().collect();
        for (n, a) in plan.actions.iter().enumerate() {
            match a {
                Action::PlaceBlock { slot } if !slots.contains(slot) => {
                    return Err(Error::field(
                        path,
                        format!("actions[{n}].slot"),
                        format!(
                            "({}, {}, {}) is not a slot of scene {}",
                            slot[0],
                            slot[1],
                            slot[2],
                            scene.file.display()
                        ),
                    ));
                }
                Action::MoveMarker { marker, .. } if *marker >= scene.markers.len() => {
                    return Err(Error::field(
                        path,
                        format!("actions[{n}].marker"),
                        format!(
                            "{marker}: the scene has {} markers (0..{})",
                            scene.markers.len(),
                            scene.markers.len()
                        ),
                    ));
                }
                _ => {}
            }
        }
        Ok(plan)
    }
}

/// Why a structure cannot be planned.
fn plan_error(scene: &Scene, field: &str, reason: String) -> Error {
    Error::field(&scene.file, field, reason)
}

fn xy(scene: &Scene, c: &Cell) -> Vector2<f64> {
    Vector2::new(
        c[0] as f64 * scene.grid.pitch,
        c[1] as f64 * scene.grid.pitch,
    )
}

/// 4-connected components of a layer's slots, as indices into `cells`.
fn components(cells: &[Cell]) -> Vec<usize> {
    let index: std::collections::HashMap<(i32, i32), usize> = cells
        .iter()
        .enumerate()
        .map(|(n, c)| ((c[0], c[1]), n))
        .collect();
    let mut comp = vec![usize::MAX; cells.len()];
    let mut next = 0;
    for start in 0..cells.len() {
        if comp[start] != usize::MAX {
            continue;
        }
        let mut stack = vec![start];
        comp[start] = next;
        while let Some(n) = stack.pop() {
            let c = cells[n];
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                if let Some(&m) = index
                    .get(&(c[0] + di, c[1] + dj))
                    .filter(|&&m| comp[m] == usize::MAX)
                {
                    comp[m] = next;
                    stack.push(m);
                }
            }
        }
        next += 1;
    }
    comp
}

struct Planner<'a> {
    scene: &'a Scene,
    world: World<'a>,
    actions: Vec<Action>,
    radius: f64,
    /// Whether hops must have a crossing with two markers in view.
    cross: bool,
}

impl Planner<'_> {
    fn move_marker(&mut self, m: usize, to: Cell) {
        let from = self.world.markers[m].expect("a resting marker");
        self.world.lift(m);
        self.world.drop_marker(m, to);
        self.actions.push(Action::MoveMarker {
            marker: m,
            from,
            to,
        });
    }

    fn place(&mut self, slot: Cell) {
        self.world.place(slot);
        self.actions.push(Action::PlaceBlock { slot });
    }

    /// The cells a marker could rest in now, near `near`: the top of every
    /// foundation column that holds no marker.
    fn rest_spots(&self, near: &Cell) -> Vec<Cell> {
        let s = self.scene;
        // No marker sees another farther than the calibrated field reaches,
        // so a hop cannot end beyond the reach of the others, which are
        // themselves within reach of this one: twice the reach bounds it.
        let noise = self.world.noise();
        let field = &s.noise.predictor.log_spline;
        let reach = noise.scale
            * field.hi[0]
                .abs()
                .max(field.lo[0].abs())
                .max(field.hi[1].abs())
                .max(field.lo[1].abs());
        let cells = (2.0 * reach / s.grid.pitch).ceil() as i32 + 1;
        let mut out = Vec::new();
        for j in
            (near[1] - cells).max(s.foundation_min[1])..=(near[1] + cells).min(s.foundation_max[1])
        {
            for i in (near[0] - cells).max(s.foundation_min[0])
                ..=(near[0] + cells).min(s.foundation_max[0])
            {
                let c = [i, j, self.world.height(i, j)];
                if s.on_foundation(i, j) && self.world.marker_at(&c).is_none() {
                    out.push(c);
                }
            }
        }
        out
    }

    /// Whether marker `exclude` can be picked up from `c`: the others in
    /// view and certain enough.
    fn covered(&self, c: &Cell, exclude: usize) -> bool {
        self.covered_holding(c, exclude, None, self.scene.certainty)
    }

    /// As `covered`, with C* at least `need`.
    fn covered_to(&self, c: &Cell, exclude: usize, need: f64) -> bool {
        self.covered_holding(c, exclude, None, need)
    }

    /// Whether marker `exclude` can be dropped at `c`: as `covered`, seen
    /// past the plate hanging from the jaws.
    fn drop_covered(&self, c: &Cell, exclude: usize) -> bool {
        self.drop_covered_to(c, exclude, self.scene.certainty)
    }

    /// As `drop_covered`, with C* at least `need`.
    fn drop_covered_to(&self, c: &Cell, exclude: usize, need: f64) -> bool {
        self.covered_holding(c, exclude, Some(self.world.plate_hang()), need)
    }

    fn covered_holding(&self, c: &Cell, exclude: usize, hang: Option<f64>, need: f64) -> bool {
        let view = self
            .world
            .view_holding(&self.world.camera_for_marker(c), Some(exclude), hang);
        view.visible.len() >= 2.min(self.scene.markers.len() - 1) && view.certainty >= need
    }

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
    fn walk_tries(&self) -> [(Vec<f64>, bool); 4] {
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
    fn crossable(&mut self, k: usize, to: &Cell) -> bool {
        let from = self.world.markers[k].expect("a resting marker");
        let (a, b) = (
            self.world.camera_for_marker(&from),
            self.world.camera_for_marker(to),
        );
        self.world.lift(k);
        let ok = self
            .world
            .crossing(&a, &b, self.world.plate_hang())
            .is_some();
        self.world.drop_marker(k, from);
        ok
    }

    /// WALKTOCOVERAGE with the tries of `walk_tries`: the first that
    /// arrives; the world and the plan are rolled back after one that fails.
    fn walk_cautiously(&mut self, destinations: &[Cell]) -> Result<(), String> {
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
    fn as_if<T>(&mut self, k: usize, c: Cell, f: impl FnOnce(&Self) -> T) -> T {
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
    fn spots_towards_goal(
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
    fn progress_move(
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
    fn enabling_move(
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
    fn walk(&mut self, destinations: &[Cell], needs: &[f64]) -> Result<(), String> {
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

/// Whether a cell is a slot of the structure that has no block yet.
fn unfilled(world: &World<'_>, c: &Cell) -> bool {
    world.is_slot(c) && !world.placed.contains(c)
}

/// Markers to destinations with the least total distance (all permutations
/// up to 7 markers, greedy beyond).
fn assign(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> Vec<usize> {
    let m = from.len();
    if m <= 7 {
        let mut perm: Vec<usize> = (0..m).collect();
        let mut best = perm.clone();
        let mut best_cost = f64::INFINITY;
        permute(&mut perm, 0, &mut |p| {
            let cost: f64 = p
                .iter()
                .enumerate()
                .map(|(k, &d)| (from[k] - to[d]).norm())
                .sum();
            if cost < best_cost - 1e-12 {
                best_cost = cost;
                best = p.to_vec();
            }
        });
        best
    } else {
        let mut used = vec![false; m];
        (0..m)
            .map(|k| {
                let d = (0..m)
                    .filter(|&d| !used[d])
                    .min_by(|&a, &b| {
                        (from[k] - to[a])
                            .norm()
                            .total_cmp(&(from[k] - to[b]).norm())
                    })
                    .expect("as many targets as markers");
                used[d] = true;
                d
            })
            .collect()
    }
}

fn permute(p: &mut Vec<usize>, k: usize, f: &mut dyn FnMut(&[usize])) {
    if k == p.len() {
        f(p);
        return;
    }
    for i in k..p.len() {
        p.swap(k, i);
        permute(p, k + 1, f);
        p.swap(k, i);
    }
}

/// Checks that every marker is covered by the others where it starts (both
/// its pickup and the first hop need it); the error names `markers.start`.
pub fn check_start(scene: &Scene) -> Result<(), Error> {
    let planner = Planner {
        scene,
        world: World::new(scene),
        actions: Vec::new(),
        radius: scene.cluster_radius,
        cross: false,
    };
    for (k, marker) in scene.markers.iter().enumerate() {
        let start = marker.start;
        if !planner.covered(&start, k) {
            return Err(plan_error(
                scene,
                "markers.start",
                format!(
                    "marker {k} at ({}, {}, 0) is not covered by the others at the start (C* below {})",
                    start[0], start[1], scene.certainty
                ),
            ));
        }
    }
    Ok(())
}

/// Plans the scene's structure with cluster radius `radius` (Algorithm 3).
pub fn plan(scene: &Scene, radius: f64) -> Result<Plan, Error> {
    crate::error::require_positive("radius", radius)?;
    let m = scene.markers.len();
    let mut planner = Planner {
        scene,
        world: World::new(scene),
        actions: Vec::new(),
        radius,
        cross: false,
    };
    check_start(scene)?;
    let mut clusters_total = 0;
    for layer in 0..scene.layer_count() as i32 {
        let cells: Vec<Cell> = scene
            .slots
            .iter()
            .filter(|s| s[2] == layer)
            .copied()
            .collect();
        let pts: Vec<Vector2<f64>> = cells.iter().map(|c| xy(scene, c)).collect();
        let comp = components(&cells);
        // At least m + 1 slots a cluster: Algorithm 3 ends a cluster by
        // lifting each marker onto a placed block of it, so one block must be
        // there besides the m marker destinations.
        let clusters = cluster_until_radius(&pts, planner.radius, m + 1, scene.seed.wrapping_add(layer as u64))
            .ok_or_else(|| plan_error(scene, "cluster_radius", format!("{radius}: layer {} cannot be split into clusters of radius ≤ {radius} m with at least {} slots each", layer + 1, m + 1)))?;
        clusters_total += clusters.len();
        let centres = cluster::centers(&pts, &clusters);
        let here: Vec<Vector2<f64>> = planner
            .world
            .markers
            .iter()
            .map(|c| xy(scene, &c.expect("resting")))
            .collect();
        let start = here.iter().sum::<Vector2<f64>>() / m as f64;
        for ci in find_tour(&centres, &start) {
            let members = &clusters[ci];
            let dest: Vec<Cell> = farthest_members(&pts, members, m)
                .iter()
                .map(|&i| cells[i])
                .collect();
            if let Err(why) = planner.walk_cautiously(&dest) {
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
            // PLACEBLOCK for the free slots, farthest from the markers first
            // so that new blocks do not hide markers from later placements.
            let marker_pts: Vec<Vector2<f64>> = dest.iter().map(|c| xy(scene, c)).collect();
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
                planner.place(cells[i]);
            }
            // Each marker onto the nearest placed block of the cluster, one
            // layer up, and a block where it stood.
            // Lift first a marker whose pickup the others cover.
            let mut waiting = dest.clone();
            let mut lifted: Vec<usize> = Vec::new();
            while !waiting.is_empty() {
                let pick = (0..waiting.len())
                    .find(|&w| {
                        let mk = planner
                            .world
                            .marker_at(&waiting[w])
                            .expect("a marker at its destination");
                        planner.covered(&waiting[w], mk)
                    })
                    .unwrap_or(0);
                let d = &waiting.remove(pick);
                let mk = planner
                    .world
                    .marker_at(d)
                    .expect("a marker at its destination");
                // Prefer the top of a block of this cluster, then of any
                // block placed so far, then any spot that is not an empty
                // slot of this layer.
                let in_cluster: HashSet<Cell> = members
                    .iter()
                    .map(|&i| [cells[i][0], cells[i][1], cells[i][2] + 1])
                    .collect();
                let mut spots: Vec<Cell> = planner
                    .rest_spots(d)
                    .into_iter()
                    .filter(|c| !(c[2] == layer && unfilled(&planner.world, c)) && c != d)
                    .collect();
                let tier = |c: &Cell| {
                    if in_cluster.contains(c) {
                        0
                    } else if c[2] > 0 {
                        1
                    } else {
                        2
                    }
                };
                spots.sort_by(|a, b| {
                    let da = (xy(scene, a) - xy(scene, d)).norm();
                    let db = (xy(scene, b) - xy(scene, d)).norm();
                    tier(a).cmp(&tier(b)).then(da.total_cmp(&db)).then(a.cmp(b))
                });
                // The first such spot whose drop is covered and that leaves
                // the markers still to be lifted covered for their pickup;
                // failing that the first covered one, failing that the first
                // at all (the checker will say what it costs).
                let keeps_waiting = |planner: &mut Planner<'_>, c: &Cell| {
                    planner.as_if(mk, *c, |p| {
                        waiting
                            .iter()
                            .all(|w| p.world.marker_at(w).is_none_or(|other| p.covered(w, other)))
                    })
                };
                // Of the valid spots in the best tier, the one whose drop
                // and the next pickups of the markers lifted so far (this
                // one too), the walk's first hops, are best covered (the
                // least C* of them): the nearest block may leave the three
                // in a line, whose bearings from the camera fuse poorly.
                // Ties go to the nearest.
                let valid: Vec<Cell> = spots
                    .iter()
                    .copied()
                    .filter(|c| planner.drop_covered(c, mk) && keeps_waiting(&mut planner, c))
                    .collect();
                let best_tier = valid.first().map(tier);
                let mut scored: Vec<(f64, Cell)> = Vec::new();
                for c in valid.iter().filter(|c| Some(tier(c)) == best_tier) {
                    // The drop there, seen past the plate in the jaws.
                    let drop = planner
                        .world
                        .view_holding(
                            &planner.world.camera_for_marker(c),
                            Some(mk),
                            Some(planner.world.plate_hang()),
                        )
                        .certainty;
                    let score = drop.min(planner.as_if(mk, *c, |p| {
                        lifted
                            .iter()
                            .chain(std::iter::once(&mk))
                            .map(|&q| {
                                let at = p.world.markers[q].expect("resting");
                                p.world
                                    .view(&p.world.camera_for_marker(&at), Some(q))
                                    .certainty
                            })
                            .fold(f64::INFINITY, f64::min)
                    }));
                    scored.push((score, *c));
                }
                // Best first (a stable sort: ties stay nearest first); the
                // first the plate can be flown to with two markers in view,
                // failing that the best.
                scored.sort_by(|a, b| b.0.total_cmp(&a.0));
                let mut up = scored
                    .iter()
                    .map(|&(_, c)| c)
                    .find(|c| planner.crossable(mk, c));
                if up.is_none() {
                    // A valid spot of a lower tier the plate can be flown
                    // to, failing that the best of the best tier.
                    up = valid
                        .iter()
                        .copied()
                        .filter(|c| Some(tier(c)) != best_tier)
                        .find(|c| planner.crossable(mk, c))
                        .or(scored.first().map(|&(_, c)| c));
                }
                let up = up
                    .or_else(|| spots.iter().copied().find(|c| planner.drop_covered(c, mk)))
                    .or(spots.first().copied());
                let Some(up) = up else {
                    return Err(plan_error(
                        scene,
                        "foundation",
                        format!("layer {}: nowhere to set marker {mk} down", layer + 1),
                    ));
                };
                planner.move_marker(mk, up);
                lifted.push(mk);
                planner.place(*d);
            }
        }
    }
    let actions = planner.actions;
    let blocks = actions
        .iter()
        .filter(|a| matches!(a, Action::PlaceBlock { .. }))
        .count();
    Ok(Plan {
        summary: Summary {
            scene: scene.name.clone(),
            cluster_radius: radius,
            steps: actions.len(),
            blocks,
            marker_moves: actions.len() - blocks,
            layers: scene.layer_count(),
            clusters: clusters_total,
        },
        actions,
    })
}
