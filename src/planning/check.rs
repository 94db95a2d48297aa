//! The plan checker (§VI.D): replays a plan over the growing structure and,
//! for every action, takes the vehicle pose it is executed from, the
//! markers the camera sees there, their fused Σ and C*; the plan's
//! predicted P(success) is the product over steps (pickup and drop both
//! count for a move). Infeasible steps are flagged with the reason.

use super::world::{Unseen, View, World};
use super::{Action, Plan};
use crate::scene::{Cell, Counted, Scene};
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StepKind {
    PlaceBlock,
    Pickup,
    Drop,
    /// A MOVEBLOCK's block taken by its top where it stands.
    TakeBlock,
    /// A MOVEBLOCK's block set down.
    SetBlock,
}

/// One checked step (a move gives two: pickup and drop, or take and set).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepCheck {
    /// Index of the action in the plan.
    pub action: usize,
    pub kind: StepKind,
    /// The cell worked on.
    pub cell: Cell,
    /// The camera position of the step's worst view (world, m): at the
    /// working altitude over the cell, or lower, with the jaws on the load
    /// (`World::worst_view`).
    pub camera: [f64; 3],
    /// Markers in view (scene indices).
    pub visible: Vec<usize>,
    /// C* of the fused prediction.
    pub certainty: f64,
    /// The step's probability of success (C*, or 0 when infeasible).
    pub probability: f64,
    /// Why the step cannot be carried out, if it cannot.
    pub infeasible: Option<String>,
}

/// The checker's verdict on a plan.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Check {
    pub steps: Vec<StepCheck>,
    pub actions: usize,
    pub blocks: usize,
    pub marker_moves: usize,
    /// MOVEBLOCKs: blocks taken from where they stand and set down.
    pub block_moves: usize,
    /// Product of the steps' probabilities.
    pub p_success: f64,
    /// The step with the lowest probability.
    pub worst: Option<usize>,
    /// Share of steps with at least two markers in view.
    pub two_in_view: f64,
    /// Moves (of markers and of blocks) whose carried plate or block can
    /// be flown from pickup to drop with two markers in view past it all
    /// the way ([`World::crossing`]), and the actions of those that cannot.
    pub crossings: usize,
    pub blind_crossings: Vec<usize>,
    /// Slots the plan leaves empty.
    pub missing_slots: Vec<Cell>,
    /// Infeasible steps and end-of-plan problems, in order.
    pub problems: Vec<String>,
}

impl Check {
    pub fn feasible(&self) -> bool {
        self.problems.is_empty()
    }

    /// The check as `plan --json` and `check --json` print it; `radius`
    /// where the plan was made here, every step where `steps`.
    pub fn summary<'a>(
        &'a self,
        scene: &'a Scene,
        radius: Option<f64>,
        steps: bool,
    ) -> CheckSummary<'a> {
        CheckSummary {
            scene: &scene.name,
            radius,
            steps: self.actions,
            blocks: self.blocks,
            marker_moves: self.marker_moves,
            block_moves: self.block_moves,
            p_success: self.p_success,
            two_in_view: self.two_in_view,
            crossings: self.crossings,
            blind_crossings: &self.blind_crossings,
            worst_step: self.worst.map(|i| &self.steps[i]),
            feasible: self.feasible(),
            problems: &self.problems,
            step_checks: steps.then_some(&self.steps),
            detector: None,
            grasp: None,
        }
    }
}

/// A plan's check in brief, for output.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CheckSummary<'a> {
    pub scene: &'a str,
    pub radius: Option<f64>,
    pub steps: usize,
    pub blocks: usize,
    pub marker_moves: usize,
    #[serde(skip_serializing_if = "super::is_zero")]
    pub block_moves: usize,
    pub p_success: f64,
    pub two_in_view: f64,
    /// Moves (of markers and blocks) flown with two markers in view past
    /// the load, and the actions of the others.
    pub crossings: usize,
    pub blind_crossings: &'a [usize],
    pub worst_step: Option<&'a StepCheck>,
    pub feasible: bool,
    pub problems: &'a [String],
    /// Every checked step: pose, markers in view, C*.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_checks: Option<&'a [StepCheck]>,
    /// The plan where the detector finds the markers (`detector_check`),
    /// for a scene that counts them by the noise model's field.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detector: Option<DetectorCheck>,
    /// The plan counted through the grasp (`grasp_check`), for a scene
    /// that counts at the working altitude.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grasp: Option<DetectorCheck>,
}

impl CheckSummary<'_> {
    /// The summary with a plan's recounts beside it.
    pub fn with(mut self, recounts: Recounts) -> Self {
        self.detector = recounts.detector;
        self.grasp = recounts.grasp;
        self
    }
}

