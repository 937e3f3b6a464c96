//! Fusion on synthetic multi-robot observation streams (pure: no network). Several robots see
//! the same objects with noisy, viewpoint-dependent positions and the real model's ambiguous
//! candidate sets; objects must end resolved with the right class, once each, and close
//! objects of different classes must stay apart.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use cartomatic_fusion::world::{CoreConfig, ObjectFilter, World};
use cartomatic_proto::{FusedObject, ObjectStatus, THESIS_CLASSES};
use common::Truth;
use rand::SeedableRng;
use rand::seq::SliceRandom;

struct Outcome {
    objects: Vec<FusedObject>,
    /// For each truth: observations generated.
    seen: Vec<usize>,
}

fn nearest(truth: &[Truth], p: [f64; 3]) -> (usize, f64) {
    truth
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let d = ((t.centre[0] - p[0]).powi(2) + (t.centre[1] - p[1]).powi(2)).sqrt();
            (i, d)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap()
}

fn run(
    truth: &[Truth],
    stream: &[cartomatic_proto::Observation],
    model: &cartomatic_classify::model::Model,
) -> Outcome {
    let mut world = World::new(CoreConfig::default());
    world.add_model(&model.info()).unwrap();
    let mut seen = vec![0; truth.len()];
    for o in stream {
        // Generated from the truth with a shift of at most 0.4 r plus noise.
        seen[nearest(truth, o.position).0] += 1;
        world.ingest(o);
    }
    Outcome {
        objects: world.objects(&ObjectFilter::default()),
        seen,
    }
}

fn check(truth: &[Truth], out: &Outcome) -> (usize, usize) {
    let mut matched = vec![Vec::new(); truth.len()];
    for o in &out.objects {
        let (i, d) = nearest(truth, o.position);
        if o.status != ObjectStatus::Tentative {
            assert!(
                d <= 0.25,
                "{} ({:?}, {} obs) is {d:.2} m from the nearest object",
                o.id,
                o.class,
                o.observations
            );
            matched[i].push(o);
        }
    }
    let (mut eligible, mut right) = (0, 0);
    for (i, t) in truth.iter().enumerate() {
        if out.seen[i] < 3 {
            continue;
        }
        eligible += 1;
        assert_eq!(
            matched[i].len(),
            1,
            "object {i} ({}, seen {} times) has {} tracks: {:?}",
            THESIS_CLASSES[t.class],
            out.seen[i],
            matched[i].len(),
            matched[i]
                .iter()
                .map(|o| (&o.id, o.observations, &o.class))
                .collect::<Vec<_>>()
        );
        let o = matched[i][0];
        if o.status == ObjectStatus::Resolved {
            assert_eq!(
                o.class.as_deref(),
                Some(THESIS_CLASSES[t.class]),
                "object {i} resolved to the wrong class ({} obs, {:?})",
                o.observations,
                &o.candidates[..3]
            );
            right += 1;
        }
    }
    (eligible, right)
}

#[test]
fn seven_robots_resolve_every_object_once_with_its_class() {
    let (model, test) = common::model_and_test();
    let (w, h) = (12.0, 8.0);
    let truth = common::arena(40, w, h, 7);
    let stream = common::stream(&truth, 7, 12, w, h, &model, &test, 11);
    let out = run(&truth, &stream, &model);
    let (eligible, right) = check(&truth, &out);
    println!(
        "{} observations, {} objects seen ≥ 3 times, {right} resolved with the right class, {} tracks",
        stream.len(),
        eligible,
        out.objects.len()
    );
    assert!(eligible >= 35, "{eligible}");
    assert!(
        right as f64 >= 0.95 * eligible as f64,
        "{right} of {eligible} resolved right"
    );
    // The red ball and the orange cylinder 0.3 m apart are two resolved objects.
    for i in [0, 1] {
        let near: Vec<&FusedObject> = out
            .objects
            .iter()
            .filter(|o| nearest(&truth, o.position).0 == i && o.status == ObjectStatus::Resolved)
            .collect();
        assert_eq!(near.len(), 1, "object {i}");
        assert_eq!(
            near[0].class.as_deref(),
            Some(THESIS_CLASSES[truth[i].class])
        );
    }
}

