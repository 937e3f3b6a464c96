//! A drifting localisation corrected against the floor plan's walls (issue #19, item 2). Pure.
//!
//! A SLAM's pose drifts slowly (the hard arena's: σ 0.15 m and 3°, over 40–90 s), and every
//! object the robot places lands off by as much plus the heading's lever arm. The server can
//! learn each robot's drift *relative* to the others' from the objects they share
//! (`cartomatic_fusion::drift`), but not the fleet's mean drift: with three robots that alone is
//! σ/√3 per axis, and it moves every object of the map. The walls do not move, and the camera
//! sees them in most frames: the points of a frame that are not floor and not an object, put
//! in `map` with the reported pose, should lie on the floor plan's wall faces. How far they
//! lie off measures the drift in absolute terms.
//!
//! Each frame, [`Relocaliser::correct`] finds the pose correction `x = (tx, ty, ψ)` (a rotation
//! `ψ` about the reported position, then a translation) that puts the frame's wall points on
//! the faces, by Gauss–Newton point-to-line least squares (each point against the nearest face
//! within `gate_m`, the faces and weights chosen again at each iteration, Huber weights), with a
//! prior: the previous frame's correction advanced as an Ornstein–Uhlenbeck process (mean 0,
//! stationary σ `position_sigma_m` and `heading_sigma_deg`, correlation time `correlation_s`),
//! the same model as the server's drift filter. A frame that sees one wall fixes the distance
//! to it and the heading; the prior keeps the direction along the wall where it was, until a
//! frame sees a wall across it.
//!
//! The points of one frame are not independent measurements (a wall's points share the
//! camera's calibration, and the segment's ends): their information is scaled as if the frame
//! had at most `effective_points` of them.
//!
//! This is our addition: the thesis's robots localise with a LIDAR against the arena's map and
//! are not corrected (§5.1); a robot that knows the floor plan can do the same with its camera.

use cartomatic_proto::floorplan::Wall;
use nalgebra::{Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// The `[relocalise]` table of the agent's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RelocaliseConfig {
    /// Stationary standard deviation of the localisation's drift per axis (m): the prior.
    pub position_sigma_m: f64,
    /// Stationary standard deviation of the heading's drift (deg).
    pub heading_sigma_deg: f64,
    /// Correlation time of the drift (s): how fast the prior forgets a correction.
    pub correlation_s: f64,
    /// A point farther than this from every wall face (after the current correction) is not a
    /// wall's (m).
    pub gate_m: f64,
    /// Standard deviation of one wall point off its face (m): depth noise and the wall's
    /// finish.
    pub point_sigma_m: f64,
    /// The points of a frame count as at most this many independent ones.
    pub effective_points: f64,
    /// Least wall points for a frame to measure anything.
    pub min_points: usize,
    /// Least extent along a face of the central 80 % of the points matched to it for the face
    /// to be used (m).
    /// What the floor plan does not have (an object too far or too sparse to be segmented, a
    /// chair's legs 5 m away) leaves a small patch of points in the height band; near a face
    /// across the robot's path it is matched to it and, being the only measure of that
    /// direction, moves the whole pose along it: on the hard arena (seed 36), a yellow chair
    /// 5 m off and 0.6 m before the far wall moved a robot 0.55 m along a corridor with σ 3 cm.
    /// Such leftovers are parts of objects (a chair's legs, a box's edge), narrower than 0.5 m.
    /// On the hard arena's frames (seeds 23–45, 3 robots, 5 Hz for 45 s, 15,594 frames), as
    /// many poses stay more than 0.25 m off (268 against 261 with every face used), but those
    /// of them beyond the correction's own covariance (χ²₃ 99 %) fall from 106 to 39: the rest
    /// the correction knows of, and its views carry it to the server (`placement::place`;
    /// `sim/tests/it/hard.rs`, `on_twenty_three_hard_arenas_the_relocaliser_knows_when_it_is_off`).
    pub min_face_span_m: f64,
    /// Height band above the floor of the points used (m): above the floor's noise and below
    /// the top of the walls.
    pub min_height_m: f64,
    /// See `min_height_m`.
    pub max_height_m: f64,
    /// Every `stride`-th column and row of the depth image is looked at.
    pub stride: usize,
}

