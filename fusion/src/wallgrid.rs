//! The mapping team's live occupancy map as a wall mask (issue #17): what a floor-plan file
//! does for walls known in advance, an occupancy grid does for walls a SLAM (slam_toolbox,
//! cartographer) has seen so far, updated as its map grows. Pure: the grid arrives here as
//! plain numbers ([`Occupancy`]); the server decodes the ROS message.
//!
//! # What counts as a wall
//!
//! An occupied cell (occupancy ≥ [`GridParams::occupied`], ROS map_server's `occupied_thresh`
//! of 0.65 by default) is a wall cell when its 8-connected blob of occupied cells spans at
//! least [`GridParams::min_wall_m`] (the diagonal of its bounding box). The LIDAR also sees
//! the objects the fleet is there to find when they reach its scan plane, as small blobs;
//! refusing every occupied cell would refuse them. Walls, door frames and furniture sides are
//! long. The choice is not the thesis's (it has no map); an object touching a wall joins its
//! blob and is masked with it, as it is by a floor-plan wall's margin.
//!
//! # The mask
//!
//! An observation is on a wall when it lies within `wall_margin_m` of a wall cell (cells are
//! taken as discs of half a cell around their centre, so the margin is measured from the
//! cell's edge, as it is from a floor-plan wall's surface). The mask is computed once per map,
//! with an exact Euclidean distance transform (Felzenszwalb and Huttenlocher, "Distance
//! transforms of sampled functions", 2012: two 1-D passes, linear in the cells whatever the
//! margin), and each lookup is one cell read: O(1) per observation, as the ingest path needs.

use serde::{Deserialize, Serialize};

/// An occupancy grid, in plain numbers (`nav_msgs/msg/OccupancyGrid`'s `info` and `data`).
#[derive(Debug, Clone, Copy)]
pub struct Occupancy<'a> {
    /// The corner of cell (0, 0) in `map` (m).
    pub origin: [f64; 2],
    /// The grid's rotation about z in `map` (rad; 0 for every SLAM in practice).
    pub yaw: f64,
    /// Cell size (m).
    pub resolution: f64,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Row-major occupancy: 0–100, or −1 (255) unknown.
    pub data: &'a [u8],
}

/// How a grid becomes a wall mask (`[ros2]` of the server).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridParams {
    /// Occupancy (0–100) from which a cell is occupied.
    pub occupied: u8,
    /// Smallest extent of a blob of occupied cells that makes it a wall (m); 0: every occupied
    /// cell is a wall.
    pub min_wall_m: f64,
}

impl Default for GridParams {
    fn default() -> Self {
        Self {
            occupied: 65,
            min_wall_m: 0.5,
        }
    }
}

/// Most cells a grid may have: 4096 × 4096, a 200 m square at 5 cm.
pub const MAX_CELLS: u64 = 1 << 24;

/// Why a grid was refused (the mask in place stays).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// No cells, or more than [`MAX_CELLS`].
    #[error("grid of {width}×{height} cells: must be 1 to {MAX_CELLS}")]
    Size {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// `data` does not hold `width × height` cells.
    #[error("grid data holds {got} cells, {want} declared")]
    Data {
        /// Cells present.
        got: usize,
        /// `width × height`.
        want: u64,
    },
    /// Resolution, origin or yaw not finite, or a resolution ≤ 0.
    #[error(
        "grid resolution {resolution} m, origin {origin:?}, yaw {yaw}: must be finite, resolution > 0"
    )]
    Geometry {
        /// Cell size (m).
        resolution: f64,
        /// Origin (m).
        origin: [f64; 2],
        /// Rotation (rad).
        yaw: f64,
    },
    /// Parameters out of range.
    #[error("grid parameters: occupied must be 1–100 and min_wall_m finite ≥ 0")]
    Params,
}

impl GridError {
    /// The counter kind (`cartomatic_wall_map_refused_total{kind}`).
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Size { .. } => "size",
            Self::Data { .. } => "data",
            Self::Geometry { .. } => "geometry",
            Self::Params => "params",
        }
    }
}

/// A wall mask from an occupancy grid: O(1) lookups.
#[derive(Debug, Clone, PartialEq)]
pub struct WallGrid {
    origin: [f64; 2],
    cos: f64,
    sin: f64,
    resolution: f64,
    width: usize,
    height: usize,
    mask: Vec<bool>,
    wall_cells: usize,
}

