//! Edge-aware segmentation of organized clouds (beyond the thesis): gap connectivity that is also
//! cut along concave creases, where two surfaces meet folding *away* from the camera.
//!
//! Touching objects meet in a concave crease (a box standing on another, a can against a box, an
//! object against a wall) while the faces of one convex object meet in convex creases. The local
//! convexity rule of LCCP (Stein et al., CVPR 2014) tells them apart from two points and their
//! normals: the connection `p–q` is concave when `(n_p − n_q)·(p − q) < 0`.
//!
//! Steps, all linear in the pixel count:
//! 1. a normal per kept pixel from central differences `normal_radius_px` pixels away (one-sided
//!    at depth discontinuities), oriented towards the camera;
//! 2. every pixel pair `pair_offset_px` apart (horizontally, vertically and diagonally) whose
//!    connection is concave by more than `concave_angle_deg` marks both pixels as *crease*
//!    pixels; the offset is larger than the normal support so both normals lie clearly on their
//!    own side of the crease, and the marked band is a few pixels thick, with no leaks;
//! 3. gap connectivity between non-crease pixels, as in [`super::organized`];
//! 4. crease pixels join the component of the nearest non-crease pixel (breadth-first from all
//!    components at once, over links within the gap), so no point is lost to the band.

use super::{SegmentationConfig, UnionFind, dist2, neighbours8 as neighbours};
use crate::cloud::PointCloud;
use std::collections::VecDeque;

/// Edge-aware parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdgeAwareConfig {
    /// Pixel distance of the central differences that estimate normals.
    pub normal_radius_px: usize,
    /// Half-width of the box filter that averages the raw normals (Kinect depth is quantised in
    /// steps of a few millimetres at 1 m, so raw normals are too noisy to compare).
    pub normal_smoothing_px: usize,
    /// Pixel distance between the two points of a convexity test.
    pub pair_offset_px: usize,
    /// A concave connection whose normals differ by more than this (degrees) is a crease.
    pub concave_angle_deg: f64,
}

impl Default for EdgeAwareConfig {
    fn default() -> Self {
        Self {
            normal_radius_px: 3,
            normal_smoothing_px: 4,
            pair_offset_px: 10,
            concave_angle_deg: 20.0,
        }
    }
}

/// Scratch buffers reused across frames.
#[derive(Debug, Default)]
pub struct Scratch {
    normals: Vec<[f32; 3]>,
    smoothing: Vec<[f32; 3]>,
    crease: Vec<bool>,
    assigned: Vec<bool>,
    sizes: Vec<u32>,
    best: Vec<(u32, u32)>,
    queue: VecDeque<u32>,
}

const NO_NORMAL: [f32; 3] = [0.0; 3];

