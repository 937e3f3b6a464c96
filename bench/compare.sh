#!/usr/bin/env bash
# Per-frame timing: Open3D peer (bench/open3d_pipeline.py time) vs our pipeline
# (robot-agent bench), then a per-file table and ratio = open3d_median / ours_median.
#
#   bench/compare.sh                 # the 8 Kinect scenes of ../shared/data/real/scenes/
#   bench/compare.sh FILE.pcd ...    # other files (paths relative to the repo root, or absolute)
#
# Environment: REPEAT (Open3D timed runs per file, default 5), ITERATIONS (ours, default 50),
# THREADS (Open3D thread limit, default 1 = per-core comparison; also exported as
# RAYON_NUM_THREADS for our binary), PEER_VENV (default .venv-peers), BENCH_OUT (directory to
# keep open3d_time.json / ours_time.json; default a temporary directory, removed on exit).
set -euo pipefail
cd "$(dirname "$0")/.."

VENV="${PEER_VENV:-.venv-peers}"
PY="$VENV/bin/python"
REPEAT="${REPEAT:-5}"
ITERATIONS="${ITERATIONS:-50}"
THREADS="${THREADS:-1}"

if [ ! -x "$PY" ] || ! "$PY" -c 'import open3d, numpy' >/dev/null 2>&1; then
  bench/setup-venv.sh
fi

if [ "$#" -gt 0 ]; then
  FILES=("$@")
else
  FILES=(../shared/data/real/scenes/*.pcd)
fi
for f in "${FILES[@]}"; do
  [ -f "$f" ] || { echo "compare.sh: no such file: $f" >&2; exit 1; }
done

if [ -n "${BENCH_OUT:-}" ]; then
  OUT="$BENCH_OUT"
  mkdir -p "$OUT"
else
  OUT="$(mktemp -d)"
  trap 'rm -rf "$OUT"' EXIT
fi

echo "== Open3D peer: ${#FILES[@]} files, repeat $REPEAT, threads $THREADS" >&2
"$PY" bench/open3d_pipeline.py time --json --repeat "$REPEAT" --threads "$THREADS" "${FILES[@]}" \
  > "$OUT/open3d_time.json"

echo "== ours: cargo run --release -p robot-agent -- bench, iterations $ITERATIONS" >&2
RAYON_NUM_THREADS="$THREADS" cargo run --release -q -p robot-agent -- \
  bench --json --iterations "$ITERATIONS" "${FILES[@]}" > "$OUT/ours_time.json"

"$PY" bench/ratio.py time "$OUT/open3d_time.json" "$OUT/ours_time.json"
