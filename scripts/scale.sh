#!/usr/bin/env bash
# Scale measurements for docs/scale.md: writes synthetic trace files of 10^6, 10^7 (and, with
# ROWS including it, 10^8) rows, and measures the wall time and peak resident memory of
# `traces check` on each and of `calibrate` on those of at most CAL_MAX rows, then deletes them.
#
# The files repeat the runs of fixtures/traces-small.parquet under new run ids
# (`cargo xtask traces synth`), so they compress far better than real drives: the time is the
# reader's and the validation's, not the disk's.
#
#   scripts/scale.sh                                  # 10^6 and 10^7 rows, Parquet and CSV
#   ROWS="1000000 10000000 100000000" scripts/scale.sh
#   GA="--population 10 --generations 2" CAL_MAX=10000000 scripts/scale.sh
#
# Peak memory is `/usr/bin/time -v`'s "Maximum resident set size"; without it, the VmHWM of
# /proc/PID/status read every 0.1 s until the process ends.
set -euo pipefail
cd "$(dirname "$0")/.."
ROWS="${ROWS:-1000000 10000000}"
FORMATS="${FORMATS:-parquet csv}"
# CSV is large on disk (≈ 200 bytes a row): only up to this many rows.
CSV_MAX="${CSV_MAX:-10000000}"
CAL_MAX="${CAL_MAX:-10000000}"
# `${GA-…}`, not `${GA:-…}`: an empty GA means the default budget.
GA="${GA---population 10 --generations 2}"
DIR="${DIR:-$(mktemp -d /tmp/scale.XXXXXX)}"
mkdir -p "$DIR"
TARGET="${CARGO_TARGET_DIR:-target}"
cargo build --release --locked -p xtask >&2
X="$TARGET/release/xtask"
ROUTE=fixtures/route.toml

# measure LABEL CMD...: prints "seconds peak_MiB" of CMD (its output discarded).
measure() {
    local t0 t1 peak
    if [ -x /usr/bin/time ]; then
        t0=$(date +%s.%N)
        /usr/bin/time -v "$@" >/dev/null 2>"$DIR/time.txt"
        t1=$(date +%s.%N)
        peak=$(awk -F: '/Maximum resident set size/ {print $2}' "$DIR/time.txt")
    else
        t0=$(date +%s.%N)
        "$@" >/dev/null 2>&1 &
        local pid=$! hwm=0 v
        while kill -0 "$pid" 2>/dev/null; do
            v=$(awk '/VmHWM/ {print $2}' "/proc/$pid/status" 2>/dev/null || true)
            [ -n "$v" ] && hwm=$v
            sleep 0.1
        done
        wait "$pid"
        t1=$(date +%s.%N)
        peak=$hwm
    fi
    awk -v a="$t0" -v b="$t1" -v k="$peak" 'BEGIN {printf "%.1f %.0f\n", b - a, k / 1024}'
}

echo "| rows | format | file MB | command | wall s | peak MiB | rows/s |"
echo "|---:|---|---:|---|---:|---:|---:|"
for n in $ROWS; do
    for fmt in $FORMATS; do
        if [ "$fmt" = csv ] && [ "$n" -gt "$CSV_MAX" ]; then continue; fi
        f="$DIR/synth-$n.$fmt"
        "$X" traces synth --from fixtures/traces-small.parquet --rows "$n" --out "$f" >/dev/null
        mb=$(du -m "$f" | cut -f1)
        read -r s m < <(measure "$X" traces check "$f")
        echo "| $n | $fmt | $mb | traces check | $s | $m | $(awk -v n="$n" -v s="$s" 'BEGIN {printf "%.2e", n / s}') |"
        if [ "$fmt" = parquet ] && [ "$n" -le "$CAL_MAX" ]; then
            # shellcheck disable=SC2086
            read -r s m < <(measure "$X" calibrate --data "$f" --route "$ROUTE" --out "$DIR/fits.csv" $GA)
            echo "| $n | $fmt | $mb | calibrate $GA | $s | $m | $(awk -v n="$n" -v s="$s" 'BEGIN {printf "%.2e", n / s}') |"
        fi
        rm -f "$f"
    done
done
rm -rf "$DIR"
