//! The plan and its JSON file: MOVEMARKER, PLACEBLOCK and MOVEBLOCK actions, the
//! summary, and the checks that a file's actions name the scene's markers
//! and slots.

use crate::error::Error;
use crate::scene::{Cell, Scene};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One action of a plan. Slots and cells are grid indices (i, j, k) of the
/// scene's foundation grid; `marker` is the marker's index in the scene.
///
/// A move's `yaw` is the vehicle's heading at its two ends, `[at the
/// pickup, at the set-down]`, in radians about the world's z axis from
/// +x, counter-clockwise (the authors' `from_angle` and `to_angle`);
/// left out (`None`), the vehicle works at heading 0, as the planner
/// plans every move. The vehicle turns to the first before it comes down
/// on the load and to the second once it has lifted it; the load turns
/// with it, so the two must differ by a quarter turn or a multiple of one
/// for a square plate or block to seat (the checker refuses the rest).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Action {
    PlaceBlock {
        slot: Cell,
    },
    MoveMarker {
        marker: usize,
        from: Cell,
        to: Cell,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        yaw: Option<[f64; 2]>,
    },
    /// A block that stands in the world (the scene's supply, or one a
    /// MOVEBLOCK or PLACEBLOCK set down before) taken by its top from
    /// `from`, carried and set down at `to`.
    MoveBlock {
        from: Cell,
        to: Cell,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        yaw: Option<[f64; 2]>,
    },
}

impl Action {
    /// The vehicle's heading at the move's pickup and at its set-down
    /// (`[0, 0]` where the action gives none, and for a placement).
    pub fn headings(&self) -> [f64; 2] {
        match self {
            Action::MoveMarker { yaw: Some(y), .. } | Action::MoveBlock { yaw: Some(y), .. } => *y,
            _ => [0.0, 0.0],
        }
    }
}

/// The blocks a list of actions handles: each placement's, and each block
/// moved from where it stood before the plan (one moved on again from
/// where an earlier action set it down, as a relay does, counts once);
/// and of them, the ones moved.
pub fn blocks_handled(actions: &[Action]) -> (usize, usize) {
    let mut set_down = std::collections::HashSet::new();
    let (mut placed, mut moved) = (0, 0);
    for a in actions {
        match a {
            Action::PlaceBlock { slot } => {
                placed += 1;
                set_down.insert(*slot);
            }
            Action::MoveBlock { from, to, .. } => {
                if !set_down.remove(from) {
                    moved += 1;
                }
                set_down.insert(*to);
            }
            Action::MoveMarker { .. } => {}
        }
    }
    (placed + moved, moved)
}

/// Counts that describe a plan.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub scene: String,
    pub cluster_radius: f64,
    pub steps: usize,
    pub blocks: usize,
    pub marker_moves: usize,
    /// MOVEBLOCKs (none in a plan the planner made without a supply; a
    /// block relayed is moved more than once).
    #[serde(default, skip_serializing_if = "super::is_zero")]
    pub block_moves: usize,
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

    /// A plan from JSON text: tidemark's own, or the authors' `unload_plan`
    /// (see `UnloadPlan`), told apart by that key.
    pub fn from_json(text: &str, path: &Path, scene: &Scene) -> Result<Plan, Error> {
        let syntax = |e: serde_json::Error| Error::Syntax {
            file: path.to_path_buf(),
            line: e.line(),
            reason: format!("column {}: {e}", e.column()),
        };
        let value: serde_json::Value = serde_json::from_str(text).map_err(syntax)?;
        let plan: Plan = if value.get("unload_plan").is_some() {
            let theirs: UnloadPlan = serde_json::from_str(text).map_err(syntax)?;
            theirs.to_plan(path, scene)?
        } else {
            serde_json::from_str(text).map_err(syntax)?
        };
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

/// A plan in the format of the authors' stack (Droplet_AUV_stack's
/// `param/plan_*.json`): `{"unload_plan": [{"from": {"x", "y", "z"}, "to":
/// {...}, "from_angle", "to_angle"}, ...]}` (the angles missing in their
/// older files), each entry moving whatever
/// stands in cell `from` (grid indices, as their structure files give
/// them) to `to`, the vehicle's yaw at each end in radians. A step whose
/// `from` column holds a marker becomes a MOVEMARKER; one whose `from`
/// holds a block (the scene's supply, as their structure files give a
/// pallet's `normal` blocks, or a block an earlier step set down) a
/// MOVEBLOCK. A marker's `z` in their files is the layer the vehicle works
/// at while it uses the marker, not where the plate rests: their
/// `plan_out.json` walks the markers from (3, 1, 2) to (3, 6, 2) and later
/// from (3, 1, 1) as the pallet comes down a layer, over columns that hold
/// no block. So a marker is found by its column, and set down on the top
/// of its `to` column (the blocks there as the plan has left them). The
/// yaws become the action's `yaw`: the vehicle flies them (a missing one
/// is 0).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnloadPlan {
    pub unload_plan: Vec<UnloadStep>,
}

