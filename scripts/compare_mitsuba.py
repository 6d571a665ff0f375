"""Render the Mitsuba comparison scenes with both renderers and show them side by side.

    python scripts/compare_mitsuba.py --out-dir cmp [--scale 2] [--spp 1024] [--runs 8]

For each scene of examples/scenes/mitsuba/ (resolution times ``--scale``): this renderer's
image, Mitsuba 3's (``--runs`` independent scalar_rgb renders, seeds 100, 101, ...), and the
per-pixel difference over its standard error (green channel), in one PNG per scene; the
region-by-region comparison (scatterlib.render.compare.compare_regions, 4 x 4 regions) is
printed per scene and channel and written to ``agreement.csv``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENES = ["halfspace_hg", "sphere_matched", "sphere_dielectric", "box_skin"]


def figure(path, name, ours, theirs, exposure):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from scatterlib.render.film import srgb

    z = (ours.image - theirs.image) / np.sqrt(ours.image_err ** 2 + theirs.image_err ** 2)
    z = np.where(np.isfinite(z), z, 0.0)[..., 1]
    fig, ax = plt.subplots(1, 3, figsize=(11, 3.4), constrained_layout=True)
    ax[0].imshow(srgb(ours.image, exposure), interpolation="nearest")
    ax[0].set_title(f"scatterlib ({ours.attrs['spp']} spp)")
    ax[1].imshow(srgb(theirs.image, exposure), interpolation="nearest")
    ax[1].set_title(f"Mitsuba 3 scalar_rgb ({theirs.attrs['spp']} spp)")
    im = ax[2].imshow(z, cmap="RdBu_r", vmin=-4, vmax=4, interpolation="nearest")
    ax[2].set_title("(scatterlib - Mitsuba) / sigma, green")
    fig.colorbar(im, ax=ax[2], shrink=0.85)
    for a in ax:
        a.set_xticks([])
        a.set_yticks([])
    fig.suptitle(name)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return z


def main(argv=None) -> int:
    from scatterlib.render import load_scene, render
    from scatterlib.render.compare import compare_regions
    from scatterlib.render.mitsuba import render_mitsuba

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", required=True)
    ap.add_argument("--scale", type=int, default=2, help="resolution factor (default 2)")
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--exposure", type=float, default=0.0)
    ap.add_argument("--scenes", nargs="*", default=SCENES)
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.scenes:
        scene = load_scene(ROOT / "examples" / "scenes" / "mitsuba" / f"{name}.yaml")
        W, H = scene.camera.resolution
        scene.camera.resolution = (W * args.scale, H * args.scale)
        ours = render(scene, spp=args.spp)
        theirs = render_mitsuba(scene, spp=args.spp, runs=args.runs, seed=100)
        cmp = compare_regions(ours, theirs, blocks=(4, 4))
        z = figure(out / f"{name}.png", name, ours, theirs, args.exposure)
        for c, ch in enumerate("rgb"):
            row = {"scene": name, "channel": ch, "regions": int(cmp.n[c]),
                   "chi2": round(float(cmp.chi2[c]), 2),
                   "threshold": round(float(cmp.threshold[c]), 2),
                   "max_abs_z": round(float(np.nanmax(np.abs(cmp.z[..., c]))), 2),
                   "mean_ours": float(ours.image[..., c].mean()),
                   "mean_mitsuba": float(theirs.image[..., c].mean()),
                   "pixel_z2_mean": round(float(np.mean(z ** 2)), 3) if ch == "g" else "",
                   "agree": bool(cmp.chi2[c] <= cmp.threshold[c] and cmp.exact_equal),
                   "ours_s": round(ours.attrs["seconds"], 1),
                   "mitsuba_s": round(theirs.attrs["seconds"], 1)}
            rows.append(row)
            print(", ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    with open(out / "agreement.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return 0 if all(r["agree"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