impl Default for RelocaliseConfig {
    fn default() -> Self {
        Self {
            position_sigma_m: 0.15,
            heading_sigma_deg: 3.0,
            correlation_s: 20.0,
            gate_m: 0.35,
            point_sigma_m: 0.03,
            effective_points: 40.0,
            min_points: 100,
            min_face_span_m: 0.5,
            min_height_m: 0.15,
            max_height_m: 1.0,
            stride: 4,
        }
    }
}

/// A configuration value out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("relocalise.{key} = {value}: {rule}")]
pub struct RelocaliseConfigError {
    /// The key.
    pub key: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub rule: &'static str,
}

impl RelocaliseConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), RelocaliseConfigError> {
        for (key, value) in [
            ("position_sigma_m", self.position_sigma_m),
            ("heading_sigma_deg", self.heading_sigma_deg),
            ("correlation_s", self.correlation_s),
            ("gate_m", self.gate_m),
            ("point_sigma_m", self.point_sigma_m),
            ("effective_points", self.effective_points),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(RelocaliseConfigError {
                    key,
                    value,
                    rule: "must be a finite number > 0",
                });
            }
        }
        if !(self.min_height_m.is_finite()
            && self.max_height_m.is_finite()
            && self.min_height_m < self.max_height_m)
        {
            return Err(RelocaliseConfigError {
                key: "max_height_m",
                value: self.max_height_m,
                rule: "must be finite and above min_height_m",
            });
        }
        if !(self.min_face_span_m.is_finite() && self.min_face_span_m >= 0.0) {
            return Err(RelocaliseConfigError {
                key: "min_face_span_m",
                value: self.min_face_span_m,
                rule: "must be a finite number ≥ 0",
            });
        }
        if self.stride == 0 {
            return Err(RelocaliseConfigError {
                key: "stride",
                value: 0.0,
                rule: "must be ≥ 1",
            });
        }
        Ok(())
    }
}

/// A wall face: the points `p` with `n · p = d` between the ends.
#[derive(Debug, Clone, Copy)]
struct Face {
    a: Vector2<f64>,
    along: Vector2<f64>,
    length: f64,
    normal: Vector2<f64>,
    half_thickness: f64,
}

/// [`Relocaliser::correct`]'s buffers, kept from frame to frame. Per face: where along it its
/// points lie, so that a face is used only when the central 80 % of them span
/// `min_face_span_m` (a few points of the next wall in its corner do not stretch a patch).
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// Each matched point: its face, its distance to it, its Jacobian.
    matches: Vec<(usize, f64, Vector3<f64>)>,
    /// Per face, its points' positions along it.
    along: Vec<Vec<f64>>,
    /// Per face, whether they span `min_face_span_m`.
    wide: Vec<bool>,
}

/// What one frame's wall points said.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Fix {
    /// Points within the gate of a face at the last iteration.
    pub points: usize,
    /// The correction after this frame: (tx, ty) m, ψ rad.
    pub correction: [f64; 3],
    /// Its standard deviations.
    pub sigma: [f64; 3],
}

/// The correction of one robot's localisation, frame after frame.
#[derive(Debug, Clone)]
pub struct Relocaliser {
    config: RelocaliseConfig,
    faces: Vec<Face>,
    mean: Vector3<f64>,
    cov: Matrix3<f64>,
    stamp_s: Option<f64>,
    object_mask: Vec<bool>,
    scratch: Scratch,
    /// Frames with enough wall points to measure.
    pub frames_fixed: u64,
    /// Frames without.
    pub frames_unfixed: u64,
}

impl Relocaliser {
    /// A relocaliser on these walls (segments shorter than 1 cm are dropped).
    pub fn new(config: RelocaliseConfig, walls: &[Wall]) -> Self {
        let faces = walls
            .iter()
            .filter_map(|w| {
                let a = Vector2::from(w.from);
                let d = Vector2::from(w.to) - a;
                let length = d.norm();
                (length >= 0.01 && length.is_finite()).then(|| {
                    let along = d / length;
                    Face {
                        a,
                        along,
                        length,
                        normal: Vector2::new(-along.y, along.x),
                        half_thickness: w.thickness.max(0.0) / 2.0,
                    }
                })
            })
            .collect();
        let cov = stationary(&config);
        Self {
            config,
            faces,
            mean: Vector3::zeros(),
            cov,
            stamp_s: None,
            object_mask: Vec::new(),
            scratch: Scratch::default(),
            frames_fixed: 0,
            frames_unfixed: 0,
        }
    }

