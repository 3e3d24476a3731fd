#!/usr/bin/env bash
# Start the pipeline's processes from a plain shell, without the supervisor: the simulated
# cell, perception, planner and the 1 kHz bridge, plus the recorder, all on one service
# prefix. Ctrl-C stops them all. (`hrc up` does the same with restarts and a summary.)
#
#   launch/run.sh [SCENARIO.toml] [PREFIX]
#
# Real robot: drop sim_robot and start the bridge with `--backend franka --config FILE`
# (build with `cargo build --release -p launch --features franka`).
set -euo pipefail
cd "$(dirname "$0")/.."
SCENARIO=${1:-launch/scenarios/demo.toml}
PREFIX=${2:-hrc}
OUT=runs/$(date -u +%Y%m%d-%H%M%S)
cargo build --release -p launch --bin hrc
HRC=target/release/hrc
mkdir -p "$OUT"
pids=()
cleanup() {
    # Planner first: the bridge's watchdog then stops the robot; the recorder last.
    for p in "${pids[@]:1}"; do kill -TERM "$p" 2>/dev/null || true; done
    sleep 1
    kill -TERM "${pids[0]}" 2>/dev/null || true
    wait
    echo "recording: $OUT/run.mcap"
}
trap 'cleanup; exit 0' INT TERM
"$HRC" record --prefix "$PREFIX" --out "$OUT/run.mcap" --scenario "$SCENARIO" 2>"$OUT/recorder.log" &
pids+=($!)
sleep 0.5
for node in planner perception sim_robot robot_bridge; do
    "$HRC" node "$node" --prefix "$PREFIX" --scenario "$SCENARIO" 2>"$OUT/$node.log" &
    pids+=($!)
done
echo "running on prefix $PREFIX, logs in $OUT; Ctrl-C to stop"
wait "${pids[3]}" || true   # the simulated cell exits when the scenario is finished
cleanup
