//! Clock skew between robots and reboots with a clock behind (issue #8, fault tests; pure, no
//! network). The server must not depend on robots agreeing about the time: stamps only order a
//! robot's own frames, and a rebooted agent is told apart by its `session`, not by its clock.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use cartomatic_fusion::world::{CoreConfig, ObjectFilter, World};
use cartomatic_proto::{FusedObject, Observation};

const HOUR_NS: u64 = 3_600_000_000_000;

fn fuse(stream: &[Observation], model: &cartomatic_classify::model::Model) -> World {
    let mut world = World::new(CoreConfig::default());
    world.add_model(&model.info()).unwrap();
    for o in stream {
        world.ingest(o);
    }
    world
}

/// What the map says, without the times (which follow the robots' clocks by design).
fn timeless(objects: &[FusedObject]) -> Vec<String> {
    objects
        .iter()
        .map(|o| format!("{} {}", o.id, common::describe(o, false)))
        .collect()
}

fn scenario() -> (Vec<Observation>, cartomatic_classify::model::Model) {
    let (model, test) = common::model_and_test();
    let (w, h) = (8.0, 6.0);
    let truth = common::arena(14, w, h, 21);
    let mut stream = common::stream(&truth, 4, 30, w, h, &model, &test, 21);
    for o in &mut stream {
        o.session = 1;
    }
    (stream, model)
}

#[test]
fn robots_hours_apart_make_the_same_map() {
    let (stream, model) = scenario();
    let reference = fuse(&stream, &model);
    // r2 an hour ahead, r3 two hours behind, r4 half a day ahead; r1 right.
    let skewed: Vec<Observation> = stream
        .iter()
        .cloned()
        .map(|mut o| {
            o.stamp_ns = match o.robot_id.as_str() {
                "r2" => o.stamp_ns + HOUR_NS,
                "r3" => o.stamp_ns - 2 * HOUR_NS,
                "r4" => o.stamp_ns + 12 * HOUR_NS,
                _ => o.stamp_ns,
            };
            o
        })
        .collect();
    let world = fuse(&skewed, &model);
    let (a, b) = (reference.counts(), world.counts());
    assert_eq!(b.fused, stream.len() as u64, "all fused: {b:?}");
    assert_eq!((b.duplicates, b.stale), (0, 0));
    assert_eq!(a, b);
    let objects = world.objects(&ObjectFilter::default());
    assert!(objects.len() >= 10, "{} objects", objects.len());
    assert_eq!(
        timeless(&reference.objects(&ObjectFilter::default())),
        timeless(&objects)
    );
}

#[test]
fn a_robot_rebooted_with_its_clock_behind_keeps_contributing() {
    let (stream, model) = scenario();
    let reference = fuse(&stream, &model);
    // r1 reboots after its frame 14: the rest of its frames are numbered from 0 again, by a new
    // session, with a clock an hour behind its stamps before the reboot.
    let rebooted: Vec<Observation> = stream
        .iter()
        .cloned()
        .map(|mut o| {
            if o.robot_id == "r1" && o.frame_seq >= 15 {
                o.session = 2;
                o.frame_seq -= 15;
                o.stamp_ns -= HOUR_NS;
            }
            o
        })
        .collect();
    let world = fuse(&rebooted, &model);
    let c = world.counts();
    assert_eq!(
        c.fused,
        stream.len() as u64,
        "every observation fused: {c:?}"
    );
    assert_eq!((c.duplicates, c.stale), (0, 0), "{c:?}");
    assert_eq!(
        timeless(&reference.objects(&ObjectFilter::default())),
        timeless(&world.objects(&ObjectFilter::default()))
    );
    // A leftover of the run before the reboot, arriving late, is refused, not fused twice.
    let mut world = world;
    let mut late = stream
        .iter()
        .find(|o| o.robot_id == "r1" && o.frame_seq == 14)
        .unwrap()
        .clone();
    late.object_index = 200;
    assert_eq!(
        world.ingest(&late),
        cartomatic_fusion::world::Ingested::Stale
    );
}

#[test]
fn without_sessions_a_reboot_behind_the_clock_is_the_documented_limit() {
    // Agents from before `session` (0): restarts are told by a newer stamp only, so a reboot
    // with the clock behind loses the frames that repeat earlier numbers (RELIABILITY.md).
    let (mut stream, model) = scenario();
    for o in &mut stream {
        o.session = 0;
        if o.robot_id == "r1" && o.frame_seq >= 15 {
            o.frame_seq -= 15;
            o.stamp_ns -= HOUR_NS;
        }
    }
    let c = fuse(&stream, &model).counts();
    assert!(c.duplicates > 0, "{c:?}");
}
