//! Placing a detected object in the map (pure): its centroid through
//! `map_from_robot * robot_from_camera` (`design.md` frames), its size and principal axes, and a
//! position covariance from the localisation's uncertainty and the sensor's range noise; then the
//! `Observation` of `design.md` with the classifier's candidate set.

use crate::pipeline::DetectedObject;
use cartomatic_proto::{Candidate, Observation, Pose};
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

/// Uncertainties that go into an observation's position covariance.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlacementConfig {
    /// Standard deviation of the localisation's position, per horizontal axis (m).
    pub localisation_sigma_m: f64,
    /// Standard deviation of the localisation's heading (deg): a lever arm to the object.
    pub localisation_yaw_sigma_deg: f64,
    /// Depth noise coefficient: σ_z = coefficient · z² (m; Kinect: 1.4·10⁻³).
    pub depth_noise_coeff: f64,
    /// Least standard deviation of the centroid along each camera axis (m): the visible surface's
    /// centroid moves with the viewpoint by more than the depth noise.
    pub min_sigma_m: f64,
}

impl Default for PlacementConfig {
    fn default() -> Self {
        Self {
            localisation_sigma_m: 0.05,
            localisation_yaw_sigma_deg: 1.0,
            depth_noise_coeff: 1.4e-3,
            min_sigma_m: 0.02,
        }
    }
}

/// A 2-D robot pose in `map` (`x`, `y` in m, `yaw` in rad) as `map_from_robot`.
pub fn map_from_robot(x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::new(Vector3::new(x, y, 0.0), Vector3::new(0.0, 0.0, yaw))
}

/// The share of an object's points left out at each end of its extents by
/// [`visible_centre`]: stray points (a mixed pixel on an edge, a speck of the floor) do not
/// stretch them.
const EXTENT_QUANTILE: f64 = 0.02;

/// The share of an object's points in front of what [`visible_centre`] takes for its front:
/// the depth noise (σ = 1.4·10⁻³ z², 1.3 cm at 3 m) puts the nearest 2 % of a surface's points
/// about two σ in front of it, while the nearest tenth of a curved front (a cylinder's, a
/// ball's) lies within half a percent of its radius behind its nearest point. Measured on the
/// hard arena's frames rendered from the true poses (seeds 23–25, 3 robots, a frame a second
/// for 45 s, 1,533 objects): median distance from the centre to the object's footprint centre
/// 8.1 cm with the 2 % quantile, 7.7 with 5 %, 7.3 with 10 %, 7.1 with 15 %, 7.3 with 20 %
/// (a fan seen whole then moved behind its centre).
const FRONT_QUANTILE: f64 = 0.1;

/// Most points [`visible_centre`] looks at: an evenly spaced sample of larger objects (the
/// 2 % quantile of 2,048 points is within a few tenths of a percent of all points'), which
/// keeps it at an eighth of the cost of the object's features (`perception` bench `centre`).
const CENTRE_SAMPLE: usize = 2048;

