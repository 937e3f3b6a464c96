//! Floor removal (thesis §2.1): the points of the support surface, and everything beneath it,
//! are dropped before segmentation so that objects standing on the floor fall apart.
//!
//! Two modes:
//! - *Calibrated* (the thesis's own): with the `robot_from_camera` extrinsic, a point is floor when
//!   its height in `base_link` is below a threshold (2.5 cm in §2.1).
//! - *Auto*, for clouds with no extrinsic (the PCL test scenes, a camera being calibrated): the
//!   dominant *support* plane is found by seeded RANSAC on a random sample of the points, then
//!   refitted by least squares on all its inliers; its inliers and everything beneath it are
//!   dropped. The plane implies the camera height and tilt, which are reported so a user can
//!   check or derive an extrinsic from them.
//!
//! Both modes reduce to one test, `n·p + d < threshold`, with the plane `n·p + d = 0` expressed
//! in the camera frame and `n` pointing up (towards the camera): calibrated mode takes the plane
//! `z = 0` of `base_link` through the extrinsic.

use crate::cloud::{PointCloud, is_finite};
use crate::geometry::Plane;
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// How the floor is found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FloorMode {
    /// Height in `base_link` through this `robot_from_camera` transform.
    Calibrated(Isometry3<f64>),
    /// Dominant support plane by RANSAC.
    Auto,
    /// Keep every finite point (clouds already segmented, tests).
    Disabled,
}

/// Floor-removal parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FloorConfig {
    /// Calibrated mode: points lower than this in `base_link` are floor (thesis §2.1: 2.5 cm).
    pub height_threshold_m: f64,
    /// Auto mode: distance from the plane within which a point is an inlier.
    pub inlier_threshold_m: f64,
    /// Auto mode: most RANSAC hypotheses.
    pub ransac_iterations: usize,
    /// Auto mode: RANSAC stops once it has drawn, with this probability, at least one all-inlier
    /// triple for the best plane so far (the standard adaptive stopping rule,
    /// `N = ln(1 − p) / ln(1 − ε³)` for inlier fraction ε).
    pub ransac_confidence: f64,
    /// Auto mode: hypotheses are scored on this many randomly drawn finite points, not on the
    /// whole frame; the winner is then refitted on all points. 2 048 points estimate an inlier
    /// fraction to about ±1 %, which is plenty to rank planes and keeps auto mode well under a
    /// millisecond.
    pub ransac_sample: usize,
    /// Auto mode: a support plane's upward normal is at most this far (degrees) from the camera's
    /// up direction (optical −y). Rejects walls; allows a camera tilted down by up to this angle.
    pub max_tilt_deg: f64,
    /// Auto mode: below this fraction of the finite points, no plane is reported as the floor.
    pub min_inlier_fraction: f64,
    /// Auto mode: RANSAC seed (deterministic results).
    pub seed: u64,
    /// Points deeper than this (m, along the optical axis: a depth camera's range is its z, as
    /// in the Kinect's 0.5 to 4.5 m working range) are treated as missing: beyond it depth noise
    /// exceeds the segmentation gap and far surfaces crumble into fragments that cost time and
    /// mean nothing. 0 disables the limit.
    pub max_range_m: f64,
    /// Give back to each object the removed points of its base: points within the floor band
    /// but clearly above the floor's noise, connected to the object within the gap. Organized
    /// clouds only. Without it every object loses its lowest 2 cm.
    pub restore_bases: bool,
    /// A removed point is clearly above the floor when its height exceeds this and
    /// `base_noise_sigmas` depth standard deviations (σ_z = 1.4·10⁻³·z² m for a Kinect, Khoshelham
    /// & Elberink 2012), so the band gives nothing back where the floor itself is that noisy.
    pub base_min_height_m: f64,
    /// See `base_min_height_m`.
    pub base_noise_sigmas: f64,
}

impl Default for FloorConfig {
    fn default() -> Self {
        Self {
            height_threshold_m: 0.025,
            inlier_threshold_m: 0.02,
            ransac_iterations: 200,
            ransac_confidence: 0.999,
            ransac_sample: 2048,
            max_tilt_deg: 50.0,
            min_inlier_fraction: 0.02,
            seed: 0,
            max_range_m: 4.5,
            restore_bases: true,
            base_min_height_m: 0.005,
            base_noise_sigmas: 3.0,
        }
    }
}

