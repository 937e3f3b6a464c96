//! The checks that run before the core thread, on Zenoh's receive threads: an observation or a
//! status payload is decoded and validated ([`cartomatic_fusion::validate`]) where it arrives,
//! in parallel with the core thread, which then only applies and logs. A rejection becomes its
//! `/rejected` log record here.

use crate::queue::{Checked, Input, Prechecked};
use cartomatic_fusion::records::{REJECTED_PAYLOAD_KEEP, RejectedRecord};
use cartomatic_fusion::validate::{self, Limits, Rejection};

/// Validates an observation or status input (the Zenoh callbacks call this, so decoding runs
/// in parallel with the core thread); other inputs pass through.
pub fn precheck(input: Input, limits: &Limits) -> Input {
    match input {
        Input::Observation { .. } | Input::Status { .. } => {
            Input::Checked(Box::new(Prechecked(check(input, limits), 0)))
        }
        other => other,
    }
}

pub(crate) fn rejected(
    key: &str,
    payload: &[u8],
    received_ns: u64,
    r: &Rejection,
) -> RejectedRecord {
    let keep = payload.len().min(REJECTED_PAYLOAD_KEEP);
    RejectedRecord {
        key: key.chars().take(256).collect(),
        reason: r.reason.label().to_owned(),
        detail: r.detail.chars().take(1024).collect(),
        received_ns,
        payload_bytes: payload.len() as u64,
        payload: String::from_utf8_lossy(&payload[..keep]).into_owned(),
    }
}

/// Checks `input` (validation of observations and statuses; other inputs pass through).
pub(crate) fn check(input: Input, limits: &Limits) -> Checked {
    match input {
        Input::Observation {
            key,
            payload,
            received_ns,
            received,
        } => match validate::observation(&key, &payload, limits)
            .and_then(|o| validate::check_stamp(o.stamp_ns, received_ns, limits).map(|()| o))
        {
            Ok(o) => Checked::Observation(Box::new(o), payload, received_ns, received),
            Err(r) => Checked::Rejected(rejected(&key, &payload, received_ns, &r), r.reason),
        },
        Input::Status {
            key,
            payload,
            received_ns,
        } => match validate::status(&key, &payload, limits)
            .and_then(|s| validate::check_stamp(s.stamp_ns, received_ns, limits).map(|()| s))
        {
            Ok(s) => Checked::Status(Box::new(s), payload, received_ns),
            Err(r) => Checked::Rejected(rejected(&key, &payload, received_ns, &r), r.reason),
        },
        Input::Alive { robot_id, alive } => Checked::Alive(robot_id, alive),
        Input::Admin {
            action,
            actor,
            reply,
        } => Checked::Admin(action, actor, reply),
        Input::WallMap {
            record,
            received_ns,
        } => Checked::WallMap(record, received_ns),
        Input::Flush { done } => Checked::Flush(done),
        Input::Checked(p) => p.0,
        Input::Shutdown => Checked::Shutdown,
    }
}
