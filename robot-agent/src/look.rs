//! Following the server's look requests (issue #19, item 3: the CARTOMATIC idea made active).
//!
//! The active server puts its look requests on `cartomatic/v1/server/look_requests` every
//! second ([`cartomatic_proto::LookRequests`]): the objects still tentative or ambiguous, and
//! where to stand to tell their candidates apart. An agent that follows them takes, whenever it
//! is free, the best request within reach as its next goal, between its own exploration
//! waypoints:
//!
//! - a simulated robot ([`crate::node::Source::Sim`]) drives there, turns to face the object,
//!   holds still [`LookFollow::dwell_s`] and explores on ([`cartomatic_sim::Trajectory::divert`]);
//! - a real robot's agent ([`crate::node::Source::Ros2`]) hands the goal to its navigation as a
//!   `geometry_msgs/msg/PoseStamped` on [`LookFollow::goal_topic`] (Nav2's `goal_pose`), in
//!   `map`, and waits [`LookFollow::goal_timeout_s`] before it sends another;
//! - recorded sources (PCD folders, recordings, bags) cannot move and ignore the requests.
//!
//! Which request: the most worth per metre of travel, an object's and a place's worth both
//! counted in objects.
//!
//! - Objects: among the viewpoints within [`LookFollow::max_distance_m`] of the robot, the
//!   one worth the most per metre of travel, `worth / (1 + distance / 2 m)` ([`worth`]: one
//!   object for an object not yet resolved, which the map does not count right until it is;
//!   the chance its class is wrong, the request's priority, for a resolved object to
//!   confirm). Among unresolved objects, the nearest first. An object this robot went to
//!   look at less than [`LookFollow::revisit_s`] ago is skipped, so that a viewpoint that did
//!   not settle it does not hold the robot. A viewpoint the server found another robot
//!   nearest to is that robot's for [`LookFollow::handoff_s`] after its object was first
//!   listed, then anyone's.
//! - Places: the server's explore targets ([`LookRequests::explore`], the views that show the
//!   most floor no camera has seen yet), the one with the most unseen floor per metre,
//!   `unseen_m2 / (1 + distance / 2 m)`, among the targets the server found this robot the
//!   nearest to ([`choose_explore`]), not taken in the last `revisit_s`. Its worth is the
//!   objects it would find: the unseen floor times the map's objects per m² of floor seen
//!   ([`LookRequests::objects_per_m2`]). A server that does not send the density gets its
//!   objects looked at first.
//!
//! Distances are straight lines. Weighing the goals by the simulated robots' free paths
//! instead (a goal behind a wall as far as the way through the door) was measured on the
//! exploration model's 20 arenas (`cartomatic_demo::explore`, when its cameras saw 3.5 m):
//! 95 % of the objects found after 41.7 s, against 37.0 s with straight lines.
//!
//! Early in a run, an unseen room holds more objects than any doubt about one is worth, and
//! the fleet covers the arena first; once it is covered, the doubtful objects. A robot on its
//! way to a goal that has dropped out of the list meanwhile (a place the fleet has seen, an
//! object settled by others' views) is free again. Robots choose independently: spread over
//! the arena, each takes the requests nearest to it, and two robots sent to the same object
//! see it from the two sides the server asked for.

use cartomatic_proto::{LookRequest, LookRequests, Viewpoint};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

/// How an agent follows look requests (`[look]` in the agent's TOML file).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LookFollow {
    /// Viewpoints farther than this from the robot are left to others (m).
    pub max_distance_m: f64,
    /// Time held still at a viewpoint, facing the object (s).
    pub dwell_s: f64,
    /// An object looked at is not taken again for this long (s).
    pub revisit_s: f64,
    /// Requests older than this are stale and not followed (s of source time, from the first
    /// frame that saw them: a silent server's last requests are not followed for ever).
    pub stale_s: f64,
    /// An object's viewpoint that the server found another robot nearest to is left to that
    /// robot for this long after the object was first listed (s); then anyone may take it.
    pub handoff_s: f64,
    /// ROS 2 sources: the topic the goals go out on (relative to the node's namespace).
    pub goal_topic: String,
    /// ROS 2 sources: time given to the navigation to reach a goal before the next (s).
    pub goal_timeout_s: f64,
}