/// What floor removal found.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FloorResult {
    /// `calibrated`, `auto` or `disabled`.
    pub mode: String,
    /// The floor plane in the camera frame, normal pointing up; `None` if none was found.
    pub plane: Option<Plane>,
    /// Height of the camera above the plane (m).
    pub camera_height_m: Option<f64>,
    /// Angle of the optical axis below the plane's horizontal (rad; positive looks down).
    pub camera_tilt_rad: Option<f64>,
    /// Points removed as floor or beneath it.
    pub removed: usize,
    /// Finite points above the floor but beyond `max_range_m`, dropped.
    pub out_of_range: usize,
    /// Finite points that remain.
    pub kept: usize,
}

/// Marks in `keep` the finite points that are not floor; returns what was found.
///
/// `keep` is resized to the cloud; reusing it across frames avoids an allocation per frame.
pub fn remove_floor(
    cloud: &PointCloud,
    mode: &FloorMode,
    config: &FloorConfig,
    keep: &mut Vec<bool>,
) -> FloorResult {
    let mut classes = Vec::new();
    remove_floor_with_bases(cloud, mode, config, keep, &mut classes)
}

/// The per-point pass of floor removal: `keep` for points at or above `t` from the plane
/// `n·p + d` and within range, and a [`class`] for the others. Branch-free so it vectorises;
/// compiled also for AVX2 and AVX-512, chosen at run time.
#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512vl+avx2+avx+fma",
    "x86_64+avx2+avx+fma",
))]
#[allow(unsafe_code)]
fn classify_points(
    xyz: &[[f32; 3]],
    plane: [f32; 4],
    t: f32,
    max_z: f32,
    bases: bool,
    min_h: f32,
    sigma_coeff: f32,
    keep: &mut [bool],
    base: &mut [u8],
) {
    let [nx, ny, nz, d] = plane;
    for ((k, c), p) in keep.iter_mut().zip(base.iter_mut()).zip(xyz) {
        let s = nx * p[0] + ny * p[1] + nz * p[2] + d;
        let near = p[2] <= max_z;
        let above = s >= t;
        let is_base = bases & (s > min_h) & (s > sigma_coeff * p[2] * p[2]);
        *k = above & near;
        // The three cases are disjoint: arithmetic instead of branches.
        *c = u8::from(above & !near) * class::FAR
            + u8::from(s < t) * (class::FLOOR + u8::from(is_base) * (class::BASE - class::FLOOR));
    }
}

/// How many items satisfy `pred`, counted in byte lanes over blocks of 255 so the loop
/// vectorises: ten times faster than `filter().count()` on the per-pixel masks.
fn count_where<T>(items: &[T], pred: impl Fn(&T) -> bool) -> usize {
    let mut total = 0usize;
    for block in items.chunks(255) {
        let mut acc = 0u8;
        for x in block {
            acc += u8::from(pred(x));
        }
        total += acc as usize;
    }
    total
}

/// Classes of the points that [`remove_floor_with_bases`] does not keep.
pub mod class {
    /// Kept, or missing.
    pub const NONE: u8 = 0;
    /// Floor, or beneath it.
    pub const FLOOR: u8 = 1;
    /// Floor band, but high enough above the floor's noise to be an object's base
    /// ([`super::FloorConfig::restore_bases`]).
    pub const BASE: u8 = 2;
    /// Beyond `max_range_m`.
    pub const FAR: u8 = 3;
}

