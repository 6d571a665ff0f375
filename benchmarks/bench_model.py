"""Speed of the model integrator: one 512 x 512 render per scene and field (after a warm-up
render that compiles or loads the numba kernels).

    python benchmarks/bench_model.py [--resolution 512] [--samples 1]

Prints the seconds per render; the target is under a minute for 512 x 512 on a 2-core
machine.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from scatterlib.render import parse_scene, render  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--samples", type=int, default=1)
    args = ap.parse_args()
    for name in ("model_fog_beam", "model_halfspace_beam"):
        path = ROOT / "examples" / "scenes" / f"{name}.yaml"
        d = yaml.safe_load(path.read_text())
        d["camera"]["resolution"] = [args.resolution, args.resolution]
        for field in ("diffusion", "single"):
            d["integrator"] = {"type": "model", "field": field, "samples": args.samples}
            sc = parse_scene(d, path=str(path))
            render(parse_scene(dict(d, camera=dict(d["camera"], resolution=[8, 8]))))
            t0 = time.perf_counter()
            render(sc)
            sec = time.perf_counter() - t0
            print(f"{name} {field} {args.resolution}x{args.resolution} samples "
                  f"{args.samples}: {sec:.2f} s")


if __name__ == "__main__":
    main()
