#!/usr/bin/env bash
# A timing soak with the machine's own latency floor measured beside it.
#
#   launch/soak.sh [SECONDS] [LAUNCH.toml] [PRIORITY]
#
# Runs `hrc up LAUNCH --duration SECONDS` (default: launch/launch/soak.toml for 600 s) and,
# for the same time, cyclictest (Debian/Ubuntu package rt-tests) sleeping to 1 ms deadlines
# at SCHED_FIFO PRIORITY (default 0: normal scheduling; give the bridge's priority when the
# bridge config sets `[rt] sched_fifo_priority`). Then it prints `hrc profile` of the run and
# cyclictest's wake-up latency as p50 / p99 / p99.9 / max and the count of wake-ups more than
# 1 ms late. The bridge's period error cannot be better than cyclictest's figures on the same
# machine: if both are late together, the machine is the cause (on a VM, its steal time; on a
# control PC, a missing PREEMPT_RT kernel, power management or an unisolated core).
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_RUN=${1:-600}
LAUNCH=${2:-launch/launch/soak.toml}
PRIO=${3:-0}
OUT=runs/soak-$(date -u +%Y%m%d-%H%M%S)
cargo build --release -p launch --bin hrc
HRC=target/release/hrc
mkdir -p "$OUT"
ct=""
if command -v cyclictest >/dev/null; then
    sched=()
    if [ "$PRIO" -gt 0 ]; then sched=(-p "$PRIO"); fi
    # -m mlockall, -i 1000 µs interval, -h histogram up to 25 ms in 1 µs bins, one thread.
    cyclictest -m "${sched[@]}" -i 1000 -l $((SECONDS_RUN * 1000)) -q -t1 -h 25000 \
        >"$OUT/cyclictest.txt" 2>&1 &
    ct=$!
else
    echo "cyclictest not found (apt install rt-tests): no reference floor this run" >&2
fi
"$HRC" up "$LAUNCH" --duration "$SECONDS_RUN" --out "$OUT" >"$OUT/up.json" 2>"$OUT/up.log"
# The same window for both: a run that ends early (its scenario finished) ends cyclictest too,
# which prints its histogram on SIGINT.
if [ -n "$ct" ]; then kill -INT "$ct" 2>/dev/null || true; wait "$ct" || true; fi
"$HRC" profile "$OUT/run.mcap"
grep -A5 '"cpu"' "$OUT/up.json" || true
if [ -n "$ct" ]; then
    awk '
        /^[0-9]/ { n[$1 + 0] = $2; tot += $2; if ($1 + 0 > 1000) late += $2 }
        /Max Latencies/ { max = $NF + 0 }
        /Histogram Overflows/ { ovf = $NF + 0 }
        END {
            if (tot == 0) { print "cyclictest: no samples"; exit 1 }
            c = 0
            for (i = 0; i <= 25000; i++) {
                c += n[i]
                if (!p50 && c >= 0.5 * tot) p50 = i
                if (!p99 && c >= 0.99 * tot) p99 = i
                if (!p999 && c >= 0.999 * tot) p999 = i
            }
            printf "machine floor (cyclictest, 1 ms deadlines): n %d p50 %d µs, p99 %d µs, ", tot + ovf, p50, p99
            printf "p99.9 %d µs, max %d µs; woke > 1 ms late: %d\n", p999, max, late + ovf
        }' "$OUT/cyclictest.txt"
fi
echo "run folder: $OUT"
