#!/usr/bin/env bash
# Creates the venv of the interoperability tests (the Python eclipse-zenoh client and the mcap
# reader) at .venv-ci, or PY_VENV=DIR. Idempotent; `.ci/run` calls it before the tests.
set -euo pipefail
cd "$(dirname "$0")/../.."
VENV="${PY_VENV:-.venv-ci}"
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
if ! "$VENV/bin/python" -c 'import zenoh, mcap' >/dev/null 2>&1; then
  "$VENV/bin/pip" install -q --upgrade pip
  "$VENV/bin/pip" install -q -r tests/python/requirements.txt
fi
"$VENV/bin/python" -c 'import zenoh, mcap; print("eclipse-zenoh", zenoh.__version__ if hasattr(zenoh, "__version__") else "?", "mcap", mcap.__version__)'
