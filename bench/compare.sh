#!/usr/bin/env bash
# Issue 21's benchmark: meshwatch against the floor (the mcap crate alone)
# and against the peers a user would script instead (rosbags, rerun mcap
# convert), on the same generated files, in one run on one machine.
#
#   bench/compare.sh          generate what is missing, then time everything
#   bench/compare.sh gen      only generate the workload into bench/out/
#   bench/compare.sh run      only time (the workload must exist)
#
# Knobs (environment): RUNS (3, medians are reported), WARMUP (1),
# PEER_RUNS (1, for the slow Python peer and rerun), LONG_RUNS (1, for the
# 600 s fleets of 100 and 30 robots), MESHWATCH (default
# target/release/meshwatch if built, else target/debug/meshwatch).
# Results land in bench/out/results/; bench/ratios.py prints the tables.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
OUT=$ROOT/bench/out
RES=$OUT/results
RUNS=${RUNS:-3}
WARMUP=${WARMUP:-1}
PEER_RUNS=${PEER_RUNS:-1}
LONG_RUNS=${LONG_RUNS:-1}
PY=${PY:-$ROOT/.venv/bin/python}
RERUN=${RERUN:-$ROOT/.venv/bin/rerun}
if [[ -z "${MESHWATCH:-}" ]]; then
    if [[ -x $ROOT/target/release/meshwatch ]]; then MESHWATCH=$ROOT/target/release/meshwatch
    else MESHWATCH=$ROOT/target/debug/meshwatch; fi
fi
FLOOR=$ROOT/bench/out/floor-target/release/meshwatch-bench-floor
# hyperfine when it is installed (`cargo install hyperfine --locked`, or
# Debian's package), else bench/timeit.py: the same arguments, the same
# JSON export, medians and CPU time included.
if command -v hyperfine >/dev/null 2>&1; then TIMER=(hyperfine); TIMER_NAME=hyperfine
else TIMER=("$PY" "$ROOT/bench/timeit.py"); TIMER_NAME=bench/timeit.py; fi
mkdir -p "$OUT" "$RES"

simulate() { # robots seconds format out
    local n=$1 s=$2 fmt=$3 out=$4
    [[ -e $out ]] && return 0
    local t0=$SECONDS
    "$MESHWATCH" simulate nominal_n10 --robots "$n" --rate 20 --duration "$s" \
        --seed 1 --format "$fmt" --out "$out"
    echo "  generated $out in $((SECONDS - t0)) s" | tee -a "$RES/generate.log"
}

gen() {
    echo "== workload into $OUT (received profile, 20 Hz, seed 1)"
    for m in 15 60; do
        simulate 10 $((m * 60)) mcap "$OUT/n10_${m}min.mcap"
    done
    simulate 10 900 rosbag2-mcap "$OUT/n10_15min_bag"
    for n in 30 100; do
        for s in 60 600; do
            simulate "$n" "$s" mcap "$OUT/fleet_n${n}_${s}s.mcap"
        done
    done
}

build_floor() {
    (cd "$ROOT/bench/floor" && cargo build --release --quiet)
}

# peak RSS (kB) and wall time of one run: label, then the command
peak() {
    local label=$1; shift
    /usr/bin/time -v "$@" >/dev/null 2>"$RES/time_$label.txt" || true
    local kb wall
    kb=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$RES/time_$label.txt")
    wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {print $2}' "$RES/time_$label.txt")
    printf '%s\t%s\t%s\n' "$label" "${kb:-?}" "${wall:-?}" >>"$RES/peak_memory.tsv"
}

# One log timed: label, log, runs, then extra analyze arguments. floor,
# --report and --rrd, each with its default threads and with --jobs 1
# (--report also with --jobs 3, a lane each for the reader and the forensic
# bank, and with the timing rule given, which the opening's probe then
# does not look for: what the probe costs).
log_block() {
    local label=$1 log=$2 runs=$3; shift 3
    local a=(analyze "$log" --quiet "$@")
    "${TIMER[@]}" --warmup "$WARMUP" --runs "$runs" --export-json "$RES/$label.json" \
        -n floor "$FLOOR $log" \
        -n "meshwatch info" "$MESHWATCH info $log" \
        -n "analyze --report" "$MESHWATCH ${a[*]} --report $RES/$label.json.report" \
        -n "analyze --report --jobs 1" "$MESHWATCH ${a[*]} --report $RES/$label.json.report --jobs 1" \
        -n "analyze --report --jobs 3" "$MESHWATCH ${a[*]} --report $RES/$label.json.report --jobs 3" \
        -n "analyze --report, timing given" "$MESHWATCH ${a[*]} --report $RES/$label.json.report --set model.timing=same_step" \
        -n "analyze --rrd" "$MESHWATCH ${a[*]} --rrd $RES/$label.rrd" \
        -n "analyze --rrd --jobs 1" "$MESHWATCH ${a[*]} --rrd $RES/$label.rrd --jobs 1"
    rm -f "$RES/$label.rrd"
}

