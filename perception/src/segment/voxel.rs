//! Exact gap connectivity for unorganized clouds: a voxel hash with union-find.
//!
//! Cells have side `gap_m / √3`, so any two points in one cell are within `gap_m` and a cell is
//! joined wholesale; two cells can hold linked points only if they are at most two cells apart on
//! every axis, so each cell is compared with the 62 such cells "ahead" of it, pair by pair until
//! one link is found (and not at all once the cells are already joined). This is the grid trick
//! of fast DBSCAN implementations with `min_points = 1`.

use super::{UnionFind, dist2};
use crate::cloud::PointCloud;
use std::collections::HashMap;

/// Links the kept points of any cloud into `uf` (reset here) by the radius-`gap_m` definition.
pub fn link(cloud: &PointCloud, keep: &[bool], gap_m: f64, uf: &mut UnionFind) {
    let n = cloud.len().min(keep.len());
    uf.reset(n);
    if gap_m.is_nan() || gap_m <= 0.0 {
        return;
    }
    let cell = gap_m / 3f64.sqrt();
    let key = |p: &[f32; 3]| -> Option<[i32; 3]> {
        let k = [p[0], p[1], p[2]].map(|c| (c as f64 / cell).floor());
        // Coordinates so far away that the cell index overflows are dropped (never real data).
        k.iter()
            .all(|c| c.abs() < i32::MAX as f64 / 4.0)
            .then(|| k.map(|c| c as i32))
    };
    // Group points by cell: sort (key, index) pairs, then one contiguous run per cell.
    let mut keyed: Vec<([i32; 3], u32)> = (0..n)
        .filter(|&i| keep[i])
        .filter_map(|i| key(&cloud.xyz[i]).map(|k| (k, i as u32)))
        .collect();
    keyed.sort_unstable();
    let mut cells: HashMap<[i32; 3], (usize, usize)> = HashMap::new();
    let mut start = 0;
    while start < keyed.len() {
        let k = keyed[start].0;
        let mut end = start + 1;
        while end < keyed.len() && keyed[end].0 == k {
            end += 1;
        }
        for j in start + 1..end {
            uf.union(keyed[start].1, keyed[j].1);
        }
        cells.insert(k, (start, end));
        start = end;
    }
    let g2 = (gap_m * gap_m) as f32;
    let offsets: Vec<[i32; 3]> = forward_offsets();
    let mut runs: Vec<(usize, usize)> = cells.values().copied().collect();
    runs.sort_unstable();
    for (a0, a1) in runs {
        let k = keyed[a0].0;
        for o in &offsets {
            let nk = [k[0] + o[0], k[1] + o[1], k[2] + o[2]];
            let Some(&(b0, b1)) = cells.get(&nk) else {
                continue;
            };
            if uf.find(keyed[a0].1) == uf.find(keyed[b0].1) {
                continue;
            }
            'pairs: for a in &keyed[a0..a1] {
                let pa = &cloud.xyz[a.1 as usize];
                for b in &keyed[b0..b1] {
                    if dist2(pa, &cloud.xyz[b.1 as usize]) <= g2 {
                        uf.union(a.1, b.1);
                        break 'pairs;
                    }
                }
            }
        }
    }
}

/// Neighbour offsets within ±2 cells that come after the origin in lexicographic order.
fn forward_offsets() -> Vec<[i32; 3]> {
    let mut out = Vec::with_capacity(62);
    for dx in -2..=2 {
        for dy in -2..=2 {
            for dz in -2..=2 {
                if [dx, dy, dz] > [0, 0, 0] {
                    out.push([dx, dy, dz]);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_cover_half_the_neighbourhood() {
        assert_eq!(forward_offsets().len(), (125 - 1) / 2);
    }
}
