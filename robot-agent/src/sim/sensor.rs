//! A Kinect-like RGB-D sensor: a pinhole camera (640×480, fx = fy = 525, principal point at the
//! centre, range 0.5 to 4.5 m) ray-cast against the arena, with the sensor's faults: depth noise
//! growing with the square of range (σ ≈ 1.4·10⁻³·z², Khoshelham & Elberink 2012), disparity
//! quantisation, missing pixels at grazing angles, at depth edges and at random, colour noise and a
//! per-frame exposure. Frames come out as organized XYZRGB clouds in the camera optical frame, with
//! the ground-truth object id of each pixel as its label (0: floor and walls).
//!
//! Speed: the primitives are binned into 32×32-pixel screen tiles by their projected bounding
//! spheres (a screen-space spatial index), each tile's list sorted by distance, so a ray tests only
//! the few primitives that can cover its pixel and stops at the first one nearer than the rest.

use super::arena::Arena;
use super::shapes::Primitive;
use crate::cloud::PointCloud;
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Sensor parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Image width (px).
    pub width: usize,
    /// Image height (px).
    pub height: usize,
    /// Focal lengths (px).
    pub fx: f32,
    /// See `fx`.
    pub fy: f32,
    /// Nearest measurable depth (m).
    pub min_range_m: f32,
    /// Farthest measurable depth (m).
    pub max_range_m: f32,
    /// Depth noise σ = coefficient · z² (m).
    pub depth_noise_coeff: f32,
    /// Disparity quantisation: depth is measured as disparity `f·b / z` in steps of this many
    /// pixels (Kinect: baseline 7.5 cm, IR focal 580 px, 1/8 px steps).
    pub disparity_step_px: f32,
    /// Pixels whose surface is seen at more than this angle from its normal (deg) are missing.
    pub grazing_limit_deg: f32,
    /// Probability that a pixel on a depth edge is missing.
    pub edge_dropout: f32,
    /// Probability that any pixel is missing.
    pub random_dropout: f32,
    /// Colour noise σ (8-bit levels).
    pub colour_noise: f32,
    /// Per-frame exposure gain is drawn in `1 ± exposure_jitter`.
    pub exposure_jitter: f32,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 525.0,
            fy: 525.0,
            min_range_m: 0.5,
            max_range_m: 4.5,
            depth_noise_coeff: 1.4e-3,
            disparity_step_px: 0.125,
            grazing_limit_deg: 80.0,
            edge_dropout: 0.5,
            random_dropout: 0.01,
            colour_noise: 4.0,
            exposure_jitter: 0.15,
        }
    }
}

const TILE: usize = 32;
const KINECT_FB: f32 = 580.0 * 0.075;

/// One primitive binned for a frame: its index and the distance below which it cannot be hit.
#[derive(Debug, Clone, Copy)]
struct Binned {
    index: u32,
    near: f32,
}

/// Reusable renderer state.
#[derive(Debug, Default)]
pub struct Renderer {
    tiles: Vec<Vec<Binned>>,
    depth: Vec<f32>,
    hit_rgb: Vec<[f32; 3]>,
    labels: Vec<u32>,
}