/// Where the centre of an object is, from its visible side: `centroid` (camera frame) pushed
/// back along the line of sight, on the floor's plane.
///
/// A camera sees the front of an object, so the centroid of its points lies in front of the
/// object's centre: by π/4 of the radius for a cylinder, by half the depth for a box seen face
/// on. Placed there, two robots that see an object from opposite sides put it up to its depth
/// apart, which the association takes for two objects (and the thesis's arena, seen from all
/// around by seven robots, averages out; three robots do not). The thesis places objects at
/// their centroid (§3.3); this is our choice, measured in the demo's position errors
/// (`BENCHMARKS.md`).
///
/// With `up`, the floor's unit normal in the camera frame (pointing up), the points are
/// measured in the floor's plane: with `u` the horizontal direction of the centroid from the
/// camera, the object's front is its nearest point along `u` (the 10 % quantile,
/// [`FRONT_QUANTILE`]), its width `w` its horizontal extent across `u` (between the 2 % and
/// 98 % quantiles), and its centre is taken `w / 2` behind its front, as for an object as deep
/// as it is wide: exact for a cylinder and a box seen on a corner. The shift is between 0 and
/// `w / 2` and horizontal, so the result never moves in front of the centroid nor further back
/// than a footprint as deep as wide allows, and keeps the centroid's height. Without `up` (no
/// floor found), the same in the camera's x–z plane (across and along the optical axis).
///
/// Why on the floor's plane: the robots' cameras look down 15°, and in the camera's x–z plane
/// an object's height leaks into its depth (a point 0.5 m above another is 0.13 m nearer
/// along the optical axis), so its front came out nearer than it is. On the hard arena's
/// frames rendered from the true poses (seeds 23–25, 3 robots, a frame a second for 45 s,
/// 1,533 objects), the centres came out 3–9 cm in front of the objects' footprint centres
/// (median along the line of sight: cylinders −6.5 cm, chairs −5 to −8 cm, boxes −7 to −9 cm;
/// all −6.5 cm), and 9.9 cm from them (median). On the floor's plane: −4.2 cm and 8.1 cm;
/// with the front as [`FRONT_QUANTILE`] too, −2.5 cm and 7.3 cm.
pub fn visible_centre(
    cloud: &crate::PointCloud,
    indices: &[u32],
    centroid: [f64; 3],
    up: Option<[f64; 3]>,
) -> [f64; 3] {
    let c = nalgebra::Vector3::from(centroid);
    // The horizontal direction `u` of the centroid and the horizontal `v` across it (the
    // camera's x–z plane without a floor: `up` is then the camera's y, which points down).
    let n = up
        .map(nalgebra::Vector3::from)
        .filter(|n| n.iter().all(|x| x.is_finite()) && (n.norm() - 1.0).abs() < 1e-3)
        .unwrap_or_else(|| nalgebra::Vector3::new(0.0, -1.0, 0.0));
    let flat = c - n * c.dot(&n);
    let norm = flat.norm();
    if norm < 1e-6 || indices.len() < 3 {
        return centroid;
    }
    let u = flat / norm;
    let v = n.cross(&u);
    // Quantiles of a few thousand points are as good as of all: every `stride`-th point.
    let stride = indices.len().div_ceil(CENTRE_SAMPLE).max(1);
    let mut along = Vec::with_capacity(CENTRE_SAMPLE.min(indices.len()));
    let mut across = Vec::with_capacity(CENTRE_SAMPLE.min(indices.len()));
    for &i in indices.iter().step_by(stride) {
        let Some(p) = cloud.xyz.get(i as usize) else {
            continue;
        };
        if !crate::cloud::is_finite(p) {
            continue;
        }
        let p = nalgebra::Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        along.push(p.dot(&u));
        across.push(p.dot(&v));
    }
    if along.len() < 3 {
        return centroid;
    }
    let q = |v: &mut Vec<f64>, f: f64| {
        let k = ((v.len() - 1) as f64 * f).round() as usize;
        *v.select_nth_unstable_by(k, f64::total_cmp).1
    };
    let front = q(&mut along, FRONT_QUANTILE);
    let width = q(&mut across, 1.0 - EXTENT_QUANTILE) - q(&mut across, EXTENT_QUANTILE);
    let shift = (front + width / 2.0 - norm).clamp(0.0, width / 2.0);
    let out = c + u * shift;
    [out.x, out.y, out.z]
}

/// The placed object: `map` position, covariance (m²), size (m) and principal axes in `map`.
#[derive(Debug, Clone, PartialEq)]
pub struct Placed {
    /// Centroid in `map`.
    pub position: [f64; 3],
    /// Covariance of `position`.
    pub covariance: [[f64; 3]; 3],
    /// PCA extents (m), descending.
    pub size: [f64; 3],
    /// Principal axes in `map`, by decreasing spread.
    pub axes: [[f64; 3]; 3],
}

