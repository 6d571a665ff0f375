#!/usr/bin/env bash
# Create .venv (Python >= 3.11) and install scatterlib with its test, workflow and mitsuba
# extras (Mitsuba 3: the renderer's comparison tests, which CI must run).
# Idempotent: re-running only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[test,workflow,mitsuba]"
.venv/bin/python -c "import scatterlib, numba, h5py, pyopencl, snakemake, mitsuba; print('setup: scatterlib', scatterlib.__version__, 'ready in .venv')"
