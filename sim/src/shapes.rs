//! Ray-castable primitives of the simulated arena: oriented boxes, vertical cylinders (and discs,
//! their flat case) and spheres, each with a colour and the ground-truth id of its owner.
//!
//! All maths in `f32` in the `map` frame (z up): a 640×480 frame casts 307 200 rays, and the
//! renderer's budget is a few tens of nanoseconds per ray.

use nalgebra::{Matrix3, Point3, Vector3};

/// Geometry of a primitive, in `map` coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Box with centre, half extents along its own axes, and rotation (columns are its axes).
    Box {
        /// Centre.
        centre: Point3<f32>,
        /// Half extents along the box axes.
        half: Vector3<f32>,
        /// Box axes as columns (map-from-box rotation).
        axes: Matrix3<f32>,
    },
    /// Cylinder with a vertical axis (a disc when flat), from `z0` to `z1`.
    Cylinder {
        /// Axis position in the floor plane.
        centre_xy: [f32; 2],
        /// Radius.
        radius: f32,
        /// Bottom height.
        z0: f32,
        /// Top height.
        z1: f32,
    },
    /// Cylinder with an arbitrary axis from `a` to `b` (legs, poles, spokes, fan heads).
    Capsule {
        /// One end of the axis.
        a: Point3<f32>,
        /// The other end.
        b: Point3<f32>,
        /// Radius.
        radius: f32,
    },
    /// Sphere.
    Sphere {
        /// Centre.
        centre: Point3<f32>,
        /// Radius.
        radius: f32,
    },
}

/// A primitive with its surface colour and owner (0 for walls and floor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitive {
    /// Geometry.
    pub shape: Shape,
    /// Base colour.
    pub rgb: [u8; 3],
    /// Ground-truth object id, 0 for the arena itself.
    pub object: u32,
    /// Amplitude (0-255 scale) of the procedural texture on the colour.
    pub texture: f32,
}

/// A ray hit: distance along the (unit) ray and the outward surface normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray (m).
    pub t: f32,
    /// Unit outward normal at the hit.
    pub normal: Vector3<f32>,
}

impl Shape {
    /// Nearest hit with `t` in `(t_min, t_max)` of the ray `o + t·d` (`d` unit length).
    /// For many rays from one origin, [`Prepared`] does the origin's share of the work once.
    pub fn intersect(
        &self,
        o: &Point3<f32>,
        d: &Vector3<f32>,
        t_min: f32,
        t_max: f32,
    ) -> Option<Hit> {
        Prepared::new(self, o).intersect(d, t_min, t_max)
    }

    /// A bounding sphere (centre, radius) for culling and screen binning.
    pub fn bounding_sphere(&self) -> (Point3<f32>, f32) {
        match self {
            Shape::Box { centre, half, .. } => (*centre, half.norm()),
            Shape::Cylinder {
                centre_xy,
                radius,
                z0,
                z1,
            } => {
                let h = (z1 - z0) * 0.5;
                (
                    Point3::new(centre_xy[0], centre_xy[1], (z0 + z1) * 0.5),
                    (h * h + radius * radius).sqrt(),
                )
            }
            Shape::Capsule { a, b, radius } => {
                (nalgebra::center(a, b), (b - a).norm() * 0.5 + radius)
            }
            Shape::Sphere { centre, radius } => (*centre, *radius),
        }
    }

    /// A bounding box as centre, half extents and axes (columns): the box itself for a box,
    /// the axis-aligned box of the others. Used for tight screen bounds.
    pub fn bounding_box(&self) -> (Point3<f32>, Vector3<f32>, Matrix3<f32>) {
        match self {
            Shape::Box { centre, half, axes } => (*centre, *half, *axes),
            Shape::Cylinder {
                centre_xy,
                radius,
                z0,
                z1,
            } => (
                Point3::new(centre_xy[0], centre_xy[1], (z0 + z1) * 0.5),
                Vector3::new(*radius, *radius, (z1 - z0) * 0.5),
                Matrix3::identity(),
            ),
            Shape::Capsule { a, b, radius } => {
                let lo = a.coords.inf(&b.coords).add_scalar(-radius);
                let hi = a.coords.sup(&b.coords).add_scalar(*radius);
                (
                    Point3::from((lo + hi) * 0.5),
                    (hi - lo) * 0.5,
                    Matrix3::identity(),
                )
            }
            Shape::Sphere { centre, radius } => {
                (*centre, Vector3::repeat(*radius), Matrix3::identity())
            }
        }
    }

