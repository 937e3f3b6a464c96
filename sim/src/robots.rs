//! Robots driving collision-free exploration paths through the arena at about 0.3 m/s, and the
//! poses their LIDAR localisation would report: the true pose plus a slow drift and white noise
//! (about 5 cm and 1° in all).
//!
//! Paths: an occupancy grid (10 cm cells, obstacles inflated by the robot's radius), breadth-first
//! search to a random free goal, the path shortened by line of sight; then the next goal. Robots
//! avoid walls and objects, not each other (they are not rendered).

use super::arena::Arena;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// Robot parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Driving speed (m/s).
    pub speed_mps: f32,
    /// Turning speed on the spot (rad/s).
    pub turn_rate: f32,
    /// Clearance kept from walls and objects (m).
    pub radius_m: f32,
    /// Trajectories are planned this far ahead (s).
    pub horizon_s: f32,
    /// Localisation error: white noise σ (m) and drift amplitude (m).
    pub position_noise_m: f32,
    /// See `position_noise_m`.
    pub position_drift_m: f32,
    /// Heading error: white noise σ (rad) and drift amplitude (rad).
    pub heading_noise_rad: f32,
    /// See `heading_noise_rad`.
    pub heading_drift_rad: f32,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            speed_mps: 0.3,
            turn_rate: 1.0,
            radius_m: 0.25,
            horizon_s: 900.0,
            position_noise_m: 0.02,
            position_drift_m: 0.035,
            heading_noise_rad: 0.005,
            heading_drift_rad: 0.012,
        }
    }
}

/// A planar pose on the floor.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose2 {
    /// Position (m).
    pub x: f32,
    /// Position (m).
    pub y: f32,
    /// Heading (rad).
    pub yaw: f32,
}

impl Pose2 {
    /// `map_from_robot` as a 3-D transform (robot origin on the floor).
    pub fn map_from_robot(&self) -> Isometry3<f32> {
        Isometry3::from_parts(
            Translation3::new(self.x, self.y, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw),
        )
    }
}

/// One robot's planned motion: keyframes `(t, pose)` with straight drives and turns between.
#[derive(Debug, Clone)]
pub struct Trajectory {
    keys: Vec<(f32, Pose2)>,
    drift: [(f32, f32, f32); 6],
    noise_seed: u64,
    config: RobotConfig,
}

struct Grid {
    w: usize,
    h: usize,
    cell: f32,
    free: Vec<bool>,
}

impl Grid {
    fn new(arena: &Arena, clearance: f32) -> Self {
        let cell = 0.1;
        let (w, h) = (
            (arena.config.width_m / cell) as usize,
            (arena.config.depth_m / cell) as usize,
        );
        let free = (0..w * h)
            .map(|i| {
                let xy = [((i % w) as f32 + 0.5) * cell, ((i / w) as f32 + 0.5) * cell];
                arena.is_free(xy, clearance)
            })
            .collect();
        Self { w, h, cell, free }
    }
    fn centre(&self, i: usize) -> [f32; 2] {
        [
            ((i % self.w) as f32 + 0.5) * self.cell,
            ((i / self.w) as f32 + 0.5) * self.cell,
        ]
    }
    fn index(&self, xy: [f32; 2]) -> Option<usize> {
        let (u, v) = ((xy[0] / self.cell).floor(), (xy[1] / self.cell).floor());
        (u >= 0.0 && v >= 0.0 && (u as usize) < self.w && (v as usize) < self.h)
            .then(|| v as usize * self.w + u as usize)
    }
    fn line_free(&self, a: [f32; 2], b: [f32; 2]) -> bool {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let steps = (len / 0.05).ceil() as usize + 1;
        (0..=steps).all(|k| {
            let s = k as f32 / steps as f32;
            self.index([a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s])
                .is_some_and(|i| self.free[i])
        })
    }
    /// The free cell nearest `xy` within `within` (m), if any.
    fn nearest_free(&self, xy: [f32; 2], within: f32) -> Option<usize> {
        if let Some(i) = self.index(xy).filter(|&i| self.free[i]) {
            return Some(i);
        }
        let r = (within / self.cell).ceil() as isize;
        let (u0, v0) = (
            (xy[0] / self.cell).floor() as isize,
            (xy[1] / self.cell).floor() as isize,
        );
        let mut best: Option<(f32, usize)> = None;
        for dv in -r..=r {
            for du in -r..=r {
                let (u, v) = (u0 + du, v0 + dv);
                if u < 0 || v < 0 || u >= self.w as isize || v >= self.h as isize {
                    continue;
                }
                let i = v as usize * self.w + u as usize;
                let c = self.centre(i);
                let d = (c[0] - xy[0]).hypot(c[1] - xy[1]);
                if self.free[i] && d <= within && best.is_none_or(|b| d < b.0) {
                    best = Some((d, i));
                }
            }
        }
        best.map(|b| b.1)
    }
    /// Breadth-first path (8-connected) from `a` to `b`, as cell centres.
    fn path(&self, a: usize, b: usize) -> Option<Vec<[f32; 2]>> {
        let mut prev = vec![usize::MAX; self.w * self.h];
        let mut queue = VecDeque::from([a]);
        prev[a] = a;
        while let Some(i) = queue.pop_front() {
            if i == b {
                let mut out = vec![self.centre(b)];
                let mut k = b;
                while k != a {
                    k = prev[k];
                    out.push(self.centre(k));
                }
                out.reverse();
                return Some(out);
            }
            let (u, v) = ((i % self.w) as isize, (i / self.w) as isize);
            for (du, dv) in [
                (1isize, 0isize),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (x, y) = (u + du, v + dv);
                if x < 0 || y < 0 || x >= self.w as isize || y >= self.h as isize {
                    continue;
                }
                let j = y as usize * self.w + x as usize;
                // Diagonal moves only between free orthogonal neighbours (no corner cutting).
                let corner_ok = du == 0
                    || dv == 0
                    || (self.free[v as usize * self.w + x as usize]
                        && self.free[y as usize * self.w + u as usize]);
                if self.free[j] && prev[j] == usize::MAX && corner_ok {
                    prev[j] = i;
                    queue.push_back(j);
                }
            }
        }
        None
    }
}

