//! rmw_zenoh's conventions (ROS 2 Kilted, `rmw_zenoh_cpp` 0.6; ros2/rmw_zenoh `docs/design.md`
//! and `liveliness_utils.cpp`), as strings and bytes: the agent and the server put them on a
//! Zenoh session of their own.
//!
//! - **Data keys**: `<domain>/<topic without its leading slash>/<pkg>::msg::dds_::<Type>_/<RIHS01
//!   hash>`; a subscriber here takes any hash (`*`), so a publisher built from other definitions
//!   is still heard, and the type name must match.
//! - **Attachment** on every sample: sequence number (`i64`, from 1), source time (`i64` ns since
//!   the epoch), the publisher's GID (a LEB128 length, 16, then 16 bytes) in zenoh-ext's
//!   serialization: 33 bytes. rmw_zenoh drops a sample without it.
//! - **Liveliness tokens** under `@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/<enclave>/
//!   <namespace>/<node>[/<topic>/<type>/<hash>/<qos>]`, every `/` inside a name written `%`:
//!   the graph `ros2 node list` and `ros2 topic list` read.
//! - **GID**: XXH3-128 of the entity's liveliness token, low 64 bits first, little endian.

use crate::types::MsgType;

/// Where a ROS name is resolved: `ROS_DOMAIN_ID` and the node's namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Graph {
    /// `ROS_DOMAIN_ID` (0–232 in practice).
    pub domain: u32,
    /// The node's namespace, `/` or `/robot1` ...
    pub namespace: String,
    /// The node's name.
    pub node: String,
}

/// Why a ROS name was refused.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("bad ROS name {name:?}: {why}")]
pub struct BadName {
    /// The name.
    pub name: String,
    /// What is wrong.
    pub why: &'static str,
}

fn check_name(name: &str, allow_slash: bool) -> Result<(), BadName> {
    let bad = |why| BadName {
        name: name.to_owned(),
        why,
    };
    if name.is_empty() {
        return Err(bad("empty"));
    }
    let ok = |c: char| c.is_ascii_alphanumeric() || c == '_' || (allow_slash && c == '/');
    if !name.chars().all(ok) {
        return Err(bad(
            "only letters, digits, '_' (and '/' between tokens) are allowed",
        ));
    }
    if name.contains("//") || (name.len() > 1 && name.ends_with('/')) {
        return Err(bad("empty token"));
    }
    if name
        .split('/')
        .filter(|t| !t.is_empty())
        .any(|t| t.starts_with(|c: char| c.is_ascii_digit()))
    {
        return Err(bad("a token starts with a digit"));
    }
    Ok(())
}

impl Graph {
    /// A node `node` in `namespace` (`""` or `/` for the root) on `domain`.
    pub fn new(domain: u32, namespace: &str, node: &str) -> Result<Self, BadName> {
        let namespace = match namespace.trim_end_matches('/') {
            "" => "/".to_owned(),
            ns if ns.starts_with('/') => ns.to_owned(),
            ns => format!("/{ns}"),
        };
        check_name(&namespace, true)?;
        check_name(node, false)?;
        Ok(Self {
            domain,
            namespace,
            node: node.to_owned(),
        })
    }

    /// The fully qualified name of `topic`: absolute names stay, relative ones go into the
    /// namespace (`~` names are not taken).
    pub fn resolve(&self, topic: &str) -> Result<String, BadName> {
        check_name(topic, true)?;
        Ok(if topic.starts_with('/') {
            topic.to_owned()
        } else if self.namespace == "/" {
            format!("/{topic}")
        } else {
            format!("{}/{topic}", self.namespace)
        })
    }

    /// The data key of `topic` (resolved) carrying `ty`, with its hash.
    pub fn topic_key(&self, topic: &str, ty: &MsgType) -> Result<String, BadName> {
        let fq = self.resolve(topic)?;
        Ok(format!(
            "{}/{}/{}/{}",
            self.domain,
            fq.trim_matches('/'),
            ty.dds_name(),
            ty.hash
        ))
    }

    /// The key a subscriber of `topic` declares: any type hash.
    pub fn topic_key_any_hash(&self, topic: &str, ty: &MsgType) -> Result<String, BadName> {
        let fq = self.resolve(topic)?;
        Ok(format!(
            "{}/{}/{}/*",
            self.domain,
            fq.trim_matches('/'),
            ty.dds_name()
        ))
    }

    /// The node's liveliness token (`NN`) for session `zid` (`session.zid().to_string()`).
    pub fn node_token(&self, zid: &str, node_id: u32) -> String {
        format!(
            "@ros2_lv/{}/{zid}/{node_id}/{node_id}/NN/%/{}/{}",
            self.domain,
            mangle(&self.namespace),
            mangle(&self.node)
        )
    }

