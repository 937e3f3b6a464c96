//! Object segmentation (thesis §2.1): after floor removal, "those points connected to each other
//! without a gap make a region which is potentially an object".
//!
//! One definition, two paths. Two points are *linked* when their Euclidean distance is at most
//! `gap_m`; an object is a connected component of links, kept when its size is within
//! `[min_points, max_points]`.
//! - Organized clouds ([`organized`]) only test links between 8-connected pixels of the depth
//!   image, with union-find over row runs: linear time, and the same components as the radius
//!   definition for a dense depth image (a pair of points closer than `gap_m` but not adjacent in
//!   the image is almost always joined through the pixels between them).
//! - Unorganized clouds ([`voxel`]) use the exact radius definition, with a voxel hash so that
//!   only nearby cells are compared.
//!
//! Beyond the thesis, [`edge_aware`] also cuts an organized cloud where the surface folds inwards
//! (a concave crease between normals) so that touching objects, stacked boxes or an object
//! against a wall, separate; convex folds (the edges of one box) stay joined.

pub mod edge_aware;
pub mod footprint;
pub mod organized;
pub mod structure;
mod union_find;
pub mod voxel;

pub use union_find::UnionFind;

use crate::cloud::PointCloud;

/// Segmentation algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SegmentationMode {
    /// The thesis's gap connectivity (§2.1).
    #[default]
    Connectivity,
    /// Connectivity that also splits at concave creases (organized clouds only; unorganized clouds
    /// fall back to connectivity).
    EdgeAware,
}

impl std::str::FromStr for SegmentationMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "connectivity" => Ok(Self::Connectivity),
            "edge-aware" => Ok(Self::EdgeAware),
            other => Err(format!(
                "unknown segmentation {other:?}: expected connectivity or edge-aware"
            )),
        }
    }
}

/// Segmentation parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentationConfig {
    /// Algorithm.
    pub mode: SegmentationMode,
    /// Largest gap (m) between two points of one object. The thesis fixes one value for
    /// recognition (§2.1); 2 cm bridges Kinect depth noise within about 2.5 m and still separates
    /// objects a hand's width apart.
    pub gap_m: f64,
    /// Organized clouds: beyond the range where it exceeds `gap_m`, the gap grows as
    /// `gap_range_coeff · z²` (m, z the larger depth of the pair): a depth camera's noise and
    /// disparity steps grow with the square of range (Kinect: a step of 2.9·10⁻³·z² m), and a fixed
    /// gap would cut every surface beyond 2.5 m into stripes. The default, 1.5 steps, changes
    /// nothing within 2 m. 0 keeps the thesis's fixed gap.
    pub gap_range_coeff: f64,
    /// Smaller components are dropped (noise, fragments).
    pub min_points: usize,
    /// Larger components are dropped (walls, furniture filling the view).
    pub max_points: usize,
    /// Parameters of the edge-aware mode.
    pub edge: edge_aware::EdgeAwareConfig,
    /// Merging of segments over one floor footprint (off by default).
    pub footprint: footprint::FootprintConfig,
    /// Removal of walls from segments wider than any object (off by default).
    pub structure: structure::StructureConfig,
}

impl Default for SegmentationConfig {
    fn default() -> Self {
        Self {
            mode: SegmentationMode::Connectivity,
            gap_m: 0.02,
            gap_range_coeff: 0.0045,
            min_points: 100,
            max_points: 200_000,
            edge: edge_aware::EdgeAwareConfig::default(),
            footprint: footprint::FootprintConfig::default(),
            structure: structure::StructureConfig::default(),
        }
    }
}

/// Reusable segmentation state: scratch buffers survive between frames.
#[derive(Debug, Default)]
pub struct Segmenter {
    uf: UnionFind,
    organized: organized::Scratch,
    edge: edge_aware::Scratch,
    root_slot: Vec<u32>,
}