    /// The current correction (tx, ty in m, ψ in rad).
    pub fn correction(&self) -> [f64; 3] {
        self.mean.into()
    }

    /// The covariance of [`Relocaliser::correction`] (m², rad²): how well the walls seen so
    /// far fix each axis, the drift's prior where they have not.
    pub fn covariance(&self) -> Matrix3<f64> {
        self.cov
    }

    /// The corrected pose `[x, y, yaw]` of a reported one.
    pub fn apply(&self, pose: [f64; 3]) -> [f64; 3] {
        [
            pose[0] + self.mean.x,
            pose[1] + self.mean.y,
            pose[2] + self.mean.z,
        ]
    }

    /// Advances the correction to `stamp_s` and corrects it with the wall points `points`
    /// (`map` x, y as the reported pose `pose` = `[x, y, yaw]` put them); returns what the
    /// frame said. The corrected pose is then [`Relocaliser::apply`]`(pose)`.
    pub fn correct(&mut self, stamp_s: f64, pose: [f64; 3], points: &[[f64; 2]]) -> Fix {
        self.predict(stamp_s);
        let o = Vector2::new(pose[0], pose[1]);
        let prior_mean = self.mean;
        let prior_info = self.cov.try_inverse().unwrap_or_else(Matrix3::identity);
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.along.resize_with(self.faces.len(), Vec::new);
        scratch.wide.resize(self.faces.len(), false);
        let Scratch {
            matches,
            along,
            wide,
        } = &mut scratch;
        let c = &self.config;
        let w_point = 1.0 / (c.point_sigma_m * c.point_sigma_m);
        let huber = 2.0 * c.point_sigma_m;
        let mut x = prior_mean;
        let mut used = 0;
        let mut info = prior_info;
        for _ in 0..5 {
            let (rot_c, rot_s) = (x.z.cos(), x.z.sin());
            let origin = o + Vector2::new(x.x, x.y);
            let mut h = Matrix3::zeros();
            let mut g = Vector3::zeros();
            used = 0;
            matches.clear();
            along.iter_mut().for_each(Vec::clear);
            for p in points {
                let rel = Vector2::new(p[0] - o.x, p[1] - o.y);
                let q = origin
                    + Vector2::new(rot_c * rel.x - rot_s * rel.y, rot_s * rel.x + rot_c * rel.y);
                let Some((face, normal, r, s)) = self.nearest_face(q, origin) else {
                    continue;
                };
                // ∂q/∂(tx, ty) = I, ∂q/∂ψ = J (q − origin), J the quarter turn.
                let lever = q - origin;
                let jac = Vector3::new(
                    normal.x,
                    normal.y,
                    normal.dot(&Vector2::new(-lever.y, lever.x)),
                );
                along[face].push(s);
                matches.push((face, r, jac));
            }
            for (w, s) in wide.iter_mut().zip(along.iter_mut()) {
                *w = central_span(s) >= c.min_face_span_m;
            }
            for &(face, r, jac) in matches.iter() {
                if !wide[face] {
                    continue;
                }
                let w = if r.abs() <= huber {
                    1.0
                } else {
                    huber / r.abs()
                };
                h += jac * jac.transpose() * w;
                g += jac * (w * r);
                used += 1;
            }
            if used < c.min_points {
                break;
            }
            let scale = w_point * (c.effective_points / used as f64).min(1.0);
            info = prior_info + h * scale;
            let rhs = prior_info * (x - prior_mean) + g * scale;
            let Some(step) = info.try_inverse().map(|i| i * rhs) else {
                break;
            };
            x -= step;
            if step.norm() < 1e-5 {
                break;
            }
        }
        if used >= c.min_points {
            if let Some(cov) = info.try_inverse() {
                self.mean = x;
                self.cov = (cov + cov.transpose()) / 2.0;
                self.frames_fixed += 1;
            } else {
                self.frames_unfixed += 1;
            }
        } else {
            self.frames_unfixed += 1;
        }
        self.scratch = scratch;
        Fix {
            points: used,
            correction: self.mean.into(),
            sigma: [0, 1, 2].map(|k| self.cov[(k, k)].max(0.0).sqrt()),
        }
    }

