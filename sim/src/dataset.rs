//! The labelled object database (like the thesis's, Table 5.1: 906 objects in 10 classes, 561
//! for training, 345 for testing), made by running the real perception pipeline on simulated
//! views.
//!
//! Each object instance of a few seeded arenas is viewed from `views` random camera poses
//! (distance 0.8 to 4 m, any bearing, aim jittered by up to ±34° so objects are also cut by the
//! image border; other objects and walls occlude as they happen to). Each frame goes through
//! floor removal, segmentation and features; the segment that holds most of the target object's
//! points is labelled with it if at least `min_purity` of its points are the target's, and
//! dropped (and counted) otherwise. The split into training and testing sets is stratified by
//! class and made over object instances (all views of an instance on one side).

use super::models::CLASSES;
use super::{SimConfig, Simulation};
use cartomatic_perception::cloud::PointCloud;
use cartomatic_perception::features::split::split_features;
use cartomatic_perception::features::{FEATURE_DIM, extract};
use cartomatic_perception::floor::FloorMode;
use cartomatic_perception::pipeline::Perception;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Database parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetConfig {
    /// First arena seed; arenas `seed .. seed + arenas` are used.
    pub seed: u64,
    /// Number of arenas (each holds `SimConfig::arena.objects` instances).
    pub arenas: usize,
    /// Views per object instance.
    pub views: usize,
    /// Least share of a segment's points that must belong to its object.
    pub min_purity: f64,
    /// Share of each class that goes to the training set (thesis: 561 of 906).
    pub train_fraction: f64,
    /// Split levels for the extra features of §2.4 (1: none).
    pub split_levels: u32,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            arenas: 3,
            views: 14,
            min_purity: 0.8,
            train_fraction: 561.0 / 906.0,
            split_levels: 1,
        }
    }
}

/// One labelled segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Class index in [`CLASSES`].
    pub class: usize,
    /// Arena seed and object id it shows.
    pub seed: u64,
    /// Ground-truth id of the object.
    pub object: u32,
    /// View number of that object.
    pub view: usize,
    /// Distance from the camera to the object (m).
    pub distance_m: f32,
    /// The 12 global features.
    pub features: [f64; FEATURE_DIM],
    /// Split features of levels 2.. (12 per sub-part, NaN where a sub-part is empty).
    pub split: Vec<f64>,
    /// Share of the segment's points that are the object's.
    pub purity: f64,
    /// The segment's points (camera frame) and colours, as an unorganized cloud.
    pub cloud: PointCloud,
    /// True for the training set.
    pub train: bool,
}

/// What a database run did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct DatasetReport {
    /// Views rendered.
    pub views: usize,
    /// Views where the object was not found at all (hidden, out of range).
    pub not_found: usize,
    /// Segments dropped for purity below the threshold.
    pub impure: usize,
    /// Samples kept, per class.
    pub per_class: Vec<(String, usize)>,
    /// Training and testing sizes.
    pub train: usize,
    /// See `train`.
    pub test: usize,
}

