//! Issue #19, item 2: two views of one frame are two objects, so a track takes one view a
//! frame; when an earlier view of the frame took a track that a later one fits far better,
//! the later one takes it back (`[association] swap_in_frame`) and the earlier one goes to its
//! own object. The case of the hard arena in real time (seed 25): a robot whose pose is off
//! sees, near, a chair placed beside a ball's track, and the ball.

use cartomatic_fusion::world::{CoreConfig, World};
use cartomatic_proto::{Candidate, FusedObject, ObjectStatus, Observation};

fn template() -> Observation {
    serde_json::from_str(include_str!("../../../data/observation.json")).unwrap()
}

const BALL: [f64; 2] = [2.8, 2.0];
const CHAIR: [f64; 2] = [3.35, 2.0];

fn view(
    robot: &str,
    frame: u64,
    index: u32,
    from: [f64; 2],
    at: [f64; 2],
    class: &str,
) -> Observation {
    let mut o = template();
    o.robot_id = robot.into();
    o.frame_seq = frame;
    o.object_index = index;
    o.stamp_ns = 1_765_560_000_000_000_000 + frame * 200_000_000;
    o.robot_pose.position = [from[0], from[1], 0.0];
    o.position = [at[0], at[1], 0.2];
    o.position_covariance = [[1e-3, 0.0, 0.0], [0.0, 1e-3, 0.0], [0.0, 0.0, 1e-3]];
    o.size = [0.24, 0.22, 0.2];
    o.candidates = vec![Candidate {
        class: class.into(),
        score: 0.95,
        member: true,
    }];
    o
}

/// r1 sees the ball and the chair from 1.5 m for 10 frames; then r2, its pose off along x
/// (σ 0.15 m that way), sees in each of 5 frames the chair first, from 0.6 m (a near view,
/// whose class counts little), placed 0.15 m from the ball and 0.4 m from the chair, then
/// the ball, 0.2 m from it. The map's confirmed objects.
fn run(swap: bool) -> Vec<FusedObject> {
    let mut cfg = CoreConfig::default();
    cfg.association.swap_in_frame = swap;
    let mut world = World::new(cfg);
    for k in 0..10 {
        world.ingest(&view("r1", k, 0, [3.0, 0.5], BALL, "red_ball"));
        world.ingest(&view("r1", k, 1, [3.0, 0.5], CHAIR, "yellow_chair"));
    }
    let from = [3.2, 1.45];
    for k in 0..5 {
        // The heading's error moves the farther chair more than the ball.
        let off = |p: [f64; 2], by: f64| [p[0] - by, p[1]];
        for (i, (at, class)) in [
            (off(CHAIR, 0.4), "yellow_chair"),
            (off(BALL, 0.2), "red_ball"),
        ]
        .into_iter()
        .enumerate()
        {
            let mut o = view("r2", k, i as u32, from, at, class);
            o.position_covariance[0][0] = 0.0225;
            world.ingest(&o);
        }
    }
    world
        .objects(&Default::default())
        .into_iter()
        .filter(|o| o.status != ObjectStatus::Tentative)
        .collect()
}

#[test]
fn a_later_view_of_a_frame_takes_its_object_back_from_an_earlier_one() {
    let objects = run(true);
    let summary: Vec<_> = objects
        .iter()
        .map(|o| (o.class.clone(), o.observations, o.position[0]))
        .collect();
    assert_eq!(objects.len(), 2, "{summary:?}");
    for (class, at) in [("red_ball", BALL), ("yellow_chair", CHAIR)] {
        let o = objects
            .iter()
            .find(|o| o.class.as_deref() == Some(class))
            .unwrap_or_else(|| panic!("no {class}: {summary:?}"));
        // Each object holds its own 10 + 5 views, and nothing of the other.
        assert_eq!(o.observations, 15, "{class}: {summary:?}");
        assert!((o.position[0] - at[0]).abs() < 0.1, "{class}: {summary:?}");
    }
    // In arrival order, the chair's near view takes the ball's track in every frame, and the
    // ball's own views make a second ball.
    let greedy = run(false);
    let balls = greedy
        .iter()
        .filter(|o| o.class.as_deref() == Some("red_ball"))
        .count();
    assert_eq!(
        balls,
        2,
        "{:?}",
        greedy
            .iter()
            .map(|o| (&o.class, o.observations))
            .collect::<Vec<_>>()
    );
}
