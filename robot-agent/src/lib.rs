//! Cartomatic robot agent library: the pure perception and classification modules that run on
//! each robot. Nothing here touches the network.
//!
//! ```
//! use robot_agent::{PointCloud, Perception, PerceptionConfig, FloorMode};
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

pub mod classify;
pub mod cloud;
pub mod eval;
pub mod features;
pub mod floor;
pub mod geometry;
pub mod io;
pub mod node;
pub mod pipeline;
pub mod placement;
pub mod preview;
pub mod record;
pub mod segment;
pub mod sim;

pub use cloud::PointCloud;
pub use floor::{FloorConfig, FloorMode, FloorResult};
pub use pipeline::{DetectedObject, FrameResult, Perception, PerceptionConfig};
pub use segment::{SegmentationConfig, SegmentationMode};
