//! What the fleet has looked at, and where nobody has yet (issue #19, item 3: the fleet spends
//! its time where the map is still uncertain, and nothing is less certain than a part of the
//! arena no camera has seen).
//!
//! The floor of the arena is a grid of [`CoverageConfig::cell_m`] cells. Each robot pose the
//! server learns (its 1 Hz status) marks as seen the cells in its camera's view: within the
//! horizontal field of view [`CoverageConfig::fov_deg`] (the Kinect's 57°) and the depth range
//! [`CoverageConfig::range_m`] (0.6–3.5 m, where the thesis's segmentation works, §3.2), and
//! not behind a wall of the floor plan. A robot also sees the cell it stands on and those
//! around it (within 0.5 m): it drove there.
//!
//! The targets are the unseen parts of the arena, as viewpoints: the arena is cut into blocks
//! of [`CoverageConfig::block_m`]; each block with at least [`CoverageConfig::min_unseen`] of
//! its cells unseen is a target, the most unseen first, at its centre, facing the centre of
//! the unseen cells around it (within the camera's range). Those are the "explore" list of the
//! look requests ([`cartomatic_proto::LookRequests::explore`]).

use crate::floorplan::{ArenaRect, Wall};
use cartomatic_proto::Viewpoint;
use serde::{Deserialize, Serialize};

/// How coverage is counted and explore targets made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CoverageConfig {
    /// Grid cell (m).
    pub cell_m: f64,
    /// The camera's horizontal field of view (degrees).
    pub fov_deg: f64,
    /// The depth range in which a camera sees the floor's objects (m).
    pub range_m: [f64; 2],
    /// Target block side (m).
    pub block_m: f64,
    /// Least share of a block's cells unseen for it to be a target.
    pub min_unseen: f64,
    /// Most targets in a list.
    pub max_targets: usize,
}

impl Default for CoverageConfig {
    fn default() -> Self {
        Self {
            cell_m: 0.25,
            fov_deg: 57.0,
            range_m: [0.6, 3.5],
            block_m: 1.5,
            min_unseen: 0.5,
            max_targets: 16,
        }
    }
}

/// The seen cells of an arena.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    arena: ArenaRect,
    cfg: CoverageConfig,
    w: usize,
    h: usize,
    seen: Vec<bool>,
}

impl Coverage {
    /// Nothing seen yet of `arena`.
    pub fn new(arena: ArenaRect, cfg: CoverageConfig) -> Self {
        let cell = cfg.cell_m.max(0.05);
        let size = |k: usize| ((arena.max[k] - arena.min[k]).max(0.0) / cell).ceil() as usize;
        let (w, h) = (size(0).clamp(1, 4000), size(1).clamp(1, 4000));
        Self {
            arena,
            cfg: CoverageConfig {
                cell_m: cell,
                ..cfg
            },
            w,
            h,
            seen: vec![false; w * h],
        }
    }

    fn centre(&self, i: usize) -> [f64; 2] {
        let c = self.cfg.cell_m;
        [
            self.arena.min[0] + ((i % self.w) as f64 + 0.5) * c,
            self.arena.min[1] + ((i / self.w) as f64 + 0.5) * c,
        ]
    }

    /// Marks what a camera at `xy` (m) facing `yaw` (rad) sees, `walls` hiding what is behind
    /// them. Poses that are not finite change nothing.
    pub fn look(&mut self, xy: [f64; 2], yaw: f64, walls: &[Wall]) {
        if !(xy[0].is_finite() && xy[1].is_finite() && yaw.is_finite()) {
            return;
        }
        let half = self.cfg.fov_deg.to_radians() / 2.0;
        let [near, far] = self.cfg.range_m;
        let c = self.cfg.cell_m;
        // Only the cells of the view's bounding square.
        let lo = |k: usize| ((xy[k] - far - self.arena.min[k]) / c).floor().max(0.0) as usize;
        let hi = |k: usize, n: usize| {
            (((xy[k] + far - self.arena.min[k]) / c).ceil().max(0.0) as usize).min(n)
        };
        for v in lo(1)..hi(1, self.h) {
            for u in lo(0)..hi(0, self.w) {
                let i = v * self.w + u;
                if self.seen[i] {
                    continue;
                }
                let p = self.centre(i);
                let (dx, dy) = (p[0] - xy[0], p[1] - xy[1]);
                let d = dx.hypot(dy);
                let in_view = d <= 0.5
                    || ((near..=far).contains(&d)
                        && crate::look::wrap(dy.atan2(dx) - yaw).abs() <= half);
                if in_view && !walls.iter().any(|w| crate::look::crosses(w, xy, p)) {
                    self.seen[i] = true;
                }
            }
        }
    }