impl Default for LookFollow {
    fn default() -> Self {
        Self {
            max_distance_m: 6.0,
            dwell_s: 1.0,
            revisit_s: 30.0,
            stale_s: 5.0,
            handoff_s: 10.0,
            goal_topic: "goal_pose".into(),
            goal_timeout_s: 30.0,
        }
    }
}

/// Where a robot stands when it chooses an object to look at ([`choose`]).
#[derive(Debug, Clone, Copy)]
pub struct Chooser<'a> {
    /// This robot's id.
    pub me: &'a str,
    /// Its position (m, `map`).
    pub at: [f64; 2],
    /// Source time (s).
    pub now: f64,
    /// Objects taken (object id → when): those taken less than `revisit_s` ago are skipped.
    pub visited: &'a HashMap<String, f64>,
    /// When each listed object was first listed (object id → source time): another robot's
    /// viewpoints wait [`LookFollow::handoff_s`] from then.
    pub listed: &'a HashMap<String, f64>,
}

/// The request and viewpoint to take next from `requests` for the robot of `c`: the most
/// [`worth`] per metre within `max_distance_m`, among the objects not visited in the last
/// `revisit_s` and the viewpoints that are this robot's (the server found it the nearest, or
/// named none), or have waited `handoff_s` for their robot.
///
/// The hand-off: a robot across the arena that took a doubtful object seen by another robot
/// nearby spent half a minute going there (seed 24 of `cartomatic-active`), while the nearby
/// robot would have looked in seconds. Leaving the object to the nearest robot alone was
/// tried too: an object whose nearest robot stayed busy was then never looked at again.
pub fn choose<'a>(
    requests: &'a [LookRequest],
    c: &Chooser<'_>,
    cfg: &LookFollow,
) -> Option<(&'a LookRequest, &'a Viewpoint)> {
    let (at, now) = (c.at, c.now);
    requests
        .iter()
        .filter(|r| {
            c.visited
                .get(&r.object_id)
                .is_none_or(|&t| now - t >= cfg.revisit_s)
        })
        .flat_map(|r| r.viewpoints.iter().map(move |v| (r, v)))
        .filter(|(r, v)| {
            v.nearest_robot.as_deref().is_none_or(|n| n == c.me)
                || c.listed
                    .get(&r.object_id)
                    .is_none_or(|&t| now - t >= cfg.handoff_s)
        })
        .filter_map(|(r, v)| {
            let d = (v.x - at[0]).hypot(v.y - at[1]);
            (d.is_finite() && d <= cfg.max_distance_m && r.priority.is_finite())
                .then(|| (r, v, worth(r) * per_metre(v, at)))
        })
        .max_by(|a, b| a.2.total_cmp(&b.2))
        .map(|(r, v, _)| (r, v))
}

/// What looking at `r`'s object is worth, in objects the map gets right: one for an object
/// not yet resolved (`tentative` or `ambiguous`: the map counts it right only once it is
/// resolved, and one look from where the server asks usually settles it), the request's
/// priority for a `resolved` one (a confirmation: the chance its class is wrong).
///
/// The priority alone (0.5 for a tentative object) was what a request was worth before. A
/// plant seen in one frame at the start of a run then stayed tentative for 42 s of 90, two
/// metres from robots that took explore views worth a little more (seed 27 of
/// `cartomatic-active`).
pub fn worth(r: &LookRequest) -> f64 {
    match r.status {
        cartomatic_proto::ObjectStatus::Resolved => r.priority,
        _ => 1.0,
    }
}

/// What a goal's worth is divided by for the way to it from `at`: `1 / (1 + distance / 2 m)`
/// (objects and explore targets alike).
fn per_metre(v: &Viewpoint, at: [f64; 2]) -> f64 {
    1.0 / (1.0 + (v.x - at[0]).hypot(v.y - at[1]) / 2.0)
}

/// The key under which an explore target is remembered as visited: its place to half a metre
/// (targets are views from the server's candidate places, 0.5 m apart).
fn explore_key(v: &Viewpoint) -> String {
    format!("explore:{:.0},{:.0}", v.x * 2.0, v.y * 2.0)
}

