#!/usr/bin/env bash
# Create (idempotently) the Python virtual environment that meshwatch's
# boundary tests use as a real peer (Foxglove's mcap reader, rosbags), and
# install the pinned packages of scripts/requirements.txt into it.
#
#   scripts/pyenv.sh            # venv at <repo>/.venv
#   MESHWATCH_VENV=/x scripts/pyenv.sh
#
# Prints the venv's python path on its last line. Re-running with unchanged
# requirements does nothing but check.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${MESHWATCH_VENV:-$repo/.venv}"
req="$repo/scripts/requirements.txt"
base_python="${MESHWATCH_BASE_PYTHON:-python3}"

if [ ! -x "$venv/bin/python" ]; then
    echo "pyenv.sh: creating venv at $venv" >&2
    "$base_python" -m venv "$venv"
fi

# The stamp holds a copy of the requirements the venv was last installed
# from; reinstall only when they changed.
stamp="$venv/.meshwatch-requirements"
if [ -f "$stamp" ] && cmp -s "$stamp" "$req"; then
    echo "pyenv.sh: $venv is up to date" >&2
else
    "$venv/bin/python" -m pip install --disable-pip-version-check --quiet -r "$req"
    cp "$req" "$stamp"
fi

echo "$venv/bin/python"
