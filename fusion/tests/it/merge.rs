//! Issue #19, item 2: where objects touch, a chair seen as two pieces (its seat and legs, and
//! its backrest) is one chair when both pieces' tracks are sure of the class
//! (`[association] same_class_merge`), and a box's face that other viewpoints show off the box's
//! centre is one box with it when the two are never seen in one frame (`piece_merge`), while
//! two chairs side by side, two boxes that touch, or a chair and the ball beside it, stay two.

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
    /// The frames that see it: `first..end`.
    frames: (u64, u64),
    /// Whether the class is a member of the view's set (inside its closed boundary).
    member: bool,
}

/// Frames 0.2 s apart, each seeing the pieces whose frames it is in; the map's objects
/// (class, position). `same_class_merge` and `piece_merge` as in `[association]`.
fn run(
    pieces: &[Piece],
    same_class_merge: f64,
    piece_merge: f64,
) -> Vec<(Option<String>, [f64; 3])> {
    let mut cfg = CoreConfig::default();
    cfg.association.same_class_merge = same_class_merge;
    cfg.association.piece_merge = piece_merge;
    run_with(pieces, cfg)
}

/// [`run`] with any configuration.
fn run_with(pieces: &[Piece], cfg: CoreConfig) -> Vec<(Option<String>, [f64; 3])> {
    let mut world = World::new(cfg);
    let base = template();
    let end = pieces.iter().map(|p| p.frames.1).max().unwrap_or(0);
    for k in 0..end {
        for (i, p) in pieces.iter().enumerate() {
            if !(p.frames.0..p.frames.1).contains(&k) {
                continue;
            }
            let mut o = base.clone();
            o.robot_id = "r1".into();
            o.frame_seq = k;
            o.object_index = i as u32;
            o.stamp_ns = 1_765_560_000_000_000_000 + k * 200_000_000;
            o.robot_pose.position = [3.0, 0.5, 0.0];
            o.position = [p.xy[0], p.xy[1], 0.3];
            // A Kinect's centroid noise at 2 m, and 3 cm of localisation.
            o.position_covariance = [[1e-3, 0.0, 0.0], [0.0, 1e-3, 0.0], [0.0, 0.0, 1e-3]];
            o.size = p.size;
            o.candidates = vec![Candidate {
                class: p.class.into(),
                score: 0.95,
                member: p.member,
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
    frames: (0, 20),
    member: true,
};

/// The backrest, 0.38 m behind the seat's centre: beyond `overlap_merge` (0.8 × 0.45 m).
const BACKREST: Piece = Piece {
    xy: [3.0, 2.38],
    size: [0.45, 0.2, 0.1],
    class: "black_chair",
    frames: (0, 20),
    member: true,
};

/// `pieces` with the rules `on` (`same_class_merge`, `piece_merge`) are one object of their
/// class, between the two; with the rules `off`, two objects.
fn one_between(pieces: [Piece; 2], on: (f64, f64), off: (f64, f64)) {
    let merged = run(&pieces, on.0, on.1);
    assert_eq!(merged.len(), 1, "{merged:?}");
    assert_eq!(merged[0].0.as_deref(), Some(pieces[0].class));
    let y = merged[0].1[1];
    assert!(
        y > pieces[0].xy[1] && y < pieces[1].xy[1],
        "between the pieces: {y}"
    );
    let apart = run(&pieces, off.0, off.1);
    assert_eq!(apart.len(), 2, "the rule off: {apart:?}");
}

#[test]
fn the_pieces_of_one_chair_are_one_chair() {
    one_between([SEAT, BACKREST], (0.7, 0.0), (0.0, 1.0));
}

#[test]
fn two_chairs_side_by_side_and_a_ball_beside_a_chair_stay_apart() {
    let beside = Piece {
        xy: [3.6, 2.0],
        ..SEAT
    };
    let two = run(&[SEAT, beside], 0.7, 1.0);
    assert_eq!(two.len(), 2, "two chairs 0.6 m apart: {two:?}");
    let ball = Piece {
        class: "red_ball",
        size: [0.25, 0.25, 0.2],
        ..BACKREST
    };
    let two = run(&[SEAT, ball], 0.7, 1.0);
    assert_eq!(two.len(), 2, "a ball 0.38 m from a chair: {two:?}");
}

/// A white box seen whole in the first ten frames, and in the last ten only its face, placed
/// 0.5 m off the box's centre: beyond the association's gate, `overlap_merge` (0.8 × 0.3 m) and
/// `same_class_merge` (0.7 × 0.55 m), within `piece_merge` (1.0 × 0.55 m).
const BOX: Piece = Piece {
    xy: [3.0, 2.0],
    size: [0.55, 0.3, 0.3],
    class: "white_box",
    frames: (0, 10),
    member: true,
};
const FACE: Piece = Piece {
    xy: [3.0, 2.5],
    size: [0.4, 0.3, 0.05],
    class: "white_box",
    frames: (10, 20),
    member: true,
};

#[test]
fn a_face_never_seen_with_its_box_is_the_box() {
    one_between([BOX, FACE], (0.7, 1.0), (0.7, 0.0));
}

#[test]
fn two_boxes_seen_together_once_stay_two() {
    // Seen together in frame 19 alone, then apart for 20 frames: two objects for good, long
    // after the frame rings of the one-observation-per-frame rule have forgotten frame 19.
    let first = Piece {
        frames: (0, 20),
        ..BOX
    };
    let second = Piece {
        frames: (19, 40),
        size: [0.55, 0.3, 0.3],
        ..FACE
    };
    let two = run(&[first, second], 0.7, 1.0);
    assert_eq!(two.len(), 2, "{two:?}");
    // Another class beside it is another object, seen together or not.
    let ball = Piece {
        class: "red_ball",
        size: [0.25, 0.25, 0.2],
        ..FACE
    };
    let two = run(&[BOX, ball], 0.7, 1.0);
    assert_eq!(two.len(), 2, "a ball 0.5 m from a box: {two:?}");
}

/// A wheeled chair 0.7 m wide as its views give it.
const WHEELED: Piece = Piece {
    xy: [3.0, 2.0],
    size: [1.1, 0.7, 0.6],
    class: "wheeled_chair",
    frames: (0, 20),
    member: true,
};

#[test]
fn a_plant_touching_a_chair_stays_apart_and_a_piece_taken_for_another_chair_joins() {
    // Seed 25 of the hard arena: a plant whose centroid lies 0.53 m from a wheeled chair's,
    // within 0.8 of the chair's width, seen in every frame with it. Their footprints (0.7 and
    // 0.33 m across) only touch: two objects.
    let plant = Piece {
        xy: [3.0, 2.53],
        size: [0.6, 0.33, 0.28],
        class: "plant",
        frames: (0, 20),
        member: true,
    };
    let two = run(&[WHEELED, plant], 0.7, 1.0);
    assert_eq!(two.len(), 2, "a plant 0.53 m from a wheeled chair: {two:?}");
    // Never seen in one frame with it, the same track is a piece of the chair.
    let later = Piece {
        frames: (20, 40),
        ..plant
    };
    let one = run(&[WHEELED, later], 0.7, 1.0);
    assert_eq!(one.len(), 1, "never seen together: {one:?}");
    // A piece of the chair 0.14 m from it, in the same frames, taken for a black chair: its
    // footprint lies over the chair's, one object.
    let piece = Piece {
        xy: [3.0, 2.14],
        size: [0.45, 0.3, 0.15],
        class: "black_chair",
        frames: (0, 20),
        member: true,
    };
    let one = run(&[WHEELED, piece], 0.7, 1.0);
    assert_eq!(one.len(), 1, "a piece 0.14 m off: {one:?}");
}

/// A wheeled chair seen from 4–5 m as two pieces in the same 40 frames, its dark base and its
/// seat (the hard arena's seed 25, real time): their tracks, 0.52 m apart, are beyond
/// `same_class_merge` (0.7 × 0.69 m) and `overlap_merge` (0.8 × 0.53 m).
const BASE: Piece = Piece {
    xy: [3.0, 1.74],
    size: [0.5, 0.34, 0.13],
    class: "wheeled_chair",
    frames: (0, 40),
    member: true,
};
const CHAIR_SEAT: Piece = Piece {
    xy: [3.0, 2.26],
    size: [0.69, 0.53, 0.4],
    class: "wheeled_chair",
    frames: (0, 40),
    member: true,
};

fn with_span(span_merge: f64) -> CoreConfig {
    let mut cfg = CoreConfig::default();
    cfg.association.span_merge = span_merge;
    cfg
}

#[test]
fn a_whole_view_over_two_pieces_of_its_class_makes_them_one() {
    // Then two whole views, 0.8 m wide, between the pieces: one chair.
    let whole = Piece {
        xy: [3.0, 2.0],
        size: [1.1, 0.8, 0.6],
        frames: (40, 42),
        ..BASE
    };
    let one = run_with(&[BASE, CHAIR_SEAT, whole], with_span(1.0));
    assert_eq!(one.len(), 1, "{one:?}");
    assert_eq!(one[0].0.as_deref(), Some("wheeled_chair"));
    let y = one[0].1[1];
    assert!(y > 1.74 && y < 2.26, "between the pieces: {y}");
    let two = run_with(&[BASE, CHAIR_SEAT, whole], with_span(0.0));
    assert_eq!(two.len(), 2, "the rule off: {two:?}");
}

#[test]
fn a_view_over_two_chairs_that_its_class_leaves_out_keeps_them_two() {
    // Two wheeled chairs side by side, 0.8 m apart, seen in the same 40 frames; then the
    // segmentation joins them in two views 1.5 m wide.
    let left = Piece {
        xy: [3.0, 1.6],
        size: [1.1, 0.7, 0.6],
        ..BASE
    };
    let right = Piece {
        xy: [3.0, 2.4],
        ..left
    };
    let joined = Piece {
        xy: [3.0, 2.0],
        size: [1.55, 1.5, 1.1],
        frames: (40, 42),
        member: false,
        ..left
    };
    let chairs = |o: &[(Option<String>, [f64; 3])]| {
        o.iter()
            .filter(|(c, _)| c.as_deref() == Some("wheeled_chair"))
            .count()
    };
    let two = run_with(&[left, right, joined], with_span(1.0));
    assert_eq!(
        chairs(&two),
        2,
        "a view outside the class's boundary: {two:?}"
    );
    // The same view, were its class to take it for one chair, would make them one: the
    // boundary is what keeps them apart.
    let member = Piece {
        member: true,
        ..joined
    };
    let one = run_with(&[left, right, member], with_span(1.0));
    assert_eq!(chairs(&one), 1, "{one:?}");
}

/// A white box's two opposite faces, each seen in ten frames, never together, 0.5 m apart:
/// its depth and what the localisation drifted between the two views, beyond the association's
/// gate and `piece_merge`'s reach (1.0 × 0.4 m).
const FRONT: Piece = Piece {
    xy: [3.0, 2.0],
    size: [0.4, 0.28, 0.03],
    class: "white_box",
    frames: (0, 10),
    member: true,
};
const BACK: Piece = Piece {
    xy: [3.0, 2.5],
    frames: (10, 20),
    ..FRONT
};

fn with_faces(face_merge: f64) -> CoreConfig {
    let mut cfg = CoreConfig::default();
    cfg.association.face_merge = face_merge;
    cfg
}

#[test]
fn two_faces_of_one_box_from_opposite_sides_are_the_box() {
    let one = run_with(&[FRONT, BACK], with_faces(1.3));
    assert_eq!(one.len(), 1, "{one:?}");
    assert_eq!(one[0].0.as_deref(), Some("white_box"));
    let y = one[0].1[1];
    assert!(y > 2.0 && y < 2.5, "between the faces: {y}");
    let two = run_with(&[FRONT, BACK], with_faces(0.0));
    assert_eq!(two.len(), 2, "the rule off: {two:?}");
    // Seen in three views each, two thin tracks may be the first arcs of two touching
    // cylinders: their thickness is not measured yet, and they stay two.
    let arcs = [
        Piece {
            frames: (0, 3),
            ..FRONT
        },
        Piece {
            frames: (3, 6),
            ..BACK
        },
    ];
    let two = run_with(&arcs, with_faces(1.3));
    assert_eq!(two.len(), 2, "three views each: {two:?}");
}
