//! The floor-plan document: the walls of the arena, which the server masks and draws
//! (`[arena].floorplan_file`) and an agent corrects its localisation against
//! (`robot-agent run --floorplan`).
//!
//! A JSON document with a `walls` array of `{"from": [x, y], "to": [x, y], "thickness": t}` in
//! `map` (m; `thickness` defaults to 0.1); other fields are ignored, so the simulator's ground
//! truth (`cartomatic-demo --truth-out`) is a valid floor plan.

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

/// Most walls a floor-plan file may hold.
pub const MAX_WALLS: usize = 10_000;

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
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    parse_walls(&bytes).map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_floor_plans_are_refused() {
        assert!(parse_walls(b"{}").is_err());
        assert!(parse_walls(b"not json").is_err());
        assert!(parse_walls(br#"{"walls":[{"from":[0,0],"to":[1,1e999]}]}"#).is_err());
        assert!(parse_walls(br#"{"walls":[{"from":[0,0],"to":[1,0],"thickness":-1}]}"#).is_err());
        let w = parse_walls(br#"{"walls":[{"from":[0,0],"to":[1,0]}],"seed":3}"#);
        assert_eq!(w.map(|w| w[0].thickness), Ok(0.1));
    }
}
