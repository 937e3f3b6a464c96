#!/usr/bin/env bash
# Load benchmark of the fusion server, in one run on loopback:
#
#   (a) raw Zenoh: `cartomatic-loadgen sink` (a plain subscriber that only counts) receives N
#       observations from `cartomatic-loadgen publish --raw` (plain publishers, same payloads);
#   (b) server: `server serve` with validation, association, fusion and MCAP logging on receives
#       N observations from 100 simulated robots (advanced publishers, as the agent publishes)
#       while `cartomatic-loadgen poll` GETs /api/v1/objects every 20 ms;
#
# and prints a Markdown table row: raw rate, server rate, their ratio, GET latency.
#
# How the rates are measured:
#   raw     the sink's receive rate: samples after the first / time from first to last sample;
#   server  the rise of `cartomatic_observations_accepted_total` (GET /metrics, scraped every
#           50 ms by `cartomatic-loadgen metrics`) between the first scrape that saw it rise and
#           the last, divided by the time between those two scrapes. That is the rate at which
#           the server accepted observations while it was busy, measured at the server: if it
#           queues behind Zenoh it is lower than the publisher's rate, and the publisher's rate
#           (also printed) is not used for it. The end-to-end figure (accepted / time from the
#           first put to the last scrape that saw the counter rise) is printed beside it.
#   GET     latency of full responses (status and body read) during the publish only: the
#           poller starts when the first observation is put and stops when the publisher exits.
#           Before it, a warm-up publish (WARMUP observations) creates the objects, so the GETs
#           answer the full object list.
#
# Settings (environment): N (default 2000000), ROBOTS (100), OBJECTS (1000), RATE (0: as fast as
# possible, else total observations/s offered to the server; the raw run is always unpaced),
# SESSIONS (4), SEED (1), PUBLISHER_NICE (0: the measured publisher's `nice` level; the generator
# stands for robots that run elsewhere, so a positive level gives the server the CPU first),
# POLLER_NICE (-10: the poller's `nice` level; it stands for the mapping team's client on its own
# machine, and at level 0 on this 2-core VM its own wait for a CPU, behind the publisher and the
# server, made the tail of the GET latency: see BENCHMARKS.md; a level below 0 needs root or
# CAP_SYS_NICE, and without them the poller runs at 0 with a warning), WARMUP (20000 observations before the measured run, at WARMUP_RATE
# 5000/s), MAX_PUBLISH_SECS (300: the measured publish stops there even if N are not out, e.g.
# when the server pushes back), ZENOH_PORT (7447), RAW_PORT (7448), HTTP (127.0.0.1:18080), POLL_INTERVAL_MS (20), RAW_ONLY (1: part (a) only),
# KEEP_TMP (1: keep the work folder with every JSON summary and log), SERVER (the server binary,
# default target/release/server), LOADGEN (the load generator, default target/release/cartomatic-loadgen).
#
# Needs: cargo, curl, jq. Run from anywhere; it works from the repository root.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."

N=${N:-2000000}
ROBOTS=${ROBOTS:-100}
OBJECTS=${OBJECTS:-1000}
RATE=${RATE:-0}
SESSIONS=${SESSIONS:-4}
SEED=${SEED:-1}
WARMUP=${WARMUP:-20000}
WARMUP_RATE=${WARMUP_RATE:-5000}
MAX_PUBLISH_SECS=${MAX_PUBLISH_SECS:-300}
ZENOH_PORT=${ZENOH_PORT:-7447}
RAW_PORT=${RAW_PORT:-7448}
HTTP=${HTTP:-127.0.0.1:18080}
POLL_INTERVAL_MS=${POLL_INTERVAL_MS:-20}
RAW_ONLY=${RAW_ONLY:-0}
PUBLISHER_NICE=${PUBLISHER_NICE:-0}
POLLER_NICE=${POLLER_NICE:--10}
KEEP_TMP=${KEEP_TMP:-0}