/// The explore target of `explore` that robot `me` at `at` takes next, skipping those visited
/// less than `revisit_s` ago: the most unseen floor per metre of the way there,
/// `unseen_m2 / (1 + distance / 2 m)` (as for objects; a target without its area counts as
/// 1 m²), among those the server found `me` the nearest robot to, if any (each robot covers
/// its own share of the arena), else among all. (A robot without a share of its own leaving
/// to the others the targets they would take, instead of taking the best of all, was tried:
/// on the exploration model's 20 arenas, when its cameras saw 3.5 m, the fleet took 40.4 s
/// to find 95 % of the objects, against 37.0 s.)
pub fn choose_explore<'a>(
    explore: &'a [Viewpoint],
    me: &str,
    at: [f64; 2],
    visited: &HashMap<String, f64>,
    now: f64,
    cfg: &LookFollow,
) -> Option<&'a Viewpoint> {
    let open = || {
        explore
            .iter()
            .filter(|v| {
                visited
                    .get(&explore_key(v))
                    .is_none_or(|&t| now - t >= cfg.revisit_s)
            })
            .filter(|v| v.x.is_finite() && v.y.is_finite())
    };
    let score = |v: &&Viewpoint| {
        let gain = v.unseen_m2.filter(|g| g.is_finite()).unwrap_or(1.0);
        gain * per_metre(v, at)
    };
    open()
        .filter(|v| v.nearest_robot.as_deref() == Some(me))
        .max_by(|a, b| score(a).total_cmp(&score(b)))
        .or_else(|| open().max_by(|a, b| score(a).total_cmp(&score(b))))
}

/// Whether explore target `goal` is still wanted by `explore`, the latest targets: one of
/// them is within [`REPLAN_M`] of it. Targets that the fleet's cameras have since seen drop
/// out of the list, and a robot on its way there is free again.
fn still_wanted(goal: &Viewpoint, explore: &[Viewpoint]) -> bool {
    explore
        .iter()
        .any(|v| (v.x - goal.x).hypot(v.y - goal.y) <= REPLAN_M)
}

/// How far a target may move between two lists and still be the same (m): twice the
/// candidates' spacing (the server's `[look.explore] spacing_m`, 0.5 m).
pub const REPLAN_M: f64 = 1.0;

/// What a robot is on its way to.
#[derive(Debug, Clone)]
enum Goal {
    /// An explore target (still wanted while one of the latest targets is near it).
    Place(Viewpoint),
    /// An object's viewpoint (still wanted while the object is listed).
    Object(String),
}

/// An agent's following state: the latest requests (kept by the subscriber's callback), what
/// it has taken and until when it is busy.
#[derive(Debug)]
pub struct Follower {
    /// The settings.
    pub cfg: LookFollow,
    /// This robot's id.
    me: String,
    /// The latest message and its number (1 for the first received).
    latest: Arc<Mutex<Option<(u64, LookRequests)>>>,
    /// Messages received and decoded.
    received: Arc<AtomicU64>,
    visited: HashMap<String, f64>,
    busy_until: f64,
    /// The goal the robot is on its way to, if any.
    heading_for: Option<Goal>,
    /// When each object of the latest list was first listed (source time).
    listed: HashMap<String, f64>,
    /// The message `listed` was last brought up to date from (its number), and the source
    /// time of the first frame that saw it: its age counts from then.
    listed_from: Option<(u64, f64)>,
    /// Goals taken.
    pub goals: u64,
    // Look-request messages that did not decode (read with `Follower::malformed`).
    malformed: Arc<AtomicU64>,
}

impl Follower {
    /// Robot `me`'s follower, with nothing received yet.
    pub fn new(me: &str, cfg: LookFollow) -> Self {
        Self {
            cfg,
            me: me.to_owned(),
            latest: Arc::default(),
            received: Arc::default(),
            visited: HashMap::new(),
            busy_until: f64::NEG_INFINITY,
            heading_for: None,
            listed: HashMap::new(),
            listed_from: None,
            goals: 0,
            malformed: Arc::default(),
        }
    }

