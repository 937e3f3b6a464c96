//! Wall removal (beyond the thesis, for objects standing on a floor): a segment whose floor
//! footprint is wider than any object is structure — a wall, possibly with an object touching
//! it. Its walls are found as lines of its footprint, and their points are removed; what is left
//! is segmented again (see [`crate::pipeline`]).
//!
//! Gap connectivity (§2.1) joins an object to the wall it stands against, and the thesis's
//! robots saw objects in the open. Walls are vertical, so in the floor plane a wall is a line:
//! a 2-D RANSAC on the projected points (two points per hypothesis) finds it. A point is on the
//! wall when it lies within `max(inlier_m, sigmas · σ(z))` of the line, σ(z) = 1.4·10⁻³·z² m the
//! Kinect's depth noise (Khoshelham & Elberink 2012); the parts of an object that touch the wall
//! go with it, the rest of the object stays. A segment may hold several walls (a corner): lines
//! are taken while one holds at least `min_wall_fraction` of what is left and spans
//! `min_span_m`.

use crate::cloud::PointCloud;
use crate::geometry::Plane;

/// Wall-removal parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StructureConfig {
    /// Remove walls from segments wider than `min_extent_m`.
    pub enabled: bool,
    /// A segment whose footprint is wider than this (m) along either floor axis holds walls
    /// (no object is this wide).
    pub min_extent_m: f64,
    /// A wall line spans at least this much (m) of the segment (more than any object's flat
    /// face, so a box's side is never taken for a wall).
    pub min_span_m: f64,
    /// Least inlier distance (m) from a wall line.
    pub inlier_m: f64,
    /// Inlier distance in depth standard deviations at the point's range.
    pub sigmas: f64,
    /// A wall line holds at least this share of the segment's remaining points.
    pub min_wall_fraction: f64,
    /// Most walls removed from one segment.
    pub max_walls: usize,
    /// RANSAC hypotheses per wall.
    pub iterations: usize,
}

impl Default for StructureConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            min_extent_m: 0.8,
            min_span_m: 0.65,
            inlier_m: 0.02,
            sigmas: 2.5,
            min_wall_fraction: 0.2,
            max_walls: 4,
            iterations: 100,
        }
    }
}

/// Floor-plane coordinates of the points: `(a, b)` along two axes orthogonal to the floor normal.
pub(crate) fn floor_axes(plane: &Plane) -> [nalgebra::Vector3<f32>; 2] {
    let n = nalgebra::Vector3::from(plane.normal).map(|v| v as f32);
    let helper = if n.x.abs() < 0.9 {
        nalgebra::Vector3::x()
    } else {
        nalgebra::Vector3::y()
    };
    let e1 = n.cross(&helper).normalize();
    let e2 = n.cross(&e1);
    [e1, e2]
}

/// Clears in `keep` the wall points of every segment wider than `min_extent_m`; returns how many
/// segments held walls (so the caller segments again only when needed).
pub fn remove_walls(
    cloud: &PointCloud,
    plane: &Plane,
    segments: &[Vec<u32>],
    keep: &mut [bool],
    config: &StructureConfig,
) -> usize {
    if !config.enabled {
        return 0;
    }
    let [e1, e2] = floor_axes(plane);
    let min_extent = config.min_extent_m as f32;
    let mut touched = 0;
    let mut pts: Vec<([f32; 2], f32, u32)> = Vec::new();
    for seg in segments {
        pts.clear();
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for &i in seg {
            let Some(p) = cloud.xyz.get(i as usize) else {
                continue;
            };
            let v = nalgebra::Vector3::from(*p);
            let ab = [v.dot(&e1), v.dot(&e2)];
            for k in 0..2 {
                lo[k] = lo[k].min(ab[k]);
                hi[k] = hi[k].max(ab[k]);
            }
            let sigma = 1.4e-3 * p[2] * p[2];
            let tol = (config.inlier_m as f32).max(config.sigmas as f32 * sigma);
            pts.push((ab, tol, i));
        }
        if hi[0] - lo[0] <= min_extent && hi[1] - lo[1] <= min_extent {
            continue;
        }
        let mut removed_any = false;
        for wall in 0..config.max_walls {
            let Some((line, count)) = best_line(&pts, config, wall as u64) else {
                break;
            };
            if (count as f64) < config.min_wall_fraction * pts.len() as f64 {
                break;
            }
            // The wall's span along its own direction.
            let dir = [-line[1], line[0]];
            let (mut tmin, mut tmax) = (f32::INFINITY, f32::NEG_INFINITY);
            for (ab, tol, _) in &pts {
                if on_line(&line, ab, *tol) {
                    let t = ab[0] * dir[0] + ab[1] * dir[1];
                    tmin = tmin.min(t);
                    tmax = tmax.max(t);
                }
            }
            if tmax - tmin < config.min_span_m as f32 {
                break;
            }
            pts.retain(|(ab, tol, i)| {
                let wall = on_line(&line, ab, *tol);
                if let (true, Some(k)) = (wall, keep.get_mut(*i as usize)) {
                    *k = false;
                }
                !wall
            });
            removed_any = true;
            if pts.is_empty() {
                break;
            }
        }
        touched += usize::from(removed_any);
    }
    touched
}

