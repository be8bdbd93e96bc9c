#!/usr/bin/env bash
# Runs the Python package's tests (pytest, python/tests) in a network
# namespace whose only interface is loopback: the two-node Ray cluster of
# the campaign tests (head and worker) then runs on 127.0.0.1 and nothing
# leaves the namespace. Needs root (CI is root) and a venv with the package
# installed (scripts/python.sh); the meshwatch binary the tests compare with
# is $MESHWATCH_BIN or target/debug/meshwatch (cargo build / cargo test).
#
#   bash python/tests/run.sh [pytest args...]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
python="${MESHWATCH_PYTHON:-$repo/.venv/bin/python}"
cd "$repo"
export MESHWATCH_TEST_NETNS=1
exec unshare -n -- sh -c 'ip link set lo up && exec "$0" -m pytest python/tests "$@"' "$python" "$@"