    /// The subscriber callback's side: decodes a `LookRequests` message and keeps it as the
    /// latest (a message that does not decode is counted and changes nothing).
    pub fn receiver(&self) -> impl Fn(&[u8]) + Send + Sync + 'static {
        let (latest, malformed) = (Arc::clone(&self.latest), Arc::clone(&self.malformed));
        let received = Arc::clone(&self.received);
        move |bytes: &[u8]| match serde_json::from_slice::<LookRequests>(bytes) {
            Ok(body) => {
                let mut latest = latest.lock().unwrap_or_else(PoisonError::into_inner);
                let n = received.fetch_add(1, Ordering::AcqRel) + 1;
                *latest = Some((n, body));
            }
            Err(_) => {
                malformed.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// The goal to take now, at source time `now` for a robot at `at`, if it is free and a
    /// fresh request is within reach; marks its object visited. A robot on its way is free
    /// again once its goal has dropped out of the latest list: an explore target the fleet
    /// has seen meanwhile, or an object that no longer needs a look (resolved by the views of
    /// others, or seen from the sides it lacked).
    pub fn next_goal(&mut self, now: f64, at: [f64; 2]) -> Option<(String, Viewpoint)> {
        let latest = self.latest.lock().unwrap_or_else(PoisonError::into_inner);
        let (n, body) = latest.as_ref()?;
        // A message's age is in source time, from the first frame that saw it (within a
        // frame of its arrival): the same as wall time on a live robot, and the same from
        // run to run on a simulated clock (`crate::lockstep`).
        let since = match self.listed_from {
            Some((m, since)) if m == *n => since,
            _ => now,
        };
        if now - since > self.cfg.stale_s {
            return None;
        }
        if self.listed_from.is_none_or(|(m, _)| m != *n) {
            // Once per message, not per frame.
            self.listed_from = Some((*n, now));
            let ids: std::collections::HashSet<&str> =
                body.requests.iter().map(|r| r.object_id.as_str()).collect();
            self.listed.retain(|id, _| ids.contains(id.as_str()));
            for id in ids {
                self.listed.entry(id.to_owned()).or_insert(now);
            }
        }
        if now < self.busy_until {
            let wanted = match &self.heading_for {
                Some(Goal::Place(goal)) => still_wanted(goal, &body.explore),
                Some(Goal::Object(id)) => body.requests.iter().any(|r| &r.object_id == id),
                None => true,
            };
            if wanted {
                return None;
            }
        }
        let chooser = Chooser {
            me: &self.me,
            at,
            now,
            visited: &self.visited,
            listed: &self.listed,
        };
        let object = choose(&body.requests, &chooser, &self.cfg);
        let explore = choose_explore(&body.explore, &self.me, at, &self.visited, now, &self.cfg);
        // Both in objects: a request's worth (`worth`); a target's unseen floor times the
        // map's density, the objects it would find.
        let explore_first = match (object, explore, body.objects_per_m2) {
            (None, Some(_), _) => true,
            (Some((r, v)), Some(e), Some(density)) if density.is_finite() => {
                let found = density * e.unseen_m2.filter(|g| g.is_finite()).unwrap_or(0.0);
                found * per_metre(e, at) > worth(r) * per_metre(v, at)
            }
            _ => false,
        };
        let (key, v, goal) = match (object, explore) {
            (Some((r, v)), _) if !explore_first => (
                r.object_id.clone(),
                v.clone(),
                Goal::Object(r.object_id.clone()),
            ),
            (_, Some(v)) => (explore_key(v), v.clone(), Goal::Place(v.clone())),
            _ => return None,
        };
        drop(latest);
        self.visited.insert(key.clone(), now);
        self.heading_for = Some(goal);
        Some((key, v))
    }

    /// The robot is busy with a goal until source time `until`.
    pub fn busy_until(&mut self, until: f64) {
        self.busy_until = until;
        self.goals += 1;
    }

    /// The count of messages received and decoded, for whoever must know what reached this
    /// follower ([`crate::lockstep::Lockstep::watch`]).
    pub fn received_counter(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.received)
    }

    /// The messages that did not decode.
    pub fn malformed(&self) -> u64 {
        self.malformed.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use cartomatic_proto::ObjectStatus;

    fn request(id: &str, priority: f64, at: [f64; 2]) -> LookRequest {
        LookRequest {
            object_id: id.into(),
            status: ObjectStatus::Ambiguous,
            position: [at[0] + 1.96, at[1], 0.2],
            candidates: vec![],
            views: 2,
            priority,
            viewpoints: vec![Viewpoint {
                x: at[0],
                y: at[1],
                yaw: 0.0,
                distance_m: 1.96,
                reason: "unseen_side".into(),
                nearest_robot: None,
                unseen_m2: None,
            }],
        }
    }

    fn at<'a>(
        now: f64,
        visited: &'a HashMap<String, f64>,
        listed: &'a HashMap<String, f64>,
    ) -> Chooser<'a> {
        Chooser {
            me: "r1",
            at: [0.0, 0.0],
            now,
            visited,
            listed,
        }
    }

