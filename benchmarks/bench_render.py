"""Renderer speed: paths per second and samples per second on two scenes, in one run.

    python benchmarks/bench_render.py [--spp 16] [--threads 0] [--scale 0.5]

* ``halfspace``: examples/scenes/halfspace_env.yaml at 64x64 (index-matched half-space,
  albedo 0.9, environment light; path tracer with next-event estimation);
* ``sphere``: examples/scenes/sphere_milk.yaml (a 2 cm sphere of regular milk, ior 1.33, over
  a floor under a sphere light; ~400 mfp across, a thousand scattering events per path);
* ``beam``: examples/scenes/beam_milk.yaml (light tracer, regular milk half-space).

Each scene is rendered once at a tiny spp to compile (not timed), then timed: wall seconds
and CPU seconds of the process (all threads; on a shared machine paths per CPU-second is the
steadier number, wall-clock paths/s shows the parallel speed-up). Compare numbers only within
one run: the machine may be shared.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from scatterlib.render import load_scene, render

SCENES = Path(__file__).resolve().parents[1] / "examples" / "scenes"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--scale", type=float, default=0.5, help="resolution factor of the "
                    "example scenes (halfspace: 64x64 times this / 0.5)")
    ap.add_argument("--scenes", default="halfspace,sphere,beam",
                    help="comma-separated subset of halfspace, sphere, beam")
    args = ap.parse_args()
    chosen = args.scenes.split(",")
    print(f"{'scene':10s} {'pixels':>9s} {'spp':>5s} {'threads':>7s} {'seconds':>8s} "
          f"{'CPU-s':>7s} {'paths/s':>10s} {'paths/CPU-s':>11s} {'events/path':>12s}")
    for name, file, res in (("halfspace", "halfspace_env.yaml", (64, 64)),
                            ("sphere", "sphere_milk.yaml", None),
                            ("beam", "beam_milk.yaml", None)):
        if name not in chosen:
            continue
        s = load_scene(SCENES / file)
        W, H = s.camera.resolution if res is None else res
        f = args.scale if res is None else args.scale / 0.5
        s.camera.resolution = (max(2, int(W * f)), max(2, int(H * f)))
        render(s, spp=2, threads=args.threads)            # compile / warm up
        t, c = time.perf_counter(), time.process_time()
        img = render(s, spp=args.spp, threads=args.threads)
        dt, dc = time.perf_counter() - t, time.process_time() - c
        a = img.attrs
        print(f"{name:10s} {s.camera.resolution[0]:>4d}x{s.camera.resolution[1]:<4d} "
              f"{a['spp']:>5d} {a['threads']:>7d} {dt:8.2f} {dc:7.2f} "
              f"{a['paths_per_second']:10.4g} {a['paths'] / dc:11.4g} "
              f"{a['scattering_events'] / a['paths']:12.1f}", flush=True)


if __name__ == "__main__":
    main()