/// A plan checked as if markers counted in view only where the detector
/// finds them (the bundled detection field of the scene's family): what
/// the rendered loop will see, for a scene that plans by the noise model's
/// field alone.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct DetectorCheck {
    /// Share of steps with at least two markers in view by the field.
    pub two_in_view: f64,
    /// Steps with fewer markers in view by the field than they need.
    pub short: usize,
    /// The first of them, as the checker words it.
    pub first_short: Option<String>,
}

/// `scene`'s plan checked against the bundled detection field of its
/// family, through the grasp (`Counted::Throughout`: the rendered loop
/// localizes all the way down to the load); `None` where the scene already
/// counts markers by a field, or where its camera is not the one the
/// bundled field was measured with.
pub fn detector_check(scene: &Scene, plan: &Plan) -> Option<DetectorCheck> {
    if scene.detection.is_some() {
        return None;
    }
    let field = crate::uncertainty::DetectionField::default_for(scene.family);
    if field.camera != scene.camera {
        return None;
    }
    let mut detected = scene.clone();
    detected.detection = Some(field);
    detected.counted = Counted::Throughout;
    Some(recount(&detected, plan))
}

/// `scene`'s plan with its markers counted through the grasp too, by its
/// own field (`Counted::Throughout`): what a scene that counts them at
/// the working altitude leaves to a single marker while the jaws work.
pub fn grasp_check(scene: &Scene, plan: &Plan) -> DetectorCheck {
    let mut through = scene.clone();
    through.counted = Counted::Throughout;
    recount(&through, plan)
}

/// The steps of `plan` replayed on `scene` (counted as it says), for the
/// share with two markers in view and those short of what they need.
fn recount(scene: &Scene, plan: &Plan) -> DetectorCheck {
    // The steps alone: what a recount changes is which markers count in
    // view; the crossings are the main check's.
    let c = replay(scene, plan, false);
    let short: Vec<&StepCheck> = c
        .steps
        .iter()
        .filter(|s| {
            s.infeasible
                .as_deref()
                .is_some_and(|w| w.contains("in view"))
        })
        .collect();
    DetectorCheck {
        two_in_view: c.two_in_view,
        short: short.len(),
        first_short: short.first().and_then(|s| {
            s.infeasible.as_ref().map(|w| {
                format!(
                    "action {} ({:?} at ({}, {}, {})): {w}",
                    s.action, s.kind, s.cell[0], s.cell[1], s.cell[2]
                )
            })
        }),
    }
}

/// What a plan's check adds beside it: the steps recounted where the
/// detector finds the markers, and through the grasp.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Recounts {
    /// `detector_check`.
    pub detector: Option<DetectorCheck>,
    /// `grasp_check`, for a scene that counts at the working altitude.
    pub grasp: Option<DetectorCheck>,
}

/// `check`, `detector_check` and `grasp_check` of one plan, side by side.
pub fn check_with_detector(scene: &Scene, plan: &Plan) -> (Check, Recounts) {
    let (c, (detector, grasp)) = rayon::join(
        || check(scene, plan),
        || {
            rayon::join(
                || detector_check(scene, plan),
                || (scene.counted == Counted::Working).then(|| grasp_check(scene, plan)),
            )
        },
    );
    (c, Recounts { detector, grasp })
}

/// One row of the paper's Table I: the plan at cluster radius `radius`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RadiusRow {
    pub radius: f64,
    pub p_success: f64,
    /// Steps and marker moves of the plan, where one was found.
    pub steps: Option<usize>,
    pub marker_moves: Option<usize>,
    pub feasible: bool,
    /// The plan's first problem, or why there is none.
    pub problem: Option<String>,
}

/// Table I: the scene planned and checked at each radius.
pub fn radius_table(scene: &Scene, radii: &[f64]) -> Vec<RadiusRow> {
    radii
        .iter()
        .map(|&radius| match super::plan(scene, radius) {
            Ok(p) => {
                let c = check(scene, &p);
                RadiusRow {
                    radius,
                    p_success: c.p_success,
                    steps: Some(c.actions),
                    marker_moves: Some(c.marker_moves),
                    feasible: c.feasible(),
                    problem: c.problems.first().cloned(),
                }
            }
            Err(e) => RadiusRow {
                radius,
                p_success: 0.0,
                steps: None,
                marker_moves: None,
                feasible: false,
                problem: Some(e.to_string()),
            },
        })
        .collect()
}