impl WallGrid {
    /// The mask of `grid`: cells within `margin_m` of a wall cell.
    pub fn new(
        grid: &Occupancy<'_>,
        params: &GridParams,
        margin_m: f64,
    ) -> Result<Self, GridError> {
        let cells = u64::from(grid.width) * u64::from(grid.height);
        if cells == 0 || cells > MAX_CELLS {
            return Err(GridError::Size {
                width: grid.width,
                height: grid.height,
            });
        }
        if grid.data.len() as u64 != cells {
            return Err(GridError::Data {
                got: grid.data.len(),
                want: cells,
            });
        }
        let geometry = [grid.origin[0], grid.origin[1], grid.yaw, grid.resolution];
        if geometry.iter().any(|v| !v.is_finite()) || grid.resolution <= 0.0 {
            return Err(GridError::Geometry {
                resolution: grid.resolution,
                origin: grid.origin,
                yaw: grid.yaw,
            });
        }
        if !(1..=100).contains(&params.occupied)
            || !params.min_wall_m.is_finite()
            || params.min_wall_m < 0.0
            || !margin_m.is_finite()
        {
            return Err(GridError::Params);
        }
        let (w, h) = (grid.width as usize, grid.height as usize);
        let occupied: Vec<bool> = grid
            .data
            .iter()
            .map(|&b| (0..=100).contains(&(b as i8)) && b >= params.occupied)
            .collect();
        let walls = long_blobs(&occupied, w, h, params.min_wall_m / grid.resolution);
        let wall_cells = walls.iter().filter(|&&x| x).count();
        // Within the margin of a cell's edge: centre distance ≤ margin + half a cell.
        let reach = margin_m.max(0.0) / grid.resolution + 0.5;
        let mask = if wall_cells == 0 {
            vec![false; w * h]
        } else {
            squared_distances(&walls, w, h)
                .into_iter()
                .map(|d2| d2 <= reach * reach)
                .collect()
        };
        Ok(Self {
            origin: grid.origin,
            cos: grid.yaw.cos(),
            sin: grid.yaw.sin(),
            resolution: grid.resolution,
            width: w,
            height: h,
            mask,
            wall_cells,
        })
    }

    /// Whether `xy` (in `map`, m) is within the margin of a wall. Outside the grid: no (what
    /// the SLAM has not seen is not a wall).
    pub fn contains(&self, xy: [f64; 2]) -> bool {
        let (dx, dy) = (xy[0] - self.origin[0], xy[1] - self.origin[1]);
        let (gx, gy) = (
            (self.cos * dx + self.sin * dy) / self.resolution,
            (-self.sin * dx + self.cos * dy) / self.resolution,
        );
        if !(gx >= 0.0 && gy >= 0.0) {
            return false;
        }
        let (col, row) = (gx as usize, gy as usize);
        col < self.width
            && row < self.height
            && self
                .mask
                .get(row * self.width + col)
                .copied()
                .unwrap_or(false)
    }

    /// Cells that are walls (before the margin).
    pub fn wall_cells(&self) -> usize {
        self.wall_cells
    }

    /// Columns and rows.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
}

