//! Look requests (issue #19, item 3: the CARTOMATIC idea made active): for each object still
//! `tentative` or `ambiguous`, where a robot should stand to tell its remaining candidates
//! apart. The thesis fuses what the robots happen to see (§5.5, "crossing the information
//! between robots"); the server knows what it has not seen yet, and asks.
//!
//! For an object seen from bearings `θ_1 … θ_n` (the direction from the object to the robot at
//! each of its recent observations), the sides not yet seen are the gaps between consecutive
//! bearings, all around the circle. Each gap of at least [`LookConfig::min_gap_deg`], widest
//! first (at most [`LookConfig::max_viewpoints`]), gives a viewpoint at its middle bearing (or,
//! when that one is unusable, nearer its edges, never within an eighth of the gap of a side
//! already seen), at
//! [`LookConfig::distance_m`] from the object, facing it. That distance is the median of the
//! training database's viewing distances (`data/sim-db`: 1.96 m, quartiles 1.34 and 2.81 m),
//! where the classifier was trained the most and so is the most reliable; an object seen only
//! from outside that band also gets a viewpoint at the median distance on its best-seen side.
//! A viewpoint outside the arena, or whose line of sight to the object crosses a wall of the
//! floor plan, is not used.
//!
//! The requests are ranked by priority: the probability mass *not* on the object's best class
//! (1 − its confidence), so that the most ambiguous objects come first; a tentative object
//! (seen once) counts the same as an even split.

use crate::floorplan::{ArenaRect, Wall};
use cartomatic_proto::{ClassProbability, FusedObject, ObjectStatus};
pub use cartomatic_proto::{LookRequest, LookRequests, Viewpoint};
use serde::{Deserialize, Serialize};

/// How look requests are made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LookConfig {
    /// Distance of a viewpoint from its object (m).
    pub distance_m: f64,
    /// The band of distances the classifier is reliable in (m): views outside it do not count
    /// as seen at the right distance.
    pub band_m: [f64; 2],
    /// The narrowest unseen side worth a viewpoint (degrees).
    pub min_gap_deg: f64,
    /// Most viewpoints per object.
    pub max_viewpoints: usize,
    /// Candidates below this probability are not listed.
    pub min_probability: f64,
    /// Most requests in a list (the highest priority first).
    pub max_requests: usize,
    /// The priority of a `resolved` object seen by one robot from one side only (0: none
    /// asked for): about the single-view error rate (7 % on the demo's arena), since views
    /// from one side are not independent evidence, and above a resolved object's own doubt
    /// (5 % at most).
    pub confirm_priority: f64,
    /// A resolved object counts as seen from one side when its widest unseen side is at least
    /// this wide (degrees; 270: all its views within a quarter turn).
    pub confirm_gap_deg: f64,
    /// How the arena's coverage is counted and its explore targets made (`[look.explore]`).
    pub explore: crate::coverage::CoverageConfig,
    /// Time between the server's look-request messages (s); 0: only when its owner asks
    /// (the demo's lockstep runs, on a simulated clock).
    pub period_s: f64,
}

impl Default for LookConfig {
    fn default() -> Self {
        Self {
            distance_m: 1.96,
            band_m: [1.34, 2.81],
            min_gap_deg: 60.0,
            max_viewpoints: 2,
            min_probability: 0.05,
            max_requests: 100,
            confirm_priority: 0.1,
            confirm_gap_deg: 270.0,
            explore: crate::coverage::CoverageConfig::default(),
            period_s: 1.0,
        }
    }
}

/// Whether `object` may get a look request: `tentative`, `ambiguous`, or `resolved` by one
/// robot's views alone while [`LookConfig::confirm_priority`] is on (whether from one side
/// only, its views tell: [`look_request`]).
pub fn wants_look(object: &FusedObject, cfg: &LookConfig) -> bool {
    match object.status {
        ObjectStatus::Tentative | ObjectStatus::Ambiguous => true,
        ObjectStatus::Resolved => cfg.confirm_priority > 0.0 && object.robots.len() <= 1,
    }
}

