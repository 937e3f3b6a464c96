//! Issue #19, item 2: the harder arena. Sixty objects fit, most of them in touching clusters,
//! and the reported poses drift like a SLAM's: σ 0.15 m per axis and 3° in heading, slowly.

use cartomatic_sim::{DRIFT_SIGMA_PER_AMPLITUDE, SimConfig, Simulation};

#[test]
fn the_hard_arena_has_touching_clusters_and_a_slam_like_drift() {
    let sim = Simulation::new(23, &SimConfig::hard(3));
    assert_eq!(sim.robots.len(), 3);
    let objects = &sim.arena.objects;
    assert_eq!(objects.len(), 60);
    // Footprint gaps: most objects have a neighbour within 0.2 m of their footprint circle.
    let close = objects
        .iter()
        .enumerate()
        .filter(|(i, a)| {
            objects.iter().enumerate().any(|(j, b)| {
                let d = (a.xy[0] - b.xy[0]).hypot(a.xy[1] - b.xy[1]);
                *i != j && d - a.radius - b.radius <= 0.2
            })
        })
        .count();
    assert!(close >= 30, "{close} of 60 in clusters");
    // The drift over 600 s of one robot: σ per axis and in heading, and slow (1 s apart, the
    // error barely moves).
    let r = &sim.robots[0];
    let (mut ex, mut eh, mut step) = (Vec::new(), Vec::new(), 0.0f64);
    let mut last: Option<(f64, f64)> = None;
    for k in 0..6000 {
        let t = k as f32 * 0.1;
        let (p, q) = (r.pose_at(t), r.reported_pose_at(t));
        let (dx, dh) = (
            f64::from(q.x - p.x),
            f64::from(
                (q.yaw - p.yaw + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU)
                    - std::f32::consts::PI,
            ),
        );
        ex.push(dx);
        eh.push(dh);
        if k % 10 == 0 {
            if let Some((lx, _)) = last {
                step = step.max((dx - lx).abs());
            }
            last = Some((dx, dh));
        }
    }
    let sd = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    };
    let (sx, sh) = (sd(&ex), sd(&eh).to_degrees());
    eprintln!("drift σ {sx:.3} m, {sh:.2}°; largest change in 1 s {step:.3} m");
    assert!((0.08..=0.25).contains(&sx), "σ x {sx}");
    assert!((1.5..=5.0).contains(&sh), "σ heading {sh}°");
    // Slowly varying, not white: within a second it moves by a fraction of σ (plus the 2 cm
    // white noise, twice).
    assert!(step < 0.1 + 4.0 * 0.02, "{step}");
}

/// A robot that knows the floor plan corrects its drifting pose with the walls its camera sees
/// (`cartomatic_perception::relocalise`): over 30 s of rendered frames of the hard arena, the
/// corrected pose is a fraction of the reported one's error off the true pose.
#[test]
fn a_robot_that_knows_the_floor_plan_corrects_its_drift_with_the_walls_it_sees() {
    use cartomatic_perception::relocalise::RelocaliseConfig;
    let sim = Simulation::new(23, &SimConfig::hard(3));
    let (mut reported, mut corrected) = ((0.0, 0.0), (0.0, 0.0));
    let (mut n, mut fixed) = (0.0, 0);
    for r in 0..3 {
        let frames = robot_frames(&sim, r, 2.0, 29.5);
        let (poses, frames_fixed) = relocalised(&sim, &frames, RelocaliseConfig::default());
        for p in &poses {
            let err = |e: &nalgebra::Vector3<f64>| (e.xy().norm(), e.z.abs().to_degrees());
            let (a, b) = (err(&p.reported), err(&p.corrected));
            reported = (reported.0 + a.0, reported.1 + a.1);
            corrected = (corrected.0 + b.0, corrected.1 + b.1);
            n += 1.0;
        }
        fixed += frames_fixed;
    }
    assert_eq!(n, 180.0);
    let (reported, corrected) = (
        (reported.0 / n, reported.1 / n),
        (corrected.0 / n, corrected.1 / n),
    );
    eprintln!(
        "mean pose error: reported {:.3} m {:.2}°, corrected {:.3} m {:.2}° ({fixed} of {n} frames \
         saw walls)",
        reported.0, reported.1, corrected.0, corrected.1
    );
    assert!(reported.0 > 0.1, "the hard arena drifts: {reported:?}");
    assert!(
        corrected.0 < 0.4 * reported.0,
        "{reported:?} → {corrected:?}"
    );
    assert!(
        corrected.1 < 0.5 * reported.1,
        "{reported:?} → {corrected:?}"
    );
}

/// A robot's rendered frame at time `t` (s) and its objects.
type RobotFrame = (
    f32,
    cartomatic_sim::SimFrame,
    Vec<cartomatic_perception::DetectedObject>,
);