    /// A publisher's (`MP`) or subscription's (`MS`) liveliness token.
    pub fn entity_token(
        &self,
        zid: &str,
        node_id: u32,
        entity_id: u32,
        kind: Entity,
        topic: &str,
        ty: &MsgType,
        qos: &Qos,
    ) -> Result<String, BadName> {
        let fq = self.resolve(topic)?;
        Ok(format!(
            "@ros2_lv/{}/{zid}/{node_id}/{entity_id}/{}/%/{}/{}/{}/{}/{}/{}",
            self.domain,
            kind.code(),
            mangle(&self.namespace),
            mangle(&self.node),
            mangle(&fq),
            ty.dds_name(),
            ty.hash,
            qos.keyexpr()
        ))
    }
}

/// `/` → `%`, as rmw_zenoh writes names inside a liveliness token.
pub fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// The kind of a graph entity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Entity {
    /// A publisher (`MP`).
    Publisher,
    /// A subscription (`MS`).
    Subscription,
}

impl Entity {
    fn code(self) -> &'static str {
        match self {
            Entity::Publisher => "MP",
            Entity::Subscription => "MS",
        }
    }
}

/// The QoS of an entity, as far as Cartomatic sets it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// RELIABLE (else BEST_EFFORT).
    pub reliable: bool,
    /// TRANSIENT_LOCAL (else VOLATILE): late joiners get the last `depth` samples.
    pub transient_local: bool,
    /// KEEP_LAST depth.
    pub depth: u32,
}

impl Qos {
    /// `rclcpp`'s default: reliable, volatile, keep last 10.
    pub const DEFAULT: Qos = Qos {
        reliable: true,
        transient_local: false,
        depth: 10,
    };
    /// `rclcpp::SensorDataQoS`: best effort, volatile, keep last 5 (camera drivers publish so).
    pub const SENSOR_DATA: Qos = Qos {
        reliable: false,
        transient_local: false,
        depth: 5,
    };
    /// A latched topic (`/tf_static`, `/map`): reliable, transient local, keep last 1.
    pub const LATCHED: Qos = Qos {
        reliable: true,
        transient_local: true,
        depth: 1,
    };

    /// rmw_zenoh's QoS chunk: `rel:dur:hist,depth:deadline:lifespan:liveliness,lease`, each
    /// value empty when it is rmw_zenoh's default (reliable, volatile, keep last 42, infinite
    /// durations, automatic liveliness).
    pub fn keyexpr(&self) -> String {
        let rel = if self.reliable { "" } else { "2" };
        let dur = if self.transient_local { "1" } else { "" };
        let depth = if self.depth == 42 {
            String::new()
        } else {
            self.depth.to_string()
        };
        format!("{rel}:{dur}:,{depth}:,:,:,,")
    }
}

/// The publisher GID: XXH3-128 of its liveliness token, low half first, little endian.
pub fn gid(token: &str) -> [u8; 16] {
    let h = xxhash_rust::xxh3::xxh3_128(token.as_bytes());
    let mut out = [0; 16];
    out[..8].copy_from_slice(&(h as u64).to_le_bytes());
    out[8..].copy_from_slice(&((h >> 64) as u64).to_le_bytes());
    out
}

/// The attachment of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// Per-publisher sequence number, from 1.
    pub sequence: i64,
    /// Source time, ns since the epoch.
    pub source_ns: i64,
    /// The publisher's GID.
    pub gid: [u8; 16],
}

/// A malformed attachment.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error(
    "rmw_zenoh attachment of {0} bytes is not sequence (8), time (8), GID length 16 and 16 bytes"
)]
pub struct BadAttachment(pub usize);

impl Attachment {
    /// The attachment of a publisher's next sample: `sequence` incremented first, the source
    /// time `now_ns`.
    pub fn next(sequence: &mut i64, now_ns: u64, gid: [u8; 16]) -> Self {
        *sequence += 1;
        Self {
            sequence: *sequence,
            source_ns: i64::try_from(now_ns).unwrap_or(i64::MAX),
            gid,
        }
    }

    /// Its 33 bytes.
    pub fn encode(&self) -> [u8; 33] {
        let mut out = [0; 33];
        out[..8].copy_from_slice(&self.sequence.to_le_bytes());
        out[8..16].copy_from_slice(&self.source_ns.to_le_bytes());
        out[16] = 16;
        out[17..].copy_from_slice(&self.gid);
        out
    }

    /// Reads 33 bytes.
    pub fn decode(b: &[u8]) -> Result<Self, BadAttachment> {
        let bad = || BadAttachment(b.len());
        if b.len() != 33 || b[16] != 16 {
            return Err(bad());
        }
        let mut s = [0; 8];
        s.copy_from_slice(&b[..8]);
        let mut t = [0; 8];
        t.copy_from_slice(&b[8..16]);
        let mut gid = [0; 16];
        gid.copy_from_slice(&b[17..]);
        Ok(Self {
            sequence: i64::from_le_bytes(s),
            source_ns: i64::from_le_bytes(t),
            gid,
        })
    }
}
