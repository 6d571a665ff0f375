#!/usr/bin/env bash
# Set up (scripts/setup.sh) and run the main job: the Snakemake workflow's default sweep
# (config/config.yaml) on all cores, then its self-contained HTML report.
# Interrupt it at any time and run it again: finished jobs are kept.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate          # the workflow's rules call `scatterlib` from PATH
snakemake "$@"                # default sweep, profiles/default (all cores)
snakemake --report results/report.html
echo "main: report in results/report.html"
