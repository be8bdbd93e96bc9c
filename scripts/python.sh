#!/usr/bin/env bash
# Build the Python package (python/, crate meshwatch-python) and install it
# into the project venv as an editable install (maturin develop, dev
# profile: it reuses what `cargo build`/`cargo test --workspace` built).
#
#   scripts/python.sh          # venv at <repo>/.venv, made by scripts/pyenv.sh
#   MESHWATCH_VENV=/x scripts/python.sh
#
# Prints the venv's python path on its last line.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${MESHWATCH_VENV:-$repo/.venv}"
python="$(bash "$repo/scripts/pyenv.sh" | tail -n 1)"
VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" \
    "$venv/bin/maturin" develop --quiet --manifest-path "$repo/python/Cargo.toml" >&2
"$python" -c 'import meshwatch, sys; sys.stderr.write(f"python.sh: meshwatch {meshwatch.__version__} in {sys.prefix}\n")'
echo "$python"