    /// Axis-aligned footprint in the floor plane: `[min_x, min_y, max_x, max_y]`.
    pub fn footprint(&self) -> [f32; 4] {
        let (c, r) = self.bounding_sphere();
        [c.x - r, c.y - r, c.x + r, c.y + r]
    }
}

/// A bounding sphere seen from the ray origin: its centre relative to the origin, the squared
/// norm of that, and its squared radius.
#[derive(Debug, Clone, Copy)]
pub struct Bound {
    oc: Vector3<f32>,
    oc2: f32,
    r2: f32,
}

impl Bound {
    fn new(o: &Point3<f32>, c: &Point3<f32>, r2: f32) -> Self {
        let oc = c - o;
        Self {
            oc,
            oc2: oc.norm_squared(),
            r2,
        }
    }

    /// True when the ray `t·d`, `t` in `(t_min, t_max)`, cannot touch the sphere.
    #[inline(always)]
    fn misses(&self, d: &Vector3<f32>, t_min: f32, t_max: f32) -> bool {
        let tca = self.oc.dot(d);
        let d2 = self.oc2 - tca * tca;
        if d2 > self.r2 {
            return true;
        }
        // The chord is tca ± sqrt(r2 - d2); miss if it lies wholly outside (t_min, t_max).
        let half_chord2 = self.r2 - d2;
        let before = tca < t_min && (t_min - tca) * (t_min - tca) > half_chord2;
        let after = tca > t_max && (tca - t_max) * (tca - t_max) > half_chord2;
        before || after
    }
}

/// A shape made ready for rays from one origin (a camera casting a frame): every term that
/// depends only on the origin is computed once, so a ray test costs only its direction's share.
#[derive(Debug, Clone, Copy)]
pub enum Prepared {
    /// An oriented box: slab bounds along its axes relative to the origin.
    Box {
        /// Bounding sphere.
        bound: Bound,
        /// Map-to-box rotation.
        axes_t: Matrix3<f32>,
        /// Box-to-map rotation (normals).
        axes: Matrix3<f32>,
        /// Slab bounds along each box axis, relative to the origin: `-half - lo`, `half - lo`.
        slabs: [[f32; 2]; 3],
    },
    /// A vertical cylinder.
    Cylinder {
        /// Origin relative to the axis in the floor plane.
        oxy: [f32; 2],
        /// `|oxy|² - r²`.
        c: f32,
        /// Squared radius.
        r2: f32,
        /// Cap heights relative to the origin (top, bottom).
        caps: [f32; 2],
    },
    /// A rod between two points.
    Capsule {
        /// Bounding sphere.
        bound: Bound,
        /// Unit axis.
        u: Vector3<f32>,
        /// Length.
        len: f32,
        /// Origin relative to the first end.
        oa: Vector3<f32>,
        /// `oa·u`.
        oau: f32,
        /// Part of `oa` perpendicular to the axis.
        op: Vector3<f32>,
        /// `|op|² - r²`.
        qc: f32,
        /// Radius.
        r: f32,
    },
    /// A sphere.
    Sphere {
        /// Origin relative to the centre.
        oc: Vector3<f32>,
        /// `|oc|² - r²`.
        c: f32,
        /// `1 / r`.
        inv_r: f32,
    },
    /// A shape no ray can hit (a rod of zero length).
    Empty,
}

