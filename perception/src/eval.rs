//! Segmentation quality against per-point ground truth: for each ground-truth object, the best
//! intersection-over-union with any found object, over the cloud's point indices.
//!
//! The mOSD label scheme (PCL's `segmentation/mOSD`): 0 = missing point, 1-19 = the table and
//! background, `10·k .. 10·k+9` = the parts of object `k` (k ≥ 2), so object id = label / 10 for
//! labels ≥ 20.

use std::collections::BTreeMap;

/// Ground-truth object id of an mOSD label, `None` for the table or background.
pub fn mosd_object_id(label: u32) -> Option<u32> {
    (label >= 20).then_some(label / 10)
}

/// Best IoU per ground-truth object.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObjectScore {
    /// Ground-truth object id.
    pub object: u32,
    /// Its point count.
    pub points: usize,
    /// Best IoU with a found segment (0 when none overlaps).
    pub best_iou: f64,
}

/// For each ground-truth object (by `object_of(label)`), the best IoU with any of `segments`.
pub fn best_iou_per_object(
    labels: &[u32],
    segments: &[Vec<u32>],
    object_of: impl Fn(u32) -> Option<u32>,
) -> Vec<ObjectScore> {
    let mut truth_size: BTreeMap<u32, usize> = BTreeMap::new();
    for &l in labels {
        if let Some(o) = object_of(l) {
            *truth_size.entry(o).or_default() += 1;
        }
    }
    let mut best: BTreeMap<u32, f64> = truth_size.keys().map(|&o| (o, 0.0)).collect();
    for seg in segments {
        let mut inter: BTreeMap<u32, usize> = BTreeMap::new();
        for &i in seg {
            if let Some(o) = labels.get(i as usize).and_then(|&l| object_of(l)) {
                *inter.entry(o).or_default() += 1;
            }
        }
        for (o, n) in inter {
            let union = truth_size[&o] + seg.len() - n;
            let iou = n as f64 / union as f64;
            if let Some(b) = best.get_mut(&o) {
                *b = b.max(iou);
            }
        }
    }
    truth_size
        .into_iter()
        .map(|(object, points)| ObjectScore {
            object,
            points,
            best_iou: best[&object],
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_partial_and_merged_segments() {
        // Object 2: points 0..4, object 3: points 4..8, table: 8..10.
        let labels = [20, 20, 21, 21, 30, 30, 30, 30, 1, 1];
        let segments = vec![vec![0, 1, 2], vec![3, 4, 5, 6, 7, 8]];
        let s = best_iou_per_object(&labels, &segments, mosd_object_id);
        assert_eq!(s.len(), 2);
        assert!((s[0].best_iou - 0.75).abs() < 1e-12);
        assert!((s[1].best_iou - 4.0 / 6.0).abs() < 1e-12);
        assert_eq!(mosd_object_id(19), None);
    }
}