impl Renderer {
    /// Renders the view of a camera at `map_from_camera` (optical frame), with the noise drawn
    /// from `seed`. Deterministic: the same inputs give the same cloud, bit for bit.
    pub fn render(
        &mut self,
        arena: &Arena,
        map_from_camera: &Isometry3<f32>,
        config: &SensorConfig,
        seed: u64,
    ) -> PointCloud {
        let (w, h) = (config.width, config.height);
        let (cx, cy) = ((w as f32 - 1.0) / 2.0, (h as f32 - 1.0) / 2.0);
        let camera_from_map = map_from_camera.inverse();
        let origin = Point3::from(map_from_camera.translation.vector);
        let rot = map_from_camera.rotation.to_rotation_matrix();
        let far = config.max_range_m * 1.6;

        // Bin primitives into tiles by their projected bounding spheres.
        let (tw, th) = (w.div_ceil(TILE), h.div_ceil(TILE));
        self.tiles.resize_with(tw * th, Vec::new);
        self.tiles.iter_mut().for_each(Vec::clear);
        for (index, p) in arena.primitives.iter().enumerate() {
            let (c, r) = p.shape.bounding_sphere();
            let cc = camera_from_map * c;
            let dist = cc.coords.norm();
            if cc.z + r < 0.05 || dist - r > far {
                continue;
            }
            let (u0, u1, v0, v1) = if cc.z - r <= 0.05 || dist <= r {
                (0.0, w as f32, 0.0, h as f32)
            } else {
                // Conservative: the sphere's image lies within the projected centre ± f·r/(z−r).
                let z = cc.z - r;
                let (su, sv) = (config.fx * r / z, config.fy * r / z);
                let (u, v) = (config.fx * cc.x / cc.z + cx, config.fy * cc.y / cc.z + cy);
                let (su, sv) = (
                    su + (config.fx * cc.x / cc.z - config.fx * cc.x / z).abs(),
                    sv + (config.fy * cc.y / cc.z - config.fy * cc.y / z).abs(),
                );
                (u - su, u + su, v - sv, v + sv)
            };
            if u1 < 0.0 || v1 < 0.0 || u0 >= w as f32 || v0 >= h as f32 {
                continue;
            }
            let (tu0, tu1) = (
                (u0.max(0.0) as usize) / TILE,
                ((u1.min(w as f32 - 1.0)) as usize) / TILE,
            );
            let (tv0, tv1) = (
                (v0.max(0.0) as usize) / TILE,
                ((v1.min(h as f32 - 1.0)) as usize) / TILE,
            );
            let near = (dist - r).max(0.0);
            for tv in tv0..=tv1.min(th - 1) {
                for tu in tu0..=tu1.min(tw - 1) {
                    self.tiles[tv * tw + tu].push(Binned {
                        index: index as u32,
                        near,
                    });
                }
            }
        }
        for t in &mut self.tiles {
            t.sort_by(|a, b| a.near.total_cmp(&b.near).then(a.index.cmp(&b.index)));
        }

        // Cast one ray per pixel.
        let n = w * h;
        self.depth.clear();
        self.depth.resize(n, f32::NAN);
        self.hit_rgb.clear();
        self.hit_rgb.resize(n, [0.0; 3]);
        self.labels.clear();
        self.labels.resize(n, 0);
        let cos_limit = config.grazing_limit_deg.to_radians().cos();
        let light = Vector3::new(0.3f32, 0.2, 0.93).normalize();
        for v in 0..h {
            for u in 0..w {
                let dc = Vector3::new(
                    (u as f32 - cx) / config.fx,
                    (v as f32 - cy) / config.fy,
                    1.0,
                );
                let dc_norm = dc.norm();
                let d = rot * (dc / dc_norm);
                // Floor: the plane z = 0 of the map.
                let mut best_t = far;
                let mut best: Option<(Vector3<f32>, [u8; 3], u32, f32)> = None;
                if d.z < -1e-6 {
                    let t = -origin.z / d.z;
                    if t > 0.0 && t < best_t {
                        best_t = t;
                        best = Some((Vector3::z(), [150, 130, 105], 0, 18.0));
                    }
                }
                for b in &self.tiles[(v / TILE) * tw + u / TILE] {
                    if b.near >= best_t {
                        break;
                    }
                    let prim: &Primitive = &arena.primitives[b.index as usize];
                    if let Some(hit) = prim.shape.intersect(&origin, &d, 1e-4, best_t) {
                        best_t = hit.t;
                        best = Some((hit.normal, prim.rgb, prim.object, prim.texture));
                    }
                }
                let Some((normal, rgb, object, texture)) = best else {
                    continue;
                };
                let z = best_t / dc_norm;
                let cos_inc = -normal.dot(&d);
                if z < config.min_range_m || z > config.max_range_m || cos_inc < cos_limit {
                    continue;
                }
                let i = v * w + u;
                self.depth[i] = z;
                self.labels[i] = object;
                let p = origin + d * best_t;
                let shade = 0.55 + 0.45 * normal.dot(&light).max(0.0);
                let tex = texture * (hash3(p) - 0.5);
                self.hit_rgb[i] = rgb.map(|c| c as f32 * shade + tex);
            }
        }

        // Sensor faults and noise, in a fixed order from the frame's seed.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let gain = 1.0 + rng.gen_range(-config.exposure_jitter..=config.exposure_jitter);
        let mut xyz = vec![[f32::NAN; 3]; n];
        let mut rgb_out = vec![[0u8; 3]; n];
        let mut labels = vec![0u32; n];
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                let z = self.depth[i];
                // Draw every random number for every pixel, so the stream does not depend on
                // which pixels are missing.
                let drop_r: f32 = rng.r#gen();
                let drop_e: f32 = rng.r#gen();
                let noise: f32 = rng.sample(StandardNormal);
                let cn: [f32; 3] = [
                    rng.sample(StandardNormal),
                    rng.sample(StandardNormal),
                    rng.sample(StandardNormal),
                ];
                if !z.is_finite() || drop_r < config.random_dropout {
                    continue;
                }
                let edge = [(1isize, 0isize), (-1, 0), (0, 1), (0, -1)]
                    .iter()
                    .any(|&(du, dv)| {
                        let (x, y) = (u as isize + du, v as isize + dv);
                        if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
                            return false;
                        }
                        // A Kinect loses the far side of a depth edge (the projector's
                        // shadow), not the near one.
                        let zn = self.depth[y as usize * w + x as usize];
                        zn.is_finite() && z - zn > 0.04 * z
                    });
                if edge && drop_e < config.edge_dropout {
                    continue;
                }
                let zn = z + noise * config.depth_noise_coeff * z * z;
                let zq = quantise(zn, config.disparity_step_px);
                if zq.is_nan() || zq <= 0.0 {
                    continue;
                }
                xyz[i] = [
                    (u as f32 - cx) * zq / config.fx,
                    (v as f32 - cy) * zq / config.fy,
                    zq,
                ];
                let c = self.hit_rgb[i];
                rgb_out[i] = [0, 1, 2].map(|k| {
                    (c[k] * gain + cn[k] * config.colour_noise)
                        .round()
                        .clamp(0.0, 255.0) as u8
                });
                labels[i] = self.labels[i];
            }
        }
        PointCloud {
            width: w,
            height: h,
            xyz,
            rgb: rgb_out,
            labels: Some(labels),
        }
    }
}

/// Depth as a Kinect measures it: the disparity `f·b / z` rounded to `step` pixels.
fn quantise(z: f32, step: f32) -> f32 {
    if step <= 0.0 {
        return z;
    }
    let disparity = (KINECT_FB / z / step).round() * step;
    if disparity > 0.0 {
        KINECT_FB / disparity
    } else {
        f32::NAN
    }
}

/// A cheap deterministic value in [0, 1) from a 3-D position (a 2 cm texture grain).
fn hash3(p: Point3<f32>) -> f32 {
    let q = [p.x, p.y, p.z].map(|c| (c * 50.0).floor() as i32 as u32);
    let mut hsh = q[0].wrapping_mul(0x8da6_b343)
        ^ q[1].wrapping_mul(0xd816_3841)
        ^ q[2].wrapping_mul(0xcb1a_b31f);
    hsh ^= hsh >> 13;
    hsh = hsh.wrapping_mul(0x5bd1_e995);
    hsh ^= hsh >> 15;
    (hsh & 0xffff) as f32 / 65536.0
}
