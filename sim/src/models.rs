//! Object models of the ten thesis classes (Table 5.1), built from primitives with per-instance
//! variation: size about ±15 %, and jitter of hue, saturation and value.
//!
//! The classes the thesis found hard to tell apart stay hard: the two boxes share one shape, the
//! two four-legged chairs too, the red ball and the orange cylinder have neighbouring hues, the
//! green cylinder and the plant's foliage share a green, and the wheeled chair is as dark as the
//! black chair.

use super::shapes::{Primitive, Shape};
use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use rand::Rng;

/// The ten classes, in the order of `design.md` (the wire types' list).
pub use cartomatic_proto::THESIS_CLASSES as CLASSES;

/// One placed object instance: class, pose on the floor and its primitives in `map`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectInstance {
    /// Ground-truth id (1-based; 0 is the arena).
    pub id: u32,
    /// Index in [`CLASSES`].
    pub class: usize,
    /// Position of the footprint centre on the floor (m).
    pub xy: [f32; 2],
    /// Rotation about z (rad).
    pub yaw: f32,
    /// Extents along the object's own x, y and z (m).
    pub size: [f32; 3],
    /// Radius of the footprint circle (placement).
    pub radius: f32,
    /// Primitives in `map`.
    pub primitives: Vec<Primitive>,
}

/// A primitive in the object's own frame (origin on the floor at the footprint centre, z up).
#[derive(Debug, Clone, Copy)]
enum Local {
    /// Centre, half extents, pitch about the local y axis (rad).
    Box([f32; 3], [f32; 3], f32),
    /// Vertical cylinder: centre xy, radius, z0, z1.
    Cyl([f32; 2], f32, f32, f32),
    /// Rod from a to b with radius.
    Rod([f32; 3], [f32; 3], f32),
    /// Sphere centre, radius.
    Ball([f32; 3], f32),
}

/// Colour with jittered hue (±0.12 rad), saturation and value (±25 %): instances of one class
/// differ, and the classes of neighbouring colours overlap (thesis §5.3: colour alone does not
/// separate them).
fn jitter_colour(rng: &mut impl Rng, rgb: [u8; 3]) -> [u8; 3] {
    let [h, s, v] = cartomatic_perception::features::colour::rgb_to_hsv(rgb);
    let h = (h + rng.gen_range(-0.12..0.12)).rem_euclid(std::f64::consts::TAU);
    let s = (s * rng.gen_range(0.75..1.25)).clamp(0.0, 1.0);
    let v = (v * rng.gen_range(0.75..1.25)).clamp(0.0, 1.0);
    hsv_to_rgb([h, s, v])
}

/// 8-bit RGB of an HSV colour (hue in radians).
pub fn hsv_to_rgb([h, s, v]: [f64; 3]) -> [u8; 3] {
    let h6 = (h / std::f64::consts::TAU * 6.0).rem_euclid(6.0);
    let c = v * s;
    let x = c * (1.0 - ((h6 % 2.0) - 1.0).abs());
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|ch| ((ch + m) * 255.0).round().clamp(0.0, 255.0) as u8)
}