/// The look request for `object`, seen from the robot positions `seen_from` (one per recent
/// observation), if it is `tentative` or `ambiguous`, or `resolved` by one robot from one side
/// only ([`LookConfig::confirm_gap_deg`]), and some viewpoint remains.
pub fn look_request(
    object: &FusedObject,
    seen_from: &[[f64; 2]],
    arena: &ArenaRect,
    walls: &[Wall],
    cfg: &LookConfig,
) -> Option<LookRequest> {
    if !wants_look(object, cfg) {
        return None;
    }
    let confirm = object.status == ObjectStatus::Resolved;
    let at = [object.position[0], object.position[1]];
    let views: Vec<(f64, f64)> = seen_from
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| {
            let (dx, dy) = (p[0] - at[0], p[1] - at[1]);
            (dy.atan2(dx), dx.hypot(dy))
        })
        .collect();
    // (middle bearing, width of the gap around it, why), best first.
    let mut candidates: Vec<(f64, f64, &str)> =
        unseen_sides(&views.iter().map(|v| v.0).collect::<Vec<_>>())
            .into_iter()
            .filter(|(_, width)| *width >= cfg.min_gap_deg.to_radians())
            .map(|(bearing, width)| (bearing, width, "unseen_side"))
            .collect();
    if confirm {
        // Resolved: only the other side, and only when it is all still unseen.
        candidates.retain(|c| c.1 >= cfg.confirm_gap_deg.to_radians());
        if candidates.is_empty() || views.is_empty() {
            return None;
        }
    }
    // Seen only from outside the band: the best-seen side again, at the right distance.
    //
    // (A tentative object's seen side again too, as a nearer way to the view it lacks, was
    // tried: `cartomatic-active`'s five arenas took 39.4 s to 95 % right, against 35.8 s
    // without, in the same session.)
    let in_band = |d: f64| (cfg.band_m[0]..=cfg.band_m[1]).contains(&d);
    if !confirm && !views.is_empty() && !views.iter().any(|v| in_band(v.1)) {
        let nearest = views.iter().min_by(|a, b| {
            (a.1 - cfg.distance_m)
                .abs()
                .total_cmp(&(b.1 - cfg.distance_m).abs())
        });
        if let Some(v) = nearest {
            candidates.push((v.0, 0.0, "distance"));
        }
    }
    let mut viewpoints = Vec::new();
    for &(middle, width, reason) in &candidates {
        if viewpoints.len() >= cfg.max_viewpoints {
            break;
        }
        // The gap's middle first, then towards its edges (never closer than an eighth of it
        // to a side already seen), until one is in the arena with a clear line of sight.
        let usable = [0.0, 0.25, -0.25, 0.375, -0.375]
            .iter()
            .map(|f| middle + f * width)
            .find_map(|bearing| {
                let p = [
                    at[0] + cfg.distance_m * bearing.cos(),
                    at[1] + cfg.distance_m * bearing.sin(),
                ];
                let inside = (0..2).all(|k| arena.min[k] <= p[k] && p[k] <= arena.max[k]);
                (inside && !walls.iter().any(|w| crosses(w, p, at))).then_some((bearing, p))
            });
        let Some((bearing, p)) = usable else {
            continue;
        };
        viewpoints.push(Viewpoint {
            x: p[0],
            y: p[1],
            yaw: wrap(bearing + std::f64::consts::PI),
            distance_m: cfg.distance_m,
            reason: reason.to_owned(),
            nearest_robot: None,
            unseen_m2: None,
        });
    }
    if viewpoints.is_empty() {
        return None;
    }
    let mut remaining: Vec<ClassProbability> = object
        .candidates
        .iter()
        .filter(|c| c.probability >= cfg.min_probability)
        .cloned()
        .collect();
    remaining.sort_by(|a, b| b.probability.total_cmp(&a.probability));
    let best = remaining.first().map_or(0.0, |c| c.probability);
    let priority = match object.status {
        ObjectStatus::Tentative => 0.5f64.max(1.0 - best),
        ObjectStatus::Ambiguous => 1.0 - best,
        ObjectStatus::Resolved => cfg.confirm_priority,
    };
    Some(LookRequest {
        object_id: object.id.clone(),
        status: object.status,
        position: object.position,
        candidates: remaining,
        views: views.len(),
        priority: priority.clamp(0.0, 1.0),
        viewpoints,
    })
}

/// The unseen sides between `bearings` (rad), widest first: (middle bearing, width). With no
/// bearing, the whole circle (from bearing 0).
pub fn unseen_sides(bearings: &[f64]) -> Vec<(f64, f64)> {
    use std::f64::consts::TAU;
    let mut b: Vec<f64> = bearings.iter().map(|v| v.rem_euclid(TAU)).collect();
    if b.is_empty() {
        return vec![(0.0, TAU)];
    }
    b.sort_by(f64::total_cmp);
    let mut gaps: Vec<(f64, f64)> = (0..b.len())
        .map(|i| {
            let from = b[i];
            let to = if i + 1 < b.len() {
                b[i + 1]
            } else {
                b[0] + TAU
            };
            let width = to - from;
            (wrap(from + width / 2.0), width)
        })
        .collect();
    gaps.sort_by(|x, y| y.1.total_cmp(&x.1));
    gaps
}

