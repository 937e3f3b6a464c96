//! Rigid transforms between the frames of `design.md` (REP-103/105): `base_link` (x forward,
//! y left, z up, origin on the floor) and the camera *optical* frame (x right, y down, z forward).
//!
//! An extrinsic is given, as ROS users write it, as the pose `x,y,z,roll,pitch,yaw` of the camera
//! *body* frame (x forward, y left, z up) in `base_link`; a positive pitch tilts the camera down.
//! [`robot_from_camera`] appends the fixed body-from-optical rotation, so the result maps
//! optical-frame points (what the sensor produces) into `base_link`.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use std::str::FromStr;

/// Camera mounting on the robot: position (m) and roll, pitch, yaw (rad) of the camera body frame
/// in `base_link`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Extrinsic {
    /// Position of the camera in `base_link`, metres.
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw (rad), applied as `Rz(yaw) · Ry(pitch) · Rx(roll)`.
    pub rpy: [f64; 3],
}

impl Extrinsic {
    /// The rotation from the optical frame (x right, y down, z forward) to the camera body frame
    /// (x forward, y left, z up).
    pub fn body_from_optical() -> Rotation3<f64> {
        // Columns are the optical axes expressed in the body frame.
        Rotation3::from_matrix_unchecked(Matrix3::new(
            0.0, 0.0, 1.0, //
            -1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0,
        ))
    }

    /// `robot_from_camera`: maps optical-frame points into `base_link`.
    pub fn robot_from_camera(&self) -> Isometry3<f64> {
        let [roll, pitch, yaw] = self.rpy;
        let body = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        let optical = UnitQuaternion::from_rotation_matrix(&Self::body_from_optical());
        Isometry3::from_parts(
            Translation3::new(self.xyz[0], self.xyz[1], self.xyz[2]),
            body * optical,
        )
    }
}

/// Error parsing an extrinsic string.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("extrinsic must be six comma-separated finite numbers x,y,z,roll,pitch,yaw (m, rad): {0}")]
pub struct ExtrinsicParseError(String);

impl FromStr for Extrinsic {
    type Err = ExtrinsicParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let values: Vec<f64> = s
            .split(',')
            .map(|t| t.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| ExtrinsicParseError(format!("{s:?}: {e}")))?;
        match values.as_slice() {
            [x, y, z, roll, pitch, yaw] if values.iter().all(|v| v.is_finite()) => Ok(Self {
                xyz: [*x, *y, *z],
                rpy: [*roll, *pitch, *yaw],
            }),
            _ => Err(ExtrinsicParseError(format!(
                "{s:?} has {} finite values",
                values.len()
            ))),
        }
    }
}

/// `robot_from_camera` for a camera `height_m` above the floor, tilted down by `tilt_rad`.
pub fn camera_on_mast(height_m: f64, tilt_rad: f64) -> Isometry3<f64> {
    Extrinsic {
        xyz: [0.0, 0.0, height_m],
        rpy: [0.0, tilt_rad, 0.0],
    }
    .robot_from_camera()
}

/// A unit normal and offset: the plane `n·p + d = 0`, signed distance `n·p + d`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plane {
    /// Unit normal.
    pub normal: [f64; 3],
    /// Offset: the signed distance of the origin.
    pub d: f64,
}

impl Plane {
    /// Signed distance of `p` from the plane.
    #[inline]
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        Vector3::from(self.normal).dot(p) + self.d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn optical_axis_points_forward_and_down_when_tilted() {
        let t = camera_on_mast(0.35, 15f64.to_radians());
        // A point 1 m along the optical axis: ahead of the robot and below the camera.
        let p = t * Point3::new(0.0, 0.0, 1.0);
        assert!((p.x - 15f64.to_radians().cos()).abs() < 1e-12);
        assert!((p.z - (0.35 - 15f64.to_radians().sin())).abs() < 1e-12);
        // Optical x (right) is -y in base_link; optical y (down) has a negative z.
        let right = t.rotation * Vector3::x();
        assert!((right.y + 1.0).abs() < 1e-12);
        assert!((t.rotation * Vector3::y()).z < 0.0);
    }

    #[test]
    fn parses_extrinsic() {
        let e: Extrinsic = "0.1, 0, 0.35, 0, 0.26, 0"
            .parse()
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(e.xyz, [0.1, 0.0, 0.35]);
        assert!("1,2,3".parse::<Extrinsic>().is_err());
        assert!("1,2,3,4,5,x".parse::<Extrinsic>().is_err());
        assert!("1,2,3,4,5,NaN".parse::<Extrinsic>().is_err());
    }
}