/// The occupied cells whose 8-connected blob spans at least `min_cells` (bounding-box
/// diagonal, in cells).
fn long_blobs(occupied: &[bool], w: usize, h: usize, min_cells: f64) -> Vec<bool> {
    if min_cells <= 0.0 {
        return occupied.to_vec();
    }
    let mut walls = vec![false; occupied.len()];
    let mut seen = vec![false; occupied.len()];
    let mut stack = Vec::new();
    let mut blob = Vec::new();
    for start in 0..occupied.len() {
        if !occupied[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        blob.clear();
        let (mut c0, mut c1, mut r0, mut r1) = (usize::MAX, 0, usize::MAX, 0);
        while let Some(i) = stack.pop() {
            blob.push(i);
            let (c, r) = (i % w, i / w);
            (c0, c1, r0, r1) = (c0.min(c), c1.max(c), r0.min(r), r1.max(r));
            for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
                for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
                    let j = rr * w + cc;
                    if occupied[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        let extent = ((c1 - c0 + 1) as f64).hypot((r1 - r0 + 1) as f64);
        if extent >= min_cells {
            for &i in &blob {
                walls[i] = true;
            }
        }
    }
    walls
}

/// Squared Euclidean distance (in cells) from each cell's centre to the nearest set cell's
/// centre ([`f64::INFINITY`] where none is set): Felzenszwalb and Huttenlocher's transform,
/// columns then rows.
fn squared_distances(set: &[bool], w: usize, h: usize) -> Vec<f64> {
    let mut d: Vec<f64> = set
        .iter()
        .map(|&s| if s { 0.0 } else { f64::INFINITY })
        .collect();
    let mut line = Vec::with_capacity(w.max(h));
    let mut out = Vec::with_capacity(w.max(h));
    let mut env = Envelope::default();
    for c in 0..w {
        line.clear();
        line.extend((0..h).map(|r| d[r * w + c]));
        env.transform(&line, &mut out);
        for (r, v) in out.iter().enumerate() {
            d[r * w + c] = *v;
        }
    }
    for r in 0..h {
        line.clear();
        line.extend_from_slice(&d[r * w..(r + 1) * w]);
        env.transform(&line, &mut out);
        d[r * w..(r + 1) * w].copy_from_slice(&out);
    }
    d
}

/// The lower envelope of the parabolas `(x − q)² + f(q)` of one line (scratch reused).
#[derive(Debug, Default)]
struct Envelope {
    /// Parabola vertices.
    v: Vec<usize>,
    /// Where each parabola starts being the lowest.
    z: Vec<f64>,
}

impl Envelope {
    /// `out[x] = min_q (x − q)² + f[q]` over the finite `f[q]` (infinite if none).
    fn transform(&mut self, f: &[f64], out: &mut Vec<f64>) {
        out.clear();
        self.v.clear();
        self.z.clear();
        for (q, &fq) in f.iter().enumerate() {
            if !fq.is_finite() {
                continue;
            }
            let qf = q as f64;
            let mut s = f64::NEG_INFINITY;
            while let Some(&p) = self.v.last() {
                let pf = p as f64;
                s = ((fq + qf * qf) - (f[p] + pf * pf)) / (2.0 * (qf - pf));
                if self.z.last().is_some_and(|&zk| s <= zk) {
                    self.v.pop();
                    self.z.pop();
                    s = f64::NEG_INFINITY;
                } else {
                    break;
                }
            }
            self.v.push(q);
            self.z.push(s);
        }
        if self.v.is_empty() {
            out.resize(f.len(), f64::INFINITY);
            return;
        }
        let mut k = 0;
        for x in 0..f.len() {
            let xf = x as f64;
            while k + 1 < self.v.len() && self.z[k + 1] < xf {
                k += 1;
            }
            let p = self.v[k];
            let dx = xf - p as f64;
            out.push(dx * dx + f[p]);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn grid(w: u32, h: u32, occupied: &[(u32, u32)]) -> Vec<u8> {
        let mut data = vec![0u8; (w * h) as usize];
        for &(c, r) in occupied {
            data[(r * w + c) as usize] = 100;
        }
        data
    }

    fn occ(data: &[u8], w: u32, h: u32) -> Occupancy<'_> {
        Occupancy {
            origin: [-1.0, -2.0],
            yaw: 0.0,
            resolution: 0.05,
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn the_distance_transform_is_exact() {
        // Against brute force on a random set.
        let (w, h) = (37, 23);
        let mut state = 7u32;
        let set: Vec<bool> = (0..w * h)
            .map(|_| {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                state >> 28 == 0
            })
            .collect();
        let d = squared_distances(&set, w, h);
        for i in 0..w * h {
            let (c, r) = ((i % w) as f64, (i / w) as f64);
            let want = (0..w * h)
                .filter(|&j| set[j])
                .map(|j| ((j % w) as f64 - c).powi(2) + ((j / w) as f64 - r).powi(2))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(d[i], want, "cell {i}");
        }
    }

    #[test]
    fn a_wall_masks_its_margin_and_a_small_blob_does_not() {
        // A wall: row 20, columns 0..=39 (2 m); an object: a 3×3 blob (0.15 m) at (30, 5).
        let (w, h) = (40, 40);
        let mut cells: Vec<(u32, u32)> = (0..40).map(|c| (c, 20)).collect();
        cells.extend((29..32).flat_map(|c| (4..7).map(move |r| (c, r))));
        let data = grid(w, h, &cells);
        let g = WallGrid::new(&occ(&data, w, h), &GridParams::default(), 0.1).unwrap();
        assert_eq!(g.wall_cells(), 40);
        // Cell (c, r) has its centre at origin + (c + 0.5, r + 0.5) × 0.05.
        let at = |c: f64, r: f64| [-1.0 + (c + 0.5) * 0.05, -2.0 + (r + 0.5) * 0.05];
        assert!(g.contains(at(10.0, 20.0)));
        // 0.1 m from the wall's edge = 2 cells + half a cell from its centre line.
        assert!(g.contains(at(10.0, 22.0)));
        assert!(g.contains(at(10.0, 17.6)));
        assert!(!g.contains(at(10.0, 23.0)));
        assert!(!g.contains(at(10.0, 17.0)));
        // The object's blob is not a wall; outside the grid is not either.
        assert!(!g.contains(at(30.0, 5.0)));
        assert!(!g.contains([-5.0, 0.0]));
        assert!(!g.contains([f64::NAN, 0.0]));
        // With every occupied cell a wall, the object is masked too.
        let all = GridParams {
            min_wall_m: 0.0,
            ..GridParams::default()
        };
        let g = WallGrid::new(&occ(&data, w, h), &all, 0.1).unwrap();
        assert_eq!(g.wall_cells(), 49);
        assert!(g.contains(at(30.0, 5.0)));
    }

    #[test]
    fn unknown_and_free_cells_are_not_walls() {
        let (w, h) = (30, 3);
        let mut data = vec![255u8; 90]; // −1: unknown
        data[30..60].fill(50); // below the threshold
        let g = WallGrid::new(&occ(&data, w, h), &GridParams::default(), 0.1).unwrap();
        assert_eq!(g.wall_cells(), 0);
        assert!(!g.contains([-1.0 + 0.5, -2.0 + 0.07]));
    }

    #[test]
    fn a_rotated_grid_is_looked_up_in_its_own_frame() {
        // A wall along the grid's x axis; the grid turned 90°: the wall runs along map y.
        let (w, h) = (40, 5);
        let data = grid(w, h, &(0..40).map(|c| (c, 2)).collect::<Vec<_>>());
        let o = Occupancy {
            origin: [0.0, 0.0],
            yaw: std::f64::consts::FRAC_PI_2,
            ..occ(&data, w, h)
        };
        let g = WallGrid::new(&o, &GridParams::default(), 0.0).unwrap();
        // Grid (x, y) = (1.0, 0.125) is map (−0.125, 1.0).
        assert!(g.contains([-0.125, 1.0]));
        assert!(!g.contains([0.125, 1.0]));
    }

    #[test]
    fn bad_grids_are_refused() {
        let p = GridParams::default();
        let data = vec![0u8; 6];
        assert_eq!(
            WallGrid::new(&occ(&data, 0, 3), &p, 0.1)
                .unwrap_err()
                .kind(),
            "size"
        );
        assert_eq!(
            WallGrid::new(&occ(&data, 2, 4), &p, 0.1)
                .unwrap_err()
                .kind(),
            "data"
        );
        let nan = Occupancy {
            resolution: f64::NAN,
            ..occ(&data, 2, 3)
        };
        assert_eq!(WallGrid::new(&nan, &p, 0.1).unwrap_err().kind(), "geometry");
        let zero = Occupancy {
            resolution: 0.0,
            ..occ(&data, 2, 3)
        };
        assert_eq!(
            WallGrid::new(&zero, &p, 0.1).unwrap_err().kind(),
            "geometry"
        );
        let bad = GridParams { occupied: 0, ..p };
        assert_eq!(
            WallGrid::new(&occ(&data, 2, 3), &bad, 0.1)
                .unwrap_err()
                .kind(),
            "params"
        );
        let huge = Occupancy {
            width: 1 << 13,
            height: 1 << 13,
            ..occ(&data, 2, 3)
        };
        assert_eq!(WallGrid::new(&huge, &p, 0.1).unwrap_err().kind(), "size");
    }
}
