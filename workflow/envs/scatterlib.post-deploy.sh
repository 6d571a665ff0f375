#!/usr/bin/env bash
# Run by snakemake inside the new conda environment, from the workflow's working directory
# (the repository root): install this checkout's scatterlib without touching the dependencies.
set -euo pipefail
python -m pip install --no-deps --no-build-isolation .