/// [`remove_floor`] that also classes in `base` the points it does not keep ([`class`]):
/// floor, the possible bases of objects (when [`FloorConfig::restore_bases`] is on and the cloud is
/// organized), and points out of range. `base` is left empty when no plane was found.
pub fn remove_floor_with_bases(
    cloud: &PointCloud,
    mode: &FloorMode,
    config: &FloorConfig,
    keep: &mut Vec<bool>,
    base: &mut Vec<u8>,
) -> FloorResult {
    keep.clear();
    base.clear();
    let (mode_name, plane, threshold) = match mode {
        FloorMode::Disabled => ("disabled", None, 0.0),
        FloorMode::Calibrated(robot_from_camera) => {
            // Height in base_link: z of R·p + t, i.e. (third row of R)·p + t_z.
            let r = robot_from_camera.rotation.to_rotation_matrix();
            let n = r.matrix().row(2).transpose();
            let plane = Plane {
                normal: [n.x, n.y, n.z],
                d: robot_from_camera.translation.z,
            };
            ("calibrated", Some(plane), config.height_threshold_m)
        }
        FloorMode::Auto => (
            "auto",
            fit_support_plane(cloud, config),
            config.inlier_threshold_m,
        ),
    };
    let mut kept = 0;
    let mut removed = 0;
    let mut out_of_range = 0;
    let max_z = if config.max_range_m > 0.0 {
        config.max_range_m as f32
    } else {
        f32::INFINITY
    };
    match plane {
        Some(plane) => {
            let n = [
                plane.normal[0] as f32,
                plane.normal[1] as f32,
                plane.normal[2] as f32,
            ];
            let d = plane.d as f32;
            let t = threshold as f32;
            let bases = config.restore_bases && cloud.is_organized();
            let min_h = config.base_min_height_m as f32;
            let sigma_coeff = (config.base_noise_sigmas * 1.4e-3) as f32;
            // Branch-free and without counters, so the loop vectorises (counting inside it makes
            // it three times slower); the counts come after, from the masks. NaN compares false:
            // a missing point is neither kept nor classed.
            keep.resize(cloud.len(), false);
            base.resize(cloud.len(), class::NONE);
            classify_points(
                &cloud.xyz,
                [n[0], n[1], n[2], d],
                t,
                max_z,
                bases,
                min_h,
                sigma_coeff,
                keep,
                base,
            );
            kept = count_where(keep, |&k| k);
            out_of_range = count_where(base, |&c| c == class::FAR);
            removed = count_where(base, |&c| c == class::FLOOR)
                + count_where(base, |&c| c == class::BASE);
        }
        None => {
            keep.resize(cloud.len(), false);
            for (k, p) in keep.iter_mut().zip(&cloud.xyz) {
                if is_finite(p) {
                    *k = p[2] <= max_z;
                    kept += usize::from(*k);
                    out_of_range += usize::from(!*k);
                }
            }
        }
    }
    let (camera_height_m, camera_tilt_rad) = match plane {
        Some(p) => (Some(p.d), Some((-p.normal[2]).clamp(-1.0, 1.0).asin())),
        None => (None, None),
    };
    FloorResult {
        mode: mode_name.to_owned(),
        plane,
        camera_height_m,
        camera_tilt_rad,
        removed,
        out_of_range,
        kept,
    }
}

/// Reusable buffers of [`restore_bases`].
#[derive(Debug, Default)]
pub struct BaseScratch {
    /// Per pixel `stamp << 16 | object`: a pixel is owned only if its stamp is this call's, so
    /// the 1.2 MB array needs no clearing between frames.
    owner: Vec<u32>,
    stamp: u32,
    queue: std::collections::VecDeque<(u32, u32)>,
    added: Vec<Vec<u32>>,
}

