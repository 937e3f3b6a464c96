//! Footprint merging (beyond the thesis, for objects standing on a floor): segments whose points,
//! projected onto the floor plane, share a cell of `gap_m` are parts of one object.
//!
//! Two segments merge when their projected points share a cell, or when the centre of one's
//! footprint rectangle lies inside the other's.
//!
//! From a robot's low camera, a chair's backrest, its seat's front edge and its legs, or a fan's
//! head and its pole, are separate regions of the depth image with a depth jump between them:
//! gap connectivity (§2.1) cannot join them. Seen from above they stand over one footprint, and
//! objects that stand apart have footprints apart. Merged groups are limited to `max_extent_m`
//! across, so a wall (a long footprint) never swallows the object in front of it. Off by default:
//! stacked objects (table-top scenes) share footprints and must not merge.

use super::UnionFind;
use crate::cloud::PointCloud;
use crate::geometry::Plane;
use std::collections::HashMap;

/// Footprint-merge parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FootprintConfig {
    /// Merge segments that share floor cells.
    pub enabled: bool,
    /// Floor cell size (m).
    pub cell_m: f64,
    /// A merged group's footprint is at most this wide (m) along either floor axis.
    pub max_extent_m: f64,
    /// Every n-th point of a segment is projected (the footprint needs no more).
    pub stride: usize,
    /// Before merging, segments down to this size are kept (the object size bounds apply to the
    /// merged objects).
    pub min_fragment_points: usize,
}

impl Default for FootprintConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            cell_m: 0.03,
            max_extent_m: 1.3,
            stride: 3,
            min_fragment_points: 10,
        }
    }
}

/// Merges the segments (index lists) whose floor footprints overlap; lists stay ascending and
/// are returned largest first.
pub fn merge_footprints(
    cloud: &PointCloud,
    plane: &Plane,
    segments: Vec<Vec<u32>>,
    config: &FootprintConfig,
) -> Vec<Vec<u32>> {
    if segments.len() < 2 || config.cell_m.is_nan() || config.cell_m <= 0.0 {
        return segments;
    }
    let n = nalgebra::Vector3::from(plane.normal).map(|v| v as f32);
    let helper = if n.x.abs() < 0.9 {
        nalgebra::Vector3::x()
    } else {
        nalgebra::Vector3::y()
    };
    let e1 = n.cross(&helper).normalize();
    let e2 = n.cross(&e1);
    let inv = 1.0 / config.cell_m as f32;
    // Per segment: its cells and its extent along e1, e2.
    let mut extent: Vec<[f32; 4]> = Vec::with_capacity(segments.len());
    let mut owner: HashMap<(i32, i32), u32> = HashMap::new();
    let mut uf = UnionFind::default();
    uf.reset(segments.len());
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    for (k, seg) in segments.iter().enumerate() {
        let mut ext = [
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        for &i in seg.iter().step_by(config.stride.max(1)) {
            let Some(p) = cloud.xyz.get(i as usize) else {
                continue;
            };
            let p = nalgebra::Vector3::from(*p);
            let (a, b) = (p.dot(&e1), p.dot(&e2));
            ext = [ext[0].min(a), ext[1].max(a), ext[2].min(b), ext[3].max(b)];
            let cell = ((a * inv).floor() as i32, (b * inv).floor() as i32);
            match owner.get(&cell) {
                Some(&other) if other != k as u32 => pairs.push((other, k as u32)),
                Some(_) => {}
                None => {
                    owner.insert(cell, k as u32);
                }
            }
        }
        extent.push(ext);
    }
    // A part whose footprint centre lies inside another part's footprint rectangle stands over
    // it too (a fan's pole inside the ring of its base, seen only at its rim).
    for a in 0..segments.len() {
        for b in 0..segments.len() {
            let (ea, eb) = (extent[a], extent[b]);
            if a == b || !(ea[0].is_finite() && eb[0].is_finite()) {
                continue;
            }
            let (ca, cb) = (((ea[0] + ea[1]) / 2.0), ((ea[2] + ea[3]) / 2.0));
            let small = (ea[1] - ea[0]).max(ea[3] - ea[2]) <= (eb[1] - eb[0]).max(eb[3] - eb[2]);
            if small && ca >= eb[0] && ca <= eb[1] && cb >= eb[2] && cb <= eb[3] {
                pairs.push((a.min(b) as u32, a.max(b) as u32));
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    // Group extents follow the unions; a union that would make a group too wide is refused.
    let max = config.max_extent_m as f32;
    let mut group_ext = extent.clone();
    for (a, b) in pairs {
        let (ra, rb) = (uf.find(a), uf.find(b));
        if ra == rb {
            continue;
        }
        let (ea, eb) = (group_ext[ra as usize], group_ext[rb as usize]);
        let merged = [
            ea[0].min(eb[0]),
            ea[1].max(eb[1]),
            ea[2].min(eb[2]),
            ea[3].max(eb[3]),
        ];
        if merged[1] - merged[0] > max || merged[3] - merged[2] > max {
            continue;
        }
        uf.union(ra, rb);
        let root = uf.find(ra) as usize;
        group_ext[root] = merged;
    }
    let mut groups: HashMap<u32, Vec<u32>> = HashMap::new();
    for (k, seg) in segments.into_iter().enumerate() {
        groups.entry(uf.find(k as u32)).or_default().extend(seg);
    }
    let mut out: Vec<Vec<u32>> = groups
        .into_values()
        .map(|mut g| {
            g.sort_unstable();
            g
        })
        .collect();
    out.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    out
}
