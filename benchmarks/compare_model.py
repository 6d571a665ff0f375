"""The model integrator against the light tracer: errors, render times, side-by-side figures.

    python benchmarks/compare_model.py --out-dir DIR [--gt-time 240] [--lt-times 15,60]
        [--lobe-model PATH]

Per scene (examples/scenes/model_fog_beam.yaml, model_halfspace_beam.yaml) and method
(model fields diffusion and single, gather ray; where the camera is inside the medium also
the lobe fields sg and de and diffusion, gather point; the lobe fields read ``--lobe-model``,
default the packaged model): the relative RMS pixel error against a long light-tracer render
(ground truth, its noise subtracted and printed), the error of the radial profile around the
image of the beam's entry point, the render time; and the light tracer's time to reach
each method's error (its error, measured at two render times against the ground truth,
falls as 1/sqrt(time)). Green channel (the media are grey). Writes DIR/SCENE_compare.png
(ground truth, each method, the relative differences), DIR/SCENE_profile.png and
DIR/results.csv; progress on stderr.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from scatterlib.render import parse_scene, render  # noqa: E402
from scatterlib.render.model_compare import (  # noqa: E402
    profile_error, radial_profile, relative_rms, signal_mask, time_to_error,
)
from scatterlib.render.scene import pack  # noqa: E402

SCENES = ["model_fog_beam", "model_halfspace_beam"]


def load(name: str, integrator: dict):
    path = ROOT / "examples" / "scenes" / f"{name}.yaml"
    d = yaml.safe_load(path.read_text())
    d["integrator"] = {k: v for k, v in integrator.items() if v is not None}
    return parse_scene(d, path=str(path), base=path.parent)


def entry_pixel(scene) -> tuple[float, float]:
    """Image position (column, row) of the beam's entry point (or origin inside)."""
    from scatterlib.render.integrators.model import segment_in

    lt = scene.lights[0]
    pk = pack(scene)
    k = next(s.index for s in scene.shapes if s.is_container)
    t0, _t1, _ins = segment_in(k, *lt.params["origin"], *lt.params["direction"], 1e-7,
                               pk.shp_i, pk.shp_f, pk.tri, pk.bvh_f, pk.bvh_i)
    b = lt.params["origin"] + t0 * lt.params["direction"]
    c = scene.camera
    q = b - c.position
    depth = q @ c.forward
    sx, sy = q @ c.right, q @ c.true_up
    if c.type == "perspective":
        sx, sy = sx / depth, sy / depth
        hw = np.tan(np.radians(c.fov) / 2)
    else:
        hw = c.width / 2
    W, H = c.resolution
    hh = hw * H / W
    return (sx / hw + 1) * 0.5 * W, (1 - sy / hh) * 0.5 * H


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", required=True)
    ap.add_argument("--gt-time", type=float, default=240.0)
    ap.add_argument("--lt-times", default="15,60")
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--lobe-model", default=None,
                    help="lobe model file for the fields sg and de (default: the packaged one)")
    args = ap.parse_args()
    lobe_model = str(Path(args.lobe_model).resolve()) if args.lobe_model else None
    lt_times = [float(x) for x in args.lt_times.split(",")]
    # the lobe fields' scenes parse (model readable, medium in range) before any long render
    for name in args.scenes.split(","):
        sc = load(name, {"type": "light"})
        if sc.container_at(sc.camera.position) is not None:
            for f in ("sg", "de"):
                load(name, {"type": "model", "field": f, "gather": "point", "model": lobe_model})
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.scenes.split(","):
        print(f"{name}: ground truth, light tracer, {args.gt_time:g} s", file=sys.stderr)
        sc_lt = load(name, {"type": "light"})
        gt = render(sc_lt, time=args.gt_time, seed=1)
        G, Ge = gt.image[..., 1], gt.image_err[..., 1]
        mask = signal_mask(G, Ge)
        _e, gt_noise = relative_rms(G, G, Ge, mask)
        print(f"{name}: ground truth {gt.attrs['paths']:.3g} photons in "
              f"{gt.attrs['seconds']:.0f} s, relative RMS noise {gt_noise:.4f} over "
              f"{int(mask.sum())} pixels", file=sys.stderr)
        lt_err = []
        for i, t in enumerate(lt_times):
            r = render(sc_lt, time=t, seed=10 + i)
            e, _n = relative_rms(r.image[..., 1], G, Ge, mask)
            lt_err.append((r.attrs["seconds"], e))
            print(f"{name}: light tracer {r.attrs['seconds']:.1f} s: error {e:.4f}",
                  file=sys.stderr)
        centre = entry_pixel(sc_lt)
        W, H = sc_lt.camera.resolution
        rmax = 0.5 * min(W, H)
        nb = 16
        rc, gp, gpe = radial_profile(G, centre, nb, rmax, Ge)
        methods = [("diffusion", {"type": "model", "field": "diffusion", "gather": "ray"}),
                   ("single", {"type": "model", "field": "single", "gather": "ray"})]
        inside = sc_lt.container_at(sc_lt.camera.position) is not None
        lobes = [(f"{f.upper()} (point)", {"type": "model", "field": f, "gather": "point",
                                           "model": lobe_model}) for f in ("sg", "de")]
        if inside:
            methods = lobes + methods + [
                ("diffusion (point)", {"type": "model", "field": "diffusion", "gather": "point"})]
        else:
            print(f"{name}: the camera is outside the medium: no lobe fields (they need gather "
                  f"point)", file=sys.stderr)
        images = {}
        for label, integ in methods:
            sc = load(name, integ)
            render(sc)                                   # compile / load kernels
            t0 = time.perf_counter()
            r = render(sc)
            sec = time.perf_counter() - t0
            M = r.image[..., 1]
            images[label] = M
            e, _n = relative_rms(M, G, Ge, mask)
            _rc, mp, _ = radial_profile(M, centre, nb, rmax)
            pe = profile_error(mp, gp, gpe)
            c, t_need, slope = time_to_error([a for a, _ in lt_err], [b for _, b in lt_err], e)
            rows.append({"scene": name, "method": label, "rel_rms_error": e,
                         "profile_error": pe, "seconds": sec,
                         "light_tracer_seconds_to_same_error": t_need,
                         "light_tracer_error_exponent": slope, "gt_noise": gt_noise,
                         "gt_seconds": gt.attrs["seconds"], "gt_photons": gt.attrs["paths"],
                         "pixels": int(mask.sum())})
            print(f"{name}: {label}: error {e:.4f}, profile error {pe:.4f}, {sec:.2f} s; the "
                  f"light tracer needs {t_need:.3g} s for it (exponent {slope:.2f})",
                  file=sys.stderr)
        figures(out, name, G, images, centre, rc, gp, gpe, nb, rmax)
    with open(out / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print("scene,method,rel_rms_error,profile_error,seconds,lt_seconds_to_same_error,gt_noise")
    for r in rows:
        print(f"{r['scene']},{r['method']},{r['rel_rms_error']:.4f},{r['profile_error']:.4f},"
              f"{r['seconds']:.2f},{r['light_tracer_seconds_to_same_error']:.3g},"
              f"{r['gt_noise']:.4f}")


def figures(out, name, G, images, centre, rc, gp, gpe, nb, rmax):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    n = len(images)
    fig, ax = plt.subplots(2, n + 1, figsize=(3.2 * (n + 1), 6.4), constrained_layout=True)
    vmax = float(G.max())
    norm = LogNorm(vmin=vmax * 1e-3, vmax=vmax)
    ax[0, 0].imshow(np.clip(G, vmax * 1e-3, None), norm=norm, cmap="magma")
    ax[0, 0].set_title("light tracer (ground truth)")
    ax[1, 0].axis("off")
    for i, (label, M) in enumerate(images.items(), start=1):
        im = ax[0, i].imshow(np.clip(M, vmax * 1e-3, None), norm=norm, cmap="magma")
        ax[0, i].set_title(f"model: {label}")
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = (M - G) / np.where(G > 0, G, np.nan)
        dm = ax[1, i].imshow(rel, vmin=-1, vmax=1, cmap="RdBu_r")
        ax[1, i].set_title(f"({label} - truth) / truth")
    fig.colorbar(im, ax=ax[0, :], shrink=0.8, label="radiance (green)")
    fig.colorbar(dm, ax=ax[1, 1:], shrink=0.8, label="relative difference")
    for a in ax.ravel():
        a.set_xticks([])
        a.set_yticks([])
    fig.savefig(out / f"{name}_compare.png", dpi=110)
    plt.close(fig)
    fig, a = plt.subplots(figsize=(5.5, 4), constrained_layout=True)
    a.errorbar(rc, gp, yerr=2 * gpe, fmt="k.", label="light tracer (2 sigma)")
    for label, M in images.items():
        _rc, mp, _ = radial_profile(M, centre, nb, rmax)
        a.plot(rc, mp, label=label)
    a.set_yscale("log")
    a.set_xlabel("image radius from the beam's entry point [pixels]")
    a.set_ylabel("mean radiance over the annulus")
    a.set_title(name)
    a.legend()
    fig.savefig(out / f"{name}_profile.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    from scatterlib.errors import ScatterlibError

    try:
        main()
    except ScatterlibError as exc:
        print(f"scatterlib: error: {exc}", file=sys.stderr)
        sys.exit(2)