# --report of one profile on a set of logs, `runs` times: label, runs,
# profile, logs.
profile_block() {
    local label=$1 runs=$2 profile=$3; shift 3
    local cmds=()
    for log in "$@"; do
        # Exit 2 is an incomplete run: the odometry profile does not use
        # the received topics of these logs, and says so.
        cmds+=(-n "$(basename "$log" .mcap)" "$MESHWATCH analyze $log --profile $profile --report $RES/$label.report --quiet || test \$? = 2")
    done
    "${TIMER[@]}" --warmup 0 --runs "$runs" --export-json "$RES/$label.json" "${cmds[@]}"
}

run() {
    build_floor
    local S=$OUT/n10_15min.mcap H=$OUT/n10_60min.mcap SB=$OUT/n10_15min_bag
    echo "== machine"; nproc; grep -m1 'model name' /proc/cpuinfo; free -m | head -2; uptime
    echo "== binary: $MESHWATCH ($("$MESHWATCH" --version))"
    echo "== timer: $TIMER_NAME"
    : >"$RES/peak_memory.tsv"

    echo "== 15- and 60-minute logs"
    log_block short "$S" "$RUNS"
    log_block long "$H" "$RUNS"

    echo "== the rosbag2 bag of the 15-minute run: rosbags against analyze --report"
    "${TIMER[@]}" --warmup "$WARMUP" --runs "$RUNS" --export-json "$RES/bag.json" \
        -n "analyze --report (bag)" "$MESHWATCH analyze $SB --report $RES/bag.report --quiet"
    local peers=(-n "rosbags read+deserialise" "$PY $ROOT/bench/rosbags_read.py $SB")
    if "$RERUN" mcap convert --help >/dev/null 2>&1; then
        peers+=(-n "rerun mcap convert" "$RERUN mcap convert $S -o $RES/rerun.rrd")
    fi
    "${TIMER[@]}" --runs "$PEER_RUNS" --export-json "$RES/peers.json" "${peers[@]}"
    rm -f "$RES/rerun.rrd"

    echo "== per message: the received and odometry profiles, 10, 30 and 100 robots"
    for p in received odometry; do
        profile_block "${p}_short" "$RUNS" "$p" "$S" "$OUT/fleet_n30_60s.mcap" "$OUT/fleet_n100_60s.mcap"
        profile_block "${p}_long" "$LONG_RUNS" "$p" "$H" "$OUT/fleet_n30_600s.mcap" "$OUT/fleet_n100_600s.mcap"
    done

    echo "== peak memory (/usr/bin/time -v, one run each)"
    for f in n10_15min n10_60min fleet_n100_60s fleet_n100_600s; do
        peak "report_$f" "$MESHWATCH" analyze "$OUT/$f.mcap" --report "$RES/peak.report" --quiet
        peak "rrd_$f" "$MESHWATCH" analyze "$OUT/$f.mcap" --rrd "$RES/peak.rrd" --quiet
        rm -f "$RES/peak.rrd"
    done
    peak "floor_n10_60min" "$FLOOR" "$H"

    # Message counts, for the times per message.
    for f in n10_15min n10_60min fleet_n30_60s fleet_n30_600s fleet_n100_60s fleet_n100_600s; do
        printf '%s\t%s\n' "$f" "$("$FLOOR" "$OUT/$f.mcap" | cut -d' ' -f1)"
    done >"$RES/messages.tsv"

    "$PY" "$ROOT/bench/ratios.py" "$RES" | tee "$RES/tables.md"
}

case "${1:-all}" in
    gen) gen ;;
    run) run ;;
    all) gen; run ;;
    *) echo "usage: $0 [gen|run|all]" >&2; exit 2 ;;
esac
