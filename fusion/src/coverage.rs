//! What the fleet has looked at, and where nobody has yet (issue #19, item 3: the fleet spends
//! its time where the map is still uncertain, and nothing is less certain than a part of the
//! arena no camera has seen).
//!
//! The floor of the arena is a grid of [`CoverageConfig::cell_m`] cells. Each robot pose the
//! server learns (its 1 Hz status) marks as seen the cells in its camera's view: within the
//! horizontal field of view [`CoverageConfig::fov_deg`] (the Kinect's 57°) and the depth range
//! [`CoverageConfig::range_m`] (0.6–3.5 m, where the thesis's segmentation works, §3.2), and
//! not behind a wall of the floor plan. A robot's own footprint (within 0.25 m) counts as
//! seen too: it drove there, so nothing stands there. Only that: an object it passes 0.5 m
//! away without facing is not seen (counting the cells within 0.5 m as seen was measured on
//! the exploration model's 20 arenas, `cartomatic_demo::explore`: 95 % of the objects found
//! after 42 s, against 37 s).
//!
//! The targets are the places to look from next: next-best views. Candidate viewpoints lie on
//! a grid of [`CoverageConfig::spacing_m`] over the arena (at most 512 places: wider apart on
//! an arena larger than about 11 × 11 m at 0.5 m), at least
//! [`CoverageConfig::clearance_m`] from its walls, each facing one of
//! [`CoverageConfig::headings`] headings; a viewpoint's gain is the unseen floor its camera
//! would bring into view (the cells in its cone and range, not behind a wall). The targets are
//! chosen greedily, as for a set cover: the viewpoint of largest gain, then the one that adds
//! the most cells the targets chosen so far do not already show, and so on, while a target adds
//! at least [`CoverageConfig::min_gain_m2`], at most [`CoverageConfig::max_targets`]. Each
//! carries its gain ([`Viewpoint::unseen_m2`]), so that a robot can weigh it against the way
//! there. Those are the "explore" list of the look requests
//! ([`cartomatic_proto::LookRequests::explore`]).
//!
//! Why views and not unseen regions: a camera sees 3.5 m ahead, so the place to look at an
//! unseen corner from is outside it, and an unseen strip along a wall (the cells a robot drove
//! past without facing) is worth a detour only as far as the view that shows it.

use crate::floorplan::{ArenaRect, Wall};
use cartomatic_proto::Viewpoint;
use serde::{Deserialize, Serialize};

/// The floor a robot stands on (m from its centre): seen, since it drove there.
const FOOTPRINT_M: f64 = 0.25;

/// Most candidate places for the next-best views ([`Coverage::targets`]).
const MAX_PLACES: usize = 512;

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
    /// Spacing of the candidate viewpoints (m); wider on an arena that would need more than
    /// 512 places at this spacing (the cost stays bounded).
    pub spacing_m: f64,
    /// Least distance of a candidate viewpoint from the arena's walls (m): where a robot can
    /// stand.
    pub clearance_m: f64,
    /// Headings tried at each candidate viewpoint, evenly spread.
    pub headings: usize,
    /// Least unseen floor a target must add (m²).
    pub min_gain_m2: f64,
    /// Most targets in a list.
    pub max_targets: usize,
}

impl Default for CoverageConfig {
    fn default() -> Self {
        Self {
            cell_m: 0.25,
            fov_deg: 57.0,
            range_m: [0.6, 3.5],
            spacing_m: 0.5,
            clearance_m: 0.35,
            headings: 16,
            min_gain_m2: 0.5,
            max_targets: 16,
        }
    }
}