impl Segmenter {
    /// Segments the points with `keep[i]` set; returns each object's point indices, largest
    /// object first (ties by first index), each list ascending.
    pub fn segment(
        &mut self,
        cloud: &PointCloud,
        keep: &[bool],
        config: &SegmentationConfig,
    ) -> Vec<Vec<u32>> {
        let n = cloud.len().min(keep.len());
        if n == 0 {
            return Vec::new();
        }
        let mut out = match (config.mode, cloud.is_organized()) {
            (SegmentationMode::Connectivity, true) => {
                organized::segment(cloud, keep, config, &mut self.organized)
            }
            (SegmentationMode::EdgeAware, true) => {
                edge_aware::link(cloud, keep, config, &mut self.uf, &mut self.edge);
                collect_components(&mut self.uf, keep, n, config, &mut self.root_slot)
            }
            (_, false) => {
                voxel::link(cloud, keep, config.gap_m, &mut self.uf);
                collect_components(&mut self.uf, keep, n, config, &mut self.root_slot)
            }
        };
        out.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
        out
    }
}

/// Gathers union-find components into index lists, filtered by size and sorted.
fn collect_components(
    uf: &mut UnionFind,
    keep: &[bool],
    n: usize,
    config: &SegmentationConfig,
    root_slot: &mut Vec<u32>,
) -> Vec<Vec<u32>> {
    const NONE: u32 = u32::MAX;
    uf.flatten();
    root_slot.clear();
    root_slot.resize(n, NONE);
    let mut sizes: Vec<usize> = Vec::new();
    // Pass 1: a slot and a size per root.
    for i in 0..n {
        if !keep[i] {
            continue;
        }
        let r = uf.root(i as u32) as usize;
        let slot = &mut root_slot[r];
        if *slot == NONE {
            *slot = sizes.len() as u32;
            sizes.push(0);
        }
        sizes[*slot as usize] += 1;
    }
    let accepted = |s: usize| s >= config.min_points && s <= config.max_points;
    let mut lists: Vec<Vec<u32>> = sizes
        .iter()
        .map(|&s| {
            if accepted(s) {
                Vec::with_capacity(s)
            } else {
                Vec::new()
            }
        })
        .collect();
    // Pass 2: indices, ascending by construction.
    for i in 0..n {
        if !keep[i] {
            continue;
        }
        let slot = root_slot[uf.root(i as u32) as usize] as usize;
        if accepted(sizes[slot]) {
            lists[slot].push(i as u32);
        }
    }
    lists.retain(|l| !l.is_empty());
    lists
}

/// The squared gap for a pair of points: `max(gap_m, coeff · z²)²`, z the larger depth.
#[inline]
pub fn gap2(a: &[f32; 3], b: &[f32; 3], gap_m: f32, coeff: f32) -> f32 {
    let z = a[2].max(b[2]);
    let g = gap_m.max(coeff * z * z);
    g * g
}

/// True when `a` and `b` are linked: within `gap_m`, or within the range-scaled gap. The fixed
/// gap is tested first, as it decides nearly every pair inside an object without the range term.
#[inline]
pub fn linked(a: &[f32; 3], b: &[f32; 3], gap_m: f32, coeff: f32) -> bool {
    let d2 = dist2(a, b);
    d2 <= gap_m * gap_m || (coeff > 0.0 && d2 <= gap2(a, b, gap_m, coeff))
}

/// Squared Euclidean distance.
#[inline]
pub fn dist2(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

/// The 8-neighbours of pixel `i` of a `w × h` image that lie inside it.
#[inline]
pub fn neighbours8(i: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let (u, v) = ((i % w) as isize, (i / w) as isize);
    const OFFSETS: [(isize, isize); 8] = [
        (-1, -1),
        (0, -1),
        (1, -1),
        (-1, 0),
        (1, 0),
        (-1, 1),
        (0, 1),
        (1, 1),
    ];
    OFFSETS.into_iter().filter_map(move |(du, dv)| {
        let (x, y) = (u + du, v + dv);
        (x >= 0 && y >= 0 && x < w as isize && y < h as isize).then(|| y as usize * w + x as usize)
    })
}