/// Links the kept pixels into `uf` (reset here), cutting at concave creases.
pub fn link(
    cloud: &PointCloud,
    keep: &[bool],
    config: &SegmentationConfig,
    uf: &mut UnionFind,
    s: &mut Scratch,
) {
    let (w, h) = (cloud.width, cloud.height);
    let n = w * h;
    uf.reset(n);
    let xyz = &cloud.xyz;
    let g = config.gap_m as f32;
    let coeff = config.gap_range_coeff as f32;
    let linked = |a: &[f32; 3], b: &[f32; 3]| super::linked(a, b, g, coeff);
    let e = &config.edge;

    estimate_normals(cloud, keep, e.normal_radius_px.max(1), g, &mut s.normals);
    smooth_normals(
        w,
        h,
        e.normal_smoothing_px,
        &mut s.normals,
        &mut s.smoothing,
    );
    for (nrm, &k) in s.normals.iter_mut().zip(keep) {
        if !k {
            *nrm = NO_NORMAL;
        }
    }

    // 2. Crease band.
    s.crease.clear();
    s.crease.resize(n, false);
    let k = e.pair_offset_px.max(1);
    let cos_t = (e.concave_angle_deg.to_radians().cos()) as f32;
    let reach2 = (k as f32 * g).powi(2);
    let dirs: [(isize, isize); 4] = [
        (k as isize, 0),
        (0, k as isize),
        (k as isize, k as isize),
        (-(k as isize), k as isize),
    ];
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            if !keep[i] || s.normals[i] == NO_NORMAL {
                continue;
            }
            for &(du, dv) in &dirs {
                let (qu, qv) = (u as isize + du, v as isize + dv);
                if qu < 0 || qu >= w as isize || qv >= h as isize {
                    continue;
                }
                let j = qv as usize * w + qu as usize;
                if !keep[j] || s.normals[j] == NO_NORMAL {
                    continue;
                }
                let (p, q) = (&xyz[i], &xyz[j]);
                if dist2(p, q) > reach2 {
                    continue;
                }
                let (np, nq) = (&s.normals[i], &s.normals[j]);
                let cos = np[0] * nq[0] + np[1] * nq[1] + np[2] * nq[2];
                if cos >= cos_t {
                    continue;
                }
                let convexity = (np[0] - nq[0]) * (p[0] - q[0])
                    + (np[1] - nq[1]) * (p[1] - q[1])
                    + (np[2] - nq[2]) * (p[2] - q[2]);
                if convexity < 0.0 {
                    s.crease[i] = true;
                    s.crease[j] = true;
                }
            }
        }
    }

    // 3. Connectivity among non-crease pixels.
    let linkable = |a: usize, b: usize, crease: &[bool]| {
        keep[b] && !crease[b] && !crease[a] && linked(&xyz[a], &xyz[b])
    };
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            if !keep[i] || s.crease[i] {
                continue;
            }
            if u + 1 < w && linkable(i, i + 1, &s.crease) {
                uf.union(i as u32, (i + 1) as u32);
            }
            if v + 1 < h {
                let j = i + w;
                if linkable(i, j, &s.crease) {
                    uf.union(i as u32, j as u32);
                }
                if u + 1 < w && linkable(i, j + 1, &s.crease) {
                    uf.union(i as u32, (j + 1) as u32);
                }
                if u > 0 && linkable(i, j - 1, &s.crease) {
                    uf.union(i as u32, (j - 1) as u32);
                }
            }
        }
    }

    // 4. Crease pixels join their nearest component, breadth-first from all components at once.
    s.assigned.clear();
    s.assigned.extend((0..n).map(|i| keep[i] && !s.crease[i]));
    s.queue.clear();
    for i in 0..n {
        if s.assigned[i] && neighbours(i, w, h).any(|j| keep[j] && s.crease[j]) {
            s.queue.push_back(i as u32);
        }
    }
    while let Some(a) = s.queue.pop_front() {
        let a = a as usize;
        for b in neighbours(a, w, h) {
            if keep[b] && !s.assigned[b] && linked(&xyz[a], &xyz[b]) {
                s.assigned[b] = true;
                uf.union(a as u32, b as u32);
                s.queue.push_back(b as u32);
            }
        }
    }
    // Crease pixels out of reach of every component form their own.
    for i in 0..n {
        if keep[i] && !s.assigned[i] {
            for j in neighbours(i, w, h) {
                if keep[j] && !s.assigned[j] && linked(&xyz[i], &xyz[j]) {
                    uf.union(i as u32, j as u32);
                }
            }
        }
    }

    // 5. Fragments too small to be objects (bits of texture or noise cut off by spurious creases)
    // join their largest neighbour within the gap instead of being dropped.
    for _ in 0..2 {
        merge_fragments(
            cloud,
            keep,
            g,
            coeff,
            config.min_points,
            uf,
            &mut s.sizes,
            &mut s.best,
        );
    }
}

/// One round of merging components smaller than `min_points` into their largest gap-linked
/// 8-neighbour component.
fn merge_fragments(
    cloud: &PointCloud,
    keep: &[bool],
    gap: f32,
    coeff: f32,
    min_points: usize,
    uf: &mut UnionFind,
    sizes: &mut Vec<u32>,
    best: &mut Vec<(u32, u32)>,
) {
    let (w, h) = (cloud.width, cloud.height);
    let n = w * h;
    let xyz = &cloud.xyz;
    sizes.clear();
    sizes.resize(n, 0);
    for i in 0..n {
        if keep[i] {
            sizes[uf.find(i as u32) as usize] += 1;
        }
    }
    best.clear();
    best.resize(n, (0, u32::MAX));
    let mut any = false;
    for i in 0..n {
        if !keep[i] {
            continue;
        }
        let ri = uf.find(i as u32);
        if sizes[ri as usize] as usize >= min_points {
            continue;
        }
        for j in neighbours(i, w, h) {
            if !keep[j] || !super::linked(&xyz[i], &xyz[j], gap, coeff) {
                continue;
            }
            let rj = uf.find(j as u32);
            let sj = sizes[rj as usize];
            let b = &mut best[ri as usize];
            if rj != ri && (sj > b.0 || (sj == b.0 && rj < b.1)) {
                *b = (sj, rj);
                any = true;
            }
        }
    }
    if !any {
        return;
    }
    for r in 0..n {
        let (size, target) = best[r];
        if size > 0 && target != u32::MAX {
            uf.union(r as u32, target);
        }
    }
}