    #[test]
    fn the_nearest_unresolved_object_within_reach_is_taken_once() {
        let cfg = LookFollow::default();
        // A resolved object's confirmation is worth its priority; an unresolved object one
        // object: 1 / (1 + 2 / 2) = 0.5 at 2 m beats 0.1 / (1 + 1 / 2) at 1 m.
        let near_sure = LookRequest {
            status: ObjectStatus::Resolved,
            ..request("near_sure", 0.1, [1.0, 0.0])
        };
        assert_eq!(worth(&near_sure), 0.1);
        let requests = vec![
            request("far", 1.0, [10.0, 0.0]),
            near_sure,
            request("near_doubtful", 0.5, [2.0, 0.0]),
        ];
        assert_eq!(worth(&requests[2]), 1.0);
        let none = HashMap::new();
        let (r, _) = choose(&requests, &at(0.0, &none, &none), &cfg).expect("one in reach");
        assert_eq!(r.object_id, "near_doubtful");
        // Out of reach: nothing.
        assert!(choose(&requests[..1], &at(0.0, &none, &none), &cfg).is_none());
        // Visited recently: the next best; long ago: again.
        let visited = HashMap::from([("near_doubtful".to_string(), 0.0)]);
        let (r, _) = choose(&requests, &at(10.0, &visited, &none), &cfg).expect("the next");
        assert_eq!(r.object_id, "near_sure");
        let (r, _) = choose(&requests, &at(31.0, &visited, &none), &cfg).expect("again");
        assert_eq!(r.object_id, "near_doubtful");
    }

    #[test]
    fn another_robots_nearer_object_waits_for_it_then_is_anyones() {
        let cfg = LookFollow::default();
        let mut theirs = request("theirs", 0.9, [1.0, 0.0]);
        theirs.viewpoints[0].nearest_robot = Some("r2".into());
        let mut mine = request("mine", 0.3, [3.0, 0.0]);
        mine.viewpoints[0].nearest_robot = Some("r1".into());
        let requests = vec![theirs, mine];
        let none = HashMap::new();
        let listed = HashMap::from([("theirs".to_string(), 5.0), ("mine".to_string(), 5.0)]);
        // Listed 4 s ago: r2's to take; r1 takes its own, though less doubtful.
        let (r, _) = choose(&requests, &at(9.0, &none, &listed), &cfg).expect("its own");
        assert_eq!(r.object_id, "mine");
        // After handoff_s, anyone's: the nearer first (both unresolved, worth one each).
        let (r, _) = choose(&requests, &at(15.0, &none, &listed), &cfg).expect("handed off");
        assert_eq!(r.object_id, "theirs");
        // Through a follower: it counts the wait from the first list it received (the server
        // sends the list again every second; each message is fresh).
        let mut f = Follower::new("r1", cfg.clone());
        let body = LookRequests {
            requests: requests[..1].to_vec(),
            ..Default::default()
        };
        let send = f.receiver();
        let send = || send(&serde_json::to_vec(&body).expect("json"));
        send();
        assert_eq!(f.next_goal(100.0, [0.0, 0.0]), None, "r2's for now");
        send();
        assert_eq!(f.next_goal(109.0, [0.0, 0.0]), None, "still r2's");
        send();
        let (id, _) = f.next_goal(110.0, [0.0, 0.0]).expect("handed off");
        assert_eq!(id, "theirs");
    }

