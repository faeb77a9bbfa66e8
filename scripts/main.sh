#!/usr/bin/env bash
# The main job on the embedded default: simulate, train, locate, report.
# Creates or reuses the project's virtual environment. Extra arguments go to the pipeline.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/venv.sh"
cd "$root"
exec "$VIBROLOC_PYTHON" -m fusion.pipeline "$@"
