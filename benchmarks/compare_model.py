"""The model integrator against the light tracer: errors, render times, side-by-side figures.

    python benchmarks/compare_model.py --out-dir DIR [--gt-time 240] [--lt-times 15,60]
        [--scenes model_fog_beam,model_halfspace_beam] [--lobe-model PATH]

The same as `scatterlib model render-compare` (scatterlib/render/model_compare.py) on the
example scenes examples/scenes/NAME.yaml: per scene and method (the lobe fields SG and DE
gathered along the rays, and at the camera (gather point) where it is inside the medium;
diffusion and Grosjean, gather ray and point; the once-scattered light alone) the relative RMS pixel error against a long light-tracer render,
the radial profile's error, the render time and the light tracer's time to the same error.
Writes DIR/SCENE_compare.png, DIR/SCENE_profile.png and DIR/results.csv; progress on stderr.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from scatterlib.cli import main  # noqa: E402


def run() -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", required=True)
    ap.add_argument("--gt-time", default="240")
    ap.add_argument("--lt-times", default="15,60")
    ap.add_argument("--scenes", default="model_fog_beam,model_halfspace_beam")
    ap.add_argument("--lobe-model", default=None,
                    help="lobe model file for the fields sg and de (default: the packaged one)")
    args = ap.parse_args()
    scenes = [str(ROOT / "examples" / "scenes" / f"{n}.yaml") for n in args.scenes.split(",")]
    argv = ["model", "render-compare", *scenes, "-o", args.out_dir, "--gt-time", args.gt_time,
            "--lt-times", args.lt_times]
    if args.lobe_model:
        argv += ["--model", args.lobe_model]
    return main(argv)


if __name__ == "__main__":
    sys.exit(run())