/// An angle wrapped to [−π, π) (rad).
pub(crate) fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    (a + PI).rem_euclid(TAU) - PI
}

/// Whether the segment `a`–`b` crosses the wall's centre line (its thickness is ignored).
pub fn crosses(w: &Wall, a: [f64; 2], b: [f64; 2]) -> bool {
    let cross = |o: [f64; 2], p: [f64; 2], q: [f64; 2]| {
        (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0])
    };
    let (c, d) = (w.from, w.to);
    let d1 = cross(c, d, a);
    let d2 = cross(c, d, b);
    let d3 = cross(a, b, c);
    let d4 = cross(a, b, d);
    (d1 > 0.0) != (d2 > 0.0) && (d3 > 0.0) != (d4 > 0.0)
}

/// The look requests of `objects` (each with the robot positions of its recent observations),
/// highest priority first, at most [`LookConfig::max_requests`].
pub fn look_requests<'a>(
    objects: impl IntoIterator<Item = (&'a FusedObject, Vec<[f64; 2]>)>,
    arena: &ArenaRect,
    walls: &[Wall],
    cfg: &LookConfig,
) -> Vec<LookRequest> {
    let mut out: Vec<LookRequest> = objects
        .into_iter()
        .filter_map(|(o, seen)| look_request(o, &seen, arena, walls, cfg))
        .collect();
    out.sort_by(|a, b| {
        b.priority
            .total_cmp(&a.priority)
            .then_with(|| a.object_id.cmp(&b.object_id))
    });
    out.truncate(cfg.max_requests);
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn object(status: ObjectStatus, at: [f64; 2]) -> FusedObject {
        FusedObject {
            id: "obj-1".into(),
            class: None,
            confidence: 0.6,
            status,
            candidates: vec![
                ClassProbability {
                    class: "white_box".into(),
                    probability: 0.6,
                },
                ClassProbability {
                    class: "blue_box".into(),
                    probability: 0.38,
                },
                ClassProbability {
                    class: "fan".into(),
                    probability: 0.02,
                },
            ],
            position: [at[0], at[1], 0.2],
            position_covariance: [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]],
            size: [0.3, 0.3, 0.3],
            observations: 2,
            robots: vec!["r1".into()],
            first_seen_ns: 0,
            last_seen_ns: 0,
        }
    }

    fn arena() -> ArenaRect {
        ArenaRect {
            min: [0.0, 0.0, -0.5],
            max: [10.0, 10.0, 2.0],
        }
    }

    #[test]
    fn an_object_seen_from_the_west_is_asked_for_from_the_east() {
        let o = object(ObjectStatus::Ambiguous, [5.0, 5.0]);
        // Seen from 2 m to the west, twice, a little apart.
        let seen = [[3.0, 5.1], [3.0, 4.9]];
        let r = look_request(&o, &seen, &arena(), &[], &LookConfig::default()).unwrap();
        let v = &r.viewpoints[0];
        assert_eq!(v.reason, "unseen_side");
        assert!(
            (v.x - (5.0 + 1.96)).abs() < 1e-9 && (v.y - 5.0).abs() < 1e-9,
            "{v:?}"
        );
        // Facing the object: west.
        assert!((v.yaw.abs() - std::f64::consts::PI).abs() < 1e-9);
        // The fan (2 %) is not a remaining candidate; the most ambiguous is worth 0.4.
        assert_eq!(r.candidates.len(), 2);
        assert!((r.priority - 0.4).abs() < 1e-12);
        assert_eq!(r.views, 2);
    }

    #[test]
    fn a_resolved_object_is_asked_for_only_when_one_robot_saw_it_from_one_side() {
        let cfg = LookConfig::default();
        let mut o = object(ObjectStatus::Resolved, [5.0, 5.0]);
        // One robot, from the west: the east side, at the confirmation's low priority.
        let r = look_request(&o, &[[3.0, 5.0], [3.2, 5.3]], &arena(), &[], &cfg).unwrap();
        assert_eq!(r.status, ObjectStatus::Resolved);
        assert!((r.priority - cfg.confirm_priority).abs() < 1e-12);
        assert!(
            r.viewpoints
                .iter()
                .all(|v| v.reason == "unseen_side" && v.x > 6.0)
        );
        // Not with confirmation off, nor from no view at all.
        let off = LookConfig {
            confirm_priority: 0.0,
            ..LookConfig::default()
        };
        assert!(!wants_look(&o, &off));
        assert!(look_request(&o, &[[3.0, 5.0]], &arena(), &[], &off).is_none());
        assert!(look_request(&o, &[], &arena(), &[], &cfg).is_none());
        // Not once its views span more than a quarter turn (west and north-east).
        assert!(look_request(&o, &[[3.0, 5.0], [6.4, 6.4]], &arena(), &[], &cfg).is_none());
        // Not once two robots have seen it.
        o.robots.push("r2".into());
        assert!(!wants_look(&o, &cfg));
        assert!(look_request(&o, &[[3.0, 5.0]], &arena(), &[], &cfg).is_none());
    }

    #[test]
    fn objects_seen_all_round_get_none() {
        let mut o = object(ObjectStatus::Resolved, [5.0, 5.0]);
        o.status = ObjectStatus::Ambiguous;
        // Eight bearings 45° apart, at the right distance: no gap of 60°.
        let all_round: Vec<[f64; 2]> = (0..8)
            .map(|k| {
                let a = k as f64 * std::f64::consts::FRAC_PI_4;
                [5.0 + 2.0 * a.cos(), 5.0 + 2.0 * a.sin()]
            })
            .collect();
        assert!(look_request(&o, &all_round, &arena(), &[], &LookConfig::default()).is_none());
    }

    #[test]
    fn viewpoints_outside_the_arena_or_behind_a_wall_are_dropped() {
        let o = object(ObjectStatus::Ambiguous, [9.0, 5.0]);
        // Seen from the west: the east side is outside the arena (x = 10.96).
        let seen = [[7.0, 5.0]];
        let cfg = LookConfig {
            max_viewpoints: 4,
            ..LookConfig::default()
        };
        let r = look_request(&o, &seen, &arena(), &[], &cfg).unwrap();
        assert!(r.viewpoints.iter().all(|v| v.x <= 10.0));
        // A wall just north of it hides the north side.
        let wall = Wall {
            from: [8.0, 5.5],
            to: [10.0, 5.5],
            thickness: 0.1,
        };
        let one = LookConfig {
            max_viewpoints: 1,
            min_gap_deg: 10.0,
            ..LookConfig::default()
        };
        let seen = [[9.0, 3.0], [7.5, 4.0], [10.0, 3.5]];
        let r = look_request(&o, &seen, &arena(), &[wall], &one);
        assert!(
            r.as_ref()
                .is_none_or(|r| r.viewpoints.iter().all(|v| v.y < 5.5)),
            "{r:?}"
        );
    }

    #[test]
    fn an_object_seen_only_from_afar_is_asked_for_at_the_right_distance() {
        let o = object(ObjectStatus::Tentative, [5.0, 5.0]);
        let cfg = LookConfig {
            min_gap_deg: 400.0, // no unseen side counts
            ..LookConfig::default()
        };
        let r = look_request(&o, &[[1.0, 5.0]], &arena(), &[], &cfg).unwrap();
        assert_eq!(r.viewpoints[0].reason, "distance");
        assert!((r.viewpoints[0].x - (5.0 - 1.96)).abs() < 1e-9);
        assert!(r.priority >= 0.5);
    }

    #[test]
    fn unseen_sides_cover_the_circle() {
        let gaps = unseen_sides(&[0.0, 1.0, 4.0]);
        let total: f64 = gaps.iter().map(|g| g.1).sum();
        assert!((total - std::f64::consts::TAU).abs() < 1e-12);
        assert!(gaps[0].1 >= gaps[1].1 && gaps[1].1 >= gaps[2].1);
        assert_eq!(unseen_sides(&[]).len(), 1);
    }

    #[test]
    fn requests_come_most_ambiguous_first_and_capped() {
        let mut a = object(ObjectStatus::Ambiguous, [5.0, 5.0]);
        a.id = "a".into();
        let mut b = a.clone();
        b.id = "b".into();
        b.candidates[0].probability = 0.5;
        b.candidates[1].probability = 0.48;
        let cfg = LookConfig {
            max_requests: 1,
            ..LookConfig::default()
        };
        let seen = vec![[3.0, 5.0]];
        let r = look_requests([(&a, seen.clone()), (&b, seen)], &arena(), &[], &cfg);
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].object_id, "b");
    }
}
