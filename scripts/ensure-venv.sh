#!/usr/bin/env bash
# Create or reuse .venv at the repo root and install the project into it.
# Reinstalls only when pyproject.toml changed since the last install.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
py="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  echo "ensure-venv: creating $venv with $("$py" --version 2>&1)" >&2
  "$py" -m venv "$venv"
fi
stamp="$venv/.hil-installed"
want="$(sha256sum "$root/pyproject.toml" | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "ensure-venv: pyproject.toml changed or first install: installing the project and its" \
       "dependencies into $venv (about a minute on a fresh machine) ..." >&2
  "$venv/bin/python" -m pip install --quiet --upgrade pip
  # pip's own progress lines, one per package collected/installed, so a long install is visible;
  # its whole output is kept in .venv/pip-install.log and shown when it fails
  log="$venv/pip-install.log"
  set +e
  "$venv/bin/python" -m pip install --progress-bar off -e "$root[dev]" 2>&1 | tee "$log" \
    | grep --line-buffered -E '^(Collecting|Installing collected|Successfully installed)' \
    | sed -u 's/^/ensure-venv: /' >&2
  rc=${PIPESTATUS[0]}
  set -e
  if [ "$rc" -ne 0 ]; then
    cat "$log" >&2
    echo "ensure-venv: pip install failed (exit $rc); full output above and in $log" >&2
    exit "$rc"
  fi
  echo "$want" > "$stamp"
  echo "ensure-venv: done" >&2
fi