/// Places `object` (camera frame) seen from `map_from_robot` with the camera at
/// `robot_from_camera`.
///
/// Covariance: the camera-frame centroid noise `diag(σ_l², σ_l², σ_z²)` (σ_z from the depth
/// noise at the centroid's depth, σ_l a tenth of it, both at least `min_sigma_m`) rotated into
/// `map`, plus the pose's error carried to the object through `∂p/∂(x, y, yaw) =
/// [I₂ | (−dᵧ, dₓ)]` (d from the robot to the object): `σ_xy²` on both horizontal axes and the
/// heading's lever arm, `(r·σ_yaw)²` across the line of sight (r the horizontal distance).
///
/// `pose_covariance`, when the pose was corrected ([`crate::relocalise::Relocaliser`]): the
/// correction's own covariance over `(x, y, yaw)` (m², rad²), added to the localisation's
/// before it is carried. A robot that has seen only walls along its way knows its position
/// along them no better than the drift's prior; its views then say so, and the server's gate
/// and fused position weigh them accordingly.
pub fn place(
    object: &DetectedObject,
    map_from_robot: &Isometry3<f64>,
    robot_from_camera: &Isometry3<f64>,
    config: &PlacementConfig,
    pose_covariance: Option<&Matrix3<f64>>,
) -> Placed {
    let map_from_camera = map_from_robot * robot_from_camera;
    let c = Point3::from(object.centre.unwrap_or(object.centroid));
    let p = map_from_camera * c;
    let z = object.centroid[2].abs();
    let sz = (config.depth_noise_coeff * z * z).max(config.min_sigma_m);
    let sl = (sz * 0.1).max(config.min_sigma_m);
    let r = map_from_camera.rotation.to_rotation_matrix();
    let cam_cov = Matrix3::from_diagonal(&Vector3::new(sl * sl, sl * sl, sz * sz));
    let mut cov = r.matrix() * cam_cov * r.matrix().transpose();
    let s2 = config.localisation_sigma_m * config.localisation_sigma_m;
    let yaw = config.localisation_yaw_sigma_deg.to_radians();
    let mut pose = Matrix3::from_diagonal(&Vector3::new(s2, s2, yaw * yaw));
    if let Some(pc) = pose_covariance.filter(|pc| pc.iter().all(|v| v.is_finite())) {
        pose += pc;
    }
    // Rows x, y of ∂p/∂(x, y, yaw); z does not move with a planar pose.
    let robot = map_from_robot.translation.vector;
    let (dx, dy) = (p.x - robot.x, p.y - robot.y);
    let j = Matrix3::new(1.0, 0.0, -dy, 0.0, 1.0, dx, 0.0, 0.0, 0.0);
    cov += j * pose * j.transpose();
    let axes = object.axes.map(|a| {
        let v = r * Vector3::from(a);
        [v.x, v.y, v.z]
    });
    Placed {
        position: [p.x, p.y, p.z],
        covariance: [0, 1, 2].map(|i| [0, 1, 2].map(|j| cov[(i, j)])),
        size: object.features.size,
        axes,
    }
}

/// Everything about a frame that is the same for each of its observations.
#[derive(Debug, Clone)]
pub struct FrameContext<'a> {
    /// The robot.
    pub robot_id: &'a str,
    /// The agent run (`Observation::session`; 0 offline).
    pub session: u32,
    /// Frame number.
    pub frame_seq: u64,
    /// Capture time (ns since the Unix epoch).
    pub stamp_ns: u64,
    /// The reported pose: x, y (m), yaw (rad).
    pub pose: [f64; 3],
    /// Class names of the model.
    pub classes: &'a [String],
    /// Classifier name.
    pub classifier: &'a str,
    /// Model id.
    pub model_id: &'a str,
}

/// The quaternion `[x, y, z, w]` of a rotation `yaw` about z.
pub fn yaw_quaternion(yaw: f64) -> [f64; 4] {
    [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()]
}

