//! The explore targets' shares (`Exploration::targets`): each target goes to the robot nearest
//! to it, and the density of objects over the floor seen weighs them.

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

#[test]
fn each_view_is_the_nearest_robots_share() {
    let e = exploration(&[("r1", [3.0, 4.0]), ("r3", [10.0, 2.0])]);
    let t = e.targets();
    assert!(t.len() >= 3, "{t:?}");
    for v in &t {
        let d = |p: [f64; 2]| (v.x - p[0]).hypot(v.y - p[1]);
        let nearest = if d([3.0, 4.0]) <= d([10.0, 2.0]) {
            "r1"
        } else {
            "r3"
        };
        assert_eq!(v.nearest_robot.as_deref(), Some(nearest), "{v:?}");
    }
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