/// The steps from a cell to its 8 neighbours: (columns, rows, cost in hundredths of a cell).
pub const STEPS: [(i64, i64, u64); 8] = [
    (1, 0, 100),
    (-1, 0, 100),
    (0, 1, 100),
    (0, -1, 100),
    (1, 1, 141),
    (1, -1, 141),
    (-1, 1, 141),
    (-1, -1, 141),
];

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
        for i in self.within_range(xy) {
            if !self.seen[i] && self.in_view(i, xy, yaw, walls) {
                self.seen[i] = true;
            }
        }
    }

    /// The cells of the square around `xy` that holds the camera's range (the only ones a
    /// camera there can see).
    fn within_range(&self, xy: [f64; 2]) -> impl Iterator<Item = usize> + use<> {
        let (far, c, min, w) = (self.cfg.range_m[1], self.cfg.cell_m, self.arena.min, self.w);
        let lo = |k: usize| ((xy[k] - far - min[k]) / c).floor().max(0.0) as usize;
        let hi =
            |k: usize, n: usize| (((xy[k] + far - min[k]) / c).ceil().max(0.0) as usize).min(n);
        let (us, vs) = (lo(0)..hi(0, self.w), lo(1)..hi(1, self.h));
        vs.flat_map(move |v| us.clone().map(move |u| v * w + u))
    }

    /// The share of the arena's cells seen.
    pub fn seen_share(&self) -> f64 {
        self.seen.iter().filter(|&&s| s).count() as f64 / self.seen.len().max(1) as f64
    }

    /// The floor seen (m²).
    pub fn seen_m2(&self) -> f64 {
        self.seen.iter().filter(|&&s| s).count() as f64 * self.cfg.cell_m * self.cfg.cell_m
    }

    /// Whether cell `i` is in the view of a camera at `xy` facing `yaw` (`walls` hiding what
    /// is behind them).
    fn in_view(&self, i: usize, xy: [f64; 2], yaw: f64, walls: &[Wall]) -> bool {
        let p = self.centre(i);
        let (dx, dy) = (p[0] - xy[0], p[1] - xy[1]);
        self.in_cone(dx.hypot(dy), dy.atan2(dx) - yaw)
            && !walls.iter().any(|w| crate::look::crosses(w, xy, p))
    }

    /// Whether a point `d` m away, `off` rad off the camera's axis, is in its view (walls
    /// aside): under the robot, or within the depth range and the field of view.
    fn in_cone(&self, d: f64, off: f64) -> bool {
        let [near, far] = self.cfg.range_m;
        d <= FOOTPRINT_M
            || ((near..=far).contains(&d)
                && crate::look::wrap(off).abs() <= self.cfg.fov_deg.to_radians() / 2.0)
    }

    /// The cell holding `xy`, if it lies in the arena.
    pub fn cell_of(&self, xy: [f64; 2]) -> Option<usize> {
        let c = self.cfg.cell_m;
        let u = ((xy[0] - self.arena.min[0]) / c).floor();
        let v = ((xy[1] - self.arena.min[1]) / c).floor();
        (u >= 0.0 && v >= 0.0 && (u as usize) < self.w && (v as usize) < self.h)
            .then(|| v as usize * self.w + u as usize)
    }

    /// For each cell, the steps to its 8 neighbours ([`STEPS`], one bit each) that cross one
    /// of `walls`: each wall is tried only on the cells around it (its bounding box, one cell
    /// wider), so the cost grows with the walls' length, not with the arena's area.
    pub fn blocked_steps(&self, walls: &[Wall]) -> Vec<u8> {
        let mut blocked = vec![0u8; self.seen.len()];
        let (c, min) = (self.cfg.cell_m, self.arena.min);
        for wall in walls {
            let span = |k: usize| {
                let (a, b) = (wall.from[k].min(wall.to[k]), wall.from[k].max(wall.to[k]));
                let lo = ((a - min[k]) / c).floor() as i64 - 1;
                let hi = ((b - min[k]) / c).floor() as i64 + 1;
                (lo.max(0), hi)
            };
            let ((u0, u1), (v0, v1)) = (span(0), span(1));
            for v in v0..=v1.min(self.h as i64 - 1) {
                for u in u0..=u1.min(self.w as i64 - 1) {
                    let i = v as usize * self.w + u as usize;
                    let here = self.centre(i);
                    for (bit, &(du, dv, _)) in STEPS.iter().enumerate() {
                        let Some(j) = self.step(i, du, dv) else {
                            continue;
                        };
                        if crate::look::crosses(wall, here, self.centre(j)) {
                            blocked[i] |= 1 << bit;
                        }
                    }
                }
            }
        }
        blocked
    }

    /// The neighbour of cell `i` `du` columns and `dv` rows away, if in the grid.
    fn step(&self, i: usize, du: i64, dv: i64) -> Option<usize> {
        let (u, v) = ((i % self.w) as i64 + du, (i / self.w) as i64 + dv);
        (u >= 0 && v >= 0 && u < self.w as i64 && v < self.h as i64)
            .then(|| v as usize * self.w + u as usize)
    }

    /// The length of the shortest way from `from` to every cell (m): over the grid's cells,
    /// 8-connected, no step crossing a wall (`blocked`, from [`Coverage::blocked_steps`]).
    /// What a robot drives, through the doors, rather than the straight line through a
    /// wall. Cells it cannot reach, and every cell when `from` lies outside the arena, are
    /// infinitely far. Dijkstra's algorithm on integer costs (hundredths of a cell), so that
    /// the heap's order is total.
    pub fn path_distances(&self, from: [f64; 2], blocked: &[u8]) -> Vec<f64> {
        let mut best = vec![u64::MAX; self.seen.len()];
        if let Some(start) = self.cell_of(from) {
            let mut heap = std::collections::BinaryHeap::new();
            best[start] = 0;
            heap.push(std::cmp::Reverse((0u64, start)));
            while let Some(std::cmp::Reverse((d, i))) = heap.pop() {
                if d > best[i] {
                    continue;
                }
                let walls = blocked.get(i).copied().unwrap_or(0);
                for (bit, &(du, dv, cost)) in STEPS.iter().enumerate() {
                    if walls & (1 << bit) != 0 {
                        continue;
                    }
                    let Some(j) = self.step(i, du, dv) else {
                        continue;
                    };
                    if d + cost < best[j] {
                        best[j] = d + cost;
                        heap.push(std::cmp::Reverse((d + cost, j)));
                    }
                }
            }
        }
        let c = self.cfg.cell_m;
        best.into_iter()
            .map(|b| {
                if b == u64::MAX {
                    f64::INFINITY
                } else {
                    b as f64 / 100.0 * c
                }
            })
            .collect()
    }

    /// The next-best views (see the module documentation): greedily, each target the one that
    /// brings the most unseen floor into view beyond what the targets before it show. The
    /// candidates stand at least `clearance_m` from `walls`.
    pub fn targets(&self, walls: &[Wall]) -> Vec<Viewpoint> {
        if self.seen.iter().all(|&s| s) {
            return Vec::new();
        }
        let cell_area = self.cfg.cell_m * self.cfg.cell_m;
        let min_cells = (self.cfg.min_gain_m2 / cell_area).ceil().max(1.0) as usize;
        let far = self.cfg.range_m[1];
        let clear = self.cfg.clearance_m;
        let headings = self.cfg.headings.clamp(1, 64);
        let (min, max) = (self.arena.min, self.arena.max);
        // At most MAX_PLACES candidate places: a larger arena gets them further apart, so that
        // the cost stays bounded (the server's default 40 × 40 m arena: 1.8 m apart).
        let area = (0..2)
            .map(|k| (max[k] - min[k] - 2.0 * clear).max(0.0))
            .product::<f64>();
        let spacing = self
            .cfg
            .spacing_m
            .max(self.cfg.cell_m)
            .max((area / MAX_PLACES as f64).sqrt());
        let steps =
            |k: usize| (((max[k] - min[k] - 2.0 * clear) / spacing).floor().max(0.0) as usize) + 1;
        // Every candidate's unseen cells in view: (position, heading, cells).
        let mut candidates: Vec<([f64; 2], f64, Vec<usize>)> = Vec::new();
        for j in 0..steps(1) {
            for i in 0..steps(0) {
                let xy = [
                    min[0] + clear + i as f64 * spacing,
                    min[1] + clear + j as f64 * spacing,
                ];
                if walls
                    .iter()
                    .any(|w| crate::floorplan::distance_to_centreline(xy, w) < clear)
                {
                    continue;
                }
                // The unseen cells within range and in sight, with their bearings.
                let near: Vec<(usize, f64, f64)> = self
                    .within_range(xy)
                    .filter(|&c| !self.seen[c])
                    .filter_map(|c| {
                        let p = self.centre(c);
                        let (dx, dy) = (p[0] - xy[0], p[1] - xy[1]);
                        let d = dx.hypot(dy);
                        (d <= far && !walls.iter().any(|w| crate::look::crosses(w, xy, p)))
                            .then(|| (c, dy.atan2(dx), d))
                    })
                    .collect();
                if near.len() < min_cells {
                    continue;
                }
                for h in 0..headings {
                    let yaw = crate::look::wrap(h as f64 * std::f64::consts::TAU / headings as f64);
                    // As `in_view`, from the bearings and distances worked out once.
                    let cells: Vec<usize> = near
                        .iter()
                        .filter(|&&(_, bearing, d)| self.in_cone(d, bearing - yaw))
                        .map(|&(c, _, _)| c)
                        .collect();
                    if cells.len() >= min_cells {
                        candidates.push((xy, yaw, cells));
                    }
                }
            }
        }
        // Lazy greedy set cover: a candidate's gain only falls as targets are chosen, so the
        // best of the stale gains, once brought up to date, is the best if it stays on top.
        let mut shown = vec![false; self.seen.len()];
        let gain = |cells: &[usize], shown: &[bool]| cells.iter().filter(|&&c| !shown[c]).count();
        let mut heap: std::collections::BinaryHeap<(usize, std::cmp::Reverse<usize>)> = candidates
            .iter()
            .enumerate()
            .map(|(k, c)| (c.2.len(), std::cmp::Reverse(k)))
            .collect();
        let mut out = Vec::new();
        while out.len() < self.cfg.max_targets {
            let Some((stale, std::cmp::Reverse(k))) = heap.pop() else {
                break;
            };
            let (xy, yaw, cells) = &candidates[k];
            let g = gain(cells, &shown);
            if g < min_cells {
                continue;
            }
            if heap.peek().is_some_and(|&(next, _)| g < next) && g < stale {
                heap.push((g, std::cmp::Reverse(k)));
                continue;
            }
            for &c in cells {
                shown[c] = true;
            }
            let mean_d = cells
                .iter()
                .map(|&c| {
                    let p = self.centre(c);
                    (p[0] - xy[0]).hypot(p[1] - xy[1])
                })
                .sum::<f64>()
                / cells.len() as f64;
            out.push(Viewpoint {
                x: xy[0],
                y: xy[1],
                yaw: *yaw,
                distance_m: mean_d,
                reason: "unexplored".into(),
                nearest_robot: None,
                unseen_m2: Some(g as f64 * cell_area),
            });
        }
        out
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
    fn the_way_goes_round_walls_through_the_doors() {
        let c = Coverage::new(arena(), CoverageConfig::default());
        let at = |xy: [f64; 2]| c.cell_of(xy).unwrap();
        // No wall: the grid's 8-connected distance, within a cell and the octile error of
        // the straight line.
        let open = c.path_distances([0.1, 0.1], &c.blocked_steps(&[]));
        let d = open[at([5.9, 2.9])];
        let line = (5.75f64).hypot(2.75);
        assert!(d >= line - 0.01 && d <= line * 1.09, "{d} against {line}");
        assert_eq!(open[at([0.1, 0.1])], 0.0);
        // A wall at x = 3 with a door at its top (y 2.5-3): from (2, 0.5) to (4, 0.5), the way
        // goes up to the door and down again, about 2 × √(1² + 2.25²).
        let wall = Wall {
            from: [3.0, 0.0],
            to: [3.0, 2.5],
            thickness: 0.1,
        };
        let blocked = c.blocked_steps(std::slice::from_ref(&wall));
        let d = c.path_distances([2.0, 0.5], &blocked)[at([4.0, 0.5])];
        let round = 2.0 * 1.0f64.hypot(2.25);
        assert!(d > round - 0.3 && d < round * 1.1, "{d} against {round}");
        // A closed room: its cells cannot be reached.
        let closed = [
            wall,
            Wall {
                from: [3.0, 2.5],
                to: [3.0, 3.0],
                thickness: 0.1,
            },
        ];
        let field = c.path_distances([2.0, 0.5], &c.blocked_steps(&closed));
        assert!(field[at([4.0, 0.5])].is_infinite());
        assert!(field[at([1.0, 2.0])].is_finite());
        // From outside the arena, nothing is reachable.
        let outside = c.path_distances([-1.0, 0.5], &blocked);
        assert!(outside.iter().all(|d| d.is_infinite()));
        assert_eq!(c.cell_of([6.5, 1.0]), None);
    }

    #[test]
    fn a_camera_sees_its_cone_and_not_behind_a_wall() {
        let mut c = Coverage::new(arena(), CoverageConfig::default());
        assert_eq!(c.seen_share(), 0.0);
        assert!(!c.targets(&[]).is_empty(), "all unseen");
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
        // The first target looks at the unseen right end, from outside it.
        let t = c.targets(&[]);
        assert!(t[0].x + 2.0 * t[0].yaw.cos() > 4.0, "{t:?}");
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
        assert!(c.targets(&[]).is_empty());
    }

    /// What a target's camera would see, by cell.
    fn shown(c: &Coverage, v: &Viewpoint, walls: &[Wall]) -> Vec<usize> {
        (0..c.seen.len())
            .filter(|&i| !c.seen[i] && c.in_view(i, [v.x, v.y], v.yaw, walls))
            .collect()
    }

    #[test]
    fn targets_are_the_views_that_show_the_most_unseen_floor_each_adding_to_the_last() {
        let cfg = CoverageConfig::default();
        let mut c = Coverage::new(arena(), cfg.clone());
        // The left half seen, from its middle, all around.
        for yaw in 0..16 {
            c.look([1.0, 1.5], f64::from(yaw) * 0.4, &[]);
        }
        let t = c.targets(&[]);
        assert!(t.len() >= 2, "{t:?}");
        let cell = cfg.cell_m * cfg.cell_m;
        // The first is the best single view: none of the candidates shows more.
        let first = shown(&c, &t[0], &[]);
        assert!((t[0].unseen_m2.unwrap() - first.len() as f64 * cell).abs() < 1e-9);
        // Each next one is counted for what it adds: the gains fall, and each adds at least
        // the least gain.
        let mut so_far: std::collections::HashSet<usize> = first.into_iter().collect();
        for w in t.windows(2) {
            assert!(w[0].unseen_m2 >= w[1].unseen_m2, "{t:?}");
        }
        for v in &t[1..] {
            let cells = shown(&c, v, &[]);
            let added = cells.iter().filter(|i| !so_far.contains(i)).count();
            assert!((v.unseen_m2.unwrap() - added as f64 * cell).abs() < 1e-9);
            assert!(added as f64 * cell >= cfg.min_gain_m2);
            so_far.extend(cells);
        }
        // Every candidate stands clear of the arena's walls and the walls given, and none
        // counts what a wall hides: a wall across the arena at x = 4.5.
        let wall = Wall {
            from: [4.5, -1.0],
            to: [4.5, 4.0],
            thickness: 0.1,
        };
        let walls = std::slice::from_ref(&wall);
        let t = c.targets(walls);
        for v in &t {
            assert!(
                v.x >= cfg.clearance_m && v.x <= 6.0 - cfg.clearance_m,
                "{v:?}"
            );
            assert!(
                v.y >= cfg.clearance_m && v.y <= 3.0 - cfg.clearance_m,
                "{v:?}"
            );
            assert!(
                crate::floorplan::distance_to_centreline([v.x, v.y], &wall) >= cfg.clearance_m,
                "{v:?}"
            );
            let cells = shown(&c, v, walls);
            assert!(v.unseen_m2.unwrap() <= cells.len() as f64 * cell + 1e-9);
        }
        // Both sides of the wall get a target.
        assert!(
            t.iter().any(|v| v.x < 4.5) && t.iter().any(|v| v.x > 4.5),
            "{t:?}"
        );
        assert!(c.seen_m2() > 0.0 && c.seen_m2() < 18.0);
    }
}