/// A robot's rendered frames and their objects at `hz` for `duration_s`.
fn robot_frames(sim: &Simulation, robot: usize, hz: f32, duration_s: f32) -> Vec<RobotFrame> {
    use cartomatic_perception::{FloorMode, Perception};
    let rc = sim.config.extrinsic().robot_from_camera();
    let mut perception = Perception::new(sim.config.perception());
    let mut renderer = cartomatic_sim::Renderer::default();
    (0..)
        .map(|k| k as f32 / hz)
        .take_while(|&t| t <= duration_s)
        .map(|t| {
            let f = sim.frame_with(&mut renderer, robot, t);
            let result = perception.process(&f.cloud, &FloorMode::Calibrated(rc));
            (t, f, result.objects)
        })
        .collect()
}

/// One frame's pose through the relocaliser: the reported and the corrected pose's errors
/// (x, y in m, yaw in rad, against the true pose) and the correction's covariance.
struct Relocalised {
    reported: nalgebra::Vector3<f64>,
    corrected: nalgebra::Vector3<f64>,
    covariance: nalgebra::Matrix3<f64>,
}

/// Each of `frames` through a relocaliser of `config` with the arena's drift as its prior
/// (the demo's agents' settings), and how many frames saw enough of the walls.
fn relocalised(
    sim: &Simulation,
    frames: &[RobotFrame],
    config: cartomatic_perception::relocalise::RelocaliseConfig,
) -> (Vec<Relocalised>, u64) {
    use cartomatic_perception::relocalise::{RelocaliseConfig, Relocaliser};
    let robot = &sim.config.robot;
    let rc = sim.config.extrinsic().robot_from_camera();
    let mut r = Relocaliser::new(
        RelocaliseConfig {
            position_sigma_m: f64::from(robot.position_drift_m * DRIFT_SIGMA_PER_AMPLITUDE),
            heading_sigma_deg: f64::from(robot.heading_drift_rad * DRIFT_SIGMA_PER_AMPLITUDE)
                .to_degrees(),
            ..config
        },
        &sim.arena.floor_plan(),
    );
    let poses = frames
        .iter()
        .map(|(t, f, objects)| {
            let p = f.reported_pose;
            let pose = [f64::from(p.x), f64::from(p.y), f64::from(p.yaw)];
            let walls = r.wall_points(&f.cloud, objects, &rc, pose);
            r.correct(f64::from(*t), pose, &walls);
            let error = |q: [f64; 3]| {
                nalgebra::Vector3::new(
                    q[0] - f64::from(f.true_pose.x),
                    q[1] - f64::from(f.true_pose.y),
                    (q[2] - f64::from(f.true_pose.yaw) + std::f64::consts::PI)
                        .rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI,
                )
            };
            Relocalised {
                reported: error(pose),
                corrected: error(r.apply(pose)),
                covariance: r.covariance(),
            }
        })
        .collect();
    (poses, r.frames_fixed)
}

/// Frames of `frames` whose pose, corrected by a relocaliser of `config` ([`relocalised`]),
/// is more than 0.25 m off the true pose, and those of them that the correction's covariance
/// does not cover (χ²₃ 99 %).
fn poses_off(
    sim: &Simulation,
    frames: &[RobotFrame],
    config: cartomatic_perception::relocalise::RelocaliseConfig,
) -> (usize, usize) {
    let (poses, _) = relocalised(sim, frames, config);
    let far: Vec<_> = poses
        .iter()
        .filter(|p| p.corrected.xy().norm() > 0.25)
        .collect();
    let unseen = far
        .iter()
        .filter(|p| {
            let e = p.corrected;
            p.covariance
                .try_inverse()
                .map_or(f64::INFINITY, |i| (e.transpose() * i * e)[0])
                > 11.34
        })
        .count();
    (far.len(), unseen)
}

