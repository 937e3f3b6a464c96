//! The floor plan the map page draws (`GET /api/v1/floorplan`): the arena bounds of
//! `[arena]` and, when known, the walls. Pure.
//!
//! The walls come from `[arena].floorplan_file`, a JSON document with a `walls` array of
//! `{"from": [x, y], "to": [x, y], "thickness": t}` in `map` (m); other fields are ignored, so
//! the simulator's ground truth (`cartomatic-demo --truth-out`) is a valid floor plan. The demo
//! sets its arena's walls directly. Without walls the page draws the bounds only.

use crate::validate::ArenaBounds;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One wall segment on the floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Wall {
    /// One end (m).
    pub from: [f64; 2],
    /// The other end (m).
    pub to: [f64; 2],
    /// Thickness (m).
    #[serde(default = "default_thickness")]
    pub thickness: f64,
}

fn default_thickness() -> f64 {
    0.1
}

/// The rectangle robots explore.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ArenaRect {
    /// Lower corner (m).
    pub min: [f64; 3],
    /// Upper corner (m).
    pub max: [f64; 3],
}

/// `GET /api/v1/floorplan`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct FloorPlan {
    /// The configured arena bounds.
    pub arena: ArenaRect,
    /// Walls, if known (may be empty).
    pub walls: Vec<Wall>,
}

/// Most walls a floor-plan file may hold.
pub const MAX_WALLS: usize = 10_000;

impl FloorPlan {
    /// The bounds of `arena`, no walls.
    pub fn bounds(arena: &ArenaBounds) -> Self {
        Self {
            arena: ArenaRect {
                min: arena.min,
                max: arena.max,
            },
            walls: Vec::new(),
        }
    }

    /// Parses the `walls` of a floor-plan JSON document; checks every number is finite.
    pub fn parse_walls(json: &[u8]) -> Result<Vec<Wall>, String> {
        #[derive(Deserialize)]
        struct Doc {
            walls: Vec<Wall>,
        }
        let doc: Doc = serde_json::from_slice(json).map_err(|e| e.to_string())?;
        if doc.walls.len() > MAX_WALLS {
            return Err(format!("{} walls, at most {MAX_WALLS}", doc.walls.len()));
        }
        for (i, w) in doc.walls.iter().enumerate() {
            let all = [w.from[0], w.from[1], w.to[0], w.to[1], w.thickness];
            if all.iter().any(|v| !v.is_finite()) || w.thickness < 0.0 {
                return Err(format!(
                    "wall {i}: coordinates and thickness must be finite, thickness ≥ 0"
                ));
            }
        }
        Ok(doc.walls)
    }

    /// Reads the walls of a floor-plan file.
    pub fn load_walls(path: &Path) -> Result<Vec<Wall>, String> {
        let bytes =
            std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Self::parse_walls(&bytes).map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// Distance from `p` to the centre line of `w` (m).
pub fn distance_to_centreline(p: [f64; 2], w: &Wall) -> f64 {
    let (dx, dy) = (w.to[0] - w.from[0], w.to[1] - w.from[1]);
    let len2 = dx * dx + dy * dy;
    let u = if len2 > 0.0 {
        (((p[0] - w.from[0]) * dx + (p[1] - w.from[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - w.from[0] - u * dx).hypot(p[1] - w.from[1] - u * dy)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn simulator_ground_truth_is_a_floor_plan() {
        let sim = cartomatic_sim::Simulation::new(3, &cartomatic_sim::SimConfig::default());
        let json = serde_json::to_vec(&sim.arena.ground_truth()).unwrap();
        let walls = FloorPlan::parse_walls(&json).unwrap();
        assert_eq!(walls.len(), sim.arena.walls.len());
        assert!(walls.len() >= 4);
        assert!((walls[0].thickness - f64::from(sim.arena.walls[0].thickness)).abs() < 1e-6);
    }

    #[test]
    fn distance_to_a_wall_segment() {
        let w = Wall {
            from: [0.0, 0.0],
            to: [2.0, 0.0],
            thickness: 0.1,
        };
        assert!((distance_to_centreline([1.0, 0.3], &w) - 0.3).abs() < 1e-12);
        assert!((distance_to_centreline([3.0, 0.0], &w) - 1.0).abs() < 1e-12);
        assert!((distance_to_centreline([-3.0, 4.0], &w) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn bad_floor_plans_are_refused() {
        assert!(FloorPlan::parse_walls(b"{}").is_err());
        assert!(FloorPlan::parse_walls(b"not json").is_err());
        assert!(FloorPlan::parse_walls(br#"{"walls":[{"from":[0,0],"to":[1,1e999]}]}"#).is_err());
        assert!(
            FloorPlan::parse_walls(br#"{"walls":[{"from":[0,0],"to":[1,0],"thickness":-1}]}"#)
                .is_err()
        );
        let ok = FloorPlan::parse_walls(br#"{"walls":[{"from":[0,0],"to":[1,0]}]}"#).unwrap();
        assert_eq!(ok[0].thickness, 0.1);
    }
}
