#!/usr/bin/env bash
# Where each thread of one `analyze --report` spends the run: perf samples
# per thread in 50 ms bins (at 1 999 Hz, about 100 a bin is a busy core),
# and when the opening's probe follower (meshwatch-probe) last ran, which
# is where the opening ends. BENCHMARKS.md's timeline figures come from it.
#
#   bench/timeline.sh BINARY LOG [analyze args...]
set -euo pipefail
bin=$1 log=$2; shift 2
data=$(mktemp /tmp/meshwatch-timeline.XXXXXX)
trap 'rm -f "$data" /tmp/meshwatch-timeline-report.json' EXIT
perf record -q -F 1999 -o "$data" "$bin" analyze "$log" --report /tmp/meshwatch-timeline-report.json -q "$@" >/dev/null 2>&1
perf script -i "$data" -F comm,time 2>/dev/null | awk '
    { t = $2 + 0; if (!start) start = t; bin = int((t - start) * 20)
      n[$1 " " bin]++; threads[$1] = 1; if (bin > last) last = bin
      if ($1 == "meshwatch-probe") probe = t; end = t }
    END {
        printf "opening ends (last probe sample) %.3f s, run %.3f s\n", probe ? probe - start : 0, end - start
        printf "%6s", "t (s)"; for (c in threads) printf " %16s", c; printf "\n"
        for (b = 0; b <= last; b++) {
            printf "%6.2f", b / 20; for (c in threads) printf " %16d", n[c " " b]; printf "\n"
        }
    }'