    #[test]
    fn with_no_object_in_reach_the_nearest_unexplored_place_is_taken() {
        let mut f = Follower::new("r1", LookFollow::default());
        let receive = f.receiver();
        let target = |x: f64| Viewpoint {
            x,
            y: 0.0,
            yaw: 0.0,
            distance_m: 0.0,
            reason: "unexplored".into(),
            nearest_robot: None,
            unseen_m2: None,
        };
        let body = LookRequests {
            requests: vec![request("far", 1.0, [10.0, 0.0])],
            explore: vec![target(8.0), target(5.0)],
            objects_per_m2: None,
        };
        receive(&serde_json::to_vec(&body).expect("json"));
        let (id, v) = f.next_goal(0.0, [0.0, 0.0]).expect("a goal");
        assert_eq!((id.as_str(), v.x), ("explore:10,0", 5.0));
        let (_, v) = f.next_goal(1.0, [0.0, 0.0]).expect("the other");
        assert_eq!(v.x, 8.0);
        assert_eq!(f.next_goal(2.0, [0.0, 0.0]), None, "both taken");
        // The server's share: r1 takes its own target first, though it is farther.
        let mine = Viewpoint {
            nearest_robot: Some("r1".into()),
            ..target(-9.0)
        };
        let theirs = Viewpoint {
            nearest_robot: Some("r2".into()),
            ..target(-2.0)
        };
        let both = [theirs, mine];
        let picked = choose_explore(&both, "r1", [0.0, 0.0], &HashMap::new(), 0.0, &f.cfg);
        assert_eq!(picked.map(|v| v.x), Some(-9.0));
        // An object within reach comes first.
        let (id, _) = f.next_goal(2.0, [9.0, 0.0]).expect("the object");
        assert_eq!(id, "far");
    }

    #[test]
    fn a_follower_waits_while_busy_and_ignores_what_does_not_decode() {
        let mut f = Follower::new("r1", LookFollow::default());
        let receive = f.receiver();
        receive(b"{not json");
        assert_eq!(f.malformed(), 1);
        assert_eq!(f.next_goal(0.0, [0.0, 0.0]), None, "nothing received");
        let body = LookRequests {
            requests: vec![request("a", 0.5, [1.0, 0.0]), request("b", 0.4, [1.0, 1.0])],
            ..Default::default()
        };
        receive(&serde_json::to_vec(&body).expect("json"));
        let (id, v) = f.next_goal(0.0, [0.0, 0.0]).expect("a goal");
        assert_eq!((id.as_str(), v.x), ("a", 1.0));
        f.busy_until(5.0);
        assert_eq!(f.next_goal(4.0, [0.0, 0.0]), None, "busy");
        let (id, _) = f.next_goal(5.0, [0.0, 0.0]).expect("free again");
        assert_eq!(id, "b", "a was just visited");
        assert_eq!(f.goals, 1);
    }

    /// A message's age counts in source time from the first frame that saw it: a silent
    /// server's last requests go stale after `stale_s`, whatever the wall clock did, and the
    /// next message is fresh.
    #[test]
    fn requests_go_stale_in_source_time() {
        let mut f = Follower::new("r1", LookFollow::default());
        let receive = f.receiver();
        let body = |id: &str| LookRequests {
            requests: vec![request(id, 0.5, [1.0, 0.0])],
            ..Default::default()
        };
        receive(&serde_json::to_vec(&body("a")).expect("json"));
        assert_eq!(f.received_counter().load(Ordering::Acquire), 1);
        assert!(f.next_goal(100.0, [0.0, 0.0]).is_some(), "fresh at 100 s");
        let stale = f.cfg.stale_s;
        f.visited.clear();
        assert!(
            f.next_goal(100.0 + stale, [0.0, 0.0]).is_some(),
            "not yet stale"
        );
        f.visited.clear();
        assert_eq!(f.next_goal(100.1 + stale, [0.0, 0.0]), None, "stale");
        receive(&serde_json::to_vec(&body("b")).expect("json"));
        assert_eq!(f.received_counter().load(Ordering::Acquire), 2);
        let (id, _) = f
            .next_goal(200.0, [0.0, 0.0])
            .expect("the new message is fresh");
        assert_eq!(id, "b");
    }

