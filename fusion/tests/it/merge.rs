//! Issue #19, item 2: where objects touch, a chair seen as two pieces (its seat and legs, and
//! its backrest) is one chair when both pieces' tracks are sure of the class
//! (`[association] same_class_merge`), while two chairs side by side, or a chair and the ball
//! beside it, stay two.

use cartomatic_fusion::world::{CoreConfig, World};
use cartomatic_proto::{Candidate, Observation};

fn template() -> Observation {
    serde_json::from_str(include_str!("../../../data/observation.json")).unwrap()
}

/// A piece seen by r1 from (3, 0.5): at `xy`, `size` (longest extent first), classed `class`
/// alone.
#[derive(Clone, Copy)]
struct Piece {
    xy: [f64; 2],
    size: [f64; 3],
    class: &'static str,
}

/// Twenty frames, 0.2 s apart, each seeing every piece; the map's objects (class, position).
fn run(pieces: &[Piece], same_class_merge: f64) -> Vec<(Option<String>, [f64; 3])> {
    let mut cfg = CoreConfig::default();
    cfg.association.same_class_merge = same_class_merge;
    let mut world = World::new(cfg);
    let base = template();
    for k in 0..20u64 {
        for (i, p) in pieces.iter().enumerate() {
            let mut o = base.clone();
            o.robot_id = "r1".into();
            o.frame_seq = k;
            o.object_index = i as u32;
            o.stamp_ns = 1_765_560_000_000_000_000 + k * 200_000_000;
            o.robot_pose.position = [3.0, 0.5, 0.0];
            o.position = [p.xy[0], p.xy[1], 0.3];
            o.size = p.size;
            o.candidates = vec![Candidate {
                class: p.class.into(),
                score: 0.95,
                member: true,
            }];
            world.ingest(&o);
        }
    }
    world
        .objects(&Default::default())
        .into_iter()
        .map(|o| (o.class, o.position))
        .collect()
}

const SEAT: Piece = Piece {
    xy: [3.0, 2.0],
    size: [0.7, 0.45, 0.3],
    class: "black_chair",
};

/// The backrest, 0.38 m behind the seat's centre: beyond `overlap_merge` (0.8 × 0.45 m).
const BACKREST: Piece = Piece {
    xy: [3.0, 2.38],
    size: [0.45, 0.2, 0.1],
    class: "black_chair",
};

#[test]
fn the_pieces_of_one_chair_are_one_chair() {
    let merged = run(&[SEAT, BACKREST], 0.7);
    assert_eq!(merged.len(), 1, "{merged:?}");
    assert_eq!(merged[0].0.as_deref(), Some("black_chair"));
    let y = merged[0].1[1];
    assert!(y > 2.0 && y < 2.38, "between the pieces: {y}");
    let apart = run(&[SEAT, BACKREST], 0.0);
    assert_eq!(apart.len(), 2, "the rule off: {apart:?}");
}

#[test]
fn two_chairs_side_by_side_and_a_ball_beside_a_chair_stay_apart() {
    let beside = Piece {
        xy: [3.6, 2.0],
        ..SEAT
    };
    let two = run(&[SEAT, beside], 0.7);
    assert_eq!(two.len(), 2, "two chairs 0.6 m apart: {two:?}");
    let ball = Piece {
        class: "red_ball",
        size: [0.25, 0.25, 0.2],
        ..BACKREST
    };
    let two = run(&[SEAT, ball], 0.7);
    assert_eq!(two.len(), 2, "a ball 0.38 m from a chair: {two:?}");
}
