"""Speed of scatterlib's renderer against Mitsuba 3, same scene, same machine, same run.

    python benchmarks/bench_render_mitsuba.py [--threads 2] [--rounds 2] [--beam]
    DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so python benchmarks/...

Sphere scene (examples/scenes/mitsuba/sphere_dielectric.yaml unless --scene): a reference of
``--reference-time`` seconds (this renderer, its own seed), then, alternating renderer by
renderer in each of ``--rounds`` rounds, renders of ``--spp`` samples per pixel by this
renderer, Mitsuba ``scalar_rgb`` and Mitsuba ``llvm_ad_rgb`` (when it starts: it needs
libLLVM >= 11, found through DRJIT_LIBLLVM_PATH; its JIT compilation is done by a warm-up
render first and not timed). Printed per renderer: camera paths per wall-second and per
CPU-second (the process's CPU time: on a machine shared with other jobs the wall clock
mostly measures the others), the RMS pixel error against the reference (the reference's
variance subtracted), and the time to reach ``--target`` RMS error from e = c / sqrt(t)
fitted over the renders; and the ratios to this renderer.

``--beam``: the beam half-spaces of the master's report, which Mitsuba cannot render (no
collimated emitter); both renderers get a narrow spot instead (cone half-angle
``--cone`` degrees, at the beam's origin and direction), an index-matched boundary (Mitsuba's
volpath cannot join a medium vertex to a point light through a dielectric) and the preset's
reduced coefficients (Mitsuba's hg takes one g). This renderer uses its light tracer, Mitsuba
volpath(mis) with next-event estimation to the spot; errors against a long light-tracer
reference.

Numbers depend on the machine and its load; compare ratios from the same run only.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LLVM_GUESS = "/usr/lib/x86_64-linux-gnu/libLLVM-19.so"


def ours_renderer(scene, threads):
    from scatterlib.render import render

    render(scene, spp=2, threads=threads, seed=999)          # compile/load the kernels

    def run(spp, seed):
        c0 = time.process_time()
        img = render(scene, spp=spp, threads=threads, seed=seed)
        return img.image, img.attrs["seconds"], time.process_time() - c0
    return run


def mitsuba_renderer(scene, variant, threads, tmp):
    import drjit as dr

    from scatterlib.render.mitsuba import load_mitsuba, scene_dict

    mi = load_mitsuba(variant)
    dr.set_thread_count(threads)
    ms = mi.load_dict(scene_dict(scene, spp=4, mesh_dir=tmp, variant=variant))
    np.array(mi.render(ms, spp=4, seed=12345))                # JIT (llvm) / warm-up

    def run(spp, seed):
        mi.set_variant(variant)
        dr.set_thread_count(threads)
        c0 = time.process_time()
        t0 = time.perf_counter()
        img = np.array(mi.render(ms, spp=spp, seed=seed), dtype=float)[..., :3]
        return img, time.perf_counter() - t0, time.process_time() - c0
    return run


def beam_as_spot(path, cone):
    """A beam scene with a spot in place of the beam, index-matched, reduced coefficients."""
    import yaml

    from scatterlib.render import parse_scene

    d = yaml.safe_load(Path(path).read_text())
    lights = []
    for lt in d["lights"]:
        if lt["type"] == "beam":
            lt = {"type": "spot", "position": lt["origin"], "direction": lt["direction"],
                  "power": lt["power"], "cone_angle": cone}
        lights.append(lt)
    d["lights"] = lights
    for m in d["media"].values():
        if "preset" in m:
            m["reduced"] = True
    for s in d["shapes"]:
        if "interior" in s:
            s["boundary"] = {"ior": 1.0}
    d["camera"]["resolution"] = [48, 48]
    return parse_scene(d, path=str(path), base=Path(path).parent)


def measure(name_scene, scene, args, spp_list, renderers):
    from scatterlib.render import render
    from scatterlib.render.compare import rms_error

    W, H = scene.camera.resolution
    print(f"\n== {name_scene}: {W}x{H} pixels, {args.threads} threads; reference "
          f"{args.reference_time:g} s of scatterlib", flush=True)
    ref = render(scene, time=args.reference_time, threads=args.threads, seed=424242)
    print(f"reference: {ref.attrs['spp']} spp, RMS of its own error "
          f"{math.sqrt(np.mean(ref.image_err ** 2)):.3g}", flush=True)
    rows = {name: [] for name in renderers}
    seed = 1
    for rnd in range(args.rounds):
        for spp in spp_list:
            for name, run in renderers.items():      # alternate: same load for each
                img, wall, cpu = run(spp, seed)
                seed += 1
                e = rms_error(img, ref.image, ref.image_err)
                rows[name].append((spp, wall, cpu, e))
                print(f"round {rnd + 1} {name:12s} {spp:5d} spp  wall {wall:7.2f} s  cpu "
                      f"{cpu:7.2f} s  RMS error {e:.4g}", flush=True)
    target = args.target if args.target else float(np.median([r[3] for r in rows["scatterlib"]]))
    print(f"\n{'renderer':12s} {'paths/s wall':>13s} {'paths/CPU-s':>12s} "
          f"{'t(err) wall':>12s} {'t(err) CPU':>11s}   (target RMS error {target:.3g})")
    summary = {}
    for name, rs in rows.items():
        r = np.array(rs)
        paths = r[:, 0] * W * H
        pw, pc = paths.sum() / r[:, 1].sum(), paths.sum() / r[:, 2].sum()
        cw = float(np.median(r[:, 3] * np.sqrt(r[:, 1])))     # e = c / sqrt(t)
        cc = float(np.median(r[:, 3] * np.sqrt(r[:, 2])))
        summary[name] = (pw, pc, (cw / target) ** 2, (cc / target) ** 2)
        print(f"{name:12s} {pw:13.4g} {pc:12.4g} {summary[name][2]:11.3g}s {summary[name][3]:10.3g}s")
    base = summary["scatterlib"]
    print("ratios scatterlib / renderer (>1: scatterlib faster): "
          + ", ".join(f"{n}: paths/s wall {base[0] / s[0]:.2f}, per CPU-s {base[1] / s[1]:.2f}, "
                      f"time to error wall {s[2] / base[2]:.2f}, CPU {s[3] / base[3]:.2f}"
                      for n, s in summary.items() if n != "scatterlib"))
    return summary


def main() -> int:
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(ROOT / "examples/scenes/mitsuba/sphere_dielectric.yaml"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--spp", type=int, nargs="+", default=[16, 64])
    ap.add_argument("--reference-time", type=float, default=60.0)
    ap.add_argument("--target", type=float, default=None,
                    help="RMS error to reach (default: the median of scatterlib's renders)")
    ap.add_argument("--variants", nargs="+", default=["scalar_rgb", "llvm_ad_rgb"])
    ap.add_argument("--beam", action="store_true", help="also the beam scenes (spot)")
    ap.add_argument("--beam-only", action="store_true")
    ap.add_argument("--cone", type=float, default=1.0)
    ap.add_argument("--beam-spp", type=int, nargs="+", default=[4, 16])
    args = ap.parse_args()
    if "DRJIT_LIBLLVM_PATH" not in os.environ and os.path.exists(LLVM_GUESS):
        os.environ["DRJIT_LIBLLVM_PATH"] = LLVM_GUESS
    from scatterlib.errors import ScatterlibError
    from scatterlib.render import load_scene

    tmp = tempfile.mkdtemp(prefix="bench-mitsuba-")
    jobs = []
    if not args.beam_only:
        jobs.append((Path(args.scene).name, load_scene(args.scene), args.spp))
    if args.beam or args.beam_only:
        for f in ("beam_milk.yaml", "beam_orange.yaml"):
            jobs.append((f"{f} as a {args.cone:g} degree spot",
                         beam_as_spot(ROOT / "examples" / "scenes" / f, args.cone),
                         args.beam_spp))
    for name, scene, spp_list in jobs:
        renderers = {"scatterlib": ours_renderer(scene, args.threads)}
        for v in args.variants:
            try:
                renderers[f"mitsuba {v.split('_')[0]}"] = mitsuba_renderer(scene, v,
                                                                            args.threads, tmp)
            except ScatterlibError as exc:
                print(f"skipping Mitsuba {v}: {exc}")
        measure(name, scene, args, spp_list, renderers)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