    fn place(x: f64, unseen_m2: f64) -> Viewpoint {
        Viewpoint {
            x,
            y: 0.0,
            yaw: 0.0,
            distance_m: 2.0,
            reason: "unexplored".into(),
            nearest_robot: Some("r1".into()),
            unseen_m2: Some(unseen_m2),
        }
    }

    #[test]
    fn objects_and_places_are_weighed_in_objects_per_metre() {
        let cfg = LookFollow::default();
        // The most unseen floor per metre: 6 m² at 4 m (2 per metre-unit) beats 3 m² at 2 m
        // (1.5) and 1 m² at 0 m (1).
        let places = [place(2.0, 3.0), place(4.0, 6.0), place(0.0, 1.0)];
        let v = choose_explore(&places, "r1", [0.0, 0.0], &HashMap::new(), 0.0, &cfg);
        assert_eq!(v.map(|v| v.x), Some(4.0));
        let goal = |density: Option<f64>| {
            let mut f = Follower::new("r1", cfg.clone());
            let body = LookRequests {
                requests: vec![request("doubtful", 0.5, [2.0, 0.0])],
                explore: vec![place(2.0, 4.0)],
                objects_per_m2: density,
            };
            f.receiver()(&serde_json::to_vec(&body).expect("json"));
            f.next_goal(0.0, [0.0, 0.0]).map(|(id, _)| id)
        };
        // 4 m² of unseen floor at 0.3 objects per m² (1.2 objects) beat an unresolved object
        // (one); at 0.1 per m² (0.4) they do not; a server without the density: the object
        // first.
        assert_eq!(goal(Some(0.3)).as_deref(), Some("explore:4,0"));
        assert_eq!(goal(Some(0.1)).as_deref(), Some("doubtful"));
        assert_eq!(goal(None).as_deref(), Some("doubtful"));
    }

    #[test]
    fn a_robot_on_its_way_to_a_place_seen_meanwhile_is_free_again() {
        let mut f = Follower::new("r1", LookFollow::default());
        let receive = f.receiver();
        let send = |explore: Vec<Viewpoint>| {
            let body = LookRequests {
                requests: Vec::new(),
                explore,
                objects_per_m2: Some(0.3),
            };
            receive(&serde_json::to_vec(&body).expect("json"));
        };
        send(vec![place(3.0, 4.0), place(-3.0, 2.0)]);
        let (id, _) = f.next_goal(0.0, [0.0, 0.0]).expect("a place");
        assert_eq!(id, "explore:6,0");
        f.busy_until(10.0);
        // Still wanted (the target moved by less than REPLAN_M as it was partly seen): busy.
        send(vec![place(3.5, 2.0), place(-3.0, 2.0)]);
        assert_eq!(f.next_goal(1.0, [0.5, 0.0]), None);
        // Seen: free for the next.
        send(vec![place(-3.0, 2.0)]);
        let (id, _) = f.next_goal(2.0, [1.0, 0.0]).expect("the next");
        assert_eq!(id, "explore:-6,0");
    }

    #[test]
    fn a_robot_on_its_way_to_an_object_settled_meanwhile_is_free_again() {
        let mut g = Follower::new("r1", LookFollow::default());
        let receive = g.receiver();
        let send = |requests: Vec<LookRequest>| {
            let body = LookRequests {
                requests,
                explore: vec![place(3.0, 4.0)],
                objects_per_m2: Some(0.01),
            };
            receive(&serde_json::to_vec(&body).expect("json"));
        };
        send(vec![request("a", 0.5, [1.0, 0.0])]);
        assert_eq!(
            g.next_goal(0.0, [0.0, 0.0]).map(|(id, _)| id).as_deref(),
            Some("a")
        );
        g.busy_until(10.0);
        // Still listed: busy, whatever the places.
        send(vec![request("a", 0.4, [1.0, 0.0])]);
        assert_eq!(g.next_goal(1.0, [0.0, 0.0]), None);
        // Settled (no longer listed): free for the next goal.
        send(Vec::new());
        let (id, _) = g.next_goal(2.0, [0.5, 0.0]).expect("the next");
        assert_eq!(id, "explore:6,0");
    }
}