    /// The points of `cloud` (camera frame) that may be a wall's, in `map` as the reported
    /// `pose` puts them: every `stride`-th column and row, finite, in the height band above
    /// the floor (`base_link` z through `robot_from_camera`), and in none of `objects`.
    pub fn wall_points(
        &mut self,
        cloud: &crate::PointCloud,
        objects: &[crate::DetectedObject],
        robot_from_camera: &nalgebra::Isometry3<f64>,
        pose: [f64; 3],
    ) -> Vec<[f64; 2]> {
        let n = cloud.xyz.len();
        self.object_mask.clear();
        self.object_mask.resize(n, false);
        for &i in objects.iter().flat_map(|o| o.indices.iter()) {
            if let Some(m) = self.object_mask.get_mut(i as usize) {
                *m = true;
            }
        }
        let c = &self.config;
        let (width, stride) = (cloud.width.max(1), c.stride.max(1));
        let (cos, sin) = (pose[2].cos(), pose[2].sin());
        let mut out = Vec::new();
        for row in (0..cloud.height.max(1)).step_by(stride) {
            for col in (0..width).step_by(stride) {
                let i = row * width + col;
                let (Some(p), Some(false)) = (cloud.xyz.get(i), self.object_mask.get(i).copied())
                else {
                    continue;
                };
                if !crate::cloud::is_finite(p) {
                    continue;
                }
                let b = robot_from_camera
                    * nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                if b.z < c.min_height_m || b.z > c.max_height_m {
                    continue;
                }
                out.push([
                    pose[0] + cos * b.x - sin * b.y,
                    pose[1] + sin * b.x + cos * b.y,
                ]);
            }
        }
        out
    }

    /// The nearest face to `q` seen from `origin` (the face on the robot's side of its wall)
    /// within the gate: its index, its normal pointing to the robot, `q`'s signed distance to
    /// it and `q`'s position along it.
    fn nearest_face(
        &self,
        q: Vector2<f64>,
        origin: Vector2<f64>,
    ) -> Option<(usize, Vector2<f64>, f64, f64)> {
        let gate = self.config.gate_m;
        let mut best: Option<(usize, Vector2<f64>, f64, f64)> = None;
        for (k, f) in self.faces.iter().enumerate() {
            let s = (q - f.a).dot(&f.along);
            if s < -gate || s > f.length + gate {
                continue;
            }
            let side = (origin - f.a).dot(&f.normal);
            let normal = if side >= 0.0 { f.normal } else { -f.normal };
            let r = (q - f.a).dot(&normal) - f.half_thickness;
            if r.abs() < gate && best.is_none_or(|(_, _, b, _)| r.abs() < b.abs()) {
                best = Some((k, normal, r, s));
            }
        }
        best
    }

    /// The Ornstein–Uhlenbeck step from the last stamp to `stamp_s`.
    fn predict(&mut self, stamp_s: f64) {
        if let Some(t0) = self.stamp_s {
            let dt = (stamp_s - t0).max(0.0);
            let phi = (-dt / self.config.correlation_s).exp();
            self.mean *= phi;
            self.cov = self.cov * (phi * phi) + stationary(&self.config) * (1.0 - phi * phi);
        }
        self.stamp_s = Some(self.stamp_s.map_or(stamp_s, |t| t.max(stamp_s)));
    }
}

/// The extent of the central 80 % of `s` (0 for fewer than 2 values); reorders `s`.
fn central_span(s: &mut [f64]) -> f64 {
    let n = s.len();
    if n < 2 {
        return 0.0;
    }
    let (lo, hi) = (n / 10, n - 1 - n / 10);
    let (_, &mut a, _) = s.select_nth_unstable_by(lo, f64::total_cmp);
    let (_, &mut b, _) = s.select_nth_unstable_by(hi, f64::total_cmp);
    b - a
}

