"""The renderer's error against render time: RMS pixel error against a long reference.

Each run is a time-limited render (``scatterlib render --time T --seed S``) of the same scene
as the reference, with its own seed (independent random streams). Its RMS pixel error over
all pixels and channels against the reference, with the reference's own variance taken out
(:func:`scatterlib.render.compare.rms_error`), is plotted against the run's render seconds
together with the error the run predicts for itself (root mean square of its ``image_err``)
and a t^-1/2 line: an unbiased renderer's error falls like that, and the two measures agree.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from scatterlib.errors import ScatterlibError
from scatterlib.plotting import pyplot, save_figure


def _scene_key(img) -> dict:
    """The scene of a render without its sampling settings (spp and seed may differ)."""
    scene = json.loads(img.attrs["scene"])
    scene["camera"].pop("spp", None)
    scene["camera"].pop("seed", None)
    return scene


def study_rows(reference_path: str, run_paths: list[str]) -> list[dict]:
    """One row per run: seconds, spp, paths, measured and predicted RMS error.

    Raises:
        ScatterlibError: a run of another scene, or with the reference's seed.
    """
    from scatterlib.render import read_h5
    from scatterlib.render.compare import rms_error

    try:
        ref = read_h5(reference_path)
    except (OSError, KeyError) as exc:
        raise ScatterlibError(f"cannot read the reference {reference_path}: {exc}") from None
    rows = []
    for path in run_paths:
        try:
            img = read_h5(path)
        except (OSError, KeyError) as exc:
            raise ScatterlibError(f"cannot read {path}: {exc}") from None
        if _scene_key(img) != _scene_key(ref):
            raise ScatterlibError(f"{path}: another scene than the reference {reference_path}")
        if int(img.attrs["seed"]) == int(ref.attrs["seed"]):
            raise ScatterlibError(f"{path}: has the reference's seed {ref.attrs['seed']}; the "
                                  f"runs must be independent of the reference")
        rows.append({
            "file": str(path),
            "seed": int(img.attrs["seed"]),
            "seconds": float(img.attrs["seconds"]),
            "spp": int(img.attrs["spp"]),
            "paths": int(img.attrs["paths"]),
            "paths_per_second": float(img.attrs["paths_per_second"]),
            "rms_error": rms_error(img.image, ref.image, ref.image_err),
            "rms_predicted": float(np.sqrt(np.mean(img.image_err ** 2))),
            "reference_seconds": float(ref.attrs["seconds"]),
            "reference_rms_error": float(np.sqrt(np.mean(ref.image_err ** 2))),
        })
    rows.sort(key=lambda r: r["seconds"])
    return rows


def slope(rows: list[dict]) -> float:
    """Least-squares slope of log(rms error) against log(seconds) (-1/2 expected)."""
    t = np.log([r["seconds"] for r in rows])
    e = np.log([max(r["rms_error"], 1e-300) for r in rows])
    if len(rows) < 2 or np.ptp(t) == 0:
        return math.nan
    return float(np.polyfit(t, e, 1)[0])


def write_csv(path: str | Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def plot(rows: list[dict], title: str, path_stem: str) -> list[str]:
    """Log-log RMS pixel error against render seconds with the t^-1/2 line."""
    plt = pyplot()
    t = np.array([r["seconds"] for r in rows])
    e = np.array([r["rms_error"] for r in rows])
    p = np.array([r["rms_predicted"] for r in rows])
    fig, ax = plt.subplots(figsize=(6.0, 4.4))
    ax.loglog(t, e, "o", color="C0", label="RMS error against the reference")
    ax.loglog(t, p, "x", color="C1", label="RMS of the run's own error estimate")
    tt = np.geomspace(t.min() / 1.5, t.max() * 1.5, 10)
    anchor = float(np.exp(np.mean(np.log(e * np.sqrt(t)))))
    ax.loglog(tt, anchor / np.sqrt(tt), "k--", lw=1, label=r"$\propto t^{-1/2}$")
    ref_s = rows[0]["reference_seconds"]
    ax.axhline(rows[0]["reference_rms_error"], color="0.6", lw=0.8, ls=":",
               label=f"reference's own error ({ref_s:.0f} s)")
    ax.set_xlabel("render time [s]")
    ax.set_ylabel("RMS pixel error (linear radiance)")
    ax.set_title(f"{title}\nfitted slope {slope(rows):.2f} (expected -0.5)", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    return save_figure(fig, path_stem)
