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
# OpenCL: where pyopencl's own PoCL cannot compile for this CPU ("unknown target CPU", e.g. AMD
# Zen 5; docs/opencl.md, "PyPI's PoCL and new CPUs"), install the system's PoCL if root with
# apt-get, else warn (numba works, the OpenCL backend does not).
opencl_probe() {
    local dir rc=0
    dir=$(mktemp -d)
    .venv/bin/scatterlib simulate --scene point --photons 100 --backend opencl -o "$dir/probe.h5" --quiet 2>&1 || rc=$?
    rm -rf "$dir"
    return $rc
}
if ! msg=$(opencl_probe); then
    if [[ $msg == *"unknown target CPU"* ]] && [ "$(id -u)" = 0 ] && command -v apt-get > /dev/null; then
        echo "setup: pyopencl's PoCL cannot compile for this CPU; installing the system's (apt-get install pocl-opencl-icd)"
        export DEBIAN_FRONTEND=noninteractive
        apt-get install -y -qq pocl-opencl-icd > /dev/null 2>&1 || \
            { apt-get update -qq && apt-get install -y -qq pocl-opencl-icd > /dev/null; }
        msg=$(opencl_probe) || { echo "setup: error: still no OpenCL after installing PoCL: $msg" >&2; exit 1; }
    else
        echo "setup: warning: the OpenCL backend does not work here: $msg" >&2
    fi
fi
.venv/bin/python -c "import scatterlib, numba, h5py, pyopencl, snakemake, mitsuba; print('setup: scatterlib', scatterlib.__version__, 'ready in .venv')"
