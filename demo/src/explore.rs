//! The exploration model (issue #19, item 3): how soon the fleet brings every object of an
//! arena into a camera's view, passive (the robots' planned paths) or active (each robot's
//! [`robot_agent::look::Follower`] taking the server's explore targets,
//! [`cartomatic_fusion::world::Exploration::targets`]), without perception or networking, in
//! a few seconds per run instead of a real-time demo.
//!
//! It runs the same code as the demo for what decides where the robots go: the simulator's
//! trajectories and [`cartomatic_sim::Trajectory::divert`], the server's coverage grid fed
//! with the robots' reported poses once a second (their status period), its explore targets
//! marked with the nearest robot, and the agents' followers. What it leaves out is what a
//! robot makes of what it sees: an object counts as seen by a camera when its footprint
//! centre lies 0.6–4.5 m away ([`SIGHT_M`]), within the 57° field of view widened
//! by half the object's angular radius (a part of it in view is enough to segment), and no
//! wall is in between; it is found once seen in [`FOUND_AFTER`] frames at 5 Hz. Objects do
//! not hide each other, and there are no object look requests, so the model measures the
//! exploration alone: the real demo's time to a right map adds the classification and the
//! look requests (`cartomatic-active`).

use cartomatic_fusion::coverage::{Coverage, CoverageConfig};
use cartomatic_fusion::floorplan::{ArenaRect, Wall};
use cartomatic_fusion::world::Exploration;
use cartomatic_proto::LookRequests;
use cartomatic_sim::{Pose2, Simulation};
use robot_agent::look::{Follower, LookFollow};

/// Frames in view before an object counts as found (the server confirms an object from its
/// observations; one glimpse is not a map entry).
pub const FOUND_AFTER: u32 = 3;

/// How far a camera sees an object (m, to its centre): the simulated camera's and the
/// agent's depth limit, 4.5 m. The demo's observations reach that far: on an active run of
/// seed 27, 26 % of them were of objects more than 3.5 m away (the coverage counts only
/// 3.5 m as seen, where views are reliable). With 3.5 m here the model's passive fleet took
/// 82 s on 60 arenas to find 95 % of the objects, against 65 s for the demo's real runs on
/// five; with 4.5 m, 68 s.
pub const SIGHT_M: f64 = 4.5;

/// The frame rate of the model's robots (Hz), as the demo's.
pub const RATE_HZ: f64 = 5.0;

/// One model run: when each object of the arena was found (s; `None`: not within the run).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelRun {
    /// By object, in the arena's order.
    pub found_at: Vec<Option<f64>>,
    /// The share of the arena's floor the coverage counts seen at the end.
    pub seen_share: f64,
    /// Explore goals the robots took.
    pub goals: u64,
}

impl ModelRun {
    /// The time until `share` of the objects were found (s), if they were.
    pub fn time_to(&self, share: f64) -> Option<f64> {
        let mut t: Vec<f64> = self.found_at.iter().flatten().copied().collect();
        t.sort_by(f64::total_cmp);
        let need = (share * self.found_at.len() as f64).ceil() as usize;
        need.checked_sub(1).and_then(|k| t.get(k).copied())
    }
}

fn sees(p: Pose2, o: [f64; 2], radius: f64, walls: &[Wall]) -> bool {
    let (x, y) = (f64::from(p.x), f64::from(p.y));
    let (dx, dy) = (o[0] - x, o[1] - y);
    let d = dx.hypot(dy);
    let off = cartomatic_sim::robots::wrap((dy.atan2(dx) - f64::from(p.yaw)) as f32).abs();
    (0.6..=SIGHT_M).contains(&d)
        && f64::from(off)
            <= (CoverageConfig::default().fov_deg / 2.0).to_radians() + 0.5 * (radius / d).atan()
        && !walls
            .iter()
            .any(|w| cartomatic_fusion::look::crosses(w, [x, y], o))
}