/// What a step needs: how many markers in view, and for a move, coverage.
struct Need {
    in_view: usize,
    /// The certainty a move's pickup and drop must reach.
    coverage: Option<f64>,
}

/// A view and, for each marker not in it (bar the one excluded), why not.
struct Seen {
    view: View,
    unseen: Vec<(usize, Unseen)>,
}

/// What a step worked from `cameras` sees at its worst height, and from
/// where (`World::worst_view`).
fn seen(
    world: &World<'_>,
    cameras: &[nalgebra::Vector3<f64>],
    exclude: Option<usize>,
    hang: Option<f64>,
) -> (Seen, nalgebra::Vector3<f64>) {
    let (view, camera) = world.worst_view(cameras, exclude, hang);
    let unseen = (0..world.markers.len())
        .filter(|&m| Some(m) != exclude && !view.visible.contains(&m))
        .filter_map(|m| world.look(&camera, m, hang).err().map(|why| (m, why)))
        .collect();
    (Seen { view, unseen }, camera)
}

fn step(
    action: usize,
    kind: StepKind,
    cell: Cell,
    camera: nalgebra::Vector3<f64>,
    seen: Seen,
    mut infeasible: Option<String>,
    need: Need,
) -> StepCheck {
    let Seen { view, unseen } = seen;
    if infeasible.is_none() && view.visible.len() < need.in_view {
        let why: Vec<String> = unseen
            .iter()
            .map(|(m, why)| format!("marker {m} {why}"))
            .collect();
        infeasible = Some(format!(
            "{} marker(s) in view; {} {} needed ({})",
            view.visible.len(),
            need.in_view,
            if need.in_view == 1 { "is" } else { "are" },
            why.join("; ")
        ));
    }
    if let Some(required) = need
        .coverage
        .filter(|&r| infeasible.is_none() && view.certainty < r)
    {
        infeasible = Some(format!(
            "no coverage for the move: C* {:.4} < {required}",
            view.certainty
        ));
    }
    StepCheck {
        action,
        kind,
        cell,
        camera: [camera.x, camera.y, camera.z],
        probability: if infeasible.is_some() {
            0.0
        } else {
            view.certainty
        },
        certainty: view.certainty,
        visible: view.visible,
        infeasible,
    }
}

/// Replays `plan` on `scene`. Markers and slots the scene lacks must have
/// been refused when the plan was read ([`Plan::from_json`]).
pub fn check(scene: &Scene, plan: &Plan) -> Check {
    replay(scene, plan, true)
}

/// `check`, with the crossings flown (`crossings`) or left out (counted as
/// neither).
fn replay(scene: &Scene, plan: &Plan, crossings: bool) -> Check {
    let mut replay = Replay {
        scene,
        world: World::new(scene),
        steps: Vec::new(),
        fly: crossings,
        crossings: 0,
        blind_crossings: Vec::new(),
    };
    for (n, action) in plan.actions.iter().enumerate() {
        match action {
            Action::PlaceBlock { slot } => replay.place(n, slot),
            Action::MoveMarker {
                marker, from, to, ..
            } => replay.move_marker(n, *marker, from, to, action.headings()),
            Action::MoveBlock { from, to, .. } => replay.move_block(n, from, to, action.headings()),
        }
        replay.world.heading = 0.0;
    }
    let Replay {
        world,
        steps,
        crossings,
        blind_crossings,
        ..
    } = replay;
    let (problems, missing_slots) = end_problems(scene, &world, &steps);
    let p_success = steps.iter().map(|s| s.probability).product();
    let worst = steps
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.probability.total_cmp(&b.1.probability))
        .map(|(i, _)| i);
    let two = steps.iter().filter(|s| s.visible.len() >= 2).count();
    let count = |f: fn(&Action) -> bool| plan.actions.iter().filter(|a| f(a)).count();
    Check {
        actions: plan.actions.len(),
        blocks: count(|a| matches!(a, Action::PlaceBlock { .. })),
        marker_moves: count(|a| matches!(a, Action::MoveMarker { .. })),
        block_moves: count(|a| matches!(a, Action::MoveBlock { .. })),
        two_in_view: if steps.is_empty() {
            1.0
        } else {
            two as f64 / steps.len() as f64
        },
        p_success: if problems.is_empty() { p_success } else { 0.0 },
        worst,
        crossings,
        blind_crossings,
        missing_slots,
        problems,
        steps,
    }
}

/// A plan replayed step by step over the growing structure.
struct Replay<'a> {
    scene: &'a Scene,
    world: World<'a>,
    steps: Vec<StepCheck>,
    /// Whether the crossings are checked.
    fly: bool,
    crossings: usize,
    blind_crossings: Vec<usize>,
}