/// What the floor plan does not have does not relocalise a robot. Hard arena, seed 36: robot r2
/// drives down a corridor along the south wall, looking along it; 5 m off, a yellow chair too
/// far to be segmented stands 0.6 m before the far wall. Taken for that wall, its few points
/// moved the pose 0.55 m along the corridor with σ 3 cm, and every object r2 saw for the next
/// 10 s landed as far off. A face is now used only when what it matched spans
/// `min_face_span_m`; the pose then keeps the drift along the corridor, and its covariance
/// says so (the views' covariance carries it to the server: `placement::place`).
#[test]
fn clutter_before_a_wall_across_the_way_does_not_relocalise_a_robot_along_it() {
    use cartomatic_perception::relocalise::RelocaliseConfig;
    let mut cfg = SimConfig::hard(3);
    cfg.arena.objects = 60;
    let sim = Simulation::new(36, &cfg);
    let frames = robot_frames(&sim, 1, 5.0, 9.8);
    assert_eq!(frames.len(), 50);
    let (far, unseen) = poses_off(&sim, &frames, RelocaliseConfig::default());
    eprintln!("frames more than 0.25 m off: {far} ({unseen} beyond the covariance) of 50");
    assert!(far <= 2 && unseen == 0, "{far}, {unseen}");
    // Every face used: the chair moves the pose, and the correction is sure of it.
    let every_face = RelocaliseConfig {
        min_face_span_m: 0.0,
        ..RelocaliseConfig::default()
    };
    let (far0, unseen0) = poses_off(&sim, &frames, every_face);
    eprintln!("with every face used: {far0} ({unseen0})");
    assert!(far0 >= 15 && unseen0 >= 15, "{far0}, {unseen0}");
}

/// The relocaliser on 23 hard arenas (seeds 23–45, 3 robots, 5 Hz for 45 s: 15,594 frames),
/// with `min_face_span_m` at its default and at 0 (every face used): the frames more than
/// 0.25 m off, and those beyond the correction's covariance. About 10 minutes; for comparing
/// designs (`BENCHMARKS.md`), not a gate.
#[test]
#[ignore = "23 arenas' frames: about 10 minutes"]
fn on_twenty_three_hard_arenas_the_relocaliser_knows_when_it_is_off() {
    use cartomatic_perception::relocalise::RelocaliseConfig;
    let mut cfg = SimConfig::hard(3);
    cfg.arena.objects = 60;
    let (mut n, mut with, mut without) = (0, (0, 0), (0, 0));
    for seed in 23..=45 {
        let sim = Simulation::new(seed, &cfg);
        for robot in 0..3 {
            let frames = robot_frames(&sim, robot, 5.0, 45.0);
            n += frames.len();
            let a = poses_off(&sim, &frames, RelocaliseConfig::default());
            let every_face = RelocaliseConfig {
                min_face_span_m: 0.0,
                ..RelocaliseConfig::default()
            };
            let b = poses_off(&sim, &frames, every_face);
            with = (with.0 + a.0, with.1 + a.1);
            without = (without.0 + b.0, without.1 + b.1);
        }
    }
    eprintln!(
        "{n} frames; more than 0.25 m off (of them beyond the covariance): {} ({}), with every \
         face used {} ({})",
        with.0, with.1, without.0, without.1
    );
    assert!(with.1 < without.1, "{with:?} against {without:?}");
}

/// Each frame of the hard arena's `seeds` (3 robots, one frame a second for 45 s, rendered
/// from the true poses) through the perception of `pc`: the simulation, the frame, and its
/// objects, each with the ground-truth ids of its points by count, most first (ties by id).
fn hard_frames(
    seeds: &[u64],
    pc: &cartomatic_perception::pipeline::PerceptionConfig,
    mut each: impl FnMut(
        &Simulation,
        &cartomatic_sim::SimFrame,
        Vec<(
            cartomatic_perception::pipeline::DetectedObject,
            Vec<(u32, usize)>,
        )>,
    ),
) {
    use cartomatic_perception::floor::FloorMode;
    use cartomatic_perception::pipeline::Perception;
    let cfg = SimConfig::hard(3);
    let floor = FloorMode::Calibrated(cfg.extrinsic().robot_from_camera());
    for &seed in seeds {
        let sim = Simulation::new(seed, &cfg);
        let mut perception = Perception::new(pc.clone());
        let mut renderer = cartomatic_sim::Renderer::default();
        for r in 0..3 {
            for t in 0..45 {
                let frame = sim.frame_with(&mut renderer, r, t as f32);
                let labels = frame.cloud.labels.as_deref().unwrap_or(&[]);
                let objects = perception
                    .process(&frame.cloud, &floor)
                    .objects
                    .into_iter()
                    .map(|o| {
                        let mut count = std::collections::HashMap::<u32, usize>::new();
                        for &i in &o.indices {
                            *count.entry(labels[i as usize]).or_default() += 1;
                        }
                        let mut count: Vec<(u32, usize)> = count.into_iter().collect();
                        count.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
                        (o, count)
                    })
                    .collect();
                each(&sim, &frame, objects);
            }
        }
    }
}