/// Runs the model on `sim` for `duration_s`, its robots following the explore targets
/// (`active`) or their planned paths.
pub fn run(mut sim: Simulation, duration_s: f64, active: bool) -> ModelRun {
    let walls = sim.arena.floor_plan();
    let arena = ArenaRect {
        min: [0.0, 0.0, -0.5],
        max: [
            f64::from(sim.arena.config.width_m),
            f64::from(sim.arena.config.depth_m),
            3.0,
        ],
    };
    let mut exploration = Exploration {
        coverage: Coverage::new(arena, CoverageConfig::default()),
        walls: walls.clone(),
        robots: Vec::new(),
    };
    let objects: Vec<([f64; 2], f64)> = sim
        .arena
        .objects
        .iter()
        .map(|o| {
            (
                [f64::from(o.xy[0]), f64::from(o.xy[1])],
                f64::from(o.radius),
            )
        })
        .collect();
    let cfg = LookFollow::default();
    let n = sim.robots.len();
    let mut followers: Vec<Follower> = (0..n)
        .map(|r| Follower::new(&format!("r{}", r + 1), cfg.clone()))
        .collect();
    let mut seen = vec![0u32; objects.len()];
    let mut found_at = vec![None; objects.len()];
    let frames = (duration_s * RATE_HZ).ceil() as u64;
    let per_status = RATE_HZ.round() as u64;
    for k in 0..frames {
        let t = k as f64 / RATE_HZ;
        for traj in &sim.robots {
            let p = traj.pose_at(t as f32);
            for (i, &(o, radius)) in objects.iter().enumerate() {
                if sees(p, o, radius, &walls) {
                    seen[i] += 1;
                    if seen[i] == FOUND_AFTER {
                        found_at[i] = Some(t);
                    }
                }
            }
        }
        let reported: Vec<Pose2> = sim
            .robots
            .iter()
            .map(|r| r.reported_pose_at(t as f32))
            .collect();
        if k % per_status == 0 {
            // The robots' status reports, and the server's look requests of that second.
            exploration.robots = reported
                .iter()
                .enumerate()
                .map(|(r, p)| (format!("r{}", r + 1), [f64::from(p.x), f64::from(p.y)]))
                .collect();
            for p in &reported {
                exploration.coverage.look(
                    [f64::from(p.x), f64::from(p.y)],
                    f64::from(p.yaw),
                    &walls,
                );
            }
            if active {
                let body = LookRequests {
                    requests: Vec::new(),
                    explore: exploration.targets(),
                    objects_per_m2: None,
                };
                let bytes = serde_json::to_vec(&body).unwrap_or_default();
                for f in &followers {
                    f.receiver()(&bytes);
                }
            }
        }
        if !active {
            continue;
        }
        for (r, f) in followers.iter_mut().enumerate() {
            let p = reported[r];
            let Some((_, v)) = f.next_goal(t, [f64::from(p.x), f64::from(p.y)]) else {
                continue;
            };
            let goal = Pose2 {
                x: v.x as f32,
                y: v.y as f32,
                yaw: v.yaw as f32,
            };
            let Simulation { arena, robots, .. } = &mut sim;
            if let Some(arrived) = robots[r].divert(arena, t as f32, goal, cfg.dwell_s as f32) {
                f.busy_until(f64::from(arrived) + cfg.dwell_s);
            }
        }
    }
    ModelRun {
        found_at,
        seen_share: exploration.coverage.seen_share(),
        goals: followers.iter().map(|f| f.goals).sum(),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn time_to_a_share_is_the_last_needed_find() {
        let r = ModelRun {
            found_at: vec![Some(3.0), None, Some(1.0), Some(2.0)],
            seen_share: 0.5,
            goals: 0,
        };
        assert_eq!(r.time_to(0.5), Some(2.0));
        assert_eq!(r.time_to(0.75), Some(3.0));
        assert_eq!(r.time_to(1.0), None);
    }
}
