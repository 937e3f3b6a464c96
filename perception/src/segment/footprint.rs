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
//!
//! Two later stages join what the overlap leaves apart: groups whose union is compact
//! ([`FootprintConfig::group_diameter_m`], for arenas whose objects stand apart), and parts of one
//! colour that stand next to each other ([`FootprintConfig::part_gap_m`], where objects touch).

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
    /// Second stage, for arenas whose objects stand apart: after the overlap merges, groups
    /// whose union fits in a footprint of this diameter (m) merge too, smallest union first
    /// (a chair's seat edge and legs, seen from below with the seat's underside lost at a
    /// grazing angle, and its backrest 0.4 m behind). Only safe when objects are at least this
    /// far apart; 0 disables it.
    pub group_diameter_m: f64,
    /// Third stage, for arenas whose objects touch: groups whose footprints come within this
    /// distance (m) of each other, whose mean colours (HSV, cartesian `(S·cos H, S·sin H, V)`)
    /// differ by less than `part_colour_distance`, and whose union fits in a footprint of
    /// `part_diameter_m`, merge (the closest colours first). A chair's spoke or armrest cut off
    /// its chair shares the chair's colour; two objects that touch mostly do not. 0 disables it.
    pub part_gap_m: f64,
    /// See `part_gap_m`.
    pub part_colour_distance: f64,
    /// See `part_gap_m` (m).
    pub part_diameter_m: f64,
}

