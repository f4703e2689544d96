# Shared set-up for scripts/*: a project virtual environment on CPython 3.11
# with everything in requirements-dev.txt. Sourced, not run.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${QUADRIG_VENV:-$ROOT/.venv}"
PY="$VENV/bin/python"
export PATH="$VENV/bin:$PATH"

ensure_venv() {
    if [ ! -x "$PY" ]; then
        local base
        base="$(command -v python3.11 || command -v python3)"
        echo "== creating virtual environment $VENV ($("$base" --version))"
        "$base" -m venv "$VENV"
    fi
    # Re-install only when the requirements changed.
    local stamp="$VENV/.quadrig-requirements"
    if ! cmp -s "$ROOT/requirements-dev.txt" "$stamp"; then
        echo "== installing Python requirements"
        "$PY" -m pip install -q --upgrade pip
        "$PY" -m pip install -q -r "$ROOT/requirements-dev.txt"
        cp "$ROOT/requirements-dev.txt" "$stamp"
    fi
    if ! command -v cargo >/dev/null; then
        echo "cargo not found: install the Rust toolchain (rustup) first" >&2
        exit 1
    fi
}