/// A line `n·x = d` with unit normal `n`, as `[nx, ny, d]`.
type Line = [f32; 3];

fn on_line(l: &Line, ab: &[f32; 2], tol: f32) -> bool {
    (l[0] * ab[0] + l[1] * ab[1] - l[2]).abs() <= tol
}

/// The line through two sampled points with the most inliers among (at most) 1 024 evenly
/// spaced points, and its inlier count over all points. Samples come from a SplitMix64 stream
/// seeded by the wall's rank, so results are deterministic.
fn best_line(
    pts: &[([f32; 2], f32, u32)],
    config: &StructureConfig,
    seed: u64,
) -> Option<(Line, usize)> {
    if pts.len() < 2 {
        return None;
    }
    let stride = (pts.len() / 1024).max(1);
    let mut state = 0x9E37_79B9_7F4A_7C15u64 ^ seed;
    let mut next = |n: usize| {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) % n as u64) as usize
    };
    let mut best: Option<(Line, usize)> = None;
    for _ in 0..config.iterations {
        let (p, q) = (pts[next(pts.len())].0, pts[next(pts.len())].0);
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let len = (dx * dx + dy * dy).sqrt();
        // Points closer than 10 cm give a poorly defined direction.
        if len < 0.1 {
            continue;
        }
        let n = [-dy / len, dx / len];
        let line = [n[0], n[1], n[0] * p[0] + n[1] * p[1]];
        let count = pts
            .iter()
            .step_by(stride)
            .filter(|(ab, tol, _)| on_line(&line, ab, *tol))
            .count();
        if best.is_none_or(|(_, c)| count > c) {
            best = Some((line, count));
        }
    }
    let (line, _) = best?;
    let count = pts
        .iter()
        .filter(|(ab, tol, _)| on_line(&line, ab, *tol))
        .count();
    Some((line, count))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wall along the camera's x axis at depth 2 m, 2 m wide and 1 m high, with a 30 cm box
    /// touching it: the wall goes, the box stays.
    #[test]
    fn wall_points_go_and_the_box_in_front_stays() {
        let mut xyz = Vec::new();
        for i in 0..200 {
            for j in 0..100 {
                xyz.push([-1.0 + i as f32 * 0.01, 0.35 - j as f32 * 0.01, 2.0]);
            }
        }
        let wall = xyz.len();
        for i in 0..30 {
            for j in 0..30 {
                xyz.push([0.2 + i as f32 * 0.01, 0.35 - j as f32 * 0.01, 1.7]);
            }
        }
        let n = xyz.len();
        let cloud = PointCloud::unorganized(xyz, vec![[0, 0, 0]; n]);
        // Camera looking along z, floor 0.35 m below it (y down).
        let plane = Plane {
            normal: [0.0, -1.0, 0.0],
            d: 0.35,
        };
        let seg: Vec<u32> = (0..n as u32).collect();
        let mut keep = vec![true; n];
        let config = StructureConfig {
            enabled: true,
            ..StructureConfig::default()
        };
        assert_eq!(remove_walls(&cloud, &plane, &[seg], &mut keep, &config), 1);
        assert!(keep[..wall].iter().all(|&k| !k));
        assert!(keep[wall..].iter().all(|&k| k));
    }
}
