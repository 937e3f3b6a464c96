//! The simulated CAROTTE arena: an apartment-like floor plan (outer walls, interior walls with
//! doors) and the objects of the ten classes standing on the floor, all deterministic from a seed.

use super::models::{CLASSES, ObjectInstance, build};
use super::shapes::{Primitive, Shape};
use nalgebra::{Matrix3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Arena parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArenaConfig {
    /// Extent along x (m).
    pub width_m: f32,
    /// Extent along y (m).
    pub depth_m: f32,
    /// Wall height (m).
    pub wall_height_m: f32,
    /// Number of objects, spread over the ten classes in turn (default 30: 3 per class).
    pub objects: usize,
    /// Share of objects placed against a wall.
    pub against_wall: f32,
    /// Share of objects placed beside another object (`clearance_m` to `clearance_m` + 0.2 m
    /// between their footprint circles).
    pub beside_other: f32,
    /// Least distance (m) between two objects' footprint circles (the circle holds the whole
    /// object, so their real shapes are at least this far apart). CAROTTE objects stand apart
    /// in the rooms; a robot's perception joins the parts of one object within a footprint
    /// smaller than this spacing (`segment::footprint`).
    pub clearance_m: f32,
}

impl Default for ArenaConfig {
    fn default() -> Self {
        Self {
            width_m: 12.0,
            depth_m: 8.0,
            wall_height_m: 1.2,
            objects: 30,
            against_wall: 0.3,
            beside_other: 0.2,
            clearance_m: 0.3,
        }
    }
}

/// A straight wall segment.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Wall {
    /// One end on the floor (m).
    pub from: [f32; 2],
    /// The other end (m).
    pub to: [f32; 2],
    /// Thickness (m).
    pub thickness: f32,
    /// Height (m).
    pub height: f32,
}

/// The arena: walls, objects and their primitives.
#[derive(Debug, Clone)]
pub struct Arena {
    /// Parameters it was built with.
    pub config: ArenaConfig,
    /// Seed it was built from.
    pub seed: u64,
    /// Wall segments.
    pub walls: Vec<Wall>,
    /// Door centres (kept free of objects so robots pass).
    pub doors: Vec<[f32; 2]>,
    /// Objects.
    pub objects: Vec<ObjectInstance>,
    /// Every primitive: walls (object 0) then objects.
    pub primitives: Vec<Primitive>,
}

/// Wall colour: a warm off-white.
const WALL_RGB: [u8; 3] = [196, 188, 170];
const DOOR_M: f32 = 1.0;
const WALL_T: f32 = 0.1;