impl Prepared {
    /// `shape` seen from `o`.
    pub fn new(shape: &Shape, o: &Point3<f32>) -> Self {
        match shape {
            Shape::Box { centre, half, axes } => {
                let lo = axes.transpose() * (o - centre);
                Prepared::Box {
                    bound: Bound::new(o, centre, half.norm_squared()),
                    axes_t: axes.transpose(),
                    axes: *axes,
                    slabs: std::array::from_fn(|k| [-half[k] - lo[k], half[k] - lo[k]]),
                }
            }
            Shape::Cylinder {
                centre_xy,
                radius,
                z0,
                z1,
            } => {
                let oxy = [o.x - centre_xy[0], o.y - centre_xy[1]];
                Prepared::Cylinder {
                    oxy,
                    c: oxy[0] * oxy[0] + oxy[1] * oxy[1] - radius * radius,
                    r2: radius * radius,
                    caps: [z1 - o.z, z0 - o.z],
                }
            }
            Shape::Capsule { a, b, radius } => {
                let axis = b - a;
                let len = axis.norm();
                if len <= 0.0 {
                    return Prepared::Empty;
                }
                let r = (b - a).norm() * 0.5 + radius;
                let u = axis / len;
                let oa = o - a;
                let oau = oa.dot(&u);
                let op = oa - u * oau;
                Prepared::Capsule {
                    bound: Bound::new(o, &nalgebra::center(a, b), r * r),
                    u,
                    len,
                    oa,
                    oau,
                    op,
                    qc: op.norm_squared() - radius * radius,
                    r: *radius,
                }
            }
            Shape::Sphere { centre, radius } => {
                let oc = o - centre;
                Prepared::Sphere {
                    oc,
                    c: oc.norm_squared() - radius * radius,
                    inv_r: 1.0 / radius,
                }
            }
        }
    }

