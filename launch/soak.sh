#!/usr/bin/env bash
# A timing soak with the machine's own latency floor measured beside it.
#
#   launch/soak.sh [SECONDS] [LAUNCH.toml] [PRIORITY] [HRC UP OPTIONS…]
#
# Runs `hrc up LAUNCH --duration SECONDS` (default: launch/launch/soak.toml for 600 s) and,
# for the same time, cyclictest (Debian/Ubuntu package rt-tests) sleeping to 1 ms deadlines
# at SCHED_FIFO PRIORITY (default 0: normal scheduling; give the bridge's priority when the
# bridge config sets `[rt] sched_fifo_priority`). Then it prints `hrc profile` of the run and
# cyclictest's wake-up latency as p50 / p99 / p99.9 / max and the count of wake-ups more than
# 1 ms late. The bridge's period error cannot be better than cyclictest's figures on the same
# machine: if both are late together, the machine is the cause (on a VM, its steal time; on a
# control PC, a missing PREEMPT_RT kernel, power management or an unisolated core).
#
# Options after the third argument go to `hrc up` (e.g. `--prefix P`). Environment: HRC, an
# `hrc` binary to use instead of building one; OUT, the run folder (runs/soak-<time>/).
set -euo pipefail
SECONDS_RUN=${1:-600}
# Paths given by the caller are relative to where they stand; the defaults to the repository.
LAUNCH=$(realpath -m "${2:-$(dirname "$0")/launch/soak.toml}")
PRIO=${3:-0}
[[ $SECONDS_RUN =~ ^[1-9][0-9]*$ ]] || { echo "SECONDS: a whole number of seconds, not '$SECONDS_RUN'" >&2; exit 2; }
[[ $PRIO =~ ^[0-9]+$ && $PRIO -le 99 ]] || { echo "PRIORITY: 0 (normal scheduling) to 99, not '$PRIO'" >&2; exit 2; }
[ -f "$LAUNCH" ] || { echo "LAUNCH.toml: no file $LAUNCH" >&2; exit 2; }
shift $(($# < 3 ? $# : 3))
if [ -n "${OUT:-}" ]; then OUT=$(realpath -m "$OUT"); fi
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/soak-$(date -u +%Y%m%d-%H%M%S)}
if [ -z "${HRC:-}" ]; then
    cargo build --release -p launch --bin hrc
    HRC=target/release/hrc
fi
mkdir -p "$OUT"
ct=""
trap 'if [ -n "$ct" ]; then kill "$ct" 2>/dev/null || true; fi' EXIT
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
if ! "$HRC" up "$LAUNCH" --duration "$SECONDS_RUN" --out "$OUT" "$@" >"$OUT/up.json" 2>"$OUT/up.log"; then
    echo "hrc up failed; the end of $OUT/up.log:" >&2
    tail -n 20 "$OUT/up.log" >&2
    exit 1
fi
# The same window for both: a run that ends early (its scenario finished) ends cyclictest too,
# which prints its histogram on SIGINT.
floor=""
if [ -n "$ct" ]; then
    kill -INT "$ct" 2>/dev/null || true
    wait "$ct" || true
    ct=""
    floor="$OUT/cyclictest.txt"
fi
"$HRC" profile "$OUT/run.mcap"
grep -A5 '"cpu"' "$OUT/up.json" || true
if [ -n "$floor" ]; then
    awk '
        /^[0-9]/ { n[$1 + 0] = $2; tot += $2; if ($1 + 0 > 1000) late += $2 }
        /Max Latencies/ { max = $NF + 0 }
        /Histogram Overflows/ { ovf = $NF + 0 }
        END {
            if (tot == 0) { print "cyclictest: no samples"; exit 1 }
            c = 0; p50 = p99 = p999 = -1
            for (i = 0; i <= 25000; i++) {
                c += n[i]
                if (p50 < 0 && c >= 0.5 * tot) p50 = i
                if (p99 < 0 && c >= 0.99 * tot) p99 = i
                if (p999 < 0 && c >= 0.999 * tot) p999 = i
            }
            printf "machine floor (cyclictest, 1 ms deadlines): n %d p50 %d µs, p99 %d µs, ", tot + ovf, p50, p99
            printf "p99.9 %d µs, max %d µs; woke > 1 ms late: %d\n", p999, max, late + ovf
        }' "$floor"
fi
echo "run folder: $OUT"