/// Gives each object the base points (class [`class::BASE`]) connected to it through base points within
/// `gap_m` on the pixel grid, breadth-first from all objects at once so a base point goes to the
/// nearest object. A base continues an object's sides *downwards*: a point is taken only if it
/// lies within `gap_m`, measured along the floor plane, of the object pixel its chain grew from,
/// so a flat object lying in the band next to an object is not swallowed by it. Each index list
/// stays ascending. Organized clouds only; others are unchanged.
pub fn restore_bases(
    cloud: &PointCloud,
    classes: &[u8],
    plane: &Plane,
    gap_m: f64,
    objects: &mut [Vec<u32>],
    s: &mut BaseScratch,
) {
    // Object numbers must fit the low 16 bits of the owner stamp.
    if !cloud.is_organized()
        || classes.len() != cloud.len()
        || objects.is_empty()
        || objects.len() >= 0xffff
    {
        return;
    }
    let base = |i: usize| classes[i] == class::BASE;
    let (w, h) = (cloud.width, cloud.height);
    const NONE: u32 = u32::MAX;
    // A new stamp per call; on wrap-around (every 65 535 frames) or a new image size, clear.
    s.stamp = (s.stamp + 1) & 0xffff;
    if s.stamp == 0 || s.owner.len() != w * h {
        s.owner.clear();
        s.owner.resize(w * h, 0);
        s.stamp = 1;
    }
    let stamp = s.stamp << 16;
    let owner_of = |owner: &[u32], i: usize| {
        let o = owner[i];
        if o & 0xffff_0000 == stamp {
            o & 0xffff
        } else {
            NONE
        }
    };
    // The queue holds (pixel, object pixel its chain started from).
    s.queue.clear();
    s.added.iter_mut().for_each(Vec::clear);
    s.added.resize(objects.len(), Vec::new());
    for (k, obj) in objects.iter().enumerate() {
        for &i in obj {
            if let Some(o) = s.owner.get_mut(i as usize) {
                *o = stamp | k as u32;
            }
        }
    }
    let neighbours = |i: usize| crate::segment::neighbours8(i, w, h);
    let g2 = (gap_m * gap_m) as f32;
    let n = plane.normal.map(|c| c as f32);
    let xyz = &cloud.xyz;
    let horizontal2 = |a: &[f32; 3], b: &[f32; 3]| {
        let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let along = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] - along * along).max(0.0)
    };
    // First ring: each base pixel next to an object pixel within the gap joins the nearest such
    // pixel's object, and that pixel seeds its chain. The class bytes are scanned 64 at a time
    // with a branch-free test, and only blocks that hold a base pixel are visited one by one.
    for (block_index, block) in classes[..w * h].chunks(64).enumerate() {
        if block
            .iter()
            .fold(0u8, |any, &c| any | u8::from(c == class::BASE))
            == 0
        {
            continue;
        }
        for (offset, &c) in block.iter().enumerate() {
            if c != class::BASE {
                continue;
            }
            let i = block_index * 64 + offset;
            let mut nearest: Option<(f32, usize)> = None;
            for j in neighbours(i) {
                if base(j) || owner_of(&s.owner, j) == NONE {
                    continue;
                }
                let d2 = crate::segment::dist2(&xyz[i], &xyz[j]);
                if d2 <= g2 && nearest.is_none_or(|(best, _)| d2 < best) {
                    nearest = Some((d2, j));
                }
            }
            if let Some((_, j)) = nearest {
                let k = owner_of(&s.owner, j);
                s.owner[i] = stamp | k;
                s.added[k as usize].push(i as u32);
                s.queue.push_back((i as u32, j as u32));
            }
        }
    }
    // Breadth-first from all objects at once, each chain staying within the gap (along the
    // floor) of its seed.
    while let Some((a, root)) = s.queue.pop_front() {
        let (a, root) = (a as usize, root as usize);
        let k = owner_of(&s.owner, a);
        for b in neighbours(a) {
            if base(b)
                && owner_of(&s.owner, b) == NONE
                && crate::segment::dist2(&xyz[a], &xyz[b]) <= g2
                && horizontal2(&xyz[root], &xyz[b]) <= g2
            {
                s.owner[b] = stamp | k;
                s.added[k as usize].push(b as u32);
                s.queue.push_back((b as u32, root as u32));
            }
        }
    }
    for (obj, added) in objects.iter_mut().zip(&mut s.added) {
        if added.is_empty() {
            continue;
        }
        added.sort_unstable();
        // The few added indices are placed by binary search, and the runs of the object's own
        // indices between them are copied whole.
        let mut merged = Vec::with_capacity(obj.len() + added.len());
        let mut start = 0;
        for &x in added.iter() {
            let pos = start + obj[start..].partition_point(|&y| y < x);
            merged.extend_from_slice(&obj[start..pos]);
            merged.push(x);
            start = pos;
        }
        merged.extend_from_slice(&obj[start..]);
        *obj = merged;
    }
}

