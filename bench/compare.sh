#!/usr/bin/env bash
# Issue 7's comparison: meshwatch against the floor (the mcap crate alone)
# and against the peers a user would script instead (rosbags, rerun mcap
# convert), on the same generated files, in one run.
#
#   bench/compare.sh          generate what is missing, then time everything
#   bench/compare.sh gen      only generate the workload into bench/out/
#   bench/compare.sh run      only time (the workload must exist)
#
# Knobs (environment): LONG_MIN (60), SHORT_MIN (15), LOG_MIN (LONG_MIN:
# the log every tool is timed on; peak memory is taken on both), FLEET_S (60, the
# scaling fleets' simulated seconds), RUNS (3), PEER_RUNS (1, for the slow
# Python peer), WARMUP (1), MESHWATCH (default target/release/meshwatch if built, else
# target/debug/meshwatch). Results land in bench/out/results/.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
OUT=$ROOT/bench/out
RES=$OUT/results
LONG_MIN=${LONG_MIN:-60}
SHORT_MIN=${SHORT_MIN:-15}
LOG_MIN=${LOG_MIN:-$LONG_MIN}
FLEET_S=${FLEET_S:-60}
RUNS=${RUNS:-3}
WARMUP=${WARMUP:-1}
PEER_RUNS=${PEER_RUNS:-1}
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
    for m in "$SHORT_MIN" "$LONG_MIN"; do
        simulate 10 $((m * 60)) mcap "$OUT/n10_${m}min.mcap"
        simulate 10 $((m * 60)) rosbag2-mcap "$OUT/n10_${m}min_bag"
    done
    for n in 10 30 100; do
        simulate "$n" "$FLEET_S" mcap "$OUT/fleet_n${n}_${FLEET_S}s.mcap"
    done
}

build_floor() {
    (cd "$ROOT/bench/floor" && cargo build --release --quiet)
}

# peak RSS (kB) and wall time of one run: label, then the command
peak() {
    local label=$1; shift
    /usr/bin/time -v "$@" >/dev/null 2>"$RES/time_$label.txt" || echo "  ($label failed: see $RES/time_$label.txt)"
    local kb wall
    kb=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$RES/time_$label.txt")
    wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {print $2}' "$RES/time_$label.txt")
    printf '%s\t%s\t%s\n' "$label" "${kb:-?}" "${wall:-?}" >>"$RES/peak_memory.tsv"
}

run() {
    build_floor
    local L=$OUT/n10_${LOG_MIN}min.mcap LB=$OUT/n10_${LOG_MIN}min_bag
    local H=$OUT/n10_${LONG_MIN}min.mcap S=$OUT/n10_${SHORT_MIN}min.mcap
    echo "== machine"; nproc; grep -m1 'model name' /proc/cpuinfo; free -m | head -2
    echo "== binary: $MESHWATCH"

    # Does analyze --rrd work yet? Does rerun have `mcap convert`?
    local rrd_ok=1 convert_ok=1
    "$MESHWATCH" analyze "$OUT/fleet_n10_${FLEET_S}s.mcap" --rrd "$RES/probe.rrd" --quiet >/dev/null 2>&1 || rrd_ok=0
    "$RERUN" mcap convert --help >/dev/null 2>&1 || convert_ok=0
    local info=()
    if "$MESHWATCH" info --help >/dev/null 2>&1; then
        info=(-n "meshwatch info" "$MESHWATCH info $L")
    fi

    echo "== $TIMER_NAME on $L (one run, same file)"; echo "LOG_MIN=$LOG_MIN" >"$RES/log_min.txt"
    local cmds=(-n floor "$FLOOR $L"
        "${info[@]}"
        -n "analyze --report" "$MESHWATCH analyze $L --report $RES/report.json --quiet")
    [[ $rrd_ok == 1 ]] && cmds+=(-n "analyze --rrd" "$MESHWATCH analyze $L --rrd $RES/meshwatch.rrd --quiet")
    "${TIMER[@]}" --warmup "$WARMUP" --runs "$RUNS" --export-json "$RES/long.json" "${cmds[@]}"

    # The peers are slow: fewer runs, their own export, same file.
    local peers=(-n "rosbags read+deserialise" "$PY $ROOT/bench/rosbags_read.py $LB")
    [[ $convert_ok == 1 ]] && peers+=(-n "rerun mcap convert" "$RERUN mcap convert $L -o $RES/rerun.rrd")
    "${TIMER[@]}" --runs "$PEER_RUNS" --export-json "$RES/peers.json" "${peers[@]}"

    echo "== scaling fleets (${FLEET_S} s each)"
    local fleet=()
    for n in 10 30 100; do
        fleet+=(-n "analyze n$n" "$MESHWATCH analyze $OUT/fleet_n${n}_${FLEET_S}s.mcap --report $RES/fleet_n$n.json --quiet")
    done
    "${TIMER[@]}" --warmup "$WARMUP" --runs "$RUNS" --export-json "$RES/fleet.json" "${fleet[@]}"

    echo "== peak memory (/usr/bin/time -v, one run each)"
    printf 'label\tmax_rss_kB\twall\n' >"$RES/peak_memory.tsv"
    peak floor_long "$FLOOR" "$H"
    peak report_long "$MESHWATCH" analyze "$H" --report "$RES/report.json" --quiet
    peak report_short "$MESHWATCH" analyze "$S" --report "$RES/report_short.json" --quiet
    [[ $rrd_ok == 1 ]] && peak rrd_long "$MESHWATCH" analyze "$H" --rrd "$RES/meshwatch.rrd" --quiet
    [[ $rrd_ok == 1 ]] && peak rrd_short "$MESHWATCH" analyze "$S" --rrd "$RES/meshwatch_short.rrd" --quiet
    [[ $convert_ok == 1 ]] && peak rerun_convert_long "$RERUN" mcap convert "$H" -o "$RES/rerun.rrd"

    # Message counts for per-message times.
    for n in 10 30 100; do
        printf 'n%s\t%s\n' "$n" "$("$FLOOR" "$OUT/fleet_n${n}_${FLEET_S}s.mcap" | cut -d' ' -f1)"
    done >"$RES/fleet_messages.tsv"

    "$PY" "$ROOT/bench/ratios.py" "$RES"
}

case "${1:-all}" in
    gen) gen ;;
    run) run ;;
    all) gen; run ;;
    *) echo "usage: $0 [gen|run|all]" >&2; exit 2 ;;
esac