/// Unit normals towards the camera from central differences `r` pixels away; a difference that
/// jumps more than `r · gap` (a depth discontinuity) is replaced by the one-sided one.
/// Pixels with no usable tangent pair get `[0, 0, 0]`.
pub fn estimate_normals(
    cloud: &PointCloud,
    keep: &[bool],
    r: usize,
    gap_m: f32,
    normals: &mut Vec<[f32; 3]>,
) {
    let (w, h) = (cloud.width, cloud.height);
    let xyz = &cloud.xyz;
    normals.clear();
    normals.resize(w * h, NO_NORMAL);
    let reach2 = (r as f32 * gap_m).powi(2);
    let near = |i: usize, j: usize| keep[j] && dist2(&xyz[i], &xyz[j]) <= reach2;
    let sub = |a: &[f32; 3], b: &[f32; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            if !keep[i] {
                continue;
            }
            let p = &xyz[i];
            let right = (u + r < w).then(|| i + r).filter(|&j| near(i, j));
            let left = (u >= r).then(|| i - r).filter(|&j| near(i, j));
            let down = (v + r < h).then(|| i + r * w).filter(|&j| near(i, j));
            let up = (v >= r).then(|| i - r * w).filter(|&j| near(i, j));
            let th = match (left, right) {
                (Some(a), Some(b)) => sub(&xyz[b], &xyz[a]),
                (None, Some(b)) => sub(&xyz[b], p),
                (Some(a), None) => sub(p, &xyz[a]),
                (None, None) => continue,
            };
            let tv = match (up, down) {
                (Some(a), Some(b)) => sub(&xyz[b], &xyz[a]),
                (None, Some(b)) => sub(&xyz[b], p),
                (Some(a), None) => sub(p, &xyz[a]),
                (None, None) => continue,
            };
            let mut c = [
                th[1] * tv[2] - th[2] * tv[1],
                th[2] * tv[0] - th[0] * tv[2],
                th[0] * tv[1] - th[1] * tv[0],
            ];
            let norm = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            if norm.is_nan() || norm <= 0.0 {
                continue;
            }
            // Towards the camera at the origin: n·p < 0.
            let s = if c[0] * p[0] + c[1] * p[1] + c[2] * p[2] > 0.0 {
                -1.0 / norm
            } else {
                1.0 / norm
            };
            c = c.map(|x| x * s);
            normals[i] = c;
        }
    }
}

/// Box-filters the normals over `(2b+1)²` pixels (separable running sums; missing normals are
/// zero vectors, so they simply do not contribute) and renormalises.
pub fn smooth_normals(
    w: usize,
    h: usize,
    b: usize,
    normals: &mut [[f32; 3]],
    tmp: &mut Vec<[f32; 3]>,
) {
    if b == 0 || normals.len() != w * h {
        return;
    }
    tmp.clear();
    tmp.resize(w * h, NO_NORMAL);
    let add = |a: &mut [f32; 3], v: &[f32; 3], s: f32| {
        a[0] += s * v[0];
        a[1] += s * v[1];
        a[2] += s * v[2];
    };
    // Rows into tmp.
    for v in 0..h {
        let row = &normals[v * w..(v + 1) * w];
        let out = &mut tmp[v * w..(v + 1) * w];
        let mut acc = [0.0f32; 3];
        for u in 0..(b + 1).min(w) {
            add(&mut acc, &row[u], 1.0);
        }
        for u in 0..w {
            out[u] = acc;
            if u + b + 1 < w {
                add(&mut acc, &row[u + b + 1], 1.0);
            }
            if u >= b {
                add(&mut acc, &row[u - b], -1.0);
            }
        }
    }
    // Columns back into normals, then renormalise.
    for u in 0..w {
        let mut acc = [0.0f32; 3];
        for v in 0..(b + 1).min(h) {
            add(&mut acc, &tmp[v * w + u], 1.0);
        }
        for v in 0..h {
            let norm = (acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]).sqrt();
            normals[v * w + u] = if norm > 1e-3 {
                acc.map(|x| x / norm)
            } else {
                NO_NORMAL
            };
            if v + b + 1 < h {
                add(&mut acc, &tmp[(v + b + 1) * w + u], 1.0);
            }
            if v >= b {
                add(&mut acc, &tmp[(v - b) * w + u], -1.0);
            }
        }
    }
}
