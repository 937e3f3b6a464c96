#!/usr/bin/env bash
# Creates the venv of the interoperability tests at .venv-ci, or PY_VENV=DIR: the Python
# eclipse-zenoh client, the mcap reader, Foxglove's own protobuf schemas with the mcap protobuf
# decoder and the Prometheus client's parser (requirements.txt),
# and ROS 2 Kilted's own message
# classes and CDR with mcap-ros2-support (requirements-ros.txt, pinned whole by
# constraints-ros.txt: the ROS wheels pin their own dependencies loosely). Idempotent; `.ci/run`
# calls it before the tests. The ROS wheels are CPython 3.11 builds.
set -euo pipefail
cd "$(dirname "$0")/../.."
VENV="${PY_VENV:-.venv-ci}"
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
if ! "$VENV/bin/python" -c 'import zenoh, mcap, prometheus_client, foxglove_schemas_protobuf, mcap_protobuf' >/dev/null 2>&1; then
  "$VENV/bin/pip" install -q --upgrade pip
  "$VENV/bin/pip" install -q -r tests/python/requirements.txt
fi
# rclpy exits at import unless RMW_IMPLEMENTATION is unset or Fast DDS's (the only rmw installed).
if ! env -u RMW_IMPLEMENTATION "$VENV/bin/python" -c 'import rclpy.serialization, sensor_msgs.msg, mcap_ros2' >/dev/null 2>&1; then
  "$VENV/bin/pip" install -q -r tests/python/requirements-ros.txt -c tests/python/constraints-ros.txt
fi
"$VENV/bin/python" -c 'import zenoh, mcap; print("eclipse-zenoh", zenoh.__version__ if hasattr(zenoh, "__version__") else "?", "mcap", mcap.__version__)'
env -u RMW_IMPLEMENTATION "$VENV/bin/python" -c 'import importlib.metadata as m, rclpy.serialization, mcap_ros2; print("rclpy", m.version("ros-rclpy"), "mcap-ros2-support", m.version("mcap-ros2-support"))'
