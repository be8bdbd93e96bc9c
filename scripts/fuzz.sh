#!/usr/bin/env bash
# Runs meshwatch's fuzz targets (fuzz/, cargo-fuzz + libFuzzer) for a while
# each and prints the executions per target.
#
#   scripts/fuzz.sh [TARGET...] [--seconds N] [--no-regressions] [--keep-going]
#
# No TARGET: all of them (see `fuzz/Cargo.toml`). --seconds: per target
# (default 30). --keep-going: fuzz on past a crash, out-of-memory or timeout
# (libFuzzer's fork mode, one job): every one found lands in
# fuzz/artifacts/TARGET/, and the run still fails. Before fuzzing, every input of fuzz/regressions/TARGET/ is run
# once through its target (a crash found earlier must stay fixed); a failing
# regression is reported and makes the exit code non-zero, but the fuzzing
# still runs. --no-regressions skips them.
#
# Needs cargo-fuzz (`cargo install cargo-fuzz --locked`); the stable
# toolchain is enough with RUSTC_BOOTSTRAP=1, which this script sets. The seed
# corpora (fuzz/corpus/TARGET/, not committed) are made on first use by
# fuzz/make_seeds.py, with the venv of scripts/pyenv.sh and the debug
# meshwatch binary (in $CARGO_TARGET_DIR when set, else target/). Crashes
# land in fuzz/artifacts/TARGET/; logs in fuzz/target/.
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
fuzz="$root/fuzz"
all_targets=(ros2msg ros2idl cdr_typed cdr_dynamic mcap_ingest rosbag2_ingest ros1_decode ros1bag_ingest mission_toml analyze_replay)
seconds=30
regressions=1
keep_going=0
targets=()
while [ $# -gt 0 ]; do
    case "$1" in
        --seconds) seconds="$2"; shift 2 ;;
        --seconds=*) seconds="${1#*=}"; shift ;;
        --no-regressions) regressions=0; shift ;;
        --keep-going) keep_going=1; shift ;;
        -h|--help) sed -n '2,21p' "$0"; exit 0 ;;
        -*) echo "fuzz.sh: unknown option $1" >&2; exit 2 ;;
        *) targets+=("$1"); shift ;;
    esac
done
[ ${#targets[@]} -gt 0 ] || targets=("${all_targets[@]}")
for t in "${targets[@]}"; do
    [[ " ${all_targets[*]} " == *" $t "* ]] || { echo "fuzz.sh: no target $t (${all_targets[*]})" >&2; exit 2; }
done

export RUSTC_BOOTSTRAP=1
if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz.sh: cargo-fuzz is missing: cargo install cargo-fuzz --locked" >&2
    exit 2
fi

# Seeds: made once, from small simulated logs and the sample logs.
need_seeds=0
for t in "${targets[@]}"; do
    [ -n "$(ls -A "$fuzz/corpus/$t" 2>/dev/null)" ] || need_seeds=1
done
if [ $need_seeds = 1 ]; then
    python="${MESHWATCH_PYTHON:-$root/.venv/bin/python}"
    [ -x "$python" ] || { echo "fuzz.sh: $python is missing: run scripts/pyenv.sh" >&2; exit 2; }
    (cd "$root" && cargo build --quiet --bin meshwatch)
    "$python" "$fuzz/make_seeds.py" "${CARGO_TARGET_DIR:-$root/target}/debug/meshwatch" "$fuzz/corpus"
fi
mkdir -p "$fuzz/target"

# One build of every target asked for (all of them in one cargo run when
# all are asked for): release, debug assertions and overflow checks on
# (cargo-fuzz's default), AddressSanitizer. `cargo fuzz run` below reuses it.
if [ ${#targets[@]} = ${#all_targets[@]} ]; then
    (cd "$fuzz" && cargo fuzz build)
else
    (cd "$fuzz" && for t in "${targets[@]}"; do cargo fuzz build "$t"; done)
fi

# Limits: a hang is an input that takes longer than 10 s; the ingest targets
# open files with a 4 MiB decompression cap, so any single allocation past
# 64 MiB is one that no cap bounded.
limits() {
    case "$1" in
        mcap_ingest|rosbag2_ingest|ros1bag_ingest) echo "-rss_limit_mb=1024 -malloc_limit_mb=64" ;;
        *) echo "-rss_limit_mb=1024 -malloc_limit_mb=256" ;;
    esac
}

status=0
summary=()
for t in "${targets[@]}"; do
    if [ $regressions = 1 ] && [ -d "$fuzz/regressions/$t" ] && [ -n "$(ls -A "$fuzz/regressions/$t")" ]; then
        for input in "$fuzz/regressions/$t"/*; do
            # shellcheck disable=SC2046
            if (cd "$fuzz" && cargo fuzz run "$t" "$input" -- $(limits "$t") -timeout=10 >"$fuzz/target/regression.log" 2>&1); then
                echo "regression ok:     $t $(basename "$input")"
            else
                echo "regression FAILS:  $t $(basename "$input") (see fuzz/target/regression.log)"
                tail -n 30 "$fuzz/target/regression.log" | grep -E "panicked|ERROR|SUMMARY|overflow|==" | head -n 5 || true
                status=1
            fi
        done
    fi
    log="$fuzz/target/fuzz-$t.log"
    mkdir -p "$fuzz/corpus/$t" "$fuzz/artifacts/$t"
    echo "fuzzing $t for $seconds s ..."
    before=$(ls "$fuzz/artifacts/$t" | wc -l)
    mode=()
    [ $keep_going = 1 ] && mode=(-fork=1 -ignore_crashes=1 -ignore_ooms=1 -ignore_timeouts=1)
    # shellcheck disable=SC2046
    if (cd "$fuzz" && cargo fuzz run "$t" "corpus/$t" -- \
            -max_total_time="$seconds" -timeout=10 $(limits "$t") -print_final_stats=1 \
            "${mode[@]}" >"$log" 2>&1); then
        result="ok"
    else
        result="CRASH"
    fi
    found=$(( $(ls "$fuzz/artifacts/$t" | wc -l) - before ))
    if [ "$found" -gt 0 ] || [ "$result" != ok ]; then
        result="CRASH: $found new in fuzz/artifacts/$t/ (log: ${log#"$root"/})"
        status=1
    fi
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -n 1 || true)
    # Fork mode prints no final stats: its last progress line counts.
    [ -n "$execs" ] || execs=$(grep -oE '^#[0-9]+' "$log" | tr -d '#' | tail -n 1 || true)
    corpus=$(ls "$fuzz/corpus/$t" | wc -l)
    summary+=("$(printf '%-16s %10s executions in %4s s, corpus %5s inputs: %s' "$t" "${execs:-?}" "$seconds" "$corpus" "$result")")
    echo "${summary[-1]}"
done

echo
echo "fuzz summary:"
printf '  %s\n' "${summary[@]}"
exit $status
