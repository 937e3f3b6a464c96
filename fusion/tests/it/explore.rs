//! The explore targets' shares (`Exploration::targets`): each target goes to the robot nearest
//! to it by the way there through the doors, and the density of objects over the floor seen
//! weighs them.

use cartomatic_fusion::coverage::{Coverage, CoverageConfig};
use cartomatic_fusion::floorplan::{ArenaRect, Wall};
use cartomatic_fusion::world::Exploration;

fn exploration(robots: &[(&str, [f64; 2])]) -> Exploration {
    let arena = ArenaRect {
        min: [0.0, 0.0, -0.5],
        max: [12.0, 8.0, 3.0],
    };
    // Two rooms, a door between them at y 3.5-4.5.
    let walls = vec![
        Wall {
            from: [6.0, 0.0],
            to: [6.0, 3.5],
            thickness: 0.1,
        },
        Wall {
            from: [6.0, 4.5],
            to: [6.0, 8.0],
            thickness: 0.1,
        },
    ];
    let mut coverage = Coverage::new(arena, CoverageConfig::default());
    // The west room's middle seen, all around.
    for k in 0..16 {
        coverage.look([3.0, 4.0], f64::from(k) * 0.4, &walls);
    }
    Exploration {
        coverage,
        walls,
        robots: robots
            .iter()
            .map(|(id, at)| ((*id).to_owned(), *at))
            .collect(),
    }
}

/// The shortest way from `a` to `b` in the arena of [`exploration`], worked out by hand: the
/// straight line within a room, else through the door's opening (x = 6, y 3.5–4.5), at its
/// best point (sampled every centimetre).
fn way(a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    if (a[0] < 6.0) == (b[0] < 6.0) {
        return d(a, b);
    }
    (0..=100)
        .map(|k| [6.0, 3.5 + f64::from(k) / 100.0])
        .map(|g| d(a, g) + d(g, b))
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn a_robot_behind_a_wall_is_far_from_what_lies_beyond_it() {
    // A view just east of the wall: r1 is 2 m away in a straight line but 5.4 m through the
    // door; r3, in the east room, is 2.8 m away in a straight line.
    let e = exploration(&[("r1", [5.0, 1.0]), ("r3", [9.0, 3.0])]);
    let mut v = cartomatic_proto::Viewpoint {
        x: 7.0,
        y: 1.0,
        yaw: 0.0,
        distance_m: 1.0,
        reason: "unexplored".into(),
        nearest_robot: None,
        unseen_m2: None,
    };
    assert!(way([5.0, 1.0], [7.0, 1.0]) > way([9.0, 3.0], [7.0, 1.0]));
    e.mark_nearest(std::iter::once(&mut v));
    assert_eq!(v.nearest_robot.as_deref(), Some("r3"));
    // Without the walls, the straight line: r1.
    let open = Exploration {
        walls: Vec::new(),
        ..e.clone()
    };
    open.mark_nearest(std::iter::once(&mut v));
    assert_eq!(v.nearest_robot.as_deref(), Some("r1"));
    // In r1's own room, r1's.
    v.x = 4.0;
    e.mark_nearest(std::iter::once(&mut v));
    assert_eq!(v.nearest_robot.as_deref(), Some("r1"));
}

#[test]
fn each_view_is_the_nearest_robots_share() {
    let e = exploration(&[("r1", [3.0, 4.0]), ("r3", [10.0, 2.0])]);
    let t = e.targets();
    assert!(t.len() >= 3, "{t:?}");
    let mut checked = 0;
    for v in &t {
        let (d1, d3) = (way([3.0, 4.0], [v.x, v.y]), way([10.0, 2.0], [v.x, v.y]));
        // The grid's ways are within a few per cent of the true ones: ties are not checked.
        if (d1 - d3).abs() > 0.1 * d1.min(d3) + 0.5 {
            let nearest = if d1 < d3 { "r1" } else { "r3" };
            assert_eq!(v.nearest_robot.as_deref(), Some(nearest), "{v:?}");
            checked += 1;
        }
    }
    assert!(2 * checked >= t.len(), "{checked} of {} checked", t.len());
    // Both have a share: the west room's edges for r1, the unseen east room for r3.
    assert!(t.iter().any(|v| v.nearest_robot.as_deref() == Some("r1")));
    assert!(
        t.iter()
            .any(|v| v.nearest_robot.as_deref() == Some("r3") && v.x > 6.0)
    );
    // With no robot, nobody's.
    let none = exploration(&[]).targets();
    assert!(!none.is_empty() && none.iter().all(|v| v.nearest_robot.is_none()));
    // The density of objects over the floor seen.
    let seen = e.coverage.seen_m2();
    assert!(seen > 0.0 && seen < 48.0, "{seen}");
    assert!((e.objects_per_m2(10).unwrap() - 10.0 / seen).abs() < 1e-12);
}