/// Seeded RANSAC for the dominant support plane, then a least-squares refit (twice, so the
/// inlier set follows the refined plane). Returns `None` when no plane holds
/// `min_inlier_fraction` of the finite points.
pub fn fit_support_plane(cloud: &PointCloud, config: &FloorConfig) -> Option<Plane> {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let n = cloud.len();
    if n == 0 || config.ransac_sample < 3 {
        return None;
    }
    // Draw the scoring sample among finite points: short strips of every third pixel from
    // random places, which reads a few dozen cache lines instead of one per point (the image
    // is 3.7 MB); bounded attempts so an all-NaN frame ends.
    const STRIP: usize = 16;
    let mut sample: Vec<Vector3<f32>> = Vec::with_capacity(config.ransac_sample);
    'draw: for _ in 0..config.ransac_sample.saturating_mul(4) {
        let start = rng.gen_range(0..n);
        for p in cloud.xyz[start..].iter().step_by(3).take(STRIP) {
            if sample.len() == config.ransac_sample {
                break 'draw;
            }
            if is_finite(p) {
                sample.push(Vector3::from(*p));
            }
        }
    }
    if sample.len() < 3 {
        return None;
    }
    let cos_max_tilt = config.max_tilt_deg.to_radians().cos() as f32;
    let t = config.inlier_threshold_m as f32;
    let mut best: Option<(usize, Vector3<f32>, f32)> = None;
    let mut needed = config.ransac_iterations;
    let mut iteration = 0;
    while iteration < needed.min(config.ransac_iterations) {
        iteration += 1;
        let a = sample[rng.gen_range(0..sample.len())];
        let b = sample[rng.gen_range(0..sample.len())];
        let c = sample[rng.gen_range(0..sample.len())];
        let Some((normal, d)) = plane_through(&a, &b, &c) else {
            continue;
        };
        // Up in the optical frame is −y.
        if -normal.y < cos_max_tilt {
            continue;
        }
        let count = sample
            .iter()
            .filter(|p| (normal.dot(p) + d).abs() < t)
            .count();
        if best.is_none_or(|(c, _, _)| count > c) {
            best = Some((count, normal, d));
            let eps = count as f64 / sample.len() as f64;
            let miss = 1.0 - eps.powi(3);
            if miss <= 0.0 {
                needed = iteration;
            } else if miss < 1.0 {
                let n = ((1.0 - config.ransac_confidence).ln() / miss.ln()).ceil();
                // At least 20 hypotheses: a small sample can flatter an early plane.
                needed = (n.max(20.0) as usize).max(iteration);
            }
        }
    }
    let (count, normal, d) = best?;
    if (count as f64) < config.min_inlier_fraction * sample.len() as f64 {
        return None;
    }
    let mut plane = Plane {
        normal: [normal.x as f64, normal.y as f64, normal.z as f64],
        d: d as f64,
    };
    // A coarse refit (a 32nd of the points) moves the plane off the hypothesis's three points;
    // the second (an eighth) settles its inlier set.
    for stride in [32, 8] {
        plane = refit(cloud, &plane, config.inlier_threshold_m, stride).unwrap_or(plane);
    }
    Some(plane)
}

/// Plane through three points, normal oriented towards the camera origin (`d > 0`).
fn plane_through(
    a: &Vector3<f32>,
    b: &Vector3<f32>,
    c: &Vector3<f32>,
) -> Option<(Vector3<f32>, f32)> {
    let n = (b - a).cross(&(c - a));
    let norm = n.norm();
    if norm.is_nan() || norm <= 1e-9 {
        return None;
    }
    let mut n = n / norm;
    let mut d = -n.dot(a);
    if d < 0.0 {
        n = -n;
        d = -d;
    }
    Some((n, d))
}