/// Drives `pose` along `path` (cell centres), shortened by line of sight: a turn on the spot
/// then a straight drive per leg, each a keyframe.
fn drive(
    grid: &Grid,
    path: &[[f32; 2]],
    pose: &mut Pose2,
    t: &mut f32,
    config: &RobotConfig,
    keys: &mut Vec<(f32, Pose2)>,
) {
    let mut waypoints = Vec::new();
    let mut anchor = 0;
    while anchor + 1 < path.len() {
        let mut next = anchor + 1;
        while next + 1 < path.len() && grid.line_free(path[anchor], path[next + 1]) {
            next += 1;
        }
        waypoints.push(path[next]);
        anchor = next;
    }
    for wp in waypoints {
        let (dx, dy) = (wp[0] - pose.x, wp[1] - pose.y);
        let len = (dx * dx + dy * dy).sqrt();
        if len < 1e-3 {
            continue;
        }
        turn(pose, dy.atan2(dx), t, config, keys);
        *t += len / config.speed_mps;
        pose.x = wp[0];
        pose.y = wp[1];
        keys.push((*t, *pose));
    }
}

/// Turns on the spot to `yaw`.
fn turn(
    pose: &mut Pose2,
    yaw: f32,
    t: &mut f32,
    config: &RobotConfig,
    keys: &mut Vec<(f32, Pose2)>,
) {
    *t += wrap(yaw - pose.yaw).abs() / config.turn_rate;
    pose.yaw = yaw;
    keys.push((*t, *pose));
}

/// Exploration from `cell` at time `t` until the horizon: random free goals, each reached by
/// the shortest path.
fn explore(
    grid: &Grid,
    free_cells: &[usize],
    rng: &mut ChaCha8Rng,
    mut cell: usize,
    mut pose: Pose2,
    mut t: f32,
    config: &RobotConfig,
    keys: &mut Vec<(f32, Pose2)>,
) {
    let mut failures = 0;
    while t < config.horizon_s && failures < 50 && !free_cells.is_empty() {
        let goal = free_cells[rng.gen_range(0..free_cells.len())];
        let Some(path) = grid.path(cell, goal).filter(|p| p.len() > 5) else {
            failures += 1;
            continue;
        };
        drive(grid, &path, &mut pose, &mut t, config, keys);
        cell = goal;
    }
}

