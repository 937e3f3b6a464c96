//! Split features (thesis §2.4): the object is halved recursively along its first principal
//! component (`x > 0` in its own PCA frame is the first half) and the 12 global features are
//! computed for every sub-part, level 1 being the whole object. Level `l` has `2^(l-1)` sub-parts,
//! each weighted `2^(1-2l)` (eq. 2.2) so that each level weighs `2^-l` in all (eq. 2.1).

use super::{GlobalFeatures, extract};
use crate::cloud::PointCloud;
use nalgebra::Vector3;

/// The features of one sub-part.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SubPart {
    /// 1 for the whole object.
    pub level: u32,
    /// Position within its level, 0-based, first halves first.
    pub index: u32,
    /// `2^(1-2·level)` (eq. 2.2).
    pub weight: f64,
    /// Points in the sub-part.
    pub point_count: usize,
    /// The sub-part's 12 features.
    pub features: GlobalFeatures,
}

/// Weight of one sub-part at `level` (eq. 2.2).
pub fn sub_part_weight(level: u32) -> f64 {
    2f64.powi(1 - 2 * level as i32)
}

/// Features of all sub-parts of the object `indices` down to `levels` (1 = no split). Sub-parts
/// with fewer than 3 points are skipped, as PCA needs a volume; the order is level by level.
pub fn split_features(cloud: &PointCloud, indices: &[u32], levels: u32) -> Vec<SubPart> {
    let mut out = Vec::new();
    let mut current: Vec<Vec<u32>> = vec![indices.to_vec()];
    for level in 1..=levels {
        let mut next = Vec::with_capacity(current.len() * 2);
        for (index, part) in current.iter().enumerate() {
            let Some(f) = (part.len() >= 3).then(|| extract(cloud, part)).flatten() else {
                next.push(Vec::new());
                next.push(Vec::new());
                continue;
            };
            out.push(SubPart {
                level,
                index: index as u32,
                weight: sub_part_weight(level),
                point_count: f.point_count,
                features: f.features,
            });
            if level < levels {
                let axis: Vector3<f64> = f.axes.column(0).into();
                let (first, second): (Vec<u32>, Vec<u32>) = part.iter().partition(|&&i| {
                    cloud.xyz.get(i as usize).is_some_and(|p| {
                        let d = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - f.centroid;
                        d.dot(&axis) > 0.0
                    })
                });
                next.push(first);
                next.push(second);
            }
        }
        current = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_follow_equation_2_2() {
        assert_eq!(sub_part_weight(1), 0.5);
        assert_eq!(sub_part_weight(2), 0.125);
        // Each level weighs 2^-level in all.
        for level in 1..6 {
            let parts = 2f64.powi(level as i32 - 1);
            assert!((parts * sub_part_weight(level) - 2f64.powi(-(level as i32))).abs() < 1e-15);
        }
    }

    #[test]
    fn halves_a_bar_along_its_length() {
        // A 1 m × 0.1 m bar, red on the left half, blue on the right.
        let mut xyz = Vec::new();
        let mut rgb = Vec::new();
        for i in 0..100 {
            for j in 0..10 {
                xyz.push([i as f32 * 0.01, j as f32 * 0.01, 0.0]);
                rgb.push(if i < 50 { [255, 0, 0] } else { [0, 0, 255] });
            }
        }
        let cloud = PointCloud::unorganized(xyz, rgb);
        let all: Vec<u32> = (0..1000).collect();
        let parts = split_features(&cloud, &all, 3);
        assert_eq!(parts.len(), 1 + 2 + 4);
        assert_eq!(parts.iter().map(|p| p.point_count).sum::<usize>(), 3 * 1000);
        let l2: Vec<_> = parts.iter().filter(|p| p.level == 2).collect();
        assert!((l2[0].features.size[0] - 0.49).abs() < 1e-6);
        // One half is pure red, the other pure blue: no colour variance in either.
        assert!(
            l2.iter()
                .all(|p| p.features.hsv_var.iter().all(|v| *v < 1e-12))
        );
        assert!(parts[0].features.hsv_var[0] > 0.1);
    }
}
