//! The floor plan's walls refuse what is on them or behind them (`World::set_walls`): a wall's
//! piece within `[association] wall_margin_m` of its surface, and anything placed beyond a
//! wall as seen from its robot, which no camera sees through.

use cartomatic_fusion::floorplan::Wall;
use cartomatic_fusion::world::{CoreConfig, Ingested, World};
use cartomatic_proto::{Candidate, Observation};

/// An arena's west wall along x = 0 with a door between y = 2 and y = 3, and a view of a box
/// from `robot` placed at `at`.
fn ingest(robot: [f64; 2], at: [f64; 2]) -> Ingested {
    let mut world = World::new(CoreConfig::default());
    let wall = |from: [f64; 2], to: [f64; 2]| Wall {
        from,
        to,
        thickness: 0.1,
    };
    world.set_walls(vec![
        wall([0.0, 0.0], [0.0, 2.0]),
        wall([0.0, 3.0], [0.0, 6.0]),
    ]);
    let mut o: Observation =
        serde_json::from_str(include_str!("../../../data/observation.json")).unwrap();
    o.robot_pose.position = [robot[0], robot[1], 0.0];
    o.position = [at[0], at[1], 0.15];
    o.candidates = vec![Candidate {
        class: "white_box".into(),
        score: 0.9,
        member: true,
    }];
    world.ingest(&o)
}

#[test]
fn what_lies_behind_a_wall_as_seen_from_its_robot_is_refused() {
    // In the room, 0.3 m from the wall: an object.
    assert!(matches!(ingest([3.0, 1.0], [0.3, 1.0]), Ingested::Fused(_)));
    // On the wall's surface: a piece of it.
    assert_eq!(ingest([3.0, 1.0], [0.1, 1.0]), Ingested::OnWall);
    // Placed 0.18 m beyond it (a wall's corner pushed back behind its visible side): refused,
    // though past the margin.
    assert_eq!(ingest([3.0, 1.0], [-0.18, 1.0]), Ingested::OnWall);
    // Seen through the door, beyond the wall's line: an object of the next room.
    assert!(matches!(
        ingest([3.0, 2.5], [-1.0, 2.5]),
        Ingested::Fused(_)
    ));
    // A robot whose pose lies on the wall (its localisation is off) is not trusted against it.
    assert!(matches!(
        ingest([0.1, 1.0], [-0.5, 1.0]),
        Ingested::Fused(_)
    ));
}
