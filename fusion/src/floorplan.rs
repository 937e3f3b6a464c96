//! The floor plan the map page draws (`GET /api/v1/floorplan`): the arena bounds of
//! `[arena]` and, when known, the walls. Pure.
//!
//! The walls come from `[arena].floorplan_file`, a floor-plan document
//! ([`cartomatic_proto::floorplan`]: the simulator's ground truth is one). The demo sets its
//! arena's walls directly. Without walls the page draws the bounds only.

use crate::validate::ArenaBounds;
pub use cartomatic_proto::floorplan::{MAX_WALLS, Wall};
use serde::{Deserialize, Serialize};
use std::path::Path;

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

    /// Parses the `walls` of a floor-plan JSON document ([`cartomatic_proto::floorplan`]).
    pub fn parse_walls(json: &[u8]) -> Result<Vec<Wall>, String> {
        cartomatic_proto::floorplan::parse_walls(json)
    }

    /// Reads the walls of a floor-plan file.
    pub fn load_walls(path: &Path) -> Result<Vec<Wall>, String> {
        cartomatic_proto::floorplan::load_walls(path)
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
}
