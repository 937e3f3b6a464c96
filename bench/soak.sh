#!/usr/bin/env bash
# Soak test of the fusion server (issue #8): ROBOTS simulated robots (default 100) publish over
# Zenoh on loopback for DURATION seconds (default 600) at RATE observations/s in all (default
# 2500: 100 robots × 5 frames/s × 5 objects), with validation, association, fusion and the MCAP
# log on. Every 10 s it samples the server's resident memory (VmRSS) and its accepted counter;
# at the end it prints a Markdown summary: published, accepted, lost, and memory at the end of
# each minute, so that bounded memory shows as a flat tail.
#
#   bench/soak.sh                      # 100 robots, 10 min
#   DURATION=120 RATE=5000 bench/soak.sh
#
# Needs cargo, curl, jq. Settings: ROBOTS, OBJECTS (1000), RATE, DURATION, ZENOH_PORT (7457),
# HTTP (127.0.0.1:18081), KEEP_TMP (1 keeps the work folder: server log, samples, MCAP logs).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

ROBOTS=${ROBOTS:-100}
OBJECTS=${OBJECTS:-1000}
RATE=${RATE:-2500}
DURATION=${DURATION:-600}
ZENOH_PORT=${ZENOH_PORT:-7457}
HTTP=${HTTP:-127.0.0.1:18081}
KEEP_TMP=${KEEP_TMP:-0}
SERVER=target/release/server
LOADGEN=target/release/cartomatic-loadgen

die() { echo "soak.sh: $*" >&2; exit 1; }
for tool in cargo curl jq; do command -v "$tool" >/dev/null || die "$tool is needed"; done
cargo build --release -p cartomatic-server -p cartomatic-demo --bins >&2

TMP=$(mktemp -d "${TMPDIR:-/tmp}/cartomatic-soak.XXXXXX")
PIDS=()
cleanup() {
    for pid in "${PIDS[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
    for pid in "${PIDS[@]}"; do wait "$pid" 2>/dev/null || true; done
    if [[ $KEEP_TMP == 1 ]]; then echo "soak.sh: work folder kept: $TMP" >&2; else rm -rf "$TMP"; fi
}
trap cleanup EXIT

"$SERVER" serve --listen "tcp/127.0.0.1:$ZENOH_PORT" --http "$HTTP" --log-dir "$TMP/logs" \
    --config bench/load-server.toml --no-replay >"$TMP/server.log" 2>&1 &
server_pid=$!
PIDS+=("$server_pid")
deadline=$((SECONDS + 60))
until [[ $(curl -s -o /dev/null -w '%{http_code}' "http://$HTTP/api/v1/health" || true) == 200 ]]; do
    kill -0 "$server_pid" 2>/dev/null || die "the server exited (see $TMP/server.log)"
    ((SECONDS < deadline)) || die "no health answer within 60 s"
    sleep 0.2
done

accepted() {
    curl -fsS "http://$HTTP/metrics" | awk '/^cartomatic_observations_accepted_total /{print $2}'
}
rss_kib() { awk '/^VmRSS:/{print $2}' "/proc/$server_pid/status"; }

"$LOADGEN" publish --connect "tcp/127.0.0.1:$ZENOH_PORT" --robots "$ROBOTS" --objects "$OBJECTS" \
    --rate "$RATE" --duration "$DURATION" >"$TMP/publish.json" 2>"$TMP/publish.log" &
pub_pid=$!
PIDS+=("$pub_pid")

echo "t_s,rss_mib,accepted" >"$TMP/samples.csv"
start=$SECONDS
while kill -0 "$pub_pid" 2>/dev/null; do
    sleep 10
    kill -0 "$server_pid" 2>/dev/null || die "the server died (see $TMP/server.log)"
    echo "$((SECONDS - start)),$(($(rss_kib) / 1024)),$(accepted)" >>"$TMP/samples.csv"
done
wait "$pub_pid" || die "the publisher failed (see $TMP/publish.log)"
published=$(jq -r '.published' "$TMP/publish.json")
# Let the server drain its queue.
deadline=$((SECONDS + 120))
while (( $(accepted) < published )) && ((SECONDS < deadline)); do sleep 1; done
final=$(accepted)
echo "$((SECONDS - start)),$(($(rss_kib) / 1024)),$final" >>"$TMP/samples.csv"

echo "| robots | rate (obs/s) | duration (s) | published | accepted | lost | RSS at 1 min (MiB) | RSS max, first half | RSS max, second half | RSS at end |"
echo "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
awk -F, -v robots="$ROBOTS" -v rate="$RATE" -v dur="$DURATION" -v pub="$published" -v acc="$final" '
    NR == 1 { next }
    { t[NR] = $1; r[NR] = $2; n = NR }
    END {
        half = dur / 2; m1 = 0; a = 0; b = 0
        for (i = 2; i <= n; i++) {
            if (m1 == 0 && t[i] >= 60) m1 = r[i]
            if (t[i] <= half) { if (r[i] > a) a = r[i] } else { if (r[i] > b) b = r[i] }
        }
        printf "| %d | %d | %d | %d | %d | %d | %d | %d | %d | %d |\n", robots, rate, dur, pub, acc, pub - acc, m1, a, b, r[n]
    }' "$TMP/samples.csv"
echo
echo "samples (t_s,rss_mib,accepted):"
cat "$TMP/samples.csv"
