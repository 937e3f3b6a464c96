//! The fusion core per observation, one core: validation (JSON decode and checks) and
//! `World::ingest` (dedup, likelihood, association, fusion) on a map of 1,000 objects; and the
//! look requests' explore targets, once a second.
//!
//!     cargo bench -p cartomatic-server --bench core

use cartomatic_fusion::validate::{Limits, observation};
use cartomatic_fusion::world::{CoreConfig, World};
use cartomatic_proto::{Candidate, Observation, THESIS_CLASSES};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

fn payloads(n: usize) -> Vec<(String, Vec<u8>)> {
    let template: Observation = serde_json::from_str(include_str!("../../data/observation.json"))
        .unwrap_or_else(|e| {
            panic!("example observation: {e}");
        });
    (0..n)
        .map(|i| {
            let mut o = template.clone();
            let k = (i % 1000) as u64;
            o.robot_id = format!("r{}", i % 100);
            o.frame_seq = (i / 100) as u64;
            o.object_index = 0;
            o.position = [
                (k % 40) as f64 * 1.5 + 1.0,
                (k / 40) as f64 * 1.5 + 1.0,
                0.2,
            ];
            o.candidates = (0..THESIS_CLASSES.len())
                .map(|c| Candidate {
                    class: THESIS_CLASSES[c].to_owned(),
                    score: 1.0 - c as f64 * 0.05,
                    member: c == (k as usize % THESIS_CLASSES.len()) || c == 0,
                })
                .collect();
            let key = format!("cartomatic/v1/robots/{}/observations", o.robot_id);
            (key, serde_json::to_vec(&o).unwrap_or_default())
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let limits = Limits {
        arena_max: [70.0, 70.0, 3.0],
        ..Limits::default()
    };
    let data = payloads(100_000);
    let mut g = c.benchmark_group("server_core");
    g.throughput(Throughput::Elements(1));
    let mut i = 0;
    g.bench_function("validate", |b| {
        b.iter(|| {
            let (k, p) = &data[i % data.len()];
            i += 1;
            observation(k, p, &limits).is_ok()
        })
    });
    // The decode alone: serde_json against the fast path (`cartomatic_proto::wire`), on 256
    // payloads that stay in cache, as a payload just received does.
    // Full-precision numbers, as real agents and the load generator write them (the template's
    // are short): every float nudged off its round value.
    let precise: Vec<(String, Vec<u8>)> = data[..256]
        .iter()
        .filter_map(|(k, p)| {
            let mut o: Observation = serde_json::from_slice(p).ok()?;
            let nudge = |v: &mut f64| *v *= 1.0 + 1e-9 * std::f64::consts::PI;
            o.position.iter_mut().for_each(nudge);
            o.position_covariance.iter_mut().flatten().for_each(nudge);
            o.size.iter_mut().for_each(nudge);
            o.features.iter_mut().for_each(nudge);
            o.candidates.iter_mut().for_each(|c| nudge(&mut c.score));
            o.robot_pose.orientation.iter_mut().for_each(nudge);
            Some((k.clone(), serde_json::to_vec(&o).ok()?))
        })
        .collect();
    let hot = &precise[..];
    let mut i = 0;
    g.bench_function("decode_serde_json", |b| {
        b.iter(|| {
            let (_, p) = &hot[i % hot.len()];
            i += 1;
            serde_json::from_slice::<Observation>(p).is_ok()
        })
    });
    let mut i = 0;
    g.bench_function("decode_wire", |b| {
        b.iter(|| {
            let (_, p) = &hot[i % hot.len()];
            i += 1;
            cartomatic_proto::wire::observation(p).is_some()
        })
    });
    let decoded: Vec<Observation> = data
        .iter()
        .filter_map(|(k, p)| observation(k, p, &limits).ok())
        .collect();
    let mut world = World::new(CoreConfig::default());
    for o in decoded.iter().take(2000) {
        world.ingest(o);
    }
    let mut j = 2000;
    let mut seq_offset = 0;
    g.bench_function("ingest_1000_objects", |b| {
        b.iter(|| {
            if j == decoded.len() {
                j = 0;
                seq_offset += 1000;
            }
            // As the core thread does: the decoded observation and its payload, which the
            // track keeps among its recent observations (the clone stands for the decode).
            let mut o = decoded[j].clone();
            o.frame_seq += seq_offset;
            let payload = bytes::Bytes::from(data[j].1.clone());
            j += 1;
            world.ingest_payload(&o, payload)
        })
    });
    g.finish();
}

/// The explore targets (`Coverage::targets`, next-best views) of the demo's 12 × 8 m arena of
/// five rooms: with nothing seen (the most candidates and cells: the worst case, the first
/// second of a run) and with a robot's view of the first room seen; and of the server's
/// default 40 × 40 m arena with nothing seen.
fn explore(c: &mut Criterion) {
    use cartomatic_fusion::coverage::{Coverage, CoverageConfig};
    use cartomatic_fusion::floorplan::{ArenaRect, Wall};
    let wall = |from: [f64; 2], to: [f64; 2]| Wall {
        from,
        to,
        thickness: 0.1,
    };
    let walls = vec![
        wall([0.0, 0.0], [12.0, 0.0]),
        wall([12.0, 0.0], [12.0, 8.0]),
        wall([12.0, 8.0], [0.0, 8.0]),
        wall([0.0, 8.0], [0.0, 0.0]),
        wall([6.0, 0.0], [6.0, 1.6]),
        wall([6.0, 2.6], [6.0, 5.4]),
        wall([6.0, 6.4], [6.0, 8.0]),
        wall([0.0, 4.0], [2.5, 4.0]),
        wall([3.5, 4.0], [6.0, 4.0]),
        wall([6.0, 3.5], [8.0, 3.5]),
        wall([9.0, 3.5], [10.5, 3.5]),
    ];
    let arena = ArenaRect {
        min: [0.0, 0.0, -0.5],
        max: [12.0, 8.0, 3.0],
    };
    let empty = Coverage::new(arena, CoverageConfig::default());
    let mut room = empty.clone();
    for k in 0..12 {
        room.look([2.0, 2.0], f64::from(k) * 0.5, &walls);
    }
    let mut g = c.benchmark_group("explore");
    g.bench_function("targets_nothing_seen", |b| {
        b.iter(|| empty.targets(&walls).len())
    });
    g.bench_function("targets_one_room_seen", |b| {
        b.iter(|| room.targets(&walls).len())
    });
    // The server's default arena (`[arena]`, 40 × 40 m, no floor plan), nothing seen: the
    // candidate places are capped (512), so the cost stays bounded on a large arena.
    let default = Coverage::new(
        ArenaRect {
            min: [-20.0, -20.0, -0.5],
            max: [20.0, 20.0, 3.0],
        },
        CoverageConfig::default(),
    );
    g.bench_function("targets_default_arena_nothing_seen", |b| {
        b.iter(|| default.targets(&[]).len())
    });
    // The targets' shares (`Exploration::mark_nearest`: the walls' blocked steps, then one
    // way-length field per robot): the demo's arena with 3 robots, and a 40 × 40 m floor plan
    // of four rooms with 7 robots (the grid's size is what costs).
    use cartomatic_fusion::world::Exploration;
    let robots = |at: &[[f64; 2]]| {
        at.iter()
            .enumerate()
            .map(|(k, p)| (format!("r{}", k + 1), *p))
            .collect::<Vec<_>>()
    };
    let demo = Exploration {
        coverage: room.clone(),
        walls: walls.clone(),
        robots: robots(&[[2.0, 2.0], [9.0, 6.0], [4.0, 6.0]]),
    };
    let shares = |e: &Exploration, targets: &[cartomatic_proto::Viewpoint]| {
        let mut t = targets.to_vec();
        e.mark_nearest(t.iter_mut());
        t.len()
    };
    let targets = room.targets(&walls);
    g.bench_function("shares_demo_arena_3_robots", |b| {
        b.iter(|| shares(&demo, &targets))
    });
    let big_walls = vec![
        wall([-20.0, -20.0], [20.0, -20.0]),
        wall([20.0, -20.0], [20.0, 20.0]),
        wall([20.0, 20.0], [-20.0, 20.0]),
        wall([-20.0, 20.0], [-20.0, -20.0]),
        wall([0.0, -20.0], [0.0, -1.0]),
        wall([0.0, 1.0], [0.0, 20.0]),
        wall([-20.0, 0.0], [-10.0, 0.0]),
        wall([-8.0, 0.0], [10.0, 0.0]),
        wall([12.0, 0.0], [20.0, 0.0]),
    ];
    let big = Exploration {
        coverage: default.clone(),
        walls: big_walls.clone(),
        robots: robots(&[
            [-15.0, -15.0],
            [-5.0, -5.0],
            [5.0, -15.0],
            [15.0, -5.0],
            [-15.0, 15.0],
            [5.0, 5.0],
            [15.0, 15.0],
        ]),
    };
    let big_targets = default.targets(&big_walls);
    g.bench_function("shares_40m_arena_7_robots", |b| {
        b.iter(|| shares(&big, &big_targets))
    });
    g.finish();
}

criterion_group!(benches, bench, explore);
criterion_main!(benches);