impl Default for FootprintConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            cell_m: 0.03,
            max_extent_m: 1.3,
            stride: 3,
            min_fragment_points: 10,
            group_diameter_m: 0.0,
            part_gap_m: 0.0,
            part_colour_distance: 0.2,
            part_diameter_m: 0.8,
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
    let [e1, e2] = super::structure::floor_axes(plane);
    let inv = 1.0 / config.cell_m as f32;
    // Per segment: its cells and its extent along e1, e2.
    let mut extent: Vec<[f32; 4]> = Vec::with_capacity(segments.len());
    let mut owner: HashMap<(i32, i32), u32> = HashMap::new();
    let mut uf = UnionFind::default();
    uf.reset(segments.len());
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    // Per segment: the sum of its sampled points' colours and their number, for the third
    // stage only (off, it costs nothing).
    let parts = config.part_gap_m > 0.0;
    let mut colour: Vec<ColourSum> = Vec::with_capacity(segments.len());
    for (k, seg) in segments.iter().enumerate() {
        let mut sum = ColourSum::default();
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
            if parts && let Some(&rgb) = cloud.rgb.get(i as usize) {
                sum.0 += nalgebra::Vector3::from(crate::features::colour::hsv_cartesian(rgb));
                sum.1 += 1;
            }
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
        colour.push(sum);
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
    if config.group_diameter_m > 0.0 {
        merge_compact_groups(&owner, &mut uf, config);
    }
    if parts {
        merge_parts(&owner, &colour, &mut uf, config);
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

/// Directions (in the floor plane) of the 8-DOP that bounds a group's footprint: its width
/// along each, the largest being the footprint's diameter to within 8 %.
const DOP_DIRS: [[f32; 2]; 4] = [
    [1.0, 0.0],
    [
        std::f32::consts::FRAC_1_SQRT_2,
        std::f32::consts::FRAC_1_SQRT_2,
    ],
    [0.0, 1.0],
    [
        -std::f32::consts::FRAC_1_SQRT_2,
        std::f32::consts::FRAC_1_SQRT_2,
    ],
];

type Dop = [[f32; 2]; 4];

fn dop_union(a: &Dop, b: &Dop) -> Dop {
    std::array::from_fn(|k| [a[k][0].min(b[k][0]), a[k][1].max(b[k][1])])
}

fn dop_diameter(d: &Dop) -> f32 {
    d.iter().map(|[lo, hi]| hi - lo).fold(0.0, f32::max)
}

/// The second stage of [`merge_footprints`]: groups (union-find roots over the segments) whose
/// joint footprint has a diameter of at most `group_diameter_m` merge, the most compact union
/// first, until no pair fits. Footprints are bounded by 8-DOPs of their floor cells; the
/// number of groups in a frame is small (tens), so the pairwise search costs microseconds.
fn merge_compact_groups(
    owner: &HashMap<(i32, i32), u32>,
    uf: &mut UnionFind,
    config: &FootprintConfig,
) {
    let dops = group_dops(owner, uf, config.cell_m as f32);
    let limit = config.group_diameter_m as f32;
    // Deterministic order: groups by root id.
    let mut live: Vec<(u32, Dop)> = dops
        .into_iter()
        .filter(|(_, d)| dop_diameter(d) <= limit)
        .collect();
    live.sort_unstable_by_key(|(r, _)| *r);
    loop {
        let mut best: Option<(f32, usize, usize)> = None;
        for a in 0..live.len() {
            for b in a + 1..live.len() {
                let d = dop_diameter(&dop_union(&live[a].1, &live[b].1));
                if d <= limit && best.is_none_or(|(bd, _, _)| d < bd) {
                    best = Some((d, a, b));
                }
            }
        }
        let Some((_, a, b)) = best else { break };
        let (gone, dop_b) = live.swap_remove(b);
        uf.union(live[a].0, gone);
        live[a] = (uf.find(live[a].0), dop_union(&live[a].1, &dop_b));
    }
}

/// The sum of sampled points' colours (`(S·cos H, S·sin H, V)`) and their number.
#[derive(Debug, Clone, Copy, Default)]
struct ColourSum(nalgebra::Vector3<f64>, usize);

impl ColourSum {
    fn mean(&self) -> nalgebra::Vector3<f64> {
        self.0 / self.1.max(1) as f64
    }

    fn add(self, other: Self) -> Self {
        Self(self.0 + other.0, self.1 + other.1)
    }
}

/// The 8-DOP of each group's floor cells (union-find roots over the segments).
fn group_dops(
    owner: &HashMap<(i32, i32), u32>,
    uf: &mut UnionFind,
    cell: f32,
) -> HashMap<u32, Dop> {
    let empty: Dop = [[f32::INFINITY, f32::NEG_INFINITY]; 4];
    let mut dops: HashMap<u32, Dop> = HashMap::new();
    for (&(i, j), &seg) in owner {
        let root = uf.find(seg);
        let d = dops.entry(root).or_insert(empty);
        let (x, y) = ((i as f32 + 0.5) * cell, (j as f32 + 0.5) * cell);
        for (k, dir) in DOP_DIRS.iter().enumerate() {
            let t = x * dir[0] + y * dir[1];
            d[k] = [d[k][0].min(t - cell / 2.0), d[k][1].max(t + cell / 2.0)];
        }
    }
    dops
}

/// The third stage of [`merge_footprints`]: groups whose floor cells come within `part_gap_m`,
/// whose mean colours are closer than `part_colour_distance`, and whose union fits in
/// `part_diameter_m`, merge, the pair of closest colours first (beyond the thesis, for arenas
/// whose objects touch).
///
/// From a low camera a wheeled chair's spoke or armrest, or a four-legged chair's backrest seen
/// apart from its seat, is cut off its chair by a depth jump, and a chair's footprint (up to
/// 0.75 m across) is wider than the compact stage may join where objects touch. Measured on the
/// hard arena's frames (13 seeds, 3 robots, 45 s), the pairs of groups within 6 cm of each other
/// that are one object have mean colours a median 0.05 apart (90 % under 0.2), the pairs that
/// are two objects a median 0.82 (90 % over 0.35): one colour and one place make one object
/// where neither does alone. Two touching objects of one colour (two yellow chairs) are kept
/// apart by the diameter bound, unless one of them is only a part. The simulator's hard arena
/// joins parts within 0.4 m whose colours are closer than 0.15 (`cartomatic_sim`'s
/// `TOUCHING_PART_GAP_M`, where the figures are).
fn merge_parts(
    owner: &HashMap<(i32, i32), u32>,
    colour: &[ColourSum],
    uf: &mut UnionFind,
    config: &FootprintConfig,
) {
    let cell = config.cell_m as f32;
    let reach = (config.part_gap_m / config.cell_m).round().max(1.0) as i32;
    let limit = config.part_diameter_m as f32;
    let mut dops = group_dops(owner, uf, cell);
    // Each group's cells, for the exact distance test below.
    let mut cells: HashMap<u32, Vec<(i32, i32)>> = HashMap::new();
    for (&c, &seg) in owner {
        cells.entry(uf.find(seg)).or_default().push(c);
    }
    let mut roots: Vec<u32> = cells.keys().copied().collect();
    roots.sort_unstable();
    // Neighbouring groups: two cells within `reach` cells (Chebyshev) of each other. Only pairs
    // whose union fits `part_diameter_m` can merge (unions only grow), which leaves a few
    // pairs a frame; a scan of every cell's neighbourhood would cost (2·reach + 1)² lookups a
    // cell (729 at 0.4 m), more than the rest of the merge.
    let mut near: Vec<(u32, u32)> = Vec::new();
    for (x, &a) in roots.iter().enumerate() {
        for &b in &roots[x + 1..] {
            let (Some(da), Some(db)) = (dops.get(&a), dops.get(&b)) else {
                continue;
            };
            if dop_diameter(&dop_union(da, db)) > limit {
                continue;
            }
            let (ca, cb) = (&cells[&a], &cells[&b]);
            let close = ca.iter().any(|&(i, j)| {
                cb.iter()
                    .any(|&(k, l)| (i - k).abs() <= reach && (j - l).abs() <= reach)
            });
            if close {
                near.push((a, b));
            }
        }
    }
    if near.is_empty() {
        return;
    }
    // Colour sums per group.
    let mut sums: HashMap<u32, ColourSum> = HashMap::new();
    for (k, &c) in colour.iter().enumerate() {
        let e = sums.entry(uf.find(k as u32)).or_default();
        *e = e.add(c);
    }
    let colour_distance = |a: u32, b: u32, sums: &HashMap<u32, ColourSum>| {
        let mean = |r| sums.get(&r).copied().unwrap_or_default().mean();
        (mean(a) - mean(b)).norm()
    };
    // Candidate pairs, closest colours first; a pair is checked again against the merged groups
    // it now joins.
    let mut order: Vec<(f64, u32, u32)> = near
        .into_iter()
        .map(|(a, b)| (colour_distance(a, b, &sums), a, b))
        .collect();
    order.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    for (_, a, b) in order {
        let (ra, rb) = (uf.find(a), uf.find(b));
        if ra == rb {
            continue;
        }
        let (Some(&da), Some(&db)) = (dops.get(&ra), dops.get(&rb)) else {
            continue;
        };
        let union = dop_union(&da, &db);
        if dop_diameter(&union) > limit
            || colour_distance(ra, rb, &sums) >= config.part_colour_distance
        {
            continue;
        }
        uf.union(ra, rb);
        let root = uf.find(ra);
        let merged = sums
            .remove(&ra)
            .unwrap_or_default()
            .add(sums.remove(&rb).unwrap_or_default());
        sums.insert(root, merged);
        dops.remove(&ra);
        dops.remove(&rb);
        dops.insert(root, union);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of a vertical strip `x0..x1` at depth `z` (camera looking along z, floor 0.35 m
    /// below along y), 1 cm apart, heights `h0..h1` above the floor.
    fn strip(xyz: &mut Vec<[f32; 3]>, [x0, x1]: [f32; 2], z: f32, [h0, h1]: [f32; 2]) -> Vec<u32> {
        let start = xyz.len() as u32;
        let (nx, nh) = (((x1 - x0) / 0.01) as usize, ((h1 - h0) / 0.01) as usize);
        for i in 0..nx {
            for j in 0..nh {
                xyz.push([x0 + i as f32 * 0.01, 0.35 - (h0 + j as f32 * 0.01), z]);
            }
        }
        (start..xyz.len() as u32).collect()
    }

    fn run(config: &FootprintConfig) -> Vec<usize> {
        let mut xyz = Vec::new();
        // A chair seen from the front: seat edge and front legs at 2.0 m, backrest 0.4 m
        // behind; a ball 1.2 m to the side.
        let front = strip(&mut xyz, [0.0, 0.45], 2.0, [0.0, 0.45]);
        let back = strip(&mut xyz, [0.0, 0.45], 2.4, [0.45, 0.9]);
        let ball = strip(&mut xyz, [1.6, 1.85], 2.1, [0.0, 0.25]);
        let n = xyz.len();
        let cloud = PointCloud::unorganized(xyz, vec![[0, 0, 0]; n]);
        let plane = Plane {
            normal: [0.0, -1.0, 0.0],
            d: 0.35,
        };
        let out = merge_footprints(&cloud, &plane, vec![front, back, ball], config);
        out.iter().map(Vec::len).collect()
    }

    /// A dark chair's body 0.4 m wide, and beside it its spoke, cut off by 5 cm, or a blue box
    /// 4 cm from it (each union wider than the compact stage's 0.6 m).
    fn parts(config: &FootprintConfig, spoke: bool) -> Vec<usize> {
        let mut xyz = Vec::new();
        let body = strip(&mut xyz, [0.0, 0.4], 2.0, [0.0, 0.45]);
        let dark = [30, 30, 36];
        let mut rgb = vec![dark; xyz.len()];
        let other = if spoke {
            strip(&mut xyz, [0.45, 0.65], 2.0, [0.0, 0.05])
        } else {
            strip(&mut xyz, [-0.3, -0.04], 2.0, [0.0, 0.3])
        };
        rgb.resize(xyz.len(), if spoke { dark } else { [40, 72, 170] });
        let cloud = PointCloud::unorganized(xyz, rgb);
        let plane = Plane {
            normal: [0.0, -1.0, 0.0],
            d: 0.35,
        };
        let out = merge_footprints(&cloud, &plane, vec![body, other], config);
        out.iter().map(Vec::len).collect()
    }

    #[test]
    fn a_part_of_one_colour_beside_its_object_joins_it_and_another_colour_stays_apart() {
        let compact = FootprintConfig {
            enabled: true,
            group_diameter_m: 0.6,
            ..FootprintConfig::default()
        };
        assert_eq!(parts(&compact, true).len(), 2);
        let with_parts = FootprintConfig {
            part_gap_m: 0.06,
            ..compact.clone()
        };
        assert_eq!(parts(&with_parts, true), vec![40 * 45 + 20 * 5]);
        let tight = FootprintConfig {
            part_diameter_m: 0.6,
            ..with_parts.clone()
        };
        assert_eq!(parts(&tight, true).len(), 2);
        // The box is as close, and its union as compact, as the spoke's: its colour keeps it
        // apart, and only that.
        assert_eq!(parts(&with_parts, false).len(), 2);
        let any_colour = FootprintConfig {
            part_colour_distance: 2.0,
            ..with_parts
        };
        assert_eq!(parts(&any_colour, false).len(), 1);
    }

    #[test]
    fn compact_groups_join_and_distant_objects_stay_apart() {
        let overlap_only = FootprintConfig {
            enabled: true,
            ..FootprintConfig::default()
        };
        // Overlap merging alone cannot join the chair's parts.
        assert_eq!(run(&overlap_only).len(), 3);
        let compact = FootprintConfig {
            group_diameter_m: 0.7,
            ..overlap_only
        };
        let sizes = run(&compact);
        assert_eq!(sizes.len(), 2, "{sizes:?}");
        assert_eq!(sizes[0], 45 * 45 + 45 * 45);
    }
}