/// The `Observation` of object `index` of a frame, placed and classified: `scores[c]` and
/// `members[c]` are the classifier's score and candidate-set membership of `ctx.classes[c]`.
/// Candidates are sorted by score, descending; non-finite scores (an empty class) are left out.
pub fn observation(
    ctx: &FrameContext<'_>,
    index: u32,
    object: &DetectedObject,
    placed: &Placed,
    scores: &[f64],
    members: &[bool],
) -> Observation {
    let mut candidates: Vec<Candidate> = ctx
        .classes
        .iter()
        .zip(scores.iter().zip(members))
        .filter(|(_, (s, _))| s.is_finite())
        .map(|(class, (&score, &member))| Candidate {
            class: class.clone(),
            score,
            member,
        })
        .collect();
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.class.cmp(&b.class)));
    Observation {
        robot_id: ctx.robot_id.to_string(),
        session: ctx.session,
        frame_seq: ctx.frame_seq,
        object_index: index,
        stamp_ns: ctx.stamp_ns,
        robot_pose: Pose {
            position: [ctx.pose[0], ctx.pose[1], 0.0],
            orientation: yaw_quaternion(ctx.pose[2]),
        },
        position: placed.position,
        position_covariance: placed.covariance,
        size: placed.size,
        point_count: object.point_count as u64,
        features: object.feature_vector().to_vec(),
        candidates,
        classifier: ctx.classifier.to_string(),
        model_id: ctx.model_id.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Extrinsic;

    #[test]
    fn a_point_ahead_of_the_camera_lands_ahead_of_the_robot() {
        let e = Extrinsic {
            xyz: [0.0, 0.0, 0.35],
            rpy: [0.0, 0.0, 0.0],
        };
        let rc = e.robot_from_camera();
        // 2 m ahead along the optical axis (z), robot at (1, 1) facing +y.
        let m = map_from_robot(1.0, 1.0, std::f64::consts::FRAC_PI_2);
        let p = m * rc * Point3::new(0.0, 0.0, 2.0);
        assert!((p.x - 1.0).abs() < 1e-9 && (p.y - 3.0).abs() < 1e-9 && (p.z - 0.35).abs() < 1e-9);
        let q = yaw_quaternion(std::f64::consts::FRAC_PI_2);
        assert!((q[2] - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
    }

    fn object_at(z: f64) -> DetectedObject {
        let cloud = crate::PointCloud::unorganized(
            (0..50)
                .flat_map(|i| (0..50).map(move |j| [i as f32 * 0.004, j as f32 * 0.004, z as f32]))
                .collect(),
            vec![[200, 30, 30]; 2500],
        );
        let indices: Vec<u32> = (0..2500).collect();
        let f = crate::features::extract(&cloud, &indices).unwrap_or_else(|| panic!("features"));
        let a = f.axes;
        DetectedObject {
            point_count: f.point_count,
            centre: None,
            centroid: [f.centroid.x, f.centroid.y, f.centroid.z],
            axes: [0, 1, 2].map(|k| [a[(0, k)], a[(1, k)], a[(2, k)]]),
            features: f.features,
            indices,
        }
    }

    /// The visible half of an upright cylinder of radius `r` whose axis is at depth `depth`
    /// (camera frame: x across, y down, z ahead), sampled evenly across the image.
    fn cylinder_front(r: f64, depth: f64) -> crate::PointCloud {
        let mut xyz = Vec::new();
        for i in 0..=200 {
            let u = r * (i as f64 / 100.0 - 1.0);
            for j in 0..20 {
                let z = depth - (r * r - u * u).max(0.0).sqrt();
                xyz.push([u as f32, j as f32 * 0.02, z as f32]);
            }
        }
        let n = xyz.len();
        crate::PointCloud::unorganized(xyz, vec![[200, 30, 30]; n])
    }

    #[test]
    fn the_centre_of_a_cylinder_is_behind_its_visible_centroid() {
        let cloud = cylinder_front(0.2, 2.0);
        let indices: Vec<u32> = (0..cloud.len() as u32).collect();
        let f = crate::features::extract(&cloud, &indices).unwrap_or_else(|| panic!("features"));
        let centroid = [f.centroid.x, f.centroid.y, f.centroid.z];
        // The centroid of the visible half is π/4 · r in front of the axis (evenly sampled
        // across, as a camera does).
        assert!((2.0 - centroid[2] - 0.2 * std::f64::consts::FRAC_PI_4).abs() < 0.01);
        let c = visible_centre(&cloud, &indices, centroid, None);
        assert!((c[2] - 2.0).abs() < 0.015, "{c:?}");
        assert!(
            c[0].abs() < 1e-3 && (c[1] - centroid[1]).abs() < 1e-12,
            "{c:?}"
        );
        // Seen off-axis, it moves back along the line of sight, not along z.
        let shifted = crate::PointCloud::unorganized(
            cloud.xyz.iter().map(|p| [p[0] + 1.0, p[1], p[2]]).collect(),
            cloud.rgb.clone(),
        );
        let off = visible_centre(
            &shifted,
            &indices,
            [centroid[0] + 1.0, centroid[1], centroid[2]],
            None,
        );
        let (dx, dz) = (off[0] - (centroid[0] + 1.0), off[2] - centroid[2]);
        assert!(
            dx > 0.0 && dz > 0.0 && (dx / dz - 1.0 / centroid[2]).abs() < 0.01,
            "{off:?}"
        );
    }

    #[test]
    fn a_camera_looking_down_places_a_tall_object_on_the_floor_plane() {
        // An upright cylinder 1 m tall whose axis stands 2 m ahead, seen by a camera pitched
        // 15° down (as the robots' are): level frame x across, y down, z ahead.
        let (r, depth, tilt) = (0.2f64, 2.0f64, 15f64.to_radians());
        let (ys, zs) = (
            nalgebra::Vector3::new(0.0, tilt.cos(), -tilt.sin()),
            nalgebra::Vector3::new(0.0, tilt.sin(), tilt.cos()),
        );
        let to_camera = |p: nalgebra::Vector3<f64>| [p.x, p.dot(&ys), p.dot(&zs)];
        let mut xyz = Vec::new();
        for i in 0..=200 {
            let u = r * (f64::from(i) / 100.0 - 1.0);
            for j in 0..50 {
                let p = nalgebra::Vector3::new(
                    u,
                    f64::from(j) * 0.02 - 0.5,
                    depth - (r * r - u * u).max(0.0).sqrt(),
                );
                xyz.push(to_camera(p).map(|v| v as f32));
            }
        }
        let n = xyz.len();
        let cloud = crate::PointCloud::unorganized(xyz, vec![[200, 30, 30]; n]);
        let indices: Vec<u32> = (0..n as u32).collect();
        let f = crate::features::extract(&cloud, &indices).unwrap_or_else(|| panic!("features"));
        let centroid = [f.centroid.x, f.centroid.y, f.centroid.z];
        let up = to_camera(nalgebra::Vector3::new(0.0, -1.0, 0.0));
        // Back in the level frame: how far ahead the centre is placed.
        let forward = nalgebra::Vector3::from(to_camera(nalgebra::Vector3::new(0.0, 0.0, 1.0)));
        let ahead = |c: [f64; 3]| nalgebra::Vector3::from(c).dot(&forward);
        let level = visible_centre(&cloud, &indices, centroid, Some(up));
        assert!((ahead(level) - depth).abs() < 0.01, "{}", ahead(level));
        // In the camera's x–z plane, the cylinder's height leaks into its depth: its top is
        // nearer along the optical axis, and the centre comes out in front of the axis.
        let tilted = visible_centre(&cloud, &indices, centroid, None);
        assert!(ahead(tilted) < depth - 0.05, "{}", ahead(tilted));
        // The height is kept.
        let height = |c: [f64; 3]| nalgebra::Vector3::from(c).dot(&nalgebra::Vector3::from(up));
        assert!((height(level) - height(centroid)).abs() < 1e-9);
    }

    #[test]
    fn a_flat_face_moves_back_by_half_its_width_and_no_further() {
        // A 0.4 m wide face at 2 m, square to the camera: as deep as wide, the centre is 0.2 m
        // behind it. A single point or an empty list stays where it is.
        let o = object_at(2.0);
        let cloud = crate::PointCloud::unorganized(
            (0..50)
                .flat_map(|i| (0..50).map(move |j| [i as f32 * 0.008 - 0.2, j as f32 * 0.004, 2.0]))
                .collect(),
            vec![[200, 30, 30]; 2500],
        );
        let c = visible_centre(&cloud, &o.indices, [0.0, 0.1, 2.0], None);
        let w = 0.392 * (1.0 - 2.0 * EXTENT_QUANTILE);
        assert!((c[2] - 2.0 - w / 2.0).abs() < 0.01, "{c:?}");
        assert_eq!(
            visible_centre(&cloud, &[3], [0.0, 0.0, 2.0], None),
            [0.0, 0.0, 2.0]
        );
        assert_eq!(
            visible_centre(&cloud, &[], [0.1, 0.0, 2.0], None),
            [0.1, 0.0, 2.0]
        );
    }

    /// The robots' camera: 0.35 m up, 15° down.
    fn robot_camera() -> Isometry3<f64> {
        Extrinsic {
            xyz: [0.0, 0.0, 0.35],
            rpy: [0.0, 0.26, 0.0],
        }
        .robot_from_camera()
    }

    #[test]
    fn the_covariance_is_symmetric_positive_and_grows_with_range() {
        let rc = robot_camera();
        let m = map_from_robot(2.0, 1.0, 0.3);
        let c = PlacementConfig::default();
        let near = place(&object_at(1.0), &m, &rc, &c, None);
        let far = place(&object_at(4.0), &m, &rc, &c, None);
        for p in [&near, &far] {
            let cov = nalgebra::Matrix3::from_fn(|i, j| p.covariance[i][j]);
            assert!((cov - cov.transpose()).norm() < 1e-12);
            assert!(cov.symmetric_eigenvalues().iter().all(|&e| e > 0.0));
        }
        let trace = |p: &Placed| p.covariance[0][0] + p.covariance[1][1] + p.covariance[2][2];
        assert!(
            trace(&far) > 1.5 * trace(&near),
            "{} vs {}",
            trace(&far),
            trace(&near)
        );
        // At least the localisation's own variance on each horizontal axis.
        assert!(near.covariance[0][0] >= 0.05 * 0.05 && near.covariance[1][1] >= 0.05 * 0.05);
        assert!(
            near.size[0] >= 0.19 && near.size[0] <= 0.28,
            "{:?}",
            near.size
        );
    }

    #[test]
    fn a_pose_known_badly_along_a_corridor_widens_the_view_along_it() {
        // A robot at the origin looking along x, its correction known to 0.2 m along x and
        // 1 cm across (it has seen only the corridor's side walls), and to 2° in heading.
        let rc = robot_camera();
        let m = map_from_robot(0.0, 0.0, 0.0);
        let c = PlacementConfig::default();
        let o = object_at(3.0);
        let plain = place(&o, &m, &rc, &c, None);
        let sh = 2f64.to_radians();
        let pc = Matrix3::from_diagonal(&Vector3::new(0.04, 1e-4, sh * sh));
        let wide = place(&o, &m, &rc, &c, Some(&pc));
        assert_eq!(plain.position, wide.position);
        let r = plain.position[0].hypot(plain.position[1]);
        // Along the line of sight: the pose's 0.2 m. Across it: 1 cm and the 2° lever arm.
        let dx = wide.covariance[0][0] - plain.covariance[0][0];
        let dy = wide.covariance[1][1] - plain.covariance[1][1];
        assert!((dx - 0.04).abs() < 0.002, "{dx}");
        assert!((dy - (1e-4 + (r * sh).powi(2))).abs() < 0.002, "{dy}");
        assert_eq!(wide.covariance[2][2], plain.covariance[2][2]);
        let cov = Matrix3::from_fn(|i, j| wide.covariance[i][j]);
        assert!(cov.symmetric_eigenvalues().iter().all(|&e| e > 0.0));
    }
}
