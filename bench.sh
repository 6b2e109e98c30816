#!/usr/bin/env bash
# Main job: set up .venv if needed, then run the paper's experiments on the
# embedded default bench (the emulated stage). Extra arguments go to `hil suite`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
bash "$root/scripts/ensure-venv.sh"
cd "$root"
exec "$root/.venv/bin/hil" suite "$@"
