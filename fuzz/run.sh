#!/usr/bin/env bash
# Runs the fuzz targets (RELIABILITY.md, "Fuzzing") on the stable toolchain.
#
#   fuzz/run.sh [TARGET...]          every target (pcd ply observation mcap_replay ros_cdr) by default
#   SECONDS_EACH=600 JOBS=2 fuzz/run.sh
#
# libFuzzer through cargo-fuzz, with `--sanitizer none` (AddressSanitizer needs nightly) and
# debug assertions and overflow checks on (`-a`). Each target runs SECONDS_EACH seconds (default
# 600), JOBS targets at a time (default 2, the machine's cores), starting from the committed
# seeds (fuzz/seeds/<target>, made by `cargo run -p cartomatic-demo --example fuzz_seeds`)
# and the corpus it grew before (fuzz/corpus/<target>, not committed).
# Limits: 2 GiB RSS (-rss_limit_mb), 512 MiB per allocation (-malloc_limit_mb), 10 s per input
# (-timeout); going over any of them is a finding, as is a panic. Findings land in
# fuzz/artifacts/<target>/; copy each into fuzz/regressions/<target>/ once fixed, where
# `cargo nextest run --test fuzz_regressions` replays it forever.
# The last lines of each run (libFuzzer's final stats) are in fuzz/logs/<target>.log.
set -euo pipefail
cd "$(dirname "$0")"
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
seconds=${SECONDS_EACH:-600}
jobs=${JOBS:-2}
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(pcd ply observation mcap_replay ros_cdr)
cargo fuzz build -s none -a
mkdir -p logs
run_one() {
  local t=$1
  mkdir -p "corpus/$t" "artifacts/$t"
  local max_len=65536
  [ "$t" = mcap_replay ] && max_len=262144
  if cargo fuzz run -s none -a "$t" "corpus/$t" "seeds/$t" -- \
      -max_total_time="$seconds" -rss_limit_mb=2048 -malloc_limit_mb=512 -timeout=10 \
      -max_len="$max_len" -print_final_stats=1 -artifact_prefix="artifacts/$t/" \
      > "logs/$t.log" 2>&1; then
    echo "$t: no finding in ${seconds} s: $(grep -E '^Done [0-9]+ runs' "logs/$t.log" | tail -1)"
  else
    echo "$t: FINDING, see fuzz/logs/$t.log and fuzz/artifacts/$t/"
    return 1
  fi
}
status=0
running=0
for t in "${targets[@]}"; do
  run_one "$t" &
  running=$((running + 1))
  if [ "$running" -ge "$jobs" ]; then
    wait -n || status=1
    running=$((running - 1))
  fi
done
while [ "$running" -gt 0 ]; do
  wait -n || status=1
  running=$((running - 1))
done
for t in "${targets[@]}"; do
  echo "== $t"
  grep -E '^stat::|^Done|cov: .* corp' "logs/$t.log" | tail -8 || true
done
exit "$status"