/// Builds the database; `progress` is called after each view with (done, total).
pub fn build(
    config: &DatasetConfig,
    sim_config: &SimConfig,
    mut progress: impl FnMut(usize, usize),
) -> (Vec<Sample>, DatasetReport) {
    let mut perception = Perception::new(sim_config.perception());
    let floor_mode = FloorMode::Calibrated(sim_config.extrinsic().robot_from_camera());
    let mut renderer = super::Renderer::default();
    let mut samples = Vec::new();
    let mut report = DatasetReport::default();
    let total = config.arenas * sim_config.arena.objects * config.views;
    for a in 0..config.arenas {
        let seed = config.seed + a as u64;
        let mut sim_cfg = sim_config.clone();
        sim_cfg.robots = 1;
        let sim = Simulation::new(seed, &sim_cfg);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0DA7_A5E7);
        let rc: Isometry3<f32> = nalgebra::convert(sim_cfg.extrinsic().robot_from_camera());
        for object in &sim.arena.objects {
            for view in 0..config.views {
                report.views += 1;
                progress(report.views, total);
                // A free camera position around the object, aimed at it with some jitter.
                let mut pose = None;
                for _ in 0..60 {
                    let d = rng.gen_range(0.8..4.0f32);
                    let phi = rng.gen_range(0.0..std::f32::consts::TAU);
                    let xy = [object.xy[0] + d * phi.cos(), object.xy[1] + d * phi.sin()];
                    if sim.arena.is_free(xy, 0.2) {
                        let yaw = phi + std::f32::consts::PI + rng.gen_range(-0.6..0.6f32);
                        pose = Some((xy, yaw, d));
                        break;
                    }
                }
                let Some((xy, yaw, d)) = pose else {
                    report.not_found += 1;
                    continue;
                };
                let map_from_robot = Isometry3::from_parts(
                    Translation3::new(xy[0], xy[1], 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
                );
                let noise_seed = seed ^ ((object.id as u64) << 32) ^ view as u64;
                let frame = renderer.render(
                    &sim.arena,
                    &(map_from_robot * rc),
                    &sim_cfg.sensor,
                    noise_seed,
                );
                let Some(labels) = frame.labels.as_ref() else {
                    continue;
                };
                let result = perception.process(&frame, &floor_mode);
                // The segment holding most of the object's points.
                let best = result
                    .objects
                    .iter()
                    .map(|o| {
                        (
                            o.indices
                                .iter()
                                .filter(|&&i| labels[i as usize] == object.id)
                                .count(),
                            o,
                        )
                    })
                    .max_by_key(|(n, _)| *n);
                let Some((n, segment)) = best.filter(|(n, _)| *n > 0) else {
                    report.not_found += 1;
                    continue;
                };
                let purity = n as f64 / segment.indices.len() as f64;
                if purity < config.min_purity {
                    report.impure += 1;
                    continue;
                }
                let Some(f) = extract(&frame, &segment.indices) else {
                    continue;
                };
                let mut split = Vec::new();
                if config.split_levels > 1 {
                    let parts = split_features(&frame, &segment.indices, config.split_levels);
                    for level in 2..=config.split_levels {
                        for index in 0..(1u32 << (level - 1)) {
                            match parts.iter().find(|p| p.level == level && p.index == index) {
                                Some(p) => split.extend(p.features.to_vector()),
                                None => split.extend([f64::NAN; FEATURE_DIM]),
                            }
                        }
                    }
                }
                let cloud = PointCloud::unorganized(
                    segment
                        .indices
                        .iter()
                        .map(|&i| frame.xyz[i as usize])
                        .collect(),
                    segment
                        .indices
                        .iter()
                        .map(|&i| frame.rgb[i as usize])
                        .collect(),
                );
                samples.push(Sample {
                    class: object.class,
                    seed,
                    object: object.id,
                    view,
                    distance_m: d,
                    features: f.features.to_vector(),
                    split,
                    purity,
                    cloud,
                    train: false,
                });
            }
        }
    }
    // Stratified split over object instances, deterministic: all views of one instance go to
    // the same side, so the testing set measures recognition of instances never seen in
    // training (the competition's "new objects in the same categories", §1.2), not recall of
    // another view of a known one.
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x0005_9117);
    for class in 0..CLASSES.len() {
        let mut instances: Vec<(u64, u32)> = samples
            .iter()
            .filter(|s| s.class == class)
            .map(|s| (s.seed, s.object))
            .collect();
        instances.sort_unstable();
        instances.dedup();
        instances.shuffle(&mut rng);
        let n_train = (instances.len() as f64 * config.train_fraction).round() as usize;
        let train: std::collections::HashSet<(u64, u32)> = instances
            [..n_train.min(instances.len())]
            .iter()
            .copied()
            .collect();
        let mut count = 0;
        for s in samples.iter_mut().filter(|s| s.class == class) {
            s.train = train.contains(&(s.seed, s.object));
            count += 1;
        }
        report.per_class.push((CLASSES[class].to_owned(), count));
    }
    report.train = samples.iter().filter(|s| s.train).count();
    report.test = samples.len() - report.train;
    (samples, report)
}

/// The name of the class of what is not an object (issue #19, item 4).
pub const BACKGROUND: &str = "background";