LOADGEN=${LOADGEN:-target/release/cartomatic-loadgen}
SERVER=${SERVER:-target/release/server}

die() {
    echo "load.sh: $*" >&2
    exit 1
}

for tool in cargo curl jq; do
    command -v "$tool" >/dev/null || die "$tool is needed"
done

echo "load.sh: building (cargo build --release -p cartomatic-server -p cartomatic-demo --bins)" >&2
cargo build --release -p cartomatic-server -p cartomatic-demo --bins >&2

[[ -x $LOADGEN ]] || die "$LOADGEN was not built"
if [[ $RAW_ONLY != 1 && ! -x $SERVER ]]; then
    die "$SERVER does not exist: the server binary (\`server serve\`) is not built yet; RAW_ONLY=1 runs the raw Zenoh part alone"
fi

# Something already listening (another run of this script?) would receive our samples, or answer
# our health checks in place of our server: refuse to start.
port_in_use() {
    (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null
}
ports=("$RAW_PORT")
[[ $RAW_ONLY == 1 ]] || ports+=("$ZENOH_PORT" "${HTTP##*:}")
for port in "${ports[@]}"; do
    if port_in_use "$port"; then
        die "port $port on 127.0.0.1 is in use (another benchmark running?); set ZENOH_PORT, RAW_PORT or HTTP"
    fi
done

TMP=$(mktemp -d "${TMPDIR:-/tmp}/cartomatic-load.XXXXXX")
PIDS=()
cleanup() {
    local status=$?
    for pid in "${PIDS[@]}"; do
        kill -TERM "$pid" 2>/dev/null || true
    done
    for pid in "${PIDS[@]}"; do
        wait "$pid" 2>/dev/null || true
    done
    if [[ $status -ne 0 || $KEEP_TMP == 1 ]]; then
        echo "load.sh: logs and summaries kept in $TMP" >&2
    else
        rm -rf "$TMP"
    fi
}
trap cleanup EXIT

# Waits (up to $2 s) for the file $1 to contain the text $3.
wait_for_line() {
    local file=$1 timeout=$2 text=$3
    local deadline=$((SECONDS + timeout))
    until grep -q "$text" "$file" 2>/dev/null; do
        ((SECONDS < deadline)) || return 1
        sleep 0.05
    done
}

common=(--robots "$ROBOTS" --objects "$OBJECTS" --sessions "$SESSIONS" --seed "$SEED")

# ---- (a) raw Zenoh ----------------------------------------------------------------------------
echo "load.sh: (a) raw Zenoh: $N observations, plain publishers -> plain subscriber" >&2
"$LOADGEN" sink --listen "tcp/127.0.0.1:$RAW_PORT" --expect "$N" --timeout 600 \
    >"$TMP/raw-sink.json" 2>"$TMP/raw-sink.log" &
sink_pid=$!
PIDS+=("$sink_pid")
wait_for_line "$TMP/raw-sink.log" 30 "sink ready" || die "the sink did not start (see $TMP/raw-sink.log)"
# Always as fast as possible: the raw figure is Zenoh's capacity, whatever RATE the server gets.
"$LOADGEN" publish --raw --connect "tcp/127.0.0.1:$RAW_PORT" --count "$N" "${common[@]}" \
    >"$TMP/raw-publish.json" 2>"$TMP/raw-publish.log" ||
    die "the raw publisher failed (see $TMP/raw-publish.log)"
wait "$sink_pid" || die "the sink did not receive every sample (see $TMP/raw-sink.json)"
raw_rate=$(jq -r '.rate_per_s' "$TMP/raw-sink.json")
raw_received=$(jq -r '.received' "$TMP/raw-sink.json")
echo "load.sh: raw: $(cat "$TMP/raw-sink.json")" >&2

if [[ $RAW_ONLY == 1 ]]; then
    echo "| observations | robots | raw Zenoh (obs/s) | raw MB/s |"
    echo "|---:|---:|---:|---:|"
    printf '| %d | %d | %.0f | %.0f |\n' "$raw_received" "$ROBOTS" "$raw_rate" \
        "$(jq -r '.mb_per_s' "$TMP/raw-sink.json")"
    exit 0
fi

# ---- (b) server -------------------------------------------------------------------------------
echo "load.sh: (b) server: $SERVER serve on tcp/127.0.0.1:$ZENOH_PORT, HTTP $HTTP" >&2
mkdir -p "$TMP/logs"
"$SERVER" serve --listen "tcp/127.0.0.1:$ZENOH_PORT" --http "$HTTP" --log-dir "$TMP/logs" \
    --config bench/load-server.toml >"$TMP/server.log" 2>&1 &
server_pid=$!
PIDS+=("$server_pid")
deadline=$((SECONDS + 60))
until [[ $(curl -s -o /dev/null -w '%{http_code}' "http://$HTTP/api/v1/health" || true) == 200 ]] &&
    kill -0 "$server_pid" 2>/dev/null; do
    if ! kill -0 "$server_pid" 2>/dev/null; then
        tail -n 20 "$TMP/server.log" >&2 || true
        die "the server exited before answering GET /api/v1/health (is \`server serve\` implemented?)"
    fi
    ((SECONDS < deadline)) || die "GET http://$HTTP/api/v1/health did not answer 200 within 60 s"
    sleep 0.1
done

echo "load.sh: warm-up: $WARMUP observations so that every object exists" >&2
"$LOADGEN" publish --connect "tcp/127.0.0.1:$ZENOH_PORT" --count "$WARMUP" --rate "$WARMUP_RATE" \
    "${common[@]}" \
    >"$TMP/warmup-publish.json" 2>"$TMP/warmup-publish.log" ||
    die "the warm-up publisher failed (see $TMP/warmup-publish.log)"
"$LOADGEN" metrics --url "http://$HTTP/metrics" --until "$WARMUP" --stall-secs 5 --timeout 120 \
    >"$TMP/warmup-metrics.json" 2>"$TMP/warmup-metrics.log" ||
    die "could not read cartomatic_observations_accepted_total (see $TMP/warmup-metrics.log)"
warm_objects=$(curl -fsS "http://$HTTP/api/v1/objects" | jq '.objects | length')
echo "load.sh: after warm-up: $(jq -c '{final, cartomatic}' "$TMP/warmup-metrics.json"), $warm_objects objects" >&2
if [[ $warm_objects -lt $OBJECTS ]]; then
    echo "load.sh: warning: the server holds $warm_objects objects after the warm-up, not $OBJECTS" >&2
fi

echo "load.sh: publishing $N observations from $ROBOTS robots, polling /api/v1/objects" >&2
"$LOADGEN" metrics --url "http://$HTTP/metrics" --increase "$N" --stall-secs 10 --interval-ms 50 \
    --timeout 900 >"$TMP/metrics.json" 2>"$TMP/metrics.log" &
metrics_pid=$!
PIDS+=("$metrics_pid")
poller_nice=$POLLER_NICE
if ! nice -n "$poller_nice" true 2>/dev/null || [[ -n $(nice -n "$poller_nice" true 2>&1) ]]; then
    echo "load.sh: warning: cannot run the poller at nice $poller_nice (needs root or CAP_SYS_NICE); it runs at 0" >&2
    poller_nice=0
fi
echo "load.sh: poller at nice $poller_nice, publisher at nice $PUBLISHER_NICE" >&2
nice -n "$poller_nice" "$LOADGEN" poll --url "http://$HTTP/api/v1/objects" --interval-ms "$POLL_INTERVAL_MS" \
    --start-file "$TMP/started" --start-timeout 120 >"$TMP/poll.json" 2>"$TMP/poll.log" &
poll_pid=$!
PIDS+=("$poll_pid")
# Frames after the warm-up's: the server treats a repeated (robot, frame, object) as a duplicate.
nice -n "$PUBLISHER_NICE" "$LOADGEN" publish --connect "tcp/127.0.0.1:$ZENOH_PORT" --count "$N" --rate "$RATE" "${common[@]}" \
    --duration "$MAX_PUBLISH_SECS" --seq-start 1000000 --started-file "$TMP/started" \
    >"$TMP/publish.json" 2>"$TMP/publish.log" ||
    die "the publisher failed (see $TMP/publish.log)"
kill -TERM "$poll_pid" 2>/dev/null || true
wait "$poll_pid" || die "the poller failed (see $TMP/poll.log)"
# It fails when the counter fell short of N (rejected or lost observations): reported below.
wait "$metrics_pid" || echo "load.sh: warning: $(tail -n 1 "$TMP/metrics.log")" >&2
[[ -s $TMP/metrics.json ]] || die "the metrics watcher printed nothing (see $TMP/metrics.log)"
if ! kill -TERM "$server_pid" 2>/dev/null; then
    echo "load.sh: warning: the server had already exited (see $TMP/server.log)" >&2
fi
for _ in $(seq 100); do
    kill -0 "$server_pid" 2>/dev/null || break
    sleep 0.1
done
kill -KILL "$server_pid" 2>/dev/null || true
wait "$server_pid" 2>/dev/null || true

echo "load.sh: publish: $(cat "$TMP/publish.json")" >&2
echo "load.sh: poll:    $(cat "$TMP/poll.json")" >&2
echo "load.sh: metrics: $(cat "$TMP/metrics.json")" >&2

accepted=$(jq -r '.increase' "$TMP/metrics.json")
server_rate=$(jq -r '.rate_per_s // 0' "$TMP/metrics.json")
# End to end: accepted / (first put .. last scrape that saw the counter rise).
e2e_rate=$(jq -n --slurpfile p "$TMP/publish.json" --slurpfile m "$TMP/metrics.json" \
    '($m[0].last_change_unix_ns // 0) as $stop | (($stop - $p[0].start_unix_ns) / 1e9) as $s
     | if $s > 0 then $m[0].increase / $s else 0 end')
pub_rate=$(jq -r '.rate_per_s' "$TMP/publish.json")
ratio=$(jq -n --argjson s "$server_rate" --argjson r "$raw_rate" 'if $r > 0 then $s / $r else 0 end')
read -r p50 p99 pmax requests errors objects < <(jq -r \
    '[.p50_ms // -1, .p99_ms // -1, .max_ms // -1, .requests, .errors, .last_objects // -1] | @tsv' \
    "$TMP/poll.json")
published=$(jq -r '.published' "$TMP/publish.json")
if [[ $published != "$N" ]]; then
    echo "load.sh: warning: only $published of the $N observations went out within MAX_PUBLISH_SECS=$MAX_PUBLISH_SECS" >&2
fi
disconnects=$(jq -r '.disconnects' "$TMP/publish.json")
if [[ $disconnects != 0 ]]; then
    echo "load.sh: warning: the publisher's sessions lost the server $disconnects time(s) (Zenoh closed a transport that stayed blocked; see $TMP/publish.log)" >&2
fi
if [[ $accepted != "$N" ]]; then
    echo "load.sh: warning: the server accepted $accepted of the $N observations (see $TMP/metrics.json)" >&2
fi

echo
echo "| observations | robots | raw Zenoh (obs/s) | server (obs/s) | server / raw | end to end (obs/s) | publisher (obs/s) | GET p50 (ms) | GET p99 (ms) | GET max (ms) | GETs (errors) | objects |"
echo "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
printf '| %.0f | %d | %.0f | %.0f | %.2f | %.0f | %.0f | %.2f | %.2f | %.2f | %d (%d) | %d |\n' \
    "$accepted" "$ROBOTS" "$raw_rate" "$server_rate" "$ratio" "$e2e_rate" "$pub_rate" \
    "$p50" "$p99" "$pmax" "$requests" "$errors" "$objects"
