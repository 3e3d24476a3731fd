#!/usr/bin/env bash
# Start the pipeline's processes from a plain shell, without the supervisor: the simulated
# cell, perception, planner and the 1 kHz bridge, plus the recorder, all on one service
# prefix. Ctrl-C stops them all. (`hrc up` does the same with restarts and a summary.)
#
#   launch/run.sh [SCENARIO.toml] [PREFIX]
#
# It runs `$HRC` (default target/release/hrc) and builds it only when it is missing or when
# HRC_BUILD=1; the run folder is `$HRC_OUT` (default runs/<timestamp>). Each process runs in its
# own session (setsid), so a Ctrl-C in the terminal reaches this script alone. Shutdown is ordered and waits for each process before signalling the next:
# the planner (the bridge's watchdog then brings the robot to rest), perception, the bridge,
# the cell, the recorder last; a process that has not exited after 5 s is killed.
#
# The control PC's processes get the scenario's cell (`hrc cell --scenario`, written to
# $OUT/cell.toml); the simulated cell gets the scenario. Real robot: drop sim_robot, give a
# cell file (launch/cells/bench.toml) instead of the scenario's and start the bridge with
# `--backend franka --config FILE` (build with
# `cargo build --release -p launch --no-default-features --features franka`).
set -euo pipefail
cd "$(dirname "$0")/.."
SCENARIO=${1:-launch/scenarios/demo.toml}
PREFIX=${2:-hrc}
OUT=${HRC_OUT:-runs/$(date -u +%Y%m%d-%H%M%S)}
HRC=${HRC:-target/release/hrc}
if [[ ! -x "$HRC" || "${HRC_BUILD:-0}" == 1 ]]; then
    cargo build --release -p launch --bin hrc
    HRC=target/release/hrc
fi
mkdir -p "$OUT"
"$HRC" cell --scenario "$SCENARIO" > "$OUT/cell.toml"
declare -A pid

# stop NAME: SIGTERM, then wait for it (SIGKILL after 5 s).
stop() {
    local p=${pid[$1]:-}
    [[ -n "$p" ]] || return 0
    if kill -0 "$p" 2>/dev/null; then
        kill -TERM "$p" 2>/dev/null || true
        for _ in $(seq 50); do
            kill -0 "$p" 2>/dev/null || break
            sleep 0.1
        done
        if kill -0 "$p" 2>/dev/null; then
            echo "$1 did not stop within 5 s: killed" >&2
            kill -KILL "$p" 2>/dev/null || true
        fi
    fi
    wait "$p" 2>/dev/null || true
    unset "pid[$1]"
}

cleanup() {
    trap - INT TERM
    for name in planner perception robot_bridge sim_robot recorder; do
        stop "$name"
    done
    echo "recording: $(ls "$OUT"/run*.mcap 2>/dev/null | tr '\n' ' ')"
}
trap 'cleanup; exit 0' INT TERM

setsid "$HRC" record --prefix "$PREFIX" --out "$OUT/run.mcap" --cell "$OUT/cell.toml" 2>"$OUT/recorder.log" &
pid[recorder]=$!
sleep 0.5
for node in planner perception robot_bridge; do
    setsid "$HRC" node "$node" --prefix "$PREFIX" --cell "$OUT/cell.toml" 2>"$OUT/$node.log" &
    pid[$node]=$!
done
setsid "$HRC" node sim_robot --prefix "$PREFIX" --scenario "$SCENARIO" 2>"$OUT/sim_robot.log" &
pid[sim_robot]=$!
echo "running on prefix $PREFIX, logs in $OUT; Ctrl-C to stop"
wait "${pid[sim_robot]}" || true   # the simulated cell exits when the scenario is finished
unset "pid[sim_robot]"
cleanup