/// Features of what is *not* an object (issue #19, item 4): the segments that walls, door
/// frames and furniture edges give the real perception pipeline, seen as a robot sees them.
///
/// For each arena `config.seed .. config.seed + config.arenas` (the training arenas, never the
/// demo's), `views` camera poses at random free places facing random directions (robots do not
/// aim at objects while exploring); each frame goes through floor removal and segmentation, and
/// every segment of at least `min_points` points of which at most 5 % belong to any object is
/// one sample. An explicit background class trained on them lets the classifier say "none of
/// the objects" with evidence, where the thesis's closed Gaussian boundaries alone still admit
/// wall pieces to some class (§3.1's rejection argument holds in the training set's span only).
pub fn background(
    config: &DatasetConfig,
    sim_config: &SimConfig,
    views: usize,
    min_points: usize,
) -> Vec<[f64; FEATURE_DIM]> {
    let mut perception = Perception::new(sim_config.perception());
    let floor_mode = FloorMode::Calibrated(sim_config.extrinsic().robot_from_camera());
    let mut renderer = super::Renderer::default();
    let mut out = Vec::new();
    for a in 0..config.arenas {
        let seed = config.seed + a as u64;
        let mut sim_cfg = sim_config.clone();
        sim_cfg.robots = 1;
        let sim = Simulation::new(seed, &sim_cfg);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0BAC_6A0D);
        let rc: Isometry3<f32> = nalgebra::convert(sim_cfg.extrinsic().robot_from_camera());
        let (w, d) = (sim.arena.config.width_m, sim.arena.config.depth_m);
        let ids: std::collections::HashSet<u32> = sim.arena.objects.iter().map(|o| o.id).collect();
        for view in 0..views {
            let Some(xy) = (0..100)
                .map(|_| [rng.gen_range(0.0..w), rng.gen_range(0.0..d)])
                .find(|xy| sim.arena.is_free(*xy, 0.25))
            else {
                continue;
            };
            let yaw = rng.gen_range(0.0..std::f32::consts::TAU);
            let map_from_robot = Isometry3::from_parts(
                Translation3::new(xy[0], xy[1], 0.0),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            );
            let frame = renderer.render(
                &sim.arena,
                &(map_from_robot * rc),
                &sim_cfg.sensor,
                seed ^ 0xB6 ^ ((view as u64) << 20),
            );
            let Some(labels) = frame.labels.as_ref() else {
                continue;
            };
            let result = perception.process(&frame, &floor_mode);
            for segment in &result.objects {
                let n = segment.indices.len();
                if n < min_points {
                    continue;
                }
                let object_points = segment
                    .indices
                    .iter()
                    .filter(|&&i| ids.contains(&labels[i as usize]))
                    .count();
                if object_points as f64 > 0.05 * n as f64 {
                    continue;
                }
                if let Some(f) = extract(&frame, &segment.indices) {
                    out.push(f.features.to_vector());
                }
            }
        }
    }
    out
}

/// Accuracy of a 1-nearest-neighbour classifier (Euclidean on z-scored features, statistics from
/// the training set) on the testing set: a yardstick of how separable the classes are.
pub fn one_nn_accuracy(samples: &[Sample]) -> Option<f64> {
    let train: Vec<&Sample> = samples.iter().filter(|s| s.train).collect();
    let test: Vec<&Sample> = samples.iter().filter(|s| !s.train).collect();
    if train.is_empty() || test.is_empty() {
        return None;
    }
    let mut mean = [0.0; FEATURE_DIM];
    let mut sd = [0.0; FEATURE_DIM];
    for s in &train {
        for k in 0..FEATURE_DIM {
            mean[k] += s.features[k] / train.len() as f64;
        }
    }
    for s in &train {
        for k in 0..FEATURE_DIM {
            sd[k] += (s.features[k] - mean[k]).powi(2) / train.len() as f64;
        }
    }
    let sd = sd.map(|v| if v > 0.0 { v.sqrt() } else { 1.0 });
    let z = |s: &Sample| -> [f64; FEATURE_DIM] {
        std::array::from_fn(|k| (s.features[k] - mean[k]) / sd[k])
    };
    let zt: Vec<_> = train.iter().map(|s| (z(s), s.class)).collect();
    let correct = test
        .iter()
        .filter(|s| {
            let q = z(s);
            let nearest = zt
                .iter()
                .min_by(|a, b| dist2(&a.0, &q).total_cmp(&dist2(&b.0, &q)))
                .map(|(_, c)| *c);
            nearest == Some(s.class)
        })
        .count();
    Some(correct as f64 / test.len() as f64)
}

fn dist2(a: &[f64; FEATURE_DIM], b: &[f64; FEATURE_DIM]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum()
}
