//! The plan and its JSON file: MOVEMARKER and PLACEBLOCK actions, the
//! summary, and the checks that a file's actions name the scene's markers
//! and slots.

use crate::error::Error;
use crate::scene::{Cell, Scene};
use serde::{Deserialize, Serialize};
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
