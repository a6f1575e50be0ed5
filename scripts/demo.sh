#!/usr/bin/env bash
# `make demo`: the paper's stop-intersection scenario end to end over ROS 2.
#  1. compile rules/ and check the nets;  2. deploy them as a bundle (what goes to the car);
#  3. start the dispatcher and the simulated car as two processes, DDS on loopback, the car
#     driving /clock at DEMO_RATE x real time (the dispatcher runs on that sim time);
#  4. print the timeline (events, behaviour changes, commanded speed) from the dispatcher's
#     log, replayed through the engine as a determinism check, and where the log is;
#  5. the closed loop in Eclipse SUMO over ROS 2: the dispatcher (sim time) and the SUMO bridge
#     node drive the town (one seed), then the report against both baselines and the figure.
# Run through make (it sets up .venv and the message package first); `bash scripts/demo.sh`
# works too once set up. Environment: DEMO_RATE (default 4, as the end-to-end tests run), DEMO_OUT (default out/demo).
set -euo pipefail
cd "$(dirname "$0")/.."

BIN=.venv/bin
RATE=${DEMO_RATE:-4}
OUT=${DEMO_OUT:-out/demo}
SCENARIO=scenarios/stop_intersection.yaml
# Never beyond 127.0.0.1; a domain of our own unless make chose one.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# A domain no other run on this machine holds (the lock files the tests and benchmarks use).
for k in $(seq 0 100); do
  d=$(( ( $$ + k ) % 101 + 1 ))
  exec 9>"/tmp/rulelang-ros-domain-$d.lock"
  if flock -n 9; then export ROS_DOMAIN_ID=$d; break; fi
done

[ -x "$BIN/rulelang-dispatcher" ] || { echo "demo: run 'make demo' (the set-up is missing)" >&2; exit 2; }

STAMP=$(date +%Y%m%d-%H%M%S)
RUN="$OUT/$STAMP"
mkdir -p "$RUN"
LOG="$RUN/log"

step() { printf '\n== %s\n' "$*"; }

step "compile rules/ -> $RUN/nets"
"$BIN/rulelang" compile rules -o "$RUN/nets"

step "check the rules and the compiled nets"
"$BIN/rulelang" check rules
"$BIN/rulelang" check "$RUN/nets"

step "make a signing key and deploy the nets as a signed bundle -> $OUT/car"
# The dispatcher trusts only bundles this key signed (docs/security.md); a real car keeps the
# private key on the deploy workstation, never on the car.
[ -f "$OUT/keys/deploy.key" ] || "$BIN/rulelang" keys generate deploy -o "$OUT/keys"
"$BIN/rulelang" deploy "$RUN/nets" "$OUT/car" --key "$OUT/keys/deploy.key"

DISPATCHER_PID=""
cleanup() {
    if [ -n "$DISPATCHER_PID" ] && kill -0 "$DISPATCHER_PID" 2>/dev/null; then
        kill -INT "$DISPATCHER_PID" 2>/dev/null || true
        for _ in $(seq 100); do kill -0 "$DISPATCHER_PID" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$DISPATCHER_PID" 2>/dev/null || true
    fi
}
trap cleanup EXIT

step "start the dispatcher (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, sim time) and the simulated car (${RATE}x)"
"$BIN/rulelang-dispatcher" --ros-args -p nets:="$OUT/car" -p log:="$LOG" -p use_sim_time:=true \
    -p trusted_keys:="$OUT/keys/deploy.pub" \
    >"$RUN/dispatcher.out" 2>"$RUN/dispatcher.err" &
DISPATCHER_PID=$!
for _ in $(seq 600); do
    grep -q "running bundle" "$RUN/dispatcher.out" 2>/dev/null && break
    kill -0 "$DISPATCHER_PID" 2>/dev/null || { cat "$RUN/dispatcher.err" >&2; exit 1; }
    sleep 0.1
done
grep -q "running bundle" "$RUN/dispatcher.out" || { echo "demo: the dispatcher did not start" >&2; exit 1; }
cat "$RUN/dispatcher.out"

"$BIN/rulelang-simcar" "$SCENARIO" --nets "$RUN/nets" --rate "$RATE" --report "$RUN/simcar.json"

cleanup
DISPATCHER_PID=""

step "timeline of the run (from the dispatcher's log, replayed through the engine)"
"$BIN/rulelang" replay "$LOG"

step "commanded speed"
"$BIN/python" - "$LOG" <<'PY'
import sys
from dispatcher.log.replay import replay
rows = [r for r in replay(sys.argv[1]).timeline if r.kind in ("speed", "start", "end", "kill")]
for r in rows:
    print(f"{r.t:8.2f} s  {r.kind:<6} {r.text}")
PY

# The closed loop in SUMO's traffic (docs/drive.md): the nets deployed as a signed bundle,
# the real dispatcher on sim time and the SUMO bridge node (rulelang-sumo-bridge, /clock from
# SUMO) over ROS 2 on a loopback domain of their own; SUMO's driver and the car without the
# executive run in-process on the same world and seed.
step "closed loop in Eclipse SUMO over ROS 2: the dispatcher and the SUMO bridge through the town (seed 1), beside SUMO's driver and a car without the executive"
"$BIN/rulelang" drive "$RUN/nets" worlds/town/world.yaml --seeds 1 --ros -o "$RUN/drive"

step "done"
echo "log (MCAP, rosbag2 layout; opens in Foxglove, PlotJuggler, ros2 bag): $LOG"
echo "replay it:   $BIN/rulelang replay $LOG"
echo "other files: $RUN (dispatcher output, simulated car report)"
echo "closed loop: $RUN/drive (report.json, figures/, logs/: the dispatcher's log of the run, for"
echo "             rulelang replay/timeline/monitor; ros/: the dispatcher's and the bridge's output)"
