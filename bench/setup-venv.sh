#!/usr/bin/env bash
# Creates the Python venv of the peer tools used by bench/ scripts and peer-comparison tests:
# open3d (point-cloud pipeline peer), scikit-learn (classifier peer), numpy. Idempotent. Peers only: nothing at runtime needs them.
#
#   bench/setup-venv.sh            # venv at .venv-peers (override with PEER_VENV=DIR)
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${PEER_VENV:-.venv-peers}"

# open3d's wheel links libusb-1.0 (for its RealSense/Kinect grabbers) even when unused.
if ! ldconfig -p | grep -q 'libusb-1.0.so.0'; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0
  else
    sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0
  fi
fi

if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
"$VENV/bin/pip" install -q --upgrade pip
"$VENV/bin/pip" install -q -r bench/requirements.txt
"$VENV/bin/python" -c 'import open3d, numpy, sklearn; print("open3d", open3d.__version__, "numpy", numpy.__version__, "scikit-learn", sklearn.__version__)'
