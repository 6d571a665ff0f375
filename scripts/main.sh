#!/usr/bin/env bash
# Set up (scripts/setup.sh) and run the main job: a default pencil simulation and its summary.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
mkdir -p results
.venv/bin/scatterlib simulate --scene pencil --g 0.9 --albedo 0.99 --photons 1e6 --seed 1 \
    -o results/pencil_g0.9_a0.99.h5
.venv/bin/scatterlib inspect results/pencil_g0.9_a0.99.h5
