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
use super::shapes::Prepared;
use cartomatic_perception::cloud::PointCloud;
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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
            exposure_jitter: 0.25,
        }
    }
}

const TILE: usize = 16;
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
    /// Shaded, textured surface colour before exposure and noise (8 bits: a quarter of the
    /// memory traffic of floats).
    hit_rgb: Vec<[u8; 3]>,
    labels: Vec<u32>,
    /// The primitives prepared for this frame's camera origin.
    prepared: Vec<Prepared>,
    /// One row's measurements: point, colour, label.
    row: Vec<([f32; 3], [u8; 3], u32)>,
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
        render_frame(self, arena, map_from_camera, config, seed)
    }
}

/// The body of [`Renderer::render`].
fn render_frame(
    r: &mut Renderer,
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

    r.prepared.clear();
    r.prepared.extend(
        arena
            .primitives
            .iter()
            .map(|p| Prepared::new(&p.shape, &origin)),
    );

    // Bin primitives into tiles by their projected bounding spheres.
    let (tw, th) = (w.div_ceil(TILE), h.div_ceil(TILE));
    r.tiles.resize_with(tw * th, Vec::new);
    r.tiles.iter_mut().for_each(Vec::clear);
    let intrinsics = [config.fx, config.fy, cx, cy];
    for (index, p) in arena.primitives.iter().enumerate() {
        let Some((u0, u1, v0, v1, near)) = screen_bounds(&p.shape, &camera_from_map, intrinsics)
        else {
            continue;
        };
        if near > far || u1 < 0.0 || v1 < 0.0 || u0 >= w as f32 || v0 >= h as f32 {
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
        for tv in tv0..=tv1.min(th - 1) {
            for tu in tu0..=tu1.min(tw - 1) {
                r.tiles[tv * tw + tu].push(Binned {
                    index: index as u32,
                    near,
                });
            }
        }
    }
    for t in &mut r.tiles {
        t.sort_by(|a, b| a.near.total_cmp(&b.near).then(a.index.cmp(&b.index)));
    }

    // Cast one ray per pixel.
    let n = w * h;
    r.depth.clear();
    r.depth.resize(n, f32::NAN);
    // Colour and label are read only where a depth was written: no need to clear them.
    r.hit_rgb.resize(n, [0; 3]);
    r.labels.resize(n, 0);
    let cos_limit = config.grazing_limit_deg.to_radians().cos();
    let light = Vector3::new(0.3f32, 0.2, 0.93).normalize();
    // Sensor faults and noise. Each pixel's random numbers come from a counter-based hash of
    // (frame seed, pixel), not from a sequential generator: deterministic, independent of
    // which pixels are missing, and a few nanoseconds a pixel.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gain = 1.0 + rng.gen_range(-config.exposure_jitter..=config.exposure_jitter);
    let key: u64 = rng.r#gen();
    // Outputs: each row is measured into a small buffer (in L1), then appended to the three
    // outputs by exact-size extends: no fill pass, no bounds or capacity checks per pixel.
    let mut xyz = Vec::with_capacity(n);
    let mut rgb_out = Vec::with_capacity(n);
    let mut labels = Vec::with_capacity(n);
    let (inv_fx, inv_fy) = (1.0 / config.fx, 1.0 / config.fy);
    let quant = Quantiser::new(config.disparity_step_px);
    // Integer uniforms on [0, 2^16): a sum of four has variance 4·2^32/12, a sum of two 8-bit
    // ones 2·2^16/12.
    let noise = Noise {
        drop_below: (config.random_dropout.clamp(0.0, 1.0) * 65536.0) as u32,
        edge_below: (config.edge_dropout.clamp(0.0, 1.0) * 65536.0) as u32,
        depth_scale: config.depth_noise_coeff * (3f32.sqrt() / 65536.0),
        colour_scale: config.colour_noise * (6f32.sqrt() / 256.0),
        gain,
    };
    // One pass: cast row v, then measure row v − 1, whose edge test needs rows v − 2 to v; the
    // rows just written are still in cache.
    for row in 0..=h {
        if row < h {
            let v = row;
            let mut last_hit = u32::MAX;
            // The ray of pixel (u, v) in the map, unnormalised, is row_start + u·u_step: no
            // per-pixel division or matrix product (|rot·dc| = |dc|, as rot is a rotation).
            let row_start = rot * Vector3::new(-cx / config.fx, (v as f32 - cy) / config.fy, 1.0);
            let u_step = rot * Vector3::new(1.0 / config.fx, 0.0, 0.0);
            let span = v * w..(v + 1) * w;
            // Tile by tile: one primitive list per 16 pixels, and the row's outputs as zipped
            // chunks (no bounds checks a pixel).
            let chunks = r.depth[span.clone()]
                .chunks_mut(TILE)
                .zip(r.labels[span.clone()].chunks_mut(TILE))
                .zip(r.hit_rgb[span].chunks_mut(TILE))
                .zip(&r.tiles[(v / TILE) * tw..(v / TILE + 1) * tw]);
            for (tu, (((depth, label), hit_rgb), list)) in chunks.enumerate() {
                let outputs = depth
                    .iter_mut()
                    .zip(label.iter_mut())
                    .zip(hit_rgb.iter_mut());
                for (k, ((depth, label), hit_rgb)) in outputs.enumerate() {
                    let u = tu * TILE + k;
                    let ray = row_start + u_step * u as f32;
                    let inv_norm = 1.0 / ray.norm();
                    let d = ray * inv_norm;
                    // Floor: the plane z = 0 of the map. `best` is the primitive hit (FLOOR
                    // for the floor, NONE for nothing); its attributes are read once, at the end.
                    const NONE: u32 = u32::MAX;
                    const FLOOR: u32 = u32::MAX - 1;
                    let mut best_t = far;
                    let mut best = NONE;
                    let mut normal = Vector3::z();
                    if d.z < -1e-6 {
                        let t = -origin.z / d.z;
                        if t > 0.0 && t < best_t {
                            best_t = t;
                            best = FLOOR;
                        }
                    }
                    // Neighbouring pixels mostly hit the same primitive: trying the previous
                    // pixel's first gives a tight bound at once, and the sorted list then stops
                    // early.
                    if let Some(hit) = r
                        .prepared
                        .get(last_hit as usize)
                        .and_then(|p| p.intersect(&d, 1e-4, best_t))
                    {
                        (best_t, best, normal) = (hit.t, last_hit, hit.normal);
                    }
                    for b in list {
                        if b.near >= best_t {
                            break;
                        }
                        if b.index == last_hit {
                            continue;
                        }
                        if let Some(hit) = r.prepared[b.index as usize].intersect(&d, 1e-4, best_t)
                        {
                            (best_t, best, normal) = (hit.t, b.index, hit.normal);
                        }
                    }
                    let (rgb, object, texture) = match arena.primitives.get(best as usize) {
                        Some(prim) => {
                            last_hit = best;
                            (prim.rgb, prim.object, prim.texture)
                        }
                        None if best == FLOOR => ([150, 130, 105], 0, 18.0),
                        None => continue,
                    };
                    let z = best_t * inv_norm;
                    let cos_inc = -normal.dot(&d);
                    if z < config.min_range_m || z > config.max_range_m || cos_inc < cos_limit {
                        continue;
                    }
                    *depth = z;
                    *label = object;
                    let p = origin + d * best_t;
                    let shade = 0.55 + 0.45 * normal.dot(&light).max(0.0);
                    let tex = texture * (hash3(p) - 0.5);
                    *hit_rgb = rgb.map(|c| to_u8(c as f32 * shade + tex));
                }
            }
        }
        if row > 0 {
            let v = row - 1;
            let depth = &r.depth;
            let rows = [
                if v > 0 {
                    &depth[(v - 1) * w..v * w]
                } else {
                    &[][..]
                },
                &depth[v * w..(v + 1) * w],
                depth.get((v + 1) * w..(v + 2) * w).unwrap_or(&[]),
            ];
            let span = v * w..(v + 1) * w;
            let inputs = r.hit_rgb[span.clone()].iter().zip(&r.labels[span]);
            r.row.clear();
            r.row.extend(inputs.enumerate().map(|(u, (hit, label))| {
                measure(
                    &noise,
                    key,
                    v * w + u,
                    [u, v],
                    rows,
                    (*hit, *label),
                    [cx, cy],
                    [inv_fx, inv_fy],
                    &quant,
                )
            }));
            xyz.extend(r.row.iter().map(|m| m.0));
            rgb_out.extend(r.row.iter().map(|m| m.1));
            labels.extend(r.row.iter().map(|m| m.2));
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

/// One pixel's measurement: dropout, depth noise and quantisation, colour noise; a missing pixel
/// is NaN with colour 0 and label 0.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn measure(
    n: &Noise,
    key: u64,
    i: usize,
    [u, v]: [usize; 2],
    rows: [&[f32]; 3],
    (hit, label): ([u8; 3], u32),
    c: [f32; 2],
    inv_f: [f32; 2],
    quant: &Quantiser,
) -> ([f32; 3], [u8; 3], u32) {
    const MISSING: ([f32; 3], [u8; 3], u32) = ([f32::NAN; 3], [0; 3], 0);
    let [above, row, below] = rows;
    let z = row.get(u).copied().unwrap_or(f32::NAN);
    if !z.is_finite() {
        return MISSING;
    }
    // Two hashes give every draw: `a` the dropout and edge draws (16 bits each) and two depth
    // uniforms; `b`, drawn only for a pixel that survives, two more depth uniforms (8 bits)
    // and two 8-bit uniforms per colour channel. Uniforms are summed as integers and converted
    // once per sum.
    let a = splitmix(key ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let lane = |x: u64, s: u32, bits: u32| ((x >> s) & ((1 << bits) - 1)) as u32;
    if lane(a, 0, 16) < n.drop_below {
        return MISSING;
    }
    // A Kinect loses the far side of a depth edge (the projector's shadow), not the near one:
    // an edge pixel has a neighbour much nearer than itself. Outside the image, `get` gives
    // nothing (NaN compares false).
    let limit = z - 0.04 * z;
    let nearer = |zn: Option<&f32>| zn.is_some_and(|&zn| zn < limit);
    let edge = nearer(row.get(u + 1))
        || nearer(u.checked_sub(1).and_then(|l| row.get(l)))
        || nearer(below.get(u))
        || nearer(above.get(u));
    if edge && lane(a, 16, 16) < n.edge_below {
        return MISSING;
    }
    let b = splitmix(key.rotate_left(17) ^ i as u64);
    // Depth noise: Irwin–Hall sum of four uniforms scaled to unit variance (close to a Gaussian,
    // cheaper than Box–Muller): the sum of four uniforms on [0, 65536) less its mean.
    // The 8-bit draws fill the upper byte, with the lower set at its middle (so their mean is
    // 2^15 like the others').
    let wide = |x: u32| (x << 8) | 0x80;
    let sum = lane(a, 32, 16) + lane(a, 48, 16) + wide(lane(b, 0, 8)) + wide(lane(b, 8, 8));
    let noise = (sum as f32 - 131_071.0) * n.depth_scale;
    let zq = quant.depth(z + noise * z * z);
    if zq.is_nan() || zq <= 0.0 {
        return MISSING;
    }
    let p = [
        (u as f32 - c[0]) * zq * inv_f[0],
        (v as f32 - c[1]) * zq * inv_f[1],
        zq,
    ];
    // Colour noise: triangular (the sum of two uniforms on [0, 256) less 255), unit variance.
    let mut rgb = [0u8; 3];
    for ch in 0..3 {
        let s = 16 + 16 * ch as u32;
        let tri = (lane(b, s, 8) + lane(b, s + 8, 8)) as f32 - 255.0;
        rgb[ch] = to_u8(hit[ch] as f32 * n.gain + tri * n.colour_scale);
    }
    (p, rgb, label)
}

/// A frame's noise constants: dropout thresholds on 16-bit draws, and the scales that turn
/// integer sums of uniforms into unit-variance noise times the sensor's amplitudes.
#[derive(Debug, Clone, Copy)]
struct Noise {
    drop_below: u32,
    edge_below: u32,
    depth_scale: f32,
    colour_scale: f32,
    gain: f32,
}

/// Screen rectangle `(u0, u1, v0, v1)` covering a shape, and the least distance from the
/// camera to it, from its bounding box: the box's corners in front of the near plane and the
/// points where its edges cross that plane bound its image exactly (the box is convex). `None`
/// when the box is wholly behind the camera.
fn screen_bounds(
    shape: &super::shapes::Shape,
    camera_from_map: &Isometry3<f32>,
    k: [f32; 4],
) -> Option<(f32, f32, f32, f32, f32)> {
    const NEAR: f32 = 0.05;
    let (c, half, axes) = shape.bounding_box();
    let rot = camera_from_map.rotation.to_rotation_matrix();
    let cc = camera_from_map * c;
    let ax = rot * axes;
    let mut corners = [Point3::origin(); 8];
    for (i, corner) in corners.iter_mut().enumerate() {
        let s = |bit: usize| if i & bit != 0 { 1.0 } else { -1.0 };
        *corner = cc
            + ax.column(0) * (s(1) * half.x)
            + ax.column(1) * (s(2) * half.y)
            + ax.column(2) * (s(4) * half.z);
    }
    if corners.iter().all(|p| p.z < NEAR) {
        return None;
    }
    // Least distance from the camera (origin) to the box: clamp the origin into box coordinates.
    let local = ax.transpose() * (-cc.coords);
    let clamped = Vector3::new(
        local.x.clamp(-half.x, half.x),
        local.y.clamp(-half.y, half.y),
        local.z.clamp(-half.z, half.z),
    );
    let near = (local - clamped).norm();
    let (mut u0, mut u1, mut v0, mut v1) = (
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::INFINITY,
        f32::NEG_INFINITY,
    );
    let mut add = |p: &Point3<f32>| {
        let (u, v) = (k[0] * p.x / p.z + k[2], k[1] * p.y / p.z + k[3]);
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    };
    for p in corners.iter().filter(|p| p.z >= NEAR) {
        add(p);
    }
    // Edges joining corners that differ in one bit; where one crosses the near plane, its
    // crossing point bounds the clipped image too.
    for i in 0..8 {
        for bit in [1, 2, 4] {
            let j = i | bit;
            if j == i {
                continue;
            }
            let (a, b) = (corners[i], corners[j]);
            if (a.z < NEAR) != (b.z < NEAR) {
                let t = (NEAR - a.z) / (b.z - a.z);
                add(&(a + (b - a) * t));
            }
        }
    }
    Some((u0, u1, v0, v1, near))
}

/// SplitMix64: a 64-bit mixing function, the usual counter-based generator.
#[inline]
fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Depth as a Kinect measures it: the disparity `f·b / z` rounded to `step` pixels, read back
/// from a table of the depths of each disparity step (one division a pixel instead of three).
#[derive(Debug)]
struct Quantiser {
    fb_over_step: f32,
    depth_of_step: Vec<f32>,
}

impl Quantiser {
    fn new(step: f32) -> Self {
        if step.is_nan() || step <= 0.0 {
            return Self {
                fb_over_step: 0.0,
                depth_of_step: Vec::new(),
            };
        }
        let fb_over_step = KINECT_FB / step;
        // Steps up to a depth of 5 cm, far nearer than any sensor measures.
        let steps = (fb_over_step / 0.05) as usize + 2;
        let depth_of_step = (0..steps)
            .map(|k| {
                if k == 0 {
                    f32::NAN
                } else {
                    fb_over_step / k as f32
                }
            })
            .collect();
        Self {
            fb_over_step,
            depth_of_step,
        }
    }

    #[inline]
    fn depth(&self, z: f32) -> f32 {
        if self.depth_of_step.is_empty() {
            return z;
        }
        // The nearest step, read from the mantissa as in `to_u8` (`round` is a library call on
        // baseline x86-64, a saturating cast a dozen instructions); a non-positive depth falls
        // on step 0 (NaN), a depth too near for the table past its end (NaN). `z` is finite.
        let top = self.depth_of_step.len() as f32;
        let x = (self.fb_over_step / z).clamp(0.0, top);
        let k = ((x + 8_388_608.0).to_bits() & 0x7f_ffff) as usize;
        self.depth_of_step.get(k).copied().unwrap_or(f32::NAN)
    }
}

/// `x` rounded to the nearest integer in 0..=255. Adding 2²³ to a float in [0, 2²³) leaves the
/// rounded integer in its low mantissa bits: four branch-free instructions, where the
/// saturating `as u8` conversion costs a dozen, and this runs six times a pixel.
#[inline(always)]
fn to_u8(x: f32) -> u8 {
    let c = x.clamp(0.0, 255.0);
    ((c + 8_388_608.0).to_bits() & 0xff) as u8
}

/// A cheap deterministic value in [0, 1) from a 3-D position (a 2 cm texture grain).
fn hash3(p: Point3<f32>) -> f32 {
    // The integer nearest to a shifted positive value, read from the mantissa (see `to_u8`):
    // a 2 cm grid for any point within 200 m of the origin, with no conversion instruction.
    let cell = |c: f32| (c * 50.0 + 10_000.0 + 8_388_608.0).to_bits() & 0x7f_ffff;
    let q = [cell(p.x), cell(p.y), cell(p.z)];
    let mut hsh = q[0].wrapping_mul(0x8da6_b343)
        ^ q[1].wrapping_mul(0xd816_3841)
        ^ q[2].wrapping_mul(0xcb1a_b31f);
    hsh ^= hsh >> 13;
    hsh = hsh.wrapping_mul(0x5bd1_e995);
    hsh ^= hsh >> 15;
    (hsh & 0xffff) as f32 / 65536.0
}