impl Arena {
    /// Builds the arena of `seed`.
    pub fn generate(seed: u64, config: &ArenaConfig) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xA5E7_A000);
        let (w, d, h) = (config.width_m, config.depth_m, config.wall_height_m);
        let mut walls = vec![
            Wall {
                from: [0.0, 0.0],
                to: [w, 0.0],
                thickness: WALL_T,
                height: h,
            },
            Wall {
                from: [w, 0.0],
                to: [w, d],
                thickness: WALL_T,
                height: h,
            },
            Wall {
                from: [w, d],
                to: [0.0, d],
                thickness: WALL_T,
                height: h,
            },
            Wall {
                from: [0.0, d],
                to: [0.0, 0.0],
                thickness: WALL_T,
                height: h,
            },
        ];
        let mut doors = Vec::new();
        // A wall across x at 40-60 % of the width with two doors; the left part split across y
        // with one door, the right part split across y with one door: five rooms.
        let xs = w * rng.gen_range(0.4..0.6);
        let split = |from: [f32; 2],
                     to: [f32; 2],
                     n_doors: usize,
                     rng: &mut ChaCha8Rng,
                     walls: &mut Vec<Wall>,
                     doors: &mut Vec<[f32; 2]>| {
            let len = ((to[0] - from[0]).powi(2) + (to[1] - from[1]).powi(2)).sqrt();
            let mut cuts: Vec<f32> = (0..n_doors)
                .map(|k| {
                    let lo = (k as f32 + 0.15) / n_doors as f32;
                    let hi = (k as f32 + 0.85) / n_doors as f32;
                    rng.gen_range(lo..hi) * len
                })
                .collect();
            cuts.sort_by(f32::total_cmp);
            let dir = [(to[0] - from[0]) / len, (to[1] - from[1]) / len];
            let at = |s: f32| [from[0] + dir[0] * s, from[1] + dir[1] * s];
            let mut start = 0.0;
            for c in cuts {
                let (a, b) = ((c - DOOR_M / 2.0).max(0.0), (c + DOOR_M / 2.0).min(len));
                if a - start > 0.05 {
                    walls.push(Wall {
                        from: at(start),
                        to: at(a),
                        thickness: WALL_T,
                        height: h,
                    });
                }
                doors.push(at(c));
                start = b;
            }
            if len - start > 0.05 {
                walls.push(Wall {
                    from: at(start),
                    to: at(len),
                    thickness: WALL_T,
                    height: h,
                });
            }
        };
        split([xs, 0.0], [xs, d], 2, &mut rng, &mut walls, &mut doors);
        let yl = d * rng.gen_range(0.4..0.6);
        split([0.0, yl], [xs, yl], 1, &mut rng, &mut walls, &mut doors);
        let yr = d * rng.gen_range(0.35..0.65);
        split(
            [xs, yr],
            [w * rng.gen_range(0.75..0.9), yr],
            1,
            &mut rng,
            &mut walls,
            &mut doors,
        );

        let mut objects: Vec<ObjectInstance> = Vec::new();
        for i in 0..config.objects {
            let class = i % CLASSES.len();
            let id = i as u32 + 1;
            for attempt in 0..400 {
                let yaw = rng.gen_range(0.0..std::f32::consts::TAU);
                let mode = rng.gen_range(0.0..1.0f32);
                // Build first (its size decides where it fits), then place.
                let mut probe = build(
                    &mut ChaCha8Rng::seed_from_u64(seed ^ (id as u64) << 20),
                    id,
                    class,
                    [0.0, 0.0],
                    yaw,
                );
                let r = probe.radius;
                let xy = if mode < config.against_wall && attempt < 200 {
                    let wall = walls[rng.gen_range(0..walls.len())];
                    let s = rng.gen_range(0.0..1.0f32);
                    let p = [
                        wall.from[0] + (wall.to[0] - wall.from[0]) * s,
                        wall.from[1] + (wall.to[1] - wall.from[1]) * s,
                    ];
                    let len = ((wall.to[0] - wall.from[0]).powi(2)
                        + (wall.to[1] - wall.from[1]).powi(2))
                    .sqrt()
                    .max(1e-6);
                    let normal = [
                        -(wall.to[1] - wall.from[1]) / len,
                        (wall.to[0] - wall.from[0]) / len,
                    ];
                    let side = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
                    let off = WALL_T / 2.0 + r + rng.gen_range(0.02..0.08);
                    [p[0] + side * normal[0] * off, p[1] + side * normal[1] * off]
                } else if mode < config.against_wall + config.beside_other
                    && !objects.is_empty()
                    && attempt < 200
                {
                    let other = &objects[rng.gen_range(0..objects.len())];
                    let a = rng.gen_range(0.0..std::f32::consts::TAU);
                    let dist = other.radius + r + config.clearance_m + rng.gen_range(0.0..0.2);
                    [other.xy[0] + dist * a.cos(), other.xy[1] + dist * a.sin()]
                } else {
                    [rng.gen_range(0.3..w - 0.3), rng.gen_range(0.3..d - 0.3)]
                };
                probe = build(
                    &mut ChaCha8Rng::seed_from_u64(seed ^ (id as u64) << 20),
                    id,
                    class,
                    xy,
                    yaw,
                );
                if fits(&probe, &walls, &doors, &objects, [w, d], config.clearance_m) {
                    objects.push(probe);
                    break;
                }
            }
        }
        let mut primitives: Vec<Primitive> = walls.iter().map(wall_primitive).collect();
        for o in &objects {
            primitives.extend_from_slice(&o.primitives);
        }
        Self {
            config: config.clone(),
            seed,
            walls,
            doors,
            objects,
            primitives,
        }
    }

    /// The walls as a floor plan (`cartomatic_proto::floorplan`): what the server masks and
    /// draws, and what an agent corrects its pose against.
    pub fn floor_plan(&self) -> Vec<cartomatic_proto::floorplan::Wall> {
        self.walls
            .iter()
            .map(|w| cartomatic_proto::floorplan::Wall {
                from: w.from.map(f64::from),
                to: w.to.map(f64::from),
                thickness: f64::from(w.thickness),
            })
            .collect()
    }

    /// Ground truth as JSON: objects (id, class, position, yaw, size) and walls.
    pub fn ground_truth(&self) -> serde_json::Value {
        let objects: Vec<_> = self
            .objects
            .iter()
            .map(|o| {
                serde_json::json!({
                    "id": o.id,
                    "class": CLASSES[o.class],
                    "position": [o.xy[0], o.xy[1], o.size[2] / 2.0],
                    "yaw": o.yaw,
                    "size": o.size,
                })
            })
            .collect();
        serde_json::json!({
            "seed": self.seed,
            "arena": {"width_m": self.config.width_m, "depth_m": self.config.depth_m},
            "objects": objects,
            "walls": self.walls,
            "doors": self.doors,
        })
    }

    /// True when a disc of `radius` at `xy` touches no wall and no object.
    pub fn is_free(&self, xy: [f32; 2], radius: f32) -> bool {
        self.walls
            .iter()
            .all(|w| segment_distance(xy, w) > radius + w.thickness / 2.0)
            && self
                .objects
                .iter()
                .all(|o| dist(xy, o.xy) > radius + o.radius * 0.8)
            && xy[0] > radius
            && xy[1] > radius
            && xy[0] < self.config.width_m - radius
            && xy[1] < self.config.depth_m - radius
    }
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Distance from a point to a wall's centre line.
pub fn segment_distance(p: [f32; 2], w: &Wall) -> f32 {
    let (ax, ay, bx, by) = (w.from[0], w.from[1], w.to[0], w.to[1]);
    let (dx, dy) = (bx - ax, by - ay);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - ax) * dx + (p[1] - ay) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [ax + t * dx, ay + t * dy])
}

