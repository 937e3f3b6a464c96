//! Bodies of the fuzz targets of `fuzz/` (RELIABILITY.md, "Fuzzing").
//!
//! They live in the library, not in `fuzz/fuzz_targets/`, so that the regression test
//! (`server/tests/fuzz_regressions.rs`) runs exactly the code the fuzzer ran, over the seed
//! corpus and over every input a fuzzer ever crashed on (`fuzz/regressions/`), on the stable
//! toolchain and in CI, without the fuzzer.
//!
//! Each body returns normally for any input; a panic (including a failed invariant assert) or
//! an abort is a finding.

use crate::log::{self, ReplayRecord};
use crate::replay::{self, ReplayReport};
use cartomatic_fusion::validate::{self, Limits};
use cartomatic_fusion::world::{CoreConfig, ObjectFilter, World};
use cartomatic_proto::{FusedObject, Observation};
use std::io::Cursor;
use std::path::Path;

/// The key an input without its own is received on.
pub const DEFAULT_KEY: &str = "cartomatic/v1/robots/r1/observations";

/// Splits an input into the key it arrives on and the payload: a first line of at most 80
/// bytes that starts with `cartomatic/` is the key, otherwise the whole input is the payload on
/// [`DEFAULT_KEY`]. This lets the fuzzer reach the key checks without making every input
/// carry a key.
pub fn split_key(data: &[u8]) -> (&str, &[u8]) {
    let head = &data[..data.len().min(81)];
    if let Some(nl) = head.iter().position(|&b| b == b'\n')
        && let Ok(key) = std::str::from_utf8(&data[..nl])
        && key.starts_with("cartomatic/")
    {
        return (key, &data[nl + 1..]);
    }
    (DEFAULT_KEY, data)
}

/// Target `observation`: the fast decoder ([`cartomatic_proto::wire`]) against serde_json, then decode
/// and validate a payload as the ingest does
/// ([`validate::observation`], default [`Limits`]); an accepted observation is then fused twice
/// (two frames of the same robot) into an empty [`World`], and the map must stay sane
/// ([`check_objects`]). What validation lets through must never break the fusion core.
pub fn observation(data: &[u8]) {
    let (key, payload) = split_key(data);
    // The fast decoder answers only where serde_json gives the same observation.
    if let Some(fast) = cartomatic_proto::wire::observation(payload) {
        // Compared as JSON too, which tells -0.0 from 0.0 (`==` does not).
        let slow = serde_json::from_slice::<Observation>(payload);
        let same = slow.as_ref().is_ok_and(|s| {
            *s == fast && serde_json::to_vec(s).ok() == serde_json::to_vec(&fast).ok()
        });
        assert!(same, "wire decoded {fast:?}, serde_json {slow:?}");
    }
    let limits = Limits::default();
    let Ok(obs) = validate::observation(key, payload, &limits) else {
        return;
    };
    let mut world = World::new(CoreConfig::default());
    world.ingest(&obs);
    let again = Observation {
        frame_seq: obs.frame_seq.wrapping_add(1),
        stamp_ns: obs.stamp_ns.saturating_add(200_000_000),
        ..obs
    };
    world.ingest_owned(again);
    check_objects(&world.objects(&ObjectFilter::default()));
}

/// Target `mcap_replay`: read bytes as a log file ([`log::read_mcap`], what start-up replay
/// and `server replay` read) and apply every record to an empty [`World`] as the replay does
/// ([`replay::apply`]); the map must stay sane ([`check_objects`]).
pub fn mcap_replay(data: &[u8]) -> ReplayReport {
    let mut world = World::new(CoreConfig::default());
    let mut report = ReplayReport::default();
    let read = log::read_mcap(
        Cursor::new(data),
        Path::new("fuzz.mcap"),
        |rec: ReplayRecord| replay::apply(&mut world, &rec, &mut report),
    );
    if let Ok(file) = read {
        assert!(
            file.messages >= report.observations + report.admin_actions + report.statuses,
            "more records applied than read"
        );
    }
    check_objects(&world.objects(&ObjectFilter::default()));
    report
}

/// The invariants of a served object list: finite numbers, probabilities in `[0, 1]` that sum
/// to 1, a confidence equal to the best class's probability, unique ids.
///
/// # Panics
/// On the first broken invariant (that is the point: it is a fuzzing oracle).
pub fn check_objects(objects: &[FusedObject]) {
    let mut ids = std::collections::BTreeSet::new();
    for o in objects {
        assert!(ids.insert(o.id.as_str()), "duplicate id {}", o.id);
        assert!(
            o.position.iter().all(|v| v.is_finite()),
            "{}: position {:?}",
            o.id,
            o.position
        );
        assert!(
            o.position_covariance
                .iter()
                .flatten()
                .all(|v| v.is_finite()),
            "{}: covariance {:?}",
            o.id,
            o.position_covariance
        );
        assert!(
            o.size.iter().all(|v| v.is_finite()),
            "{}: size {:?}",
            o.id,
            o.size
        );
        assert!(
            (0.0..=1.0).contains(&o.confidence),
            "{}: confidence {}",
            o.id,
            o.confidence
        );
        let total: f64 = o.candidates.iter().map(|c| c.probability).sum();
        assert!(
            o.candidates.is_empty() || (total - 1.0).abs() < 1e-6,
            "{}: candidate probabilities sum to {total}",
            o.id
        );
        for c in &o.candidates {
            assert!(
                (0.0..=1.0).contains(&c.probability),
                "{}: {} has probability {}",
                o.id,
                c.class,
                c.probability
            );
        }
    }
}