fn stationary(c: &RelocaliseConfig) -> Matrix3<f64> {
    let p = c.position_sigma_m * c.position_sigma_m;
    Matrix3::from_diagonal(&Vector3::new(
        p,
        p,
        c.heading_sigma_deg.to_radians().powi(2),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6 m × 4 m room of 0.1 m walls.
    fn room() -> Vec<Wall> {
        let c = [[0.0, 0.0], [6.0, 0.0], [6.0, 4.0], [0.0, 4.0]];
        (0..4)
            .map(|k| Wall {
                from: c[k],
                to: c[(k + 1) % 4],
                thickness: 0.1,
            })
            .collect()
    }

    /// The inner wall faces seen from the true pose `(x, y, yaw)` in a 100° field of view,
    /// as a pose `drift` off reports them (points every 2 cm), plus `clutter` points.
    fn frame(truth: [f64; 3], drift: [f64; 3], clutter: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let faces: [([f64; 2], [f64; 2]); 4] = [
            ([0.05, 0.05], [5.95, 0.05]),
            ([5.95, 0.05], [5.95, 3.95]),
            ([5.95, 3.95], [0.05, 3.95]),
            ([0.05, 3.95], [0.05, 0.05]),
        ];
        let mut true_points = Vec::new();
        for (a, b) in faces {
            let n = f64::hypot(b[0] - a[0], b[1] - a[1]) / 0.02;
            for i in 0..n as usize {
                let s = i as f64 / n;
                let p = [a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s];
                let bearing = (p[1] - truth[1]).atan2(p[0] - truth[0]) - truth[2];
                let bearing = (bearing + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                if bearing.abs() < 50f64.to_radians() {
                    true_points.push(p);
                }
            }
        }
        true_points.extend_from_slice(clutter);
        // Reported = true + drift: a point at robot-frame v lands at reported ⊕ v.
        let reported = [
            truth[0] + drift[0],
            truth[1] + drift[1],
            truth[2] + drift[2],
        ];
        true_points
            .iter()
            .map(|p| {
                let (dx, dy) = (p[0] - truth[0], p[1] - truth[1]);
                let (c, s) = (drift[2].cos(), drift[2].sin());
                [reported[0] + c * dx - s * dy, reported[1] + s * dx + c * dy]
            })
            .collect()
    }

    fn error(r: &Relocaliser, truth: [f64; 3], drift: [f64; 3]) -> (f64, f64) {
        let reported = [
            truth[0] + drift[0],
            truth[1] + drift[1],
            truth[2] + drift[2],
        ];
        let p = r.apply(reported);
        (
            (p[0] - truth[0]).hypot(p[1] - truth[1]),
            (p[2] - truth[2]).abs(),
        )
    }

    #[test]
    fn a_corner_in_view_recovers_the_drift() {
        // Looking at the corner (6, 4): two walls, so both axes and the heading.
        let truth = [3.0, 1.5, 0.7];
        let drift = [0.2, -0.15, 3f64.to_radians()];
        let mut r = Relocaliser::new(RelocaliseConfig::default(), &room());
        let before = error(&r, truth, drift);
        for k in 0..5 {
            let pts = frame(truth, drift, &[]);
            let fix = r.correct(
                k as f64 * 0.2,
                [
                    truth[0] + drift[0],
                    truth[1] + drift[1],
                    truth[2] + drift[2],
                ],
                &pts,
            );
            assert!(fix.points > 100, "{fix:?}");
        }
        let after = error(&r, truth, drift);
        assert!(before.0 > 0.24 && after.0 < 0.02, "{before:?} → {after:?}");
        assert!(after.1 < 0.2f64.to_radians(), "{before:?} → {after:?}");
    }

    #[test]
    fn one_wall_fixes_its_distance_and_the_heading_and_leaves_the_rest_to_the_prior() {
        // Facing the east wall only (x = 5.95) from the middle of the room.
        let truth = [3.0, 2.0, 0.0];
        let drift = [0.2, 0.2, 0.0];
        let cfg = RelocaliseConfig {
            gate_m: 0.5,
            ..RelocaliseConfig::default()
        };
        let mut r = Relocaliser::new(cfg, &room());
        let reported = [truth[0] + drift[0], truth[1] + drift[1], truth[2]];
        let pts: Vec<[f64; 2]> = frame(truth, drift, &[])
            .into_iter()
            .filter(|p| p[0] > 5.5 && (0.5..3.5).contains(&p[1]))
            .collect();
        let fix = r.correct(0.0, reported, &pts);
        let c = r.correction();
        assert!((c[0] + 0.2).abs() < 0.01, "{fix:?}");
        assert!(c[1].abs() < 0.03, "along the wall the prior holds: {fix:?}");
        assert!(fix.sigma[1] > 10.0 * fix.sigma[0], "{fix:?}");
    }

    #[test]
    fn a_patch_of_clutter_before_a_wall_across_the_way_does_not_move_the_pose_along_it() {
        // Looking down the room (−x) along the south wall, which fixes y and the heading. The
        // only points near a face across the way are a 0.3 m patch 0.35 m before the west
        // wall: a chair too far off to be segmented (hard arena, seed 36).
        let truth = [4.0, 1.0, std::f64::consts::PI];
        let drift = [-0.2, 0.0, 0.0];
        let reported = [truth[0] + drift[0], truth[1], truth[2]];
        let clutter: Vec<[f64; 2]> = (0..30).map(|i| [0.4, 1.0 + 0.01 * i as f64]).collect();
        let pts: Vec<[f64; 2]> = frame(truth, drift, &clutter)
            .into_iter()
            .filter(|p| p[1] < 0.3 || (p[0] > 0.0 && p[0] < 1.0 && p[1] > 0.5))
            .collect();
        let fix_with = |min_face_span_m: f64| {
            let cfg = RelocaliseConfig {
                min_face_span_m,
                ..RelocaliseConfig::default()
            };
            let mut r = Relocaliser::new(cfg, &room());
            r.correct(0.0, reported, &pts)
        };
        let fix = fix_with(RelocaliseConfig::default().min_face_span_m);
        assert!(fix.correction[0].abs() < 0.02, "{fix:?}");
        assert!(fix.sigma[0] > 0.1, "x is as unknown as before: {fix:?}");
        assert!(fix.sigma[1] < 0.03, "the south wall fixes y: {fix:?}");
        // Taken for the west wall, the patch would move the pose 0.15 m the wrong way, sure of
        // it to a centimetre.
        let fooled = fix_with(0.0);
        assert!(fooled.correction[0] < -0.1, "{fooled:?}");
        assert!(fooled.sigma[0] < 0.03, "{fooled:?}");
    }

    #[test]
    fn points_off_every_wall_and_too_few_points_change_nothing() {
        let truth = [3.0, 1.5, 0.7];
        let drift = [0.1, 0.0, 0.0];
        let reported = [truth[0] + drift[0], truth[1] + drift[1], truth[2]];
        // An object in the middle of the room: no face within the gate.
        let object: Vec<[f64; 2]> = (0..400)
            .map(|i| [3.5 + 0.001 * i as f64, 2.2 + 0.0005 * i as f64])
            .collect();
        let mut r = Relocaliser::new(RelocaliseConfig::default(), &room());
        let fix = r.correct(0.0, reported, &object);
        assert_eq!((fix.points, r.correction()), (0, [0.0; 3]));
        assert_eq!((r.frames_fixed, r.frames_unfixed), (0, 1));
        // The same object beside the walls does not pull the fix off.
        let mut r = Relocaliser::new(RelocaliseConfig::default(), &room());
        let pts = frame(truth, drift, &object);
        r.correct(0.0, reported, &pts);
        let after = error(&r, truth, drift);
        assert!(after.0 < 0.02, "{after:?}");
    }

    #[test]
    fn without_walls_in_view_the_correction_decays_to_zero() {
        let truth = [3.0, 1.5, 0.7];
        let drift = [0.2, -0.15, 0.0];
        let reported = [truth[0] + drift[0], truth[1] + drift[1], truth[2]];
        let mut r = Relocaliser::new(RelocaliseConfig::default(), &room());
        r.correct(0.0, reported, &frame(truth, drift, &[]));
        let c0 = r.correction();
        r.correct(20.0, reported, &[]);
        let c1 = r.correction();
        let e = (-1.0f64).exp();
        assert!((c1[0] - c0[0] * e).abs() < 1e-9 && (c1[1] - c0[1] * e).abs() < 1e-9);
    }

    #[test]
    fn bad_settings_are_refused() {
        let d = RelocaliseConfig::default;
        assert!(d().validate().is_ok());
        let cases = [
            (
                RelocaliseConfig {
                    gate_m: f64::NAN,
                    ..d()
                },
                "gate_m",
            ),
            (
                RelocaliseConfig {
                    point_sigma_m: 0.0,
                    ..d()
                },
                "point_sigma_m",
            ),
            (
                RelocaliseConfig {
                    max_height_m: 0.1,
                    ..d()
                },
                "max_height_m",
            ),
            (
                RelocaliseConfig {
                    min_face_span_m: -0.1,
                    ..d()
                },
                "min_face_span_m",
            ),
            (RelocaliseConfig { stride: 0, ..d() }, "stride"),
        ];
        for (c, key) in cases {
            assert_eq!(c.validate().map_err(|e| e.key), Err(key));
        }
    }
}
