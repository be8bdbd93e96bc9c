#!/usr/bin/env bash
# Regenerates the sample logs byte for byte with `meshwatch simulate`.
#
#   sample_logs/regenerate.sh            # the committed .mcap files, here
#   sample_logs/regenerate.sh --all DIR  # every scenario in all three forms, under DIR
#
# The rosbag2 forms (sqlite3 storage is ~30 MB for paper_sim_n10) are not
# committed; the tests write them where they need them.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
top=$(cd "$here/.." && pwd)
bin=${MESHWATCH:-}
if [ -z "$bin" ]; then
  cargo build --quiet --manifest-path "$top/Cargo.toml" --bin meshwatch
  bin="$top/target/debug/meshwatch"
fi
scenarios=(paper_sim_n10 turtlebot_exp_n5 nominal_n10 settled_attack_n6 link_attack_n6)
if [ "${1:-}" = "--all" ]; then
  out=${2:?usage: regenerate.sh --all DIR}
  mkdir -p "$out"
  for s in "${scenarios[@]}"; do
    "$bin" simulate "$s" --seed 1 --format mcap --out "$out/$s.mcap" --quiet
    for f in rosbag2-sqlite3 rosbag2-mcap; do
      rm -rf "${out:?}/${s}_$f"
      "$bin" simulate "$s" --seed 1 --format "$f" --out "$out/${s}_$f" --quiet
    done
  done
  ls -l "$out"
else
  for s in "${scenarios[@]}"; do
    "$bin" simulate "$s" --seed 1 --out "$here/$s.mcap"
  done
fi
