//! Hostile observations (issue #8's bad-input campaign): a seeded generator of the messages a
//! broken or malicious robot could publish, each with the rejection reason the server must
//! give it. Pure; the campaign test (`tests/hostile.rs`) publishes them over Zenoh, mixed with
//! valid traffic, to a real server.

use cartomatic_fusion::validate::Reason;
use cartomatic_proto::{Observation, keys};
use rand::Rng;

/// One kind of hostile message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum HostileKind {
    /// Cut in the middle.
    TruncatedJson,
    /// Random bytes, not UTF-8.
    Binary,
    /// A `NaN` literal (not JSON).
    NanLiteral,
    /// `1e999`: infinity once parsed.
    Infinity,
    /// 10,000 nested arrays.
    DeepNesting,
    /// A features array of 5,000 numbers.
    HugeArray,
    /// A payload of 70 KB.
    Oversize,
    /// Published under another robot's key.
    WrongRobotForKey,
    /// A key whose robot id is not a robot id.
    BadKey,
    /// A class the server does not know.
    UnknownClass,
    /// 1 km outside the arena.
    FarOutside,
    /// A negative variance.
    BadCovariance,
    /// A candidate set with no member.
    NoMember,
    /// An object 50 m long.
    HugeSize,
}

impl HostileKind {
    /// Every kind.
    pub const ALL: [HostileKind; 14] = [
        HostileKind::TruncatedJson,
        HostileKind::Binary,
        HostileKind::NanLiteral,
        HostileKind::Infinity,
        HostileKind::DeepNesting,
        HostileKind::HugeArray,
        HostileKind::Oversize,
        HostileKind::WrongRobotForKey,
        HostileKind::BadKey,
        HostileKind::UnknownClass,
        HostileKind::FarOutside,
        HostileKind::BadCovariance,
        HostileKind::NoMember,
        HostileKind::HugeSize,
    ];

    /// The reason the server must give (default [`cartomatic_fusion::validate::Limits`]).
    pub fn reason(self) -> Reason {
        match self {
            HostileKind::TruncatedJson
            | HostileKind::Binary
            | HostileKind::NanLiteral
            | HostileKind::Infinity
            | HostileKind::DeepNesting => Reason::InvalidJson,
            HostileKind::HugeArray => Reason::CountOutOfRange,
            HostileKind::Oversize => Reason::PayloadTooLarge,
            HostileKind::WrongRobotForKey => Reason::RobotIdMismatch,
            HostileKind::BadKey => Reason::BadKey,
            HostileKind::UnknownClass => Reason::UnknownClass,
            HostileKind::FarOutside => Reason::OutOfBounds,
            HostileKind::BadCovariance => Reason::BadCovariance,
            HostileKind::NoMember => Reason::BadCandidates,
            HostileKind::HugeSize => Reason::SizeOutOfRange,
        }
    }

    /// Relative frequency in a campaign: the big ones (70 KB, 20 KB of brackets, 5,000
    /// numbers) are rarer so that 100,000 messages stay a few hundred MB.
    pub fn weight(self) -> u32 {
        match self {
            HostileKind::Oversize | HostileKind::DeepNesting => 1,
            HostileKind::HugeArray => 2,
            _ => 10,
        }
    }

    /// Draws a kind by [`HostileKind::weight`].
    pub fn draw(rng: &mut impl Rng) -> Self {
        let total: u32 = Self::ALL.iter().map(|k| k.weight()).sum();
        let mut x = rng.gen_range(0..total);
        for k in Self::ALL {
            if x < k.weight() {
                return k;
            }
            x -= k.weight();
        }
        HostileKind::Binary
    }
}

/// A hostile message of `kind` made from the valid observation `valid` (published by
/// `valid.robot_id`): the key to publish it under and its payload.
pub fn hostile(kind: HostileKind, valid: &Observation, rng: &mut impl Rng) -> (String, Vec<u8>) {
    let key = keys::observations(&valid.robot_id).unwrap_or_default();
    let mut o = valid.clone();
    let json = |o: &Observation| serde_json::to_string(o).unwrap_or_default();
    let payload = match kind {
        HostileKind::TruncatedJson => {
            let s = json(&o);
            let cut = rng.gen_range(1..s.len().max(2));
            s.as_bytes()[..cut.min(s.len())].to_vec()
        }
        HostileKind::Binary => {
            let n = rng.gen_range(1..512);
            let mut b: Vec<u8> = (0..n).map(|_| rng.r#gen::<u8>()).collect();
            b[0] = 0xff; // never valid UTF-8
            b
        }
        HostileKind::NanLiteral => {
            o.size = [0.123_456, 0.2, 0.3];
            json(&o).replacen("0.123456", "NaN", 1).into_bytes()
        }
        HostileKind::Infinity => {
            o.size = [0.123_456, 0.2, 0.3];
            json(&o).replacen("0.123456", "1e999", 1).into_bytes()
        }
        HostileKind::DeepNesting => {
            format!("{}{}", "[".repeat(10_000), "]".repeat(10_000)).into_bytes()
        }
        HostileKind::HugeArray => {
            o.features = vec![0.5; 5_000];
            json(&o).into_bytes()
        }
        HostileKind::Oversize => {
            let mut b = json(&o).into_bytes();
            b.resize(70_000, b' ');
            b
        }
        HostileKind::WrongRobotForKey => {
            o.robot_id = format!("{}-impostor", valid.robot_id);
            json(&o).into_bytes()
        }
        HostileKind::BadKey => {
            return (
                format!("{}/robots/R 3!/observations", keys::PREFIX),
                json(&o).into_bytes(),
            );
        }
        HostileKind::UnknownClass => {
            if let Some(c) = o.candidates.first_mut() {
                c.class = "unicorn".into();
            }
            json(&o).into_bytes()
        }
        HostileKind::FarOutside => {
            o.position = [1000.0 + rng.gen_range(0.0..10.0), -1000.0, 0.3];
            json(&o).into_bytes()
        }
        HostileKind::BadCovariance => {
            o.position_covariance[0][0] = -1.0;
            json(&o).into_bytes()
        }
        HostileKind::NoMember => {
            for c in &mut o.candidates {
                c.member = false;
            }
            json(&o).into_bytes()
        }
        HostileKind::HugeSize => {
            o.size = [50.0, 0.2, 0.1];
            json(&o).into_bytes()
        }
    };
    (key, payload)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use cartomatic_fusion::validate::{Limits, observation};
    use rand::SeedableRng;

    #[test]
    fn every_kind_gets_its_reason() {
        let valid: Observation =
            serde_json::from_str(include_str!("../../data/observation.json")).unwrap();
        let key = keys::observations(&valid.robot_id).unwrap();
        let ok = serde_json::to_vec(&valid).unwrap();
        assert!(observation(&key, &ok, &Limits::default()).is_ok());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for kind in HostileKind::ALL {
            for _ in 0..50 {
                let (k, p) = hostile(kind, &valid, &mut rng);
                let got = observation(&k, &p, &Limits::default())
                    .err()
                    .map(|r| r.reason);
                assert_eq!(got, Some(kind.reason()), "{kind:?}");
            }
        }
    }

    #[test]
    fn draws_cover_every_kind() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..10_000 {
            seen.insert(HostileKind::draw(&mut rng));
        }
        assert_eq!(seen.len(), HostileKind::ALL.len());
    }
}
