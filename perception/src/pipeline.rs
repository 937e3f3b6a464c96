//! One RGB-D frame to isolated objects with their features: floor removal (§2.1), segmentation
//! (§2.1) and the 12-D global features (§2.3). [`Perception`] keeps its scratch buffers between
//! frames, so a robot's steady state allocates only the per-object index lists.

use crate::cloud::PointCloud;
use crate::features::{self, GlobalFeatures};
use crate::floor::{
    BaseScratch, FloorConfig, FloorMode, FloorResult, remove_floor_with_bases, restore_bases,
};
use crate::segment::{SegmentationConfig, Segmenter};

/// Perception parameters: floor removal and segmentation.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionConfig {
    /// Floor removal.
    pub floor: FloorConfig,
    /// Segmentation.
    pub segmentation: SegmentationConfig,
}

/// One object found in a frame, in the cloud's (camera) frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DetectedObject {
    /// Points in the object.
    pub point_count: usize,
    /// Centroid of the visible points (m).
    pub centroid: [f64; 3],
    /// The object's centre as estimated from its visible side (m, camera frame): the centroid
    /// pushed back along the line of sight ([`crate::placement::visible_centre`]). This is where
    /// the object is placed in the map; defaults to the centroid when absent.
    #[serde(default)]
    pub centre: Option<[f64; 3]>,
    /// Principal axes, one `[x, y, z]` per axis, by decreasing spread.
    pub axes: [[f64; 3]; 3],
    /// The four feature sets.
    pub features: GlobalFeatures,
    /// The object's point indices in the cloud, ascending.
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub indices: Vec<u32>,
}

impl DetectedObject {
    /// The 12-D feature vector (`design.md` order).
    pub fn feature_vector(&self) -> [f64; features::FEATURE_DIM] {
        self.features.to_vector()
    }
}

/// What one frame gave.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrameResult {
    /// The floor that was removed.
    pub floor: FloorResult,
    /// Objects, largest first.
    pub objects: Vec<DetectedObject>,
}

/// The perception pipeline with its reusable buffers.
#[derive(Debug, Default)]
pub struct Perception {
    /// Parameters.
    pub config: PerceptionConfig,
    keep: Vec<bool>,
    base: Vec<u8>,
    base_scratch: BaseScratch,
    segmenter: Segmenter,
}

impl Perception {
    /// A pipeline with these parameters.
    pub fn new(config: PerceptionConfig) -> Self {
        Self {
            config,
            ..Self::default()
        }
    }

    /// Runs floor removal, segmentation and features on one frame.
    pub fn process(&mut self, cloud: &PointCloud, floor_mode: &FloorMode) -> FrameResult {
        let floor = remove_floor_with_bases(
            cloud,
            floor_mode,
            &self.config.floor,
            &mut self.keep,
            &mut self.base,
        );
        let seg = &self.config.segmentation;
        let merge = seg.footprint.enabled && floor.plane.is_some();
        let mut segments = if merge {
            // Fragments below `min_points` may be the parts of an object (a chair leg, a pole):
            // keep them for the merge, and apply the size bounds to the merged objects.
            let mut fine = seg.clone();
            fine.min_points = seg.footprint.min_fragment_points;
            fine.max_points = usize::MAX;
            self.segmenter.segment(cloud, &self.keep, &fine)
        } else {
            self.segmenter.segment(cloud, &self.keep, seg)
        };
        if let (true, Some(plane)) = (seg.structure.enabled, &floor.plane) {
            // Walls out of the segments wider than any object, then segment what is left: an
            // object that touched a wall stands alone.
            let walls = crate::segment::structure::remove_walls(
                cloud,
                plane,
                &segments,
                &mut self.keep,
                &seg.structure,
            );
            if walls > 0 {
                let mut again = seg.clone();
                if merge {
                    again.min_points = seg.footprint.min_fragment_points;
                    again.max_points = usize::MAX;
                }
                segments = self.segmenter.segment(cloud, &self.keep, &again);
            }
        }
        if let (true, Some(plane)) = (merge, &floor.plane) {
            segments =
                crate::segment::footprint::merge_footprints(cloud, plane, segments, &seg.footprint);
            segments.retain(|s| s.len() >= seg.min_points && s.len() <= seg.max_points);
        }
        if let (false, Some(plane)) = (self.base.is_empty(), &floor.plane) {
            restore_bases(
                cloud,
                &self.base,
                plane,
                self.config.segmentation.gap_m,
                &mut segments,
                &mut self.base_scratch,
            );
        }
        let up = floor.plane.as_ref().map(|p| p.normal);
        let objects = segments
            .into_iter()
            .filter_map(|indices| {
                let f = features::extract(cloud, &indices)?;
                let a = f.axes;
                let centroid = [f.centroid.x, f.centroid.y, f.centroid.z];
                Some(DetectedObject {
                    point_count: f.point_count,
                    centre: Some(crate::placement::visible_centre(
                        cloud, &indices, centroid, up,
                    )),
                    centroid,
                    axes: [0, 1, 2].map(|k| [a[(0, k)], a[(1, k)], a[(2, k)]]),
                    features: f.features,
                    indices,
                })
            })
            .collect();
        FrameResult { floor, objects }
    }
}

impl Perception {
    /// The non-floor finite points of the last frame processed.
    pub fn kept(&self) -> &[bool] {
        &self.keep
    }
}
