//! Algorithm 3, the layer-based clustering planner: layers, clusters of
//! width ≤ r, a tour of their centres, the markers walked into each cluster
//! by the hopping gait, blocks placed, markers lifted one layer up. Plans are
//! lists of MOVEMARKER / PLACEBLOCK actions; the checker replays any plan
//! and predicts its certainty step by step.

mod assign;
mod check;
mod cluster;
mod coverage;
mod destinations;
mod gait;
mod layers;
pub mod one_d;
mod plan_file;
mod relay;
mod search;
mod tour;
mod world;

pub use check::{
    Check, CheckSummary, DetectorCheck, RadiusRow, Recounts, StepCheck, StepKind, check,
    check_with_detector, detector_check, grasp_check, radius_table,
};
pub use cluster::{cluster_until_radius, farthest_members, kmeans, spread};
pub use layers::plan;
pub use plan_file::{Action, Plan, Summary, blocks_handled};
pub use tour::find_tour;
pub use world::{Crossing, Unseen, View, World};

use crate::error::Error;
use crate::scene::{Cell, Scene};
use nalgebra::Vector2;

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

/// The planner's state: the world as planned so far and its actions.
struct Planner<'a> {
    scene: &'a Scene,
    world: World<'a>,
    actions: Vec<Action>,
    radius: f64,
    /// Whether hops must have a crossing with two markers in view.
    cross: bool,
    /// Slots of the layer being planned (the planned walk's budgets grow
    /// with it).
    layer_slots: usize,
}

/// A count left out of a plan's, a check's or a mission report's JSON
/// when zero (block moves: none in most plans, whose files and reports
/// stay as they were).
pub(crate) fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// Whether a cell is a slot of the structure that has no block yet.
fn unfilled(world: &World<'_>, c: &Cell) -> bool {
    world.is_slot(c) && !world.placed.contains(c)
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
        layer_slots: 0,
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