    /// The share of the arena's cells seen.
    pub fn seen_share(&self) -> f64 {
        self.seen.iter().filter(|&&s| s).count() as f64 / self.seen.len().max(1) as f64
    }

    /// The unseen blocks as viewpoints, the most unseen first ("unexplored").
    pub fn targets(&self) -> Vec<Viewpoint> {
        let c = self.cfg.cell_m;
        let b = ((self.cfg.block_m / c).round() as usize).max(1);
        let mut blocks = Vec::new();
        for bv in (0..self.h).step_by(b) {
            for bu in (0..self.w).step_by(b) {
                let cells: Vec<usize> = (bv..(bv + b).min(self.h))
                    .flat_map(|v| (bu..(bu + b).min(self.w)).map(move |u| v * self.w + u))
                    .collect();
                let unseen = cells.iter().filter(|&&i| !self.seen[i]).count();
                let share = unseen as f64 / cells.len().max(1) as f64;
                if share >= self.cfg.min_unseen && unseen > 0 {
                    blocks.push((share, cells));
                }
            }
        }
        blocks.sort_by(|a, b| b.0.total_cmp(&a.0));
        blocks
            .into_iter()
            .take(self.cfg.max_targets)
            .map(|(_, cells)| {
                let n = cells.len() as f64;
                let at = cells.iter().fold([0.0, 0.0], |acc, &i| {
                    let p = self.centre(i);
                    [acc[0] + p[0] / n, acc[1] + p[1] / n]
                });
                // Face the unseen cells around (beyond the block, within the camera's range).
                let (mut sx, mut sy) = (0.0, 0.0);
                for (i, _) in self.seen.iter().enumerate().filter(|(_, s)| !**s) {
                    let p = self.centre(i);
                    let d = (p[0] - at[0]).hypot(p[1] - at[1]);
                    if (self.cfg.block_m / 2.0..=self.cfg.range_m[1]).contains(&d) {
                        sx += (p[0] - at[0]) / d;
                        sy += (p[1] - at[1]) / d;
                    }
                }
                Viewpoint {
                    x: at[0],
                    y: at[1],
                    yaw: if sx == 0.0 && sy == 0.0 {
                        0.0
                    } else {
                        sy.atan2(sx)
                    },
                    distance_m: 0.0,
                    reason: "unexplored".into(),
                    nearest_robot: None,
                }
            })
            .collect()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn arena() -> ArenaRect {
        ArenaRect {
            min: [0.0, 0.0, 0.0],
            max: [6.0, 3.0, 2.5],
        }
    }

    #[test]
    fn a_camera_sees_its_cone_and_not_behind_a_wall() {
        let mut c = Coverage::new(arena(), CoverageConfig::default());
        assert_eq!(c.seen_share(), 0.0);
        assert_eq!(c.targets().len(), 8, "4 × 2 blocks of 1.5 m, all unseen");
        // At the left end facing +x: the cone up to 3.5 m.
        c.look([0.2, 1.5], 0.0, &[]);
        let seen = |c: &Coverage, p: [f64; 2]| {
            let (u, v) = ((p[0] / 0.25) as usize, (p[1] / 0.25) as usize);
            c.seen[v * c.w + u]
        };
        assert!(seen(&c, [2.0, 1.5]) && seen(&c, [3.5, 1.5]));
        assert!(!seen(&c, [4.5, 1.5]), "beyond the range");
        assert!(!seen(&c, [1.0, 0.1]), "outside the field of view");
        let share = c.seen_share();
        assert!(share > 0.1 && share < 0.4, "{share}");
        // The unseen right end comes first among the targets; none is in the seen cone.
        let t = c.targets();
        assert!(t[0].x > 4.0, "{t:?}");
        assert!(t.iter().all(|v| v.reason == "unexplored"));
        // A wall across the arena at x = 2 hides what is behind it.
        let mut d = Coverage::new(arena(), CoverageConfig::default());
        let wall = Wall {
            from: [2.0, -1.0],
            to: [2.0, 4.0],
            thickness: 0.1,
        };
        d.look([0.2, 1.5], 0.0, std::slice::from_ref(&wall));
        assert!(seen(&d, [1.5, 1.5]) && !seen(&d, [2.5, 1.5]));
        // Bad poses are ignored.
        let before = d.clone();
        d.look([f64::NAN, 0.0], 0.0, &[]);
        assert_eq!(d, before);
    }

    #[test]
    fn a_fully_seen_arena_has_no_target() {
        let mut c = Coverage::new(arena(), CoverageConfig::default());
        for x in 0..7 {
            for yaw in 0..8 {
                c.look([x as f64, 1.5], yaw as f64 * 0.8, &[]);
            }
        }
        assert_eq!(c.seen_share(), 1.0);
        assert!(c.targets().is_empty());
    }
}
