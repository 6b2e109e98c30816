#!/usr/bin/env bash
# Tests: set up .venv if needed, then ruff, mypy, the import contracts (import-linter) and pytest.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
bash "$root/scripts/ensure-venv.sh"
cd "$root"
"$root/.venv/bin/ruff" check hil drivers tests benchmarks examples
"$root/.venv/bin/mypy"
"$root/.venv/bin/lint-imports" --no-cache
exec "$root/.venv/bin/pytest" "$@"