/// Placement test: inside the arena, its footprint circle (which holds the whole object) at
/// least 2 cm clear of the walls and `clearance` clear of other objects, away from doors.
fn fits(
    o: &ObjectInstance,
    walls: &[Wall],
    doors: &[[f32; 2]],
    others: &[ObjectInstance],
    [w, d]: [f32; 2],
    clearance: f32,
) -> bool {
    let r = o.radius + 0.02;
    o.xy[0] > r + WALL_T
        && o.xy[1] > r + WALL_T
        && o.xy[0] < w - r - WALL_T
        && o.xy[1] < d - r - WALL_T
        && walls
            .iter()
            .all(|wall| segment_distance(o.xy, wall) >= r + wall.thickness / 2.0)
        && doors.iter().all(|door| dist(o.xy, *door) > o.radius + 0.6)
        && others
            .iter()
            .all(|p| dist(o.xy, p.xy) > o.radius + p.radius + clearance)
}

fn wall_primitive(w: &Wall) -> Primitive {
    let (dx, dy) = (w.to[0] - w.from[0], w.to[1] - w.from[1]);
    let len = (dx * dx + dy * dy).sqrt();
    let yaw = dy.atan2(dx);
    let axes: Matrix3<f32> =
        nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner();
    Primitive {
        shape: Shape::Box {
            centre: Point3::new(
                (w.from[0] + w.to[0]) / 2.0,
                (w.from[1] + w.to[1]) / 2.0,
                w.height / 2.0,
            ),
            // Walls overlap at their ends by half a thickness so corners are closed.
            half: Vector3::new(
                len / 2.0 + w.thickness / 2.0,
                w.thickness / 2.0,
                w.height / 2.0,
            ),
            axes,
        },
        rgb: WALL_RGB,
        object: 0,
        texture: 6.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arena_is_deterministic_and_objects_do_not_overlap() {
        let c = ArenaConfig::default();
        let a = Arena::generate(42, &c);
        let b = Arena::generate(42, &c);
        assert_eq!(a.ground_truth(), b.ground_truth());
        assert_ne!(a.ground_truth(), Arena::generate(43, &c).ground_truth());
        assert_eq!(a.objects.len(), 30, "all objects placed");
        for class in 0..CLASSES.len() {
            assert_eq!(a.objects.iter().filter(|o| o.class == class).count(), 3);
        }
        for (i, o) in a.objects.iter().enumerate() {
            for p in &a.objects[i + 1..] {
                assert!(
                    dist(o.xy, p.xy) > 0.8 * (o.radius + p.radius),
                    "objects {} and {} overlap",
                    o.id,
                    p.id
                );
            }
        }
        assert!(a.walls.len() >= 8 && a.doors.len() == 4);
    }
}
