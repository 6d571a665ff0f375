"""Speed of the model integrator: one 512 x 512 render per scene and field (after a warm-up
render that compiles or loads the numba kernels).

    python benchmarks/bench_model.py [--resolution 512] [--samples 1] [--lobe-model PATH]

The methods of the model comparison (scatterlib.render.model_compare.methods_for): the lobe
fields sg and de (reading ``--lobe-model``, default the packaged model), diffusion and Grosjean
gathered along the rays, the once-scattered light alone, and where the camera is inside the
medium (the fog) the lobe fields, diffusion and Grosjean at the camera (gather point). Prints the seconds per render;
the target is under a minute for 512 x 512 on a 2-core machine.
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
from scatterlib.render.model_compare import methods_for  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--samples", type=int, default=1)
    ap.add_argument("--lobe-model", default=None,
                    help="lobe model file for the fields sg and de (default: the packaged one)")
    args = ap.parse_args()
    lobe_model = str(Path(args.lobe_model).resolve()) if args.lobe_model else None
    for name in ("model_fog_beam", "model_halfspace_beam"):
        path = ROOT / "examples" / "scenes" / f"{name}.yaml"
        d = yaml.safe_load(path.read_text())
        d["camera"]["resolution"] = [args.resolution, args.resolution]
        for label, integ in methods_for(parse_scene(d, path=str(path)), lobe_model):
            d["integrator"] = {**{k: v for k, v in integ.items() if v is not None},
                               "samples": args.samples}
            sc = parse_scene(d, path=str(path))
            render(parse_scene(dict(d, camera=dict(d["camera"], resolution=[8, 8])),
                               path=str(path)))
            t0 = time.perf_counter()
            render(sc)
            sec = time.perf_counter() - t0
            print(f"{name} {label} {args.resolution}x{args.resolution} samples "
                  f"{args.samples}: {sec:.2f} s", flush=True)

if __name__ == "__main__":
    from scatterlib.errors import ScatterlibError

    try:
        main()
    except ScatterlibError as exc:
        print(f"scatterlib: error: {exc}", file=sys.stderr)
        sys.exit(2)
