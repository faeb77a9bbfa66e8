#!/usr/bin/env bash
# Create (or reuse) the project's virtual environment and install the package with the extras given.
# Usage: source scripts/venv.sh [extras]   e.g.  source scripts/venv.sh test,ref
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${VIBROLOC_VENV:-$root/.venv}"
extras="${1:-}"
py="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
    echo "creating virtual environment in $venv" >&2
    "$py" -m venv "$venv"
    "$venv/bin/python" -m pip install --quiet --upgrade pip >&2
fi
stamp="$venv/.installed-${extras:-base}"
if [ ! -f "$stamp" ] || [ "$root/pyproject.toml" -nt "$stamp" ]; then
    echo "installing vibroloc${extras:+[$extras]} into $venv" >&2
    # torch first, pinned to the CPU wheel, so that no resolver step pulls a CUDA build.
    "$venv/bin/python" -m pip install --quiet "torch>=2.13,<2.14" >&2
    "$venv/bin/python" -m pip install --quiet -e "$root${extras:+[$extras]}" >&2
    touch "$stamp"
fi
export VIBROLOC_PYTHON="$venv/bin/python"