/// Over the hard arena's frames (`seeds`, 3 robots, one frame a second for 45 s): objects cut
/// into several segments in one frame (each extra segment whose points are mostly that object's
/// counts once), and segments that join two objects (the second holds over a fifth of it).
fn splits_and_joins(
    seeds: &[u64],
    footprint: &cartomatic_perception::segment::footprint::FootprintConfig,
) -> (usize, usize) {
    let mut pc = SimConfig::hard(3).perception();
    pc.segmentation.footprint = footprint.clone();
    let (mut splits, mut joins) = (0, 0);
    hard_frames(seeds, &pc, |_, _, objects| {
        let mut segments_of = std::collections::HashMap::<u32, usize>::new();
        for (o, count) in objects {
            let Some(&(owner, _)) = count.first().filter(|c| c.0 != 0) else {
                continue;
            };
            *segments_of.entry(owner).or_default() += 1;
            if count
                .get(1)
                .is_some_and(|&(l, n)| l != 0 && 5 * n > o.indices.len())
            {
                joins += 1;
            }
        }
        splits += segments_of.values().map(|n| n - 1).sum::<usize>();
    });
    (splits, joins)
}

/// Where objects touch, the footprint merge joins groups up to 0.4 m across whatever their
/// colours, then neighbouring parts of one colour up to 0.8 m (a wheeled chair's spoke, a
/// chair's backrest seen apart from its seat). On arenas the thresholds were not chosen on
/// (seeds 40 and 41; they were chosen on 23-35), it leaves far fewer objects in pieces and
/// joins far fewer objects together than the compact stage alone at 0.6 m, colour-blind; and
/// each of its two stages alone does worse on one of the two counts.
#[test]
fn parts_of_one_colour_join_their_object_and_touching_objects_stay_apart() {
    let seeds = [40, 41];
    let now = SimConfig::hard(3).perception().segmentation.footprint;
    let compact_only = |d: f64| cartomatic_perception::segment::footprint::FootprintConfig {
        group_diameter_m: d,
        part_gap_m: 0.0,
        ..now.clone()
    };
    let (split, join) = splits_and_joins(&seeds, &now);
    let (split_06, join_06) = splits_and_joins(&seeds, &compact_only(0.6));
    let (split_04, _) = splits_and_joins(&seeds, &compact_only(0.4));
    eprintln!(
        "both stages: {split} pieces, {join} joins; compact 0.6 m alone: {split_06}, {join_06}; \
         compact 0.4 m alone: {split_04} pieces"
    );
    assert!(split_06 >= 40, "{split_06}");
    assert!(
        10 * split <= 7 * split_06,
        "{split} pieces against {split_06}"
    );
    assert!(10 * join <= 7 * join_06, "{join} joins against {join_06}");
    assert!(
        2 * split <= split_04,
        "{split} pieces against {split_04} without the part stage"
    );
}

/// Objects are placed at their centre from the side a camera sees
/// (`cartomatic_perception::placement::visible_centre`): over the hard arena's frames rendered
/// from the true poses (seeds 23–25, 3 robots, a frame a second for 45 s), each segment that is
/// mostly one object's, placed with the true pose, lies near that object's footprint centre,
/// and not in front of it along the line of sight (the robots' cameras look 15° down: measured
/// in the camera's x–z plane instead of the floor's, the object's height came out as depth).
#[test]
fn objects_are_placed_at_their_centre_from_the_side_a_camera_sees() {
    let (mut centre, mut centroid, mut along) = (Vec::new(), Vec::new(), Vec::new());
    let pc = SimConfig::hard(3).perception();
    hard_frames(&[23, 24, 25], &pc, |sim, frame, objects| {
        let map_from_camera: nalgebra::Isometry3<f64> =
            nalgebra::convert(sim.map_from_camera(&frame.true_pose));
        let camera = map_from_camera.translation.vector.xy();
        for (o, count) in objects {
            let Some(&(id, n)) = count.first() else {
                continue;
            };
            let Some(truth) = sim.arena.objects.iter().find(|t| t.id == id) else {
                continue;
            };
            if 5 * n < 4 * o.indices.len() {
                continue;
            }
            let t = nalgebra::Vector2::new(f64::from(truth.xy[0]), f64::from(truth.xy[1]));
            let sight = (t - camera).normalize();
            let off = |c: [f64; 3]| (map_from_camera * nalgebra::Point3::from(c)).coords.xy() - t;
            let e = off(o.centre.unwrap_or(o.centroid));
            centre.push(e.norm());
            along.push(e.dot(&sight));
            centroid.push(off(o.centroid).norm());
        }
    });
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let n = centre.len();
    let (centre, centroid, along) = (
        median(&mut centre),
        median(&mut centroid),
        median(&mut along),
    );
    eprintln!(
        "{n} objects: median distance to the footprint centre {centre:.4} m (centroid {centroid:.4} \
         m), median along the line of sight {along:+.4} m"
    );
    assert!(n > 1000, "{n}");
    assert!(
        centre < 0.08 && centre < 0.8 * centroid,
        "{centre} against {centroid}"
    );
    assert!(along > -0.035, "{along}");
}