impl Trajectory {
    /// Plans robot `index` (0-based) of the arena, deterministically from `seed`.
    pub fn plan(arena: &Arena, index: usize, seed: u64, config: &RobotConfig) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0B07_0000 ^ ((index as u64) << 32));
        let grid = Grid::new(arena, config.radius_m);
        let free_cells: Vec<usize> = (0..grid.free.len()).filter(|&i| grid.free[i]).collect();
        let mut keys = Vec::new();
        if let Some(&start) = free_cells.get(rng.gen_range(0..free_cells.len().max(1))) {
            let t = 0.0f32;
            let p = grid.centre(start);
            let pose = Pose2 {
                x: p[0],
                y: p[1],
                yaw: rng.gen_range(-3.1..3.1),
            };
            keys.push((t, pose));
            explore(
                &grid,
                &free_cells,
                &mut rng,
                start,
                pose,
                t,
                config,
                &mut keys,
            );
        }
        let drift = std::array::from_fn(|_| {
            (
                rng.gen_range(0.0..std::f32::consts::TAU),
                rng.gen_range(40.0..90.0),
                rng.gen_range(0.5..1.0),
            )
        });
        Self {
            keys,
            drift,
            noise_seed: rng.r#gen(),
            config: config.clone(),
        }
    }

    /// Sends the robot, from where it is at time `t`, to `goal` by the shortest free path (to
    /// the nearest free cell within half a metre when `goal` itself is too close to something),
    /// turns it to `goal.yaw`, holds it there `dwell_s`, then lets it explore again from there
    /// (new random goals, drawn from the seed and `t`). What was planned after `t` is replaced.
    /// Returns the time it is in place, facing the goal; `None` (and nothing changed) when the
    /// goal cannot be reached.
    ///
    /// This is how a simulated robot takes a look request (issue #19, item 3).
    pub fn divert(&mut self, arena: &Arena, t: f32, goal: Pose2, dwell_s: f32) -> Option<f32> {
        let grid = Grid::new(arena, self.config.radius_m);
        let here = self.pose_at(t);
        let from = grid.nearest_free([here.x, here.y], 0.5)?;
        let to = grid.nearest_free([goal.x, goal.y], 0.5)?;
        let path = grid.path(from, to)?;
        let keep = self.keys.partition_point(|(kt, _)| *kt <= t);
        let mut keys = self.keys[..keep].to_vec();
        let (mut pose, mut now) = (here, t);
        keys.push((now, pose));
        drive(&grid, &path, &mut pose, &mut now, &self.config, &mut keys);
        turn(&mut pose, goal.yaw, &mut now, &self.config, &mut keys);
        let arrived = now;
        now += dwell_s.max(0.0);
        keys.push((now, pose));
        let free_cells: Vec<usize> = (0..grid.free.len()).filter(|&i| grid.free[i]).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(self.noise_seed ^ u64::from(t.to_bits()) << 16);
        let horizon = RobotConfig {
            horizon_s: self.config.horizon_s.max(now + 60.0),
            ..self.config.clone()
        };
        explore(
            &grid,
            &free_cells,
            &mut rng,
            to,
            pose,
            now,
            &horizon,
            &mut keys,
        );
        self.keys = keys;
        Some(arrived)
    }

    /// Duration planned (s).
    pub fn duration(&self) -> f32 {
        self.keys.last().map_or(0.0, |k| k.0)
    }

    /// True pose at time `t` (s), held at the ends.
    pub fn pose_at(&self, t: f32) -> Pose2 {
        let Some(first) = self.keys.first() else {
            return Pose2 {
                x: 0.0,
                y: 0.0,
                yaw: 0.0,
            };
        };
        if t <= first.0 {
            return first.1;
        }
        let k = self.keys.partition_point(|(kt, _)| *kt <= t);
        let Some(&(t1, p1)) = self.keys.get(k) else {
            return self.keys[self.keys.len() - 1].1;
        };
        let (t0, p0) = self.keys[k - 1];
        let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
        Pose2 {
            x: p0.x + (p1.x - p0.x) * s,
            y: p0.y + (p1.y - p0.y) * s,
            yaw: wrap(p0.yaw + wrap(p1.yaw - p0.yaw) * s),
        }
    }

    /// The pose the localisation reports at time `t`: the true pose plus a slow drift (sums of
    /// sinusoids with random phases and periods of 40 to 90 s) and white noise drawn from
    /// `(seed, t)`, so it is reproducible.
    pub fn reported_pose_at(&self, t: f32) -> Pose2 {
        let p = self.pose_at(t);
        let drift = |k: usize| {
            let (phase, period, amp) = self.drift[k];
            amp * (phase + t * std::f32::consts::TAU / period).sin()
        };
        let mut rng =
            ChaCha8Rng::seed_from_u64(self.noise_seed ^ (t * 1000.0).round() as i64 as u64);
        let mut gauss = || -> f32 {
            // Box-Muller on two uniform draws.
            let (u1, u2): (f32, f32) = (rng.gen_range(1e-7..1.0), rng.r#gen());
            (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
        };
        let c = &self.config;
        Pose2 {
            x: p.x
                + c.position_drift_m * (drift(0) + drift(1)) / 2.0
                + c.position_noise_m * gauss(),
            y: p.y
                + c.position_drift_m * (drift(2) + drift(3)) / 2.0
                + c.position_noise_m * gauss(),
            yaw: wrap(
                p.yaw
                    + c.heading_drift_rad * (drift(4) + drift(5)) / 2.0
                    + c.heading_noise_rad * gauss(),
            ),
        }
    }
}

/// Angle wrapped to (−π, π].
pub fn wrap(a: f32) -> f32 {
    let t = std::f32::consts::TAU;
    let r = (a + std::f32::consts::PI).rem_euclid(t) - std::f32::consts::PI;
    if r <= -std::f32::consts::PI { r + t } else { r }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::arena::ArenaConfig;

    /// Checks every 0.1 s of `traj` from step `from` to `to`: clear of walls and objects, and
    /// never faster than its speed.
    fn drives_free_at_speed(
        traj: &Trajectory,
        arena: &Arena,
        config: &RobotConfig,
        from: u32,
        to: u32,
    ) {
        let mut prev = traj.pose_at(from as f32 * 0.1);
        for k in from + 1..to {
            let t = k as f32 * 0.1;
            let p = traj.pose_at(t);
            assert!(
                arena.is_free([p.x, p.y], config.radius_m * 0.6),
                "hits something at t={t}"
            );
            let step = (p.x - prev.x).hypot(p.y - prev.y);
            assert!(step <= config.speed_mps * 0.1 + 1e-4, "too fast at t={t}");
            prev = p;
        }
    }

    #[test]
    fn robots_drive_collision_free_at_their_speed() {
        let arena = Arena::generate(3, &ArenaConfig::default());
        let config = RobotConfig {
            horizon_s: 200.0,
            ..RobotConfig::default()
        };
        for r in 0..7 {
            let traj = Trajectory::plan(&arena, r, 3, &config);
            assert!(
                traj.duration() >= 200.0,
                "robot {r} stopped at {}",
                traj.duration()
            );
            drives_free_at_speed(&traj, &arena, &config, 0, 2000);
            let (p, q) = (traj.pose_at(50.0), traj.reported_pose_at(50.0));
            let err = ((p.x - q.x).powi(2) + (p.y - q.y).powi(2)).sqrt();
            assert!(err < 0.15, "localisation error {err}");
            assert_eq!(q, traj.reported_pose_at(50.0));
        }
    }

    #[test]
    fn a_diverted_robot_reaches_its_goal_facing_it_and_explores_on() {
        let arena = Arena::generate(3, &ArenaConfig::default());
        let config = RobotConfig {
            horizon_s: 200.0,
            ..RobotConfig::default()
        };
        let mut traj = Trajectory::plan(&arena, 0, 3, &config);
        let before = traj.pose_at(20.0);
        // A goal across the arena, somewhere free.
        let goal = (0..400)
            .map(|k| Pose2 {
                x: arena.config.width_m * ((k % 20) as f32 + 0.5) / 20.0,
                y: arena.config.depth_m * ((k / 20) as f32 + 0.5) / 20.0,
                yaw: 1.0,
            })
            .filter(|g| arena.is_free([g.x, g.y], config.radius_m))
            .max_by(|a, b| {
                let d = |g: &Pose2| (g.x - before.x).hypot(g.y - before.y);
                d(a).total_cmp(&d(b))
            })
            .expect("a free goal");
        let arrived = traj.divert(&arena, 20.0, goal, 2.0).expect("reachable");
        assert!(arrived > 20.0);
        assert_eq!(traj.pose_at(20.0), before, "the past is kept");
        for t in [arrived, arrived + 1.0] {
            let p = traj.pose_at(t);
            assert!(
                (p.x - goal.x).hypot(p.y - goal.y) < 0.15,
                "at the goal at {t}: {p:?}"
            );
            assert!(wrap(p.yaw - goal.yaw).abs() < 1e-3, "facing it at {t}");
        }
        drives_free_at_speed(&traj, &arena, &config, 200, 2000);
        assert!(traj.duration() >= 200.0, "it explores on");
        // Into a wall: refused, nothing changed.
        let plan = traj.clone();
        let wall = Pose2 {
            x: -5.0,
            y: -5.0,
            yaw: 0.0,
        };
        assert_eq!(traj.divert(&arena, 30.0, wall, 1.0), None);
        assert_eq!(traj.pose_at(100.0), plan.pose_at(100.0));
    }
}
