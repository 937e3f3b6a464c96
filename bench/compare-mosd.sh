#!/usr/bin/env bash
# Segmentation quality on the labelled mOSD frames: Open3D peer (plane removal + DBSCAN,
# bench/open3d_pipeline.py mosd) vs ours (robot-agent eval-seg, --segmentation connectivity and
# --segmentation edge-aware); prints a per-file side-by-side table of recovered objects
# (best IoU >= 0.7) and the totals.
#
#   bench/compare-mosd.sh               # the 12 files of ../shared/data/real/labeled_mosd/
#   bench/compare-mosd.sh FILE.pcd ...  # other labelled files
#
# Environment: EPS (Open3D DBSCAN eps, default 0.01), MIN_POINTS (default 10), IOU (default 0.7,
# Open3D side only; ours uses its own default), THREADS (Open3D thread limit, default 1),
# PEER_VENV (default .venv-peers), BENCH_OUT (directory to keep the JSON documents; default a
# temporary directory, removed on exit).
set -euo pipefail
cd "$(dirname "$0")/.."

VENV="${PEER_VENV:-.venv-peers}"
PY="$VENV/bin/python"
EPS="${EPS:-0.01}"
MIN_POINTS="${MIN_POINTS:-10}"
IOU="${IOU:-0.7}"
THREADS="${THREADS:-1}"

if [ ! -x "$PY" ] || ! "$PY" -c 'import open3d, numpy' >/dev/null 2>&1; then
  bench/setup-venv.sh
fi

if [ "$#" -gt 0 ]; then
  FILES=("$@")
else
  FILES=(../shared/data/real/labeled_mosd/*.pcd)
fi
for f in "${FILES[@]}"; do
  [ -f "$f" ] || { echo "compare-mosd.sh: no such file: $f" >&2; exit 1; }
done

if [ -n "${BENCH_OUT:-}" ]; then
  OUT="$BENCH_OUT"
  mkdir -p "$OUT"
else
  OUT="$(mktemp -d)"
  trap 'rm -rf "$OUT"' EXIT
fi

echo "== Open3D peer: ${#FILES[@]} files, DBSCAN eps $EPS min_points $MIN_POINTS, IoU $IOU" >&2
"$PY" bench/open3d_pipeline.py mosd --json --eps "$EPS" --min-points "$MIN_POINTS" --iou "$IOU" \
  --threads "$THREADS" "${FILES[@]}" > "$OUT/open3d_mosd.json"

for seg in connectivity edge-aware; do
  echo "== ours: eval-seg --segmentation $seg" >&2
  cargo run --release -q -p robot-agent -- \
    eval-seg --json --segmentation "$seg" "${FILES[@]}" > "$OUT/ours_mosd_$seg.json"
done

"$PY" bench/ratio.py mosd "$OUT/open3d_mosd.json" \
  "$OUT/ours_mosd_connectivity.json" "$OUT/ours_mosd_edge-aware.json"