/// Least-squares plane (centroid and smallest principal axis) of the points within `threshold`
/// of `plane`, oriented like `plane`.
fn refit(cloud: &PointCloud, plane: &Plane, threshold: f64, stride: usize) -> Option<Plane> {
    let n = plane.normal.map(|c| c as f32);
    let (d, t) = (plane.d as f32, threshold as f32);
    // Tens of thousands of inliers fix a plane to well under a millimetre, so a subset does as
    // well as all points: one block of 64 consecutive points in every `stride` blocks, which
    // reads 1/stride of the memory (a plain stride over 12-byte points would touch every cache
    // line). Sums in f32 within a block, f64 across blocks, about the first point.
    let o = cloud.xyz.iter().find(|p| is_finite(p))?;
    let mut m = crate::features::pca::Moments::with_origin(o);
    for block in cloud.xyz.chunks(64).step_by(stride.max(1)) {
        m.add_block_f32(
            block
                .iter()
                .filter(|p| (n[0] * p[0] + n[1] * p[1] + n[2] * p[2] + d).abs() < t),
        );
    }
    if m.count() < 3 {
        return None;
    }
    let (centroid, cov) = m.mean_cov()?;
    let eig = cov.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let mut normal: Vector3<f64> = eig.eigenvectors.column(imin).into();
    if normal.dot(&Vector3::from(plane.normal)) < 0.0 {
        normal = -normal;
    }
    let d = -normal.dot(&centroid);
    if !(normal.iter().all(|v| v.is_finite()) && d.is_finite()) {
        return None;
    }
    Some(Plane {
        normal: [normal.x, normal.y, normal.z],
        d,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::camera_on_mast;
    use nalgebra::Point3;

    /// A floor seen by a camera 0.5 m high tilted down 20°, plus a 0.3 m cube standing on it.
    fn synthetic_scene() -> (PointCloud, Isometry3<f64>) {
        let robot_from_camera = camera_on_mast(0.5, 20f64.to_radians());
        let camera_from_robot = robot_from_camera.inverse();
        let mut xyz = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                let p = Point3::new(1.0 + i as f64 * 0.02, -1.0 + j as f64 * 0.02, 0.0);
                let c = camera_from_robot * p;
                xyz.push([c.x as f32, c.y as f32, c.z as f32]);
            }
        }
        for i in 0..30 {
            for k in 0..30 {
                let p = Point3::new(1.5, -0.15 + i as f64 * 0.01, 0.003 + k as f64 * 0.01);
                let c = camera_from_robot * p;
                xyz.push([c.x as f32, c.y as f32, c.z as f32]);
            }
        }
        xyz.push([f32::NAN; 3]);
        let rgb = vec![[128, 128, 128]; xyz.len()];
        (PointCloud::unorganized(xyz, rgb), robot_from_camera)
    }

    #[test]
    fn auto_mode_finds_camera_height_and_tilt() {
        let (cloud, _) = synthetic_scene();
        let mut keep = Vec::new();
        let r = remove_floor(&cloud, &FloorMode::Auto, &FloorConfig::default(), &mut keep);
        let h = r.camera_height_m.unwrap_or_default();
        let tilt = r.camera_tilt_rad.unwrap_or_default();
        assert!((h - 0.5).abs() < 1e-3, "height {h}");
        assert!((tilt - 20f64.to_radians()).abs() < 1e-3, "tilt {tilt}");
        // The cube's points higher than 2 cm survive; the floor does not.
        assert_eq!(r.removed, 100 * 100 + 2 * 30);
        assert_eq!(r.kept, 30 * 28);
        assert!(!keep[cloud.len() - 1], "NaN point kept");
    }

    #[test]
    fn calibrated_mode_uses_the_height_threshold() {
        let (cloud, robot_from_camera) = synthetic_scene();
        let mut keep = Vec::new();
        let r = remove_floor(
            &cloud,
            &FloorMode::Calibrated(robot_from_camera),
            &FloorConfig::default(),
            &mut keep,
        );
        // Cube rows at 3, 13 and 23 mm are below 2.5 cm.
        assert_eq!(r.kept, 30 * 27);
        assert!((r.camera_height_m.unwrap_or_default() - 0.5).abs() < 1e-9);
        assert!((r.camera_tilt_rad.unwrap_or_default() - 20f64.to_radians()).abs() < 1e-9);
    }

    #[test]
    fn empty_and_all_nan_clouds_find_no_plane() {
        let mut keep = Vec::new();
        let empty = PointCloud::default();
        let r = remove_floor(&empty, &FloorMode::Auto, &FloorConfig::default(), &mut keep);
        assert_eq!((r.plane, r.kept, r.removed), (None, 0, 0));
        let far = PointCloud::unorganized(vec![[0.0, 0.0, 5.0]; 10], vec![[0; 3]; 10]);
        let r = remove_floor(
            &far,
            &FloorMode::Disabled,
            &FloorConfig::default(),
            &mut keep,
        );
        assert_eq!((r.kept, r.out_of_range), (0, 10));
        let nan = PointCloud::unorganized(vec![[f32::NAN; 3]; 1000], vec![[0; 3]; 1000]);
        let r = remove_floor(&nan, &FloorMode::Auto, &FloorConfig::default(), &mut keep);
        assert_eq!((r.plane, r.kept, r.removed), (None, 0, 0));
    }
}