#[test]
fn arrival_order_does_not_change_the_map() {
    let (model, test) = common::model_and_test();
    let (w, h) = (10.0, 6.0);
    let truth = common::arena(25, w, h, 3);
    let stream = common::stream(&truth, 5, 10, w, h, &model, &test, 5);
    let a = run(&truth, &stream, &model);
    let mut shuffled = stream.clone();
    shuffled.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
    let b = run(&truth, &shuffled, &model);
    // Online association is greedy, so two confusable objects close together (two chairs)
    // may trade a few observations with the order; the objects, their classes and their
    // statuses must not change.
    let summary = |o: &Outcome| {
        let mut v: Vec<(usize, Option<String>, ObjectStatus, u64)> = o
            .objects
            .iter()
            .filter(|o| o.status != ObjectStatus::Tentative)
            .map(|o| {
                (
                    nearest(&truth, o.position).0,
                    o.class.clone(),
                    o.status,
                    o.observations,
                )
            })
            .collect();
        v.sort_by_key(|x| x.0);
        v
    };
    let (sa, sb) = (summary(&a), summary(&b));
    assert_eq!(sa.len(), sb.len());
    let mut moved = 0;
    for (x, y) in sa.iter().zip(&sb) {
        assert_eq!((x.0, &x.1, x.2), (y.0, &y.1, y.2));
        moved += x.3.abs_diff(y.3);
    }
    let total: u64 = sa.iter().map(|x| x.3).sum();
    println!("{moved} of {total} observations on other tracks after shuffling");
    assert!(moved * 50 <= total, "{moved} of {total} moved");
    check(&truth, &b);
}

#[test]
fn same_input_same_ids_and_duplicates_change_nothing() {
    let (model, test) = common::model_and_test();
    let (w, h) = (8.0, 6.0);
    let truth = common::arena(15, w, h, 4);
    let stream = common::stream(&truth, 3, 8, w, h, &model, &test, 6);
    let a = run(&truth, &stream, &model);
    let mut doubled = Vec::new();
    for o in &stream {
        doubled.push(o.clone());
        doubled.push(o.clone());
    }
    let b = run(&truth, &doubled, &model);
    assert_eq!(a.objects, b.objects);
}

/// The loss audit (`World::audit`): a robot's status report a period ago claiming more
/// observations than the server recorded for its run asks for a cache refetch, at most once per
/// back-off (2 s, then doubling), and not at all once the shortfall is gone.
#[test]
fn the_audit_asks_for_a_refetch_only_while_observations_are_missing() {
    use cartomatic_fusion::world::AUDIT_BACKOFF_MIN;
    use std::time::{Duration, Instant};
    let (model, test) = common::model_and_test();
    let truth = common::arena(6, 8.0, 6.0, 5);
    let r1: Vec<_> = common::stream(&truth, 1, 20, 8.0, 6.0, &model, &test, 6)
        .into_iter()
        .filter(|o| o.robot_id == "r1")
        .collect();
    assert!(r1.len() >= 16, "{} observations", r1.len());
    let mut world = World::new(CoreConfig::default());
    world.add_model(&model.info()).unwrap();
    for o in &r1[..10] {
        world.ingest(o);
    }
    let t0 = Instant::now();
    let at = |s: u64| t0 + Duration::from_secs(s);
    assert!(!world.audit("r1", 10, at(0)), "no earlier report");
    assert!(!world.audit("r1", 12, at(1)), "10 reported, 10 recorded");
    // The report before said 12: 2 are missing.
    assert!(world.audit("r1", 15, at(2)));
    assert!(!world.audit("r1", 15, at(3)), "within the back-off");
    assert!(world.audit("r1", 15, at(2) + AUDIT_BACKOFF_MIN));
    assert!(
        !world.audit("r1", 15, at(2) + AUDIT_BACKOFF_MIN * 2),
        "the back-off has doubled"
    );
    assert!(world.audit("r1", 15, at(2) + AUDIT_BACKOFF_MIN * 3));
    // The refetch brought them: no more requests, and the back-off starts again.
    for o in &r1[10..15] {
        world.ingest(o);
    }
    // Duplicates do not count.
    world.ingest(&r1[0]);
    assert!(!world.audit("r1", 15, at(60)));
    assert!(!world.audit("r1", 16, at(61)));
    assert!(world.audit("r1", 16, at(62)), "one missing again");
    assert!(!world.audit("r1", 16, at(63)));
    assert!(
        world.audit("r1", 16, at(64)),
        "the back-off restarted at 2 s"
    );
    assert!(!world.audit("r2", 0, at(64)), "another robot");
}