    /// Nearest hit with `t` in `(t_min, t_max)` of the ray `o + t·d` (`d` unit length, `o` the
    /// origin this was prepared for).
    #[inline]
    pub fn intersect(&self, d: &Vector3<f32>, t_min: f32, t_max: f32) -> Option<Hit> {
        match self {
            Prepared::Box {
                bound,
                axes_t,
                axes,
                slabs,
            } => {
                // Cheap rejection by the bounding sphere first (most tests are misses, or lie
                // beyond the nearest hit so far), then the slab test in the box frame.
                if bound.misses(d, t_min, t_max) {
                    return None;
                }
                let ld = axes_t * d;
                let (mut t0, mut t1) = (t_min, t_max);
                let mut axis = 0usize;
                let mut sign = 1.0f32;
                for k in 0..3 {
                    let [na, nb] = slabs[k];
                    if ld[k].abs() < 1e-12 {
                        // Parallel to the slab: inside it (na ≤ 0 ≤ nb) or a miss.
                        if na > 0.0 || nb < 0.0 {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / ld[k];
                    let (mut ta, mut tb) = (na * inv, nb * inv);
                    let mut s = -1.0;
                    if ta > tb {
                        std::mem::swap(&mut ta, &mut tb);
                        s = 1.0;
                    }
                    if ta > t0 {
                        t0 = ta;
                        axis = k;
                        sign = s;
                    }
                    t1 = t1.min(tb);
                    if t0 > t1 {
                        return None;
                    }
                }
                if t0 <= t_min {
                    return None;
                }
                Some(Hit {
                    t: t0,
                    normal: axes.column(axis) * sign,
                })
            }
            Prepared::Cylinder { oxy, c, r2, caps } => {
                let [ox, oy] = *oxy;
                let mut best: Option<Hit> = None;
                // Side.
                let a = d.x * d.x + d.y * d.y;
                if a > 1e-12 {
                    let b = ox * d.x + oy * d.y;
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / a;
                        let z = t * d.z;
                        if t > t_min && t < t_max && z >= caps[1] && z <= caps[0] {
                            let n = Vector3::new(ox + t * d.x, oy + t * d.y, 0.0) / r2.sqrt();
                            best = Some(Hit { t, normal: n });
                        }
                    }
                }
                // Caps.
                if d.z.abs() > 1e-12 {
                    for (zc, nz) in [(caps[0], 1.0f32), (caps[1], -1.0)] {
                        let t = zc / d.z;
                        if t > t_min && t < best.map_or(t_max, |h| h.t) {
                            let (x, y) = (ox + t * d.x, oy + t * d.y);
                            if x * x + y * y <= *r2 {
                                best = Some(Hit {
                                    t,
                                    normal: Vector3::new(0.0, 0.0, nz),
                                });
                            }
                        }
                    }
                }
                best
            }
            Prepared::Capsule {
                bound,
                u,
                len,
                oa,
                oau,
                op,
                qc,
                r,
            } => {
                if bound.misses(d, t_min, t_max) {
                    return None;
                }
                // A finite open cylinder (a rod) with flat end caps. Components perpendicular
                // to the axis:
                let du = d.dot(u);
                let dp = d - u * du;
                let qa = dp.norm_squared();
                let mut best: Option<Hit> = None;
                if qa > 1e-12 {
                    let qb = op.dot(&dp);
                    let disc = qb * qb - qa * qc;
                    if disc >= 0.0 {
                        let t = (-qb - disc.sqrt()) / qa;
                        if t > t_min && t < t_max {
                            let s = oau + du * t;
                            if (0.0..=*len).contains(&s) {
                                let n = (op + dp * t) / *r;
                                best = Some(Hit { t, normal: n });
                            }
                        }
                    }
                }
                if du.abs() > 1e-12 {
                    for (s_cap, sign) in [(0.0f32, -1.0f32), (*len, 1.0)] {
                        let t = (s_cap - oau) / du;
                        if t > t_min && t < best.map_or(t_max, |h| h.t) {
                            let p = oa + d * t - u * s_cap;
                            if p.norm_squared() <= r * r {
                                best = Some(Hit {
                                    t,
                                    normal: u * sign,
                                });
                            }
                        }
                    }
                }
                best
            }
            Prepared::Sphere { oc, c, inv_r } => {
                let b = oc.dot(d);
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let sq = disc.sqrt();
                let t = if -b - sq > t_min { -b - sq } else { -b + sq };
                if t <= t_min || t >= t_max {
                    return None;
                }
                Some(Hit {
                    t,
                    normal: (oc + d * t) * *inv_r,
                })
            }
            Prepared::Empty => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f32; 3], d: [f32; 3]) -> (Point3<f32>, Vector3<f32>) {
        (Point3::from(o), Vector3::from(d).normalize())
    }

    #[test]
    fn box_hit_distance_and_normal() {
        let s = Shape::Box {
            centre: Point3::new(2.0, 0.0, 0.5),
            half: Vector3::new(0.5, 0.5, 0.5),
            axes: Matrix3::identity(),
        };
        let (o, d) = ray([0.0, 0.0, 0.5], [1.0, 0.0, 0.0]);
        let h = s
            .intersect(&o, &d, 0.0, 10.0)
            .unwrap_or_else(|| panic!("miss"));
        assert!((h.t - 1.5).abs() < 1e-6);
        assert_eq!(h.normal, Vector3::new(-1.0, 0.0, 0.0));
        let (o, d) = ray([0.0, 2.0, 0.5], [1.0, 0.0, 0.0]);
        assert!(s.intersect(&o, &d, 0.0, 10.0).is_none());
    }

    #[test]
    fn cylinder_side_and_cap() {
        let s = Shape::Cylinder {
            centre_xy: [2.0, 0.0],
            radius: 0.2,
            z0: 0.0,
            z1: 0.4,
        };
        let (o, d) = ray([0.0, 0.0, 0.2], [1.0, 0.0, 0.0]);
        let h = s
            .intersect(&o, &d, 0.0, 10.0)
            .unwrap_or_else(|| panic!("miss"));
        assert!((h.t - 1.8).abs() < 1e-6 && (h.normal.x + 1.0).abs() < 1e-6);
        let (o, d) = ray([2.0, 0.0, 1.0], [0.0, 0.0, -1.0]);
        let h = s
            .intersect(&o, &d, 0.0, 10.0)
            .unwrap_or_else(|| panic!("miss"));
        assert!((h.t - 0.6).abs() < 1e-6 && h.normal.z > 0.99);
    }

    #[test]
    fn rod_and_sphere() {
        let rod = Shape::Capsule {
            a: Point3::new(1.0, -1.0, 0.3),
            b: Point3::new(1.0, 1.0, 0.3),
            radius: 0.05,
        };
        let (o, d) = ray([0.0, 0.0, 0.3], [1.0, 0.0, 0.0]);
        let h = rod
            .intersect(&o, &d, 0.0, 10.0)
            .unwrap_or_else(|| panic!("miss"));
        assert!((h.t - 0.95).abs() < 1e-5);
        let ball = Shape::Sphere {
            centre: Point3::new(3.0, 0.0, 0.3),
            radius: 0.5,
        };
        let h = ball
            .intersect(&o, &d, 0.0, 10.0)
            .unwrap_or_else(|| panic!("miss"));
        assert!((h.t - 2.5).abs() < 1e-5);
        assert!(ball.intersect(&o, &d, 0.0, 2.0).is_none());
    }
}