/// Builds a random instance of class `class` (index in [`CLASSES`]) at `xy`, `yaw`.
pub fn build(rng: &mut impl Rng, id: u32, class: usize, xy: [f32; 2], yaw: f32) -> ObjectInstance {
    let k = |rng: &mut dyn rand::RngCore| rng.gen_range(0.85f32..1.15);
    let mut parts: Vec<(Local, [u8; 3], f32)> = Vec::new();
    let size: [f32; 3];
    match CLASSES[class] {
        "black_chair" | "yellow_chair" => {
            let base = if class == 0 {
                [28, 28, 30]
            } else {
                [225, 190, 40]
            };
            let colour = jitter_colour(rng, base);
            let (w, dpt, seat_h) = (0.42 * k(rng), 0.42 * k(rng), 0.45 * k(rng));
            let back_h = 0.40 * k(rng);
            let leg = 0.015 * k(rng);
            let tilt = rng.gen_range(0.05..0.15);
            // Like most four-legged chairs: the back legs run on up as the posts of the
            // backrest, and side stretchers join front and back legs low down, so the chair is
            // one connected piece even from a camera below its seat.
            let (fx, bx, y0) = (dpt / 2.0 - 0.03, -(dpt / 2.0 - 0.03), w / 2.0 - 0.03);
            for sy in [1.0f32, -1.0] {
                let y = sy * y0;
                parts.push((
                    Local::Rod([fx, y, 0.0], [fx, y, seat_h - 0.03], leg),
                    colour,
                    8.0,
                ));
                let top = [bx - back_h * tilt, y, seat_h + back_h];
                parts.push((Local::Rod([bx, y, 0.0], [bx, y, seat_h], leg), colour, 8.0));
                parts.push((Local::Rod([bx, y, seat_h], top, leg), colour, 8.0));
                parts.push((
                    Local::Rod([fx, y, 0.15], [bx, y, 0.15], leg * 0.8),
                    colour,
                    8.0,
                ));
            }
            parts.push((
                Local::Box([0.0, 0.0, seat_h - 0.015], [dpt / 2.0, w / 2.0, 0.015], 0.0),
                colour,
                10.0,
            ));
            parts.push((
                Local::Box(
                    [
                        bx - back_h / 2.0 * tilt - 0.01,
                        0.0,
                        seat_h + back_h / 2.0 + 0.05,
                    ],
                    [0.012, y0, back_h / 2.0 - 0.05],
                    -tilt,
                ),
                colour,
                10.0,
            ));
            size = [dpt, w, seat_h + back_h];
        }
        "wheeled_chair" => {
            let base = jitter_colour(rng, [20, 20, 22]);
            let fabric = jitter_colour(rng, [36, 38, 52]);
            let s = k(rng);
            let (spoke, seat_h) = (0.30 * s, 0.48 * k(rng));
            let phase = rng.gen_range(0.0..std::f32::consts::TAU);
            for i in 0..5 {
                let a = phase + i as f32 * std::f32::consts::TAU / 5.0;
                let (x, y) = (spoke * a.cos(), spoke * a.sin());
                parts.push((Local::Rod([0.0, 0.0, 0.07], [x, y, 0.06], 0.018), base, 4.0));
                parts.push((Local::Ball([x, y, 0.03], 0.03), base, 2.0));
            }
            parts.push((
                Local::Rod([0.0, 0.0, 0.07], [0.0, 0.0, seat_h - 0.04], 0.025),
                base,
                4.0,
            ));
            let (sw, sd) = (0.48 * s, 0.46 * s);
            parts.push((
                Local::Box([0.0, 0.0, seat_h], [sd / 2.0, sw / 2.0, 0.04], 0.0),
                fabric,
                12.0,
            ));
            // The bracket that carries the backrest, from under the seat to the backrest.
            parts.push((
                Local::Box(
                    [-sd / 2.0 + 0.01, 0.0, seat_h + 0.08],
                    [0.035, 0.05, 0.13],
                    0.0,
                ),
                base,
                4.0,
            ));
            let back_h = 0.50 * k(rng);
            let tilt = rng.gen_range(0.1..0.2);
            parts.push((
                Local::Box(
                    [
                        -sd / 2.0 - back_h / 2.0 * tilt,
                        0.0,
                        seat_h + 0.1 + back_h / 2.0,
                    ],
                    [0.03, sw / 2.0 * 0.95, back_h / 2.0],
                    -tilt,
                ),
                fabric,
                12.0,
            ));
            size = [
                2.0 * spoke.max(sd / 2.0),
                2.0 * spoke.max(sw / 2.0),
                seat_h + 0.1 + back_h,
            ];
        }
        "white_box" | "blue_box" => {
            let base = if class == 3 {
                [232, 232, 226]
            } else {
                [40, 72, 170]
            };
            let colour = jitter_colour(rng, base);
            let (x, y, z) = (0.40 * k(rng), 0.30 * k(rng), 0.30 * k(rng));
            parts.push((
                Local::Box([0.0, 0.0, z / 2.0], [x / 2.0, y / 2.0, z / 2.0], 0.0),
                colour,
                6.0,
            ));
            size = [x, y, z];
        }
        "orange_cylinder" | "green_cylinder" => {
            let base = if class == 5 {
                [232, 110, 28]
            } else {
                [48, 150, 60]
            };
            let colour = jitter_colour(rng, base);
            let (r, h) = (0.15 * k(rng), 0.50 * k(rng));
            parts.push((Local::Cyl([0.0, 0.0], r, 0.0, h), colour, 6.0));
            size = [2.0 * r, 2.0 * r, h];
        }
        "fan" => {
            let colour = jitter_colour(rng, [205, 205, 210]);
            let dark = jitter_colour(rng, [60, 60, 65]);
            let (r_base, pole, r_head) = (0.16 * k(rng), 0.95 * k(rng), 0.20 * k(rng));
            parts.push((Local::Cyl([0.0, 0.0], r_base, 0.0, 0.035), dark, 4.0));
            // The pole runs up into the motor housing, so head and stand are one piece.
            parts.push((
                Local::Rod([0.0, 0.0, 0.035], [0.0, 0.0, pole + r_head], 0.015),
                colour,
                4.0,
            ));
            parts.push((
                Local::Rod(
                    [0.04, 0.0, pole + r_head],
                    [0.14, 0.0, pole + r_head],
                    r_head,
                ),
                colour,
                14.0,
            ));
            parts.push((
                Local::Rod(
                    [-0.06, 0.0, pole + r_head],
                    [0.04, 0.0, pole + r_head],
                    0.07,
                ),
                dark,
                4.0,
            ));
            size = [
                2.0 * r_base.max(0.1),
                2.0 * r_head.max(r_base),
                pole + 2.0 * r_head,
            ];
        }
        "red_ball" => {
            let colour = jitter_colour(rng, [210, 55, 30]);
            let r = 0.12 * k(rng);
            parts.push((Local::Ball([0.0, 0.0, r], r), colour, 6.0));
            size = [2.0 * r, 2.0 * r, 2.0 * r];
        }
        _ => {
            // Plant: a pot and irregular foliage of overlapping spheres.
            let pot = jitter_colour(rng, [165, 85, 50]);
            let (r_pot, h_pot) = (0.12 * k(rng), 0.25 * k(rng));
            parts.push((Local::Cyl([0.0, 0.0], r_pot, 0.0, h_pot), pot, 8.0));
            // A stem, and leaves clustered along it so that they overlap one another and the
            // stem: one plant, with an irregular outline.
            let leaves = rng.gen_range(9..16);
            let crown = 0.22 * k(rng);
            let stem_top = h_pot + 0.35 * k(rng);
            let stem = jitter_colour(rng, [70, 90, 40]);
            parts.push((
                Local::Rod([0.0, 0.0, h_pot - 0.02], [0.0, 0.0, stem_top], 0.02),
                stem,
                6.0,
            ));
            let mut top = stem_top;
            let mut reach = r_pot;
            for i in 0..leaves {
                let leaf = jitter_colour(rng, [50, 125, 45]);
                if i == 0 {
                    // The lowest leaf sits on the pot, so foliage and pot touch.
                    let r = 0.1 * k(rng);
                    parts.push((Local::Ball([0.0, 0.0, h_pot + 0.8 * r], r), leaf, 30.0));
                    continue;
                }
                let (a, e) = (
                    rng.gen_range(0.0..std::f32::consts::TAU),
                    rng.gen_range(0.0..1.0f32),
                );
                let r = rng.gen_range(0.06..0.11);
                let rho = (crown * 0.6 * e.sqrt()).min(r * 0.9);
                let z = rng.gen_range(h_pot + 0.06..stem_top);
                parts.push((
                    Local::Ball([rho * a.cos(), rho * a.sin(), z], r),
                    leaf,
                    30.0,
                ));
                top = top.max(z + r);
                reach = reach.max(rho + r);
            }
            size = [2.0 * reach, 2.0 * reach, top];
        }
    }
    let (c, s) = (yaw.cos(), yaw.sin());
    let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
    let to_map = |p: [f32; 3]| {
        Point3::new(
            xy[0] + c * p[0] - s * p[1],
            xy[1] + s * p[0] + c * p[1],
            p[2],
        )
    };
    let primitives = parts
        .into_iter()
        .map(|(local, rgb, texture)| {
            let shape = match local {
                Local::Box(centre, half, pitch) => {
                    let axes: Matrix3<f32> =
                        (rot * Rotation3::from_axis_angle(&Vector3::y_axis(), pitch)).into_inner();
                    Shape::Box {
                        centre: to_map(centre),
                        half: Vector3::from(half),
                        axes,
                    }
                }
                Local::Cyl(cxy, radius, z0, z1) => {
                    let p = to_map([cxy[0], cxy[1], 0.0]);
                    Shape::Cylinder {
                        centre_xy: [p.x, p.y],
                        radius,
                        z0,
                        z1,
                    }
                }
                Local::Rod(a, b, radius) => Shape::Capsule {
                    a: to_map(a),
                    b: to_map(b),
                    radius,
                },
                Local::Ball(centre, radius) => Shape::Sphere {
                    centre: to_map(centre),
                    radius,
                },
            };
            Primitive {
                shape,
                rgb,
                object: id,
                texture,
            }
        })
        .collect();
    let radius = (size[0] * size[0] + size[1] * size[1]).sqrt() / 2.0;
    ObjectInstance {
        id,
        class,
        xy,
        yaw,
        size,
        radius,
        primitives,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn every_class_builds_within_its_footprint() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for class in 0..CLASSES.len() {
            let o = build(&mut rng, 1, class, [2.0, 3.0], 0.7);
            assert!(!o.primitives.is_empty());
            assert!(
                o.size.iter().all(|s| *s > 0.1 && *s < 1.5),
                "{}: {:?}",
                CLASSES[class],
                o.size
            );
            for p in &o.primitives {
                let (c, r) = p.shape.bounding_sphere();
                let d = ((c.x - 2.0).powi(2) + (c.y - 3.0).powi(2)).sqrt();
                assert!(
                    d - r < o.radius + 0.05,
                    "{}: part outside footprint",
                    CLASSES[class]
                );
                assert!(c.z - r > -0.2, "{}: below the floor", CLASSES[class]);
            }
        }
    }

    #[test]
    fn hsv_round_trip() {
        for rgb in [
            [200u8, 30, 30],
            [40, 72, 170],
            [48, 150, 60],
            [10, 10, 10],
            [255, 255, 255],
        ] {
            let back = hsv_to_rgb(cartomatic_perception::features::colour::rgb_to_hsv(rgb));
            assert!(
                rgb.iter()
                    .zip(back)
                    .all(|(a, b)| (*a as i32 - b as i32).abs() <= 1),
                "{rgb:?} {back:?}"
            );
        }
    }
}