impl Replay<'_> {
    /// The scene's `markers.in_view` (two by default: the paper's rule).
    fn place_need(&self) -> Need {
        Need {
            in_view: self.scene.markers_needed,
            coverage: None,
        }
    }

    /// While one is carried, as many of the others as there are, up to
    /// the scene's `markers.in_view`, and the scene's certainty.
    fn move_need(&self) -> Need {
        Need {
            in_view: self.scene.markers_needed.min(self.scene.markers.len() - 1),
            coverage: Some(self.scene.certainty),
        }
    }

    /// Action `n`, PLACEBLOCK at `slot`.
    fn place(&mut self, n: usize, slot: &Cell) {
        let world = &self.world;
        let (view, camera) = seen(
            world,
            &world.block_cameras(slot),
            None,
            Some(world.block_hang()),
        );
        let problem = if !world.is_slot(slot) {
            Some("not a slot of the structure".to_string())
        } else if world.placed.contains(slot) {
            Some("the slot already holds a block".into())
        } else if let Some(mk) = world.marker_at(slot) {
            Some(format!("marker {mk} stands in the slot"))
        } else if slot[2] > 0 && !world.placed.contains(&[slot[0], slot[1], slot[2] - 1]) {
            Some("unsupported: no block below".into())
        } else {
            None
        };
        let ok = problem.is_none();
        let need = self.place_need();
        self.steps.push(step(
            n,
            StepKind::PlaceBlock,
            *slot,
            camera,
            view,
            problem,
            need,
        ));
        if ok {
            self.world.place(*slot);
        }
    }

    /// Action `n`, MOVEMARKER `mk` from `from` to `to`: its pickup, the
    /// crossing and its drop.
    fn move_marker(&mut self, n: usize, mk: usize, from: &Cell, to: &Cell, yaw: [f64; 2]) {
        self.world.heading = yaw[0];
        let world = &self.world;
        let at = world.markers.get(mk).copied().flatten();
        let (view, camera) = seen(world, &world.marker_cameras(from), Some(mk), None);
        let problem = (at != Some(*from)).then(|| match at {
            Some(c) => format!(
                "marker {mk} is at ({}, {}, {}), not at `from`",
                c[0], c[1], c[2]
            ),
            None => format!("marker {mk} is not in the scene"),
        });
        let ok_pickup = problem.is_none();
        let need = self.move_need();
        self.steps.push(step(
            n,
            StepKind::Pickup,
            *from,
            camera,
            view,
            problem,
            need,
        ));
        if !ok_pickup {
            return;
        }
        self.world.lift(mk);
        self.world.heading = yaw[1];
        let world = &self.world;
        let crossed = self.fly.then(|| {
            world.can_cross(
                &world.camera_for_marker(from),
                &world.camera_for_marker(to),
                world.plate_hang(),
            )
        });
        let (view, camera) = seen(
            world,
            &world.marker_cameras(to),
            Some(mk),
            Some(world.plate_hang()),
        );
        let problem = if let Some(why) = occupied(self.scene, world, to) {
            Some(why)
        } else if let Some(why) = off_square(yaw) {
            Some(why)
        } else if world.height(to[0], to[1]) != to[2] {
            Some(format!(
                "a marker rests on the top of its column (layer {}), not at layer {}",
                world.height(to[0], to[1]),
                to[2]
            ))
        } else {
            None
        };
        self.count_crossing(n, crossed);
        let ok = problem.is_none();
        let need = self.move_need();
        self.steps
            .push(step(n, StepKind::Drop, *to, camera, view, problem, need));
        self.world.drop_marker(mk, if ok { *to } else { *from });
    }

    /// Action `n`, MOVEBLOCK from `from` to `to`: the block taken by its top
    /// (two markers in view, as for a placement), the crossing with it in
    /// the jaws, and its setting down.
    fn move_block(&mut self, n: usize, from: &Cell, to: &Cell, yaw: [f64; 2]) {
        self.world.heading = yaw[0];
        let world = &self.world;
        let (view, camera) = seen(world, &world.block_cameras(from), None, None);
        let above = [from[0], from[1], from[2] + 1];
        let problem = if !world.placed.contains(from) {
            Some("no block stands there".to_string())
        } else if world.placed.contains(&above) {
            Some("a block stands on it".into())
        } else {
            world
                .marker_at(&above)
                .map(|mk| format!("marker {mk} stands on it"))
        };
        let ok_take = problem.is_none();
        let need = self.place_need();
        self.steps.push(step(
            n,
            StepKind::TakeBlock,
            *from,
            camera,
            view,
            problem,
            need,
        ));
        if !ok_take {
            return;
        }
        self.world.unplace(*from);
        self.world.heading = yaw[1];
        let world = &self.world;
        let hang = world.block_hang();
        let crossed = self.fly.then(|| {
            world.can_cross(
                &world.camera_for_slot(from),
                &world.camera_for_slot(to),
                hang,
            )
        });
        let (view, camera) = seen(world, &world.block_cameras(to), None, Some(hang));
        let problem = if to[2] < 0 {
            Some("below the foundation (layer < 0)".to_string())
        } else if let Some(why) = occupied(self.scene, world, to) {
            Some(why)
        } else if to[2] > 0 && !world.placed.contains(&[to[0], to[1], to[2] - 1]) {
            Some("unsupported: no block below".into())
        } else {
            off_square(yaw)
        };
        self.count_crossing(n, crossed);
        let ok = problem.is_none();
        let need = self.place_need();
        self.steps.push(step(
            n,
            StepKind::SetBlock,
            *to,
            camera,
            view,
            problem,
            need,
        ));
        self.world.place(if ok { *to } else { *from });
    }

    /// Action `n`'s crossing counted: flown in view, blind, or not checked.
    fn count_crossing(&mut self, n: usize, crossed: Option<bool>) {
        match crossed {
            Some(true) => self.crossings += 1,
            Some(false) => self.blind_crossings.push(n),
            None => {}
        }
    }
}

