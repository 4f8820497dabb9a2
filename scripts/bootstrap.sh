#!/usr/bin/env bash
# Create .venv and install qpmpc-buildings with every extra (torch pinned to the 2.13.0 CPU build).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet "torch==2.13.0"
.venv/bin/python -m pip install --quiet -e ".[all,dev]"
# Optional: the hpipm backend's libraries (BLASFEO + HPIPM) into .venv/lib, when a compiler is present.
# The package never needs them; the backend is registered only when they load.
if command -v cc >/dev/null && command -v cmake >/dev/null && command -v make >/dev/null; then
    scripts/build_hpipm.sh "${HPIPM_SRC:-../shared/vendor}" \
        || echo "bootstrap: HPIPM build failed; going on without the hpipm backend"
else
    echo "bootstrap: no C compiler/cmake/make; going on without the hpipm backend (scripts/build_hpipm.sh builds it)"
fi
