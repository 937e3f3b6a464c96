#!/usr/bin/env bash
# Classifier prediction time per object: ours (`robot-agent bench-classify`) and the
# scikit-learn peers (bench/classify_peers.py) in the same run, on the same data, then ratios
# peer / ours (> 1: ours is faster). Our figures are single-object calls, as on a robot; the
# peers' are given both batched (their best case) and single.
#
#   bench/classify_compare.sh                        # data/sim-db (the thesis-sized database)
#   TRAIN=../shared/data/tabular/digits_train.csv TEST=../shared/data/tabular/digits_test.csv bench/classify_compare.sh
#
# Environment: TRAIN, TEST (CSV files), PASSES (ours, default 200), PEER_PASSES (default 20),
# PEER_VENV (default .venv-peers). One thread for every library (OMP/MKL/OPENBLAS = 1).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${PEER_VENV:-.venv-peers}"
PY="$VENV/bin/python"
TRAIN="${TRAIN:-data/sim-db/train.csv}"
TEST="${TEST:-data/sim-db/test.csv}"
if [ ! -x "$PY" ] || ! "$PY" -c 'import sklearn' >/dev/null 2>&1; then
  bench/setup-venv.sh
fi
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
OUT="$(mktemp -d)"
trap 'rm -rf "$OUT"' EXIT
cargo build -q --release -p robot-agent
target/release/robot-agent bench-classify --train "$TRAIN" --test "$TEST" --passes "${PASSES:-200}" --json > "$OUT/ours.json"
"$PY" bench/classify_peers.py --train "$TRAIN" --test "$TEST" --passes "${PEER_PASSES:-20}" --json > "$OUT/peers.json"
python3 - "$OUT/ours.json" "$OUT/peers.json" <<'PY'
import json, sys
ours = json.load(open(sys.argv[1])); peers = json.load(open(sys.argv[2]))
print(f"data: {ours['test_objects']} test objects")
print("| ours | µs/object | peer | peer batch µs/object | peer single µs/object | ratio batch | ratio single |")
print("|---|---:|---|---:|---:|---:|---:|")
pairs = {"svm σ=1": "sklearn SVC sigma=1", "classomatic": "sklearn 1-NN"}
by = {p["classifier"]: p for p in peers["predict"]}
for r in ours["predict"]:
    p = by.get(pairs.get(r["classifier"], ""))
    us = r["ns_per_object"] / 1e3
    if p:
        b, s = p["batch_ns_per_object"] / 1e3, p["single_ns_per_object"] / 1e3
        print(f"| {r['classifier']} | {us:.3f} | {p['classifier']} | {b:.3f} | {s:.1f} | {b / us:.1f} | {s / us:.0f} |")
    else:
        print(f"| {r['classifier']} | {us:.3f} | | | | | |")
print(f"split-and-merge training on {ours['train_split_merge_objects']} objects: {ours['train_split_merge_ms']:.3f} ms")
for p in peers["predict"]:
    print(f"peer accuracy: {p['classifier']} {100 * p['accuracy']:.2f} %")
PY
