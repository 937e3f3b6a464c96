//! Cartomatic perception: one RGB-D frame to its objects, pure (no network, no async). Point
//! clouds and their I/O (PCD, PLY, LZF), frames and geometry, floor removal (thesis §2.1),
//! segmentation by 3-D connectivity (§2.1), the 12-D global features (§2.2-2.4, appendix A),
//! the frame pipeline, placement in the map, segmentation scoring and previews.
//!
//! ```
//! use cartomatic_perception::{PointCloud, Perception, PerceptionConfig, FloorMode};
//! // A red 0.3 m × 0.1 m board 1 m in front of the camera, as an unorganized cloud.
//! let mut xyz = Vec::new();
//! for i in 0..61 {
//!     for j in 0..21 {
//!         xyz.push([i as f32 * 0.005 - 0.15, j as f32 * 0.005 - 0.05, 1.0]);
//!     }
//! }
//! let cloud = PointCloud::unorganized(xyz, vec![[200, 20, 20]; 61 * 21]);
//! let frame = Perception::new(PerceptionConfig::default()).process(&cloud, &FloorMode::Disabled);
//! assert_eq!(frame.objects.len(), 1);
//! let size = frame.objects[0].features.size;
//! assert!((size[0] - 0.3).abs() < 1e-3 && (size[1] - 0.1).abs() < 1e-3 && size[2] < 1e-3);
//! ```

pub mod cloud;
pub mod eval;
pub mod features;
pub mod floor;
pub mod geometry;
pub mod io;
pub mod pipeline;
pub mod placement;
pub mod preview;
pub mod relocalise;
pub mod segment;

pub use cloud::PointCloud;
pub use floor::{FloorConfig, FloorMode, FloorResult};
pub use pipeline::{DetectedObject, FrameResult, Perception, PerceptionConfig};
pub use segment::{SegmentationConfig, SegmentationMode};
