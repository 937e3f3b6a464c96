//! Gap connectivity on the pixel grid of an organized cloud, run-based.
//!
//! Each row is first cut into *runs*: maximal spans of kept pixels whose horizontal neighbours
//! are within `gap_m`. Runs of consecutive rows that touch (8-connectivity, diagonals included)
//! are joined with union-find as soon as one pixel pair between them is within `gap_m`. This is
//! the same relation as linking every pixel to its 8 neighbours, but union-find works on a few
//! thousand runs instead of every pixel, and once two runs are joined their remaining pixel
//! pairs need no test: the pass costs about one distance per pixel.

use super::{SegmentationConfig, UnionFind, linked};
use crate::cloud::PointCloud;

/// A horizontal span `[start, end)` of linked kept pixels in one row.
#[derive(Debug, Clone, Copy)]
struct Run {
    row: u32,
    start: u32,
    end: u32,
}

/// Reusable buffers.
#[derive(Debug, Default)]
pub struct Scratch {
    runs: Vec<Run>,
    row_first: Vec<usize>,
    uf: UnionFind,
    slot: Vec<u32>,
}

/// Segments the kept pixels of an organized cloud: index lists of the components whose size is
/// within the configured bounds, unsorted.
pub fn segment(
    cloud: &PointCloud,
    keep: &[bool],
    config: &SegmentationConfig,
    s: &mut Scratch,
) -> Vec<Vec<u32>> {
    let (w, h) = (cloud.width, cloud.height);
    if w == 0 || keep.len() < w * h || cloud.xyz.len() < w * h {
        return Vec::new();
    }
    let (gap, coeff) = (config.gap_m as f32, config.gap_range_coeff as f32);
    let xyz = &cloud.xyz;

    // Runs, row by row.
    s.runs.clear();
    s.row_first.clear();
    for v in 0..h {
        s.row_first.push(s.runs.len());
        let row = v * w;
        let (k, p) = (&keep[row..row + w], &xyz[row..row + w]);
        let mut u = 0;
        while u < w {
            if !k[u] {
                u += 1;
                continue;
            }
            let start = u;
            while u + 1 < w && k[u + 1] && linked(&p[u], &p[u + 1], gap, coeff) {
                u += 1;
            }
            s.runs.push(Run {
                row: v as u32,
                start: start as u32,
                end: (u + 1) as u32,
            });
            u += 1;
        }
    }
    s.row_first.push(s.runs.len());

    // Join touching runs of consecutive rows.
    s.uf.reset(s.runs.len());
    for v in 0..h.saturating_sub(1) {
        let (a_lo, a_hi) = (s.row_first[v], s.row_first[v + 1]);
        let (b_lo, b_hi) = (s.row_first[v + 1], s.row_first[v + 2]);
        let mut b0 = b_lo;
        for a in a_lo..a_hi {
            let ra = s.runs[a];
            // Runs below that can touch `ra`: start ≤ ra.end and end ≥ ra.start (diagonals).
            while b0 < b_hi && s.runs[b0].end < ra.start {
                b0 += 1;
            }
            let mut b = b0;
            while b < b_hi && s.runs[b].start <= ra.end {
                let rb = s.runs[b];
                if s.uf.find(a as u32) != s.uf.find(b as u32)
                    && runs_linked(xyz, w, &ra, &rb, gap, coeff)
                {
                    s.uf.union(a as u32, b as u32);
                }
                b += 1;
            }
        }
    }

    // Components: sizes from run lengths, then index lists in raster order (ascending).
    s.uf.flatten();
    const NONE: u32 = u32::MAX;
    s.slot.clear();
    s.slot.resize(s.runs.len(), NONE);
    let mut sizes: Vec<usize> = Vec::new();
    for (i, r) in s.runs.iter().enumerate() {
        let root = s.uf.root(i as u32) as usize;
        if s.slot[root] == NONE {
            s.slot[root] = sizes.len() as u32;
            sizes.push(0);
        }
        sizes[s.slot[root] as usize] += (r.end - r.start) as usize;
    }
    let accepted = |n: usize| n >= config.min_points && n <= config.max_points;
    let mut lists: Vec<Vec<u32>> = sizes
        .iter()
        .map(|&n| {
            if accepted(n) {
                Vec::with_capacity(n)
            } else {
                Vec::new()
            }
        })
        .collect();
    for (i, r) in s.runs.iter().enumerate() {
        let slot = s.slot[s.uf.root(i as u32) as usize] as usize;
        if accepted(sizes[slot]) {
            let base = r.row * w as u32;
            lists[slot].extend(base + r.start..base + r.end);
        }
    }
    lists.retain(|l| !l.is_empty());
    lists
}

/// True when some pixel of `a` (row v) is within the gap of an 8-neighbour in `b` (row v + 1).
#[inline]
fn runs_linked(xyz: &[[f32; 3]], w: usize, a: &Run, b: &Run, gap: f32, coeff: f32) -> bool {
    let (ra, rb) = (a.row as usize * w, b.row as usize * w);
    let lo = a.start.max(b.start.saturating_sub(1)) as usize;
    let hi = a.end.min(b.end + 1) as usize;
    for u in lo..hi {
        let p = &xyz[ra + u];
        let x0 = u.saturating_sub(1).max(b.start as usize);
        let x1 = (u + 2).min(b.end as usize);
        for x in x0..x1 {
            let q = &xyz[rb + x];
            if linked(p, q, gap, coeff) {
                return true;
            }
        }
    }
    false
}