/// How far from a quarter turn a load may be turned between a move's two
/// ends and still be set down square (rad): 1°.
const SQUARE_TURN: f64 = std::f64::consts::PI / 180.0;

/// Why a load turned from `yaw[0]` to `yaw[1]` with the vehicle cannot be
/// set down, if so: a square plate or block seats square on its pin, at a
/// whole number of quarter turns from how it was taken.
fn off_square(yaw: [f64; 2]) -> Option<String> {
    let quarter = std::f64::consts::FRAC_PI_2;
    let turn = yaw[1] - yaw[0];
    let off = (turn - (turn / quarter).round() * quarter).abs();
    (off > SQUARE_TURN).then(|| {
        format!(
            "the load turns {:.1}° with the vehicle between the move's ends \
             (yaw {:.4} to {:.4} rad): a square plate or block seats only a whole \
             number of quarter turns from how it was taken",
            turn.to_degrees(),
            yaw[0],
            yaw[1]
        )
    })
}

/// Why nothing can be set down in cell `to`, if so: off the foundation, or
/// a block or a marker there.
fn occupied(scene: &Scene, world: &World<'_>, to: &Cell) -> Option<String> {
    if !scene.on_foundation(to[0], to[1]) {
        Some("off the foundation".to_string())
    } else if world.placed.contains(to) {
        Some("a block is there".into())
    } else {
        world
            .marker_at(to)
            .map(|other| format!("marker {other} is there"))
    }
}

/// What is wrong at the end beyond the steps: every infeasible step, the
/// slots left empty, and markers walled in with no coverage to lift them
/// out; and the empty slots.
fn end_problems(scene: &Scene, world: &World<'_>, steps: &[StepCheck]) -> (Vec<String>, Vec<Cell>) {
    let mut problems: Vec<String> = steps
        .iter()
        .filter_map(|s| {
            s.infeasible.as_ref().map(|why| {
                format!(
                    "action {} ({:?} at ({}, {}, {})): {why}",
                    s.action, s.kind, s.cell[0], s.cell[1], s.cell[2]
                )
            })
        })
        .collect();
    let missing_slots: Vec<Cell> = scene
        .slots
        .iter()
        .copied()
        .filter(|s| !world.placed.contains(s))
        .collect();
    if !missing_slots.is_empty() {
        problems.push(format!(
            "{} slot(s) left empty, the first ({}, {}, {})",
            missing_slots.len(),
            missing_slots[0][0],
            missing_slots[0][1],
            missing_slots[0][2]
        ));
    }
    for (mk, c) in world.markers.iter().enumerate() {
        if let Some(c) = c {
            // A marker walled in: every neighbouring column is higher than
            // where it rests, so it cannot be seen from the side to be
            // lifted out, and it blocks nothing but can never be moved on.
            let walled = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .all(|(di, dj)| world.height(c[0] + di, c[1] + dj) > c[2]);
            if walled && world.pickup_view(c, mk).visible.len() < 2.min(scene.markers.len() - 1) {
                problems.push(format!("marker {mk} is left stranded at ({}, {}, {}): walled in, with no coverage to lift it out", c[0], c[1], c[2]));
            }
        }
    }
    (problems, missing_slots)
}