/// One entry of an `unload_plan`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnloadStep {
    pub from: UnloadCell,
    pub to: UnloadCell,
    /// The vehicle's yaw at each end, rad (their older files leave it out).
    #[serde(default)]
    pub from_angle: Option<f64>,
    #[serde(default)]
    pub to_angle: Option<f64>,
}

/// A cell as the authors' files write it.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnloadCell {
    pub x: i32,
    pub y: i32,
    pub z: i32,
}

impl UnloadCell {
    fn cell(self) -> Cell {
        [self.x, self.y, self.z]
    }
}

fn show(c: &Cell) -> String {
    format!("({}, {}, {})", c[0], c[1], c[2])
}

impl UnloadPlan {
    /// The same steps as tidemark's actions, following the scene's markers
    /// from their starts and its blocks from its supply.
    pub fn to_plan(&self, path: &Path, scene: &Scene) -> Result<Plan, Error> {
        let mut at: Vec<Cell> = scene.markers.iter().map(|m| m.start).collect();
        let mut blocks: std::collections::HashSet<Cell> = scene.supply.iter().copied().collect();
        let mut actions = Vec::with_capacity(self.unload_plan.len());
        for (n, step) in self.unload_plan.iter().enumerate() {
            for (name, yaw) in [("from_angle", step.from_angle), ("to_angle", step.to_angle)] {
                if let Some(yaw) = yaw
                    && !yaw.is_finite()
                {
                    return Err(Error::field(
                        path,
                        format!("unload_plan[{n}].{name}"),
                        format!("{yaw}: must be a finite angle in radians"),
                    ));
                }
            }
            // Their older files give no yaw: heading 0, as tidemark's plans.
            let yaw = (step.from_angle.is_some() || step.to_angle.is_some())
                .then(|| [step.from_angle.unwrap_or(0.0), step.to_angle.unwrap_or(0.0)]);
            let (from, to) = (step.from.cell(), step.to.cell());
            let column = |c: &Cell, d: &Cell| c[0] == d[0] && c[1] == d[1];
            let moving = at.iter().position(|c| column(c, &from));
            // (A marker moved within its own column is taken up and set
            // down where it stands: in their files, a change of layer.)
            if let Some(other) = (0..at.len()).find(|&m| Some(m) != moving && column(&at[m], &to)) {
                return Err(Error::field(
                    path,
                    format!("unload_plan[{n}].to"),
                    format!("{}: marker {other} stands there", show(&to)),
                ));
            }
            if let Some(marker) = moving {
                let top = blocks
                    .iter()
                    .filter(|b| column(b, &to))
                    .map(|b| b[2] + 1)
                    .max()
                    .unwrap_or(0);
                let (from, to) = (at[marker], [to[0], to[1], top]);
                at[marker] = to;
                actions.push(Action::MoveMarker {
                    marker,
                    from,
                    to,
                    yaw,
                });
            } else if blocks.remove(&from) {
                if !blocks.insert(to) {
                    return Err(Error::field(
                        path,
                        format!("unload_plan[{n}].to"),
                        format!("{}: a block stands there", show(&to)),
                    ));
                }
                actions.push(Action::MoveBlock { from, to, yaw });
            } else {
                let markers: Vec<String> = at.iter().map(show).collect();
                return Err(Error::field(
                    path,
                    format!("unload_plan[{n}].from"),
                    format!(
                        "{} holds neither a marker of scene {} (they stand at {} by then) \
                         nor a block (the scene's `supply`, or one an earlier step set down)",
                        show(&from),
                        scene.file.display(),
                        markers.join(", ")
                    ),
                ));
            }
        }
        let block_moves = actions
            .iter()
            .filter(|a| matches!(a, Action::MoveBlock { .. }))
            .count();
        Ok(Plan {
            summary: Summary {
                scene: scene.name.clone(),
                steps: actions.len(),
                marker_moves: actions.len() - block_moves,
                block_moves,
                ..Summary::default()
            },
            actions,
        })
    }
}
