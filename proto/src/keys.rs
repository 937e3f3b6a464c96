//! The Zenoh key space (v1) of `design.md`.

/// Prefix of every key.
pub const PREFIX: &str = "cartomatic/v1";

/// Every robot's observations (for subscribers).
pub const ALL_OBSERVATIONS: &str = "cartomatic/v1/robots/*/observations";
/// Every robot's status.
pub const ALL_STATUS: &str = "cartomatic/v1/robots/*/status";
/// Every robot's liveliness token.
pub const ALL_ALIVE: &str = "cartomatic/v1/robots/*/alive";
/// The server's object-list queryable.
pub const SERVER_OBJECTS: &str = "cartomatic/v1/server/objects";
/// The server's updates (one `FusedObject` per change).
pub const SERVER_UPDATES: &str = "cartomatic/v1/server/updates";
/// The admin actions the active server applied (one `AdminRecord` JSON each), which a standby
/// server applies too.
pub const SERVER_ADMIN: &str = "cartomatic/v1/server/admin";
/// The look requests (`{"requests": [LookRequest]}` JSON, every second, from the active
/// server): where robots should look next to resolve the map. The server's publisher caches
/// the latest list (zenoh-ext): a subscriber with history has it as it joins.
pub const SERVER_LOOK_REQUESTS: &str = "cartomatic/v1/server/look_requests";
/// Every active server's liveliness token (`.../server/active/{name}`): at most one holds it.
pub const ALL_SERVER_ACTIVE: &str = "cartomatic/v1/server/active/*";

/// `cartomatic/v1/server/active/{name}`, the liveliness token of the active server `name`
/// (`[a-z0-9_-]{1,32}`, or a Zenoh id).
pub fn server_active(name: &str) -> Result<String, BadRobotId> {
    check_robot_id(name)?;
    Ok(format!("{PREFIX}/server/active/{name}"))
}

/// The server name of an `ALL_SERVER_ACTIVE` key.
pub fn server_of(key: &str) -> Option<&str> {
    let name = key.strip_prefix(PREFIX)?.strip_prefix("/server/active/")?;
    check_robot_id(name).ok().map(|_| name)
}

/// A robot id that breaks `[a-z0-9_-]{1,32}`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("robot id {0:?} must match [a-z0-9_-]{{1,32}}")]
pub struct BadRobotId(pub String);

/// Checks a robot id against `[a-z0-9_-]{1,32}`.
pub fn check_robot_id(id: &str) -> Result<(), BadRobotId> {
    let ok = (1..=32).contains(&id.len())
        && id
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(BadRobotId(id.to_string()))
    }
}

/// `cartomatic/v1/robots/{robot_id}/observations`.
pub fn observations(robot_id: &str) -> Result<String, BadRobotId> {
    check_robot_id(robot_id)?;
    Ok(format!("{PREFIX}/robots/{robot_id}/observations"))
}

/// `cartomatic/v1/robots/{robot_id}/status`.
pub fn status(robot_id: &str) -> Result<String, BadRobotId> {
    check_robot_id(robot_id)?;
    Ok(format!("{PREFIX}/robots/{robot_id}/status"))
}

/// `cartomatic/v1/robots/{robot_id}/alive`.
pub fn alive(robot_id: &str) -> Result<String, BadRobotId> {
    check_robot_id(robot_id)?;
    Ok(format!("{PREFIX}/robots/{robot_id}/alive"))
}

/// The robot id of a `cartomatic/v1/robots/{robot_id}/...` key, if it is one.
pub fn robot_of(key: &str) -> Option<&str> {
    let rest = key.strip_prefix(PREFIX)?.strip_prefix("/robots/")?;
    let (id, _) = rest.split_once('/')?;
    check_robot_id(id).ok().map(|_| id)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_and_robot_ids() {
        assert_eq!(
            observations("r3").as_deref(),
            Ok("cartomatic/v1/robots/r3/observations")
        );
        assert_eq!(robot_of("cartomatic/v1/robots/r3/status"), Some("r3"));
        assert_eq!(robot_of("cartomatic/v1/robots/R3/status"), None);
        assert_eq!(robot_of("other/v1/robots/r3/status"), None);
        for bad in ["", "R1", "r 1", "r/1", &"a".repeat(33)] {
            assert!(check_robot_id(bad).is_err(), "{bad:?}");
        }
        assert!(check_robot_id(&"a-_9".repeat(8)).is_ok());
    }
}
