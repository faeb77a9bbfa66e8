#!/usr/bin/env bash
# Run the test suite in the project's virtual environment (created on first use).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/venv.sh" test,ref,cluster
cd "$root"
exec "$VIBROLOC_PYTHON" -m pytest "$@"
