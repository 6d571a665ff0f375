"""Error against run time for each backend, fluence estimator and weighting.

Inputs are simulation files of one convergence sweep: the point scene, whose exact
shell-averaged fluence is known (scatterlib.theory), and the pencil scene, whose absorption
moments are exact (scatterlib.moments), each traced with several photon counts and methods.

For every file:

- ``rms_dev``: RMS over the reference quantities (point: shells; pencil: the four moments) of
  the realised relative deviation (simulation - exact) / exact;
- ``rms_err``: RMS of the estimated relative standard error, err / exact (what the file's
  error bars promise; rms_dev should scatter around it);
- ``fom``: figure of merit 1 / (rms_err^2 * trace_seconds), independent of the photon count
  for a 1/sqrt(N) estimator: the larger, the sooner a method reaches a given accuracy.

:func:`method_table` condenses the files of each method into one FOM (median over photon
counts) and its ratio to the best method of the same scene.
"""

from __future__ import annotations

import csv
from dataclasses import asdict, dataclass

import numpy as np

from scatterlib.plotting import pyplot, save_figure

from scatterlib.moments import exact_moments

MOMENTS = ("mean_z", "mean_z2", "mean_rho2", "mean_r2")


@dataclass
class Point:
    """One simulation file's place in the study."""

    file: str
    scene: str
    g: float
    albedo: float
    backend: str
    estimator: str
    weighting: str
    photons: int
    seconds: float
    rms_dev: float
    rms_err: float
    fom: float

    @property
    def method(self) -> tuple[str, str, str]:
        return (self.backend, self.estimator, self.weighting)


def _exact_shells(r_edges, albedo, g, cache={}):  # noqa: B006 - deliberate memo
    from scatterlib.theory import fluence_exact, shell_average

    key = (tuple(np.round(r_edges, 12)), float(albedo), float(g))
    if key not in cache:
        cache[key] = shell_average(lambda r: fluence_exact(r, albedo, g), r_edges)
    return cache[key]


def relative_errors(result) -> tuple[np.ndarray, np.ndarray]:
    """(relative deviations, relative standard errors) of a file's reference quantities."""
    a = result.attrs
    if a["scene"] == "point":
        exact = _exact_shells(result.axes["r"].edges, a["albedo"], a["g"])
        t = result.tallies["fluence"]
        return (t.values - exact) / exact, t.errors / exact
    exact = exact_moments("pencil", a["albedo"], a["g"])
    if exact is None:
        raise ValueError("the pencil moments are undefined at albedo 1")
    dev = np.array([(a[m] - exact[m]) / exact[m] for m in MOMENTS])
    err = np.array([a[f"{m}_err"] / exact[m] for m in MOMENTS])
    return dev, err


def study_point(path: str, result) -> Point:
    a = result.attrs
    dev, err = relative_errors(result)
    rms_dev = float(np.sqrt(np.mean(dev ** 2)))
    rms_err = float(np.sqrt(np.mean(err ** 2)))
    seconds = float(a["trace_seconds"])
    fom = 1.0 / (rms_err ** 2 * seconds) if rms_err > 0 and seconds > 0 else float("nan")
    return Point(str(path), a["scene"], float(a["g"]), float(a["albedo"]), a["backend"],
                 a["estimator"], a["weighting"], int(a["photons"]), seconds, rms_dev,
                 rms_err, fom)


def method_table(points: list[Point]) -> list[dict]:
    """One row per (scene, method): median FOM over photon counts and ratio to the scene's best."""
    rows = []
    for scene in sorted({p.scene for p in points}):
        by_method: dict[tuple, list[Point]] = {}
        for p in points:
            if p.scene == scene:
                by_method.setdefault(p.method, []).append(p)
        foms = {m: float(np.median([p.fom for p in ps])) for m, ps in by_method.items()}
        best = max(foms.values())
        for m, ps in sorted(by_method.items()):
            ps = sorted(ps, key=lambda p: p.photons)
            rows.append({
                "scene": scene, "g": ps[0].g, "albedo": ps[0].albedo,
                "backend": m[0], "estimator": m[1], "weighting": m[2],
                "runs": len(ps), "max_photons": ps[-1].photons,
                "fom_median": foms[m], "fom_ratio_to_best": foms[m] / best,
                "rms_err_at_max": ps[-1].rms_err, "rms_dev_at_max": ps[-1].rms_dev,
                "seconds_at_max": ps[-1].seconds,
            })
    return rows


def write_csv(path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def points_as_rows(points: list[Point]) -> list[dict]:
    return [asdict(p) for p in sorted(points, key=lambda p: (p.scene, p.method, p.photons))]


def plot(points: list[Point], path_stem: str) -> list[str]:
    """Log-log error against trace time per scene, with the expected t^(-1/2) slope."""
    plt = pyplot()
    from matplotlib.ticker import NullFormatter

    scenes = sorted({p.scene for p in points})
    fig, axes = plt.subplots(1, len(scenes), figsize=(6.2 * len(scenes), 4.8), squeeze=False)
    for ax, scene in zip(axes[0], scenes):
        methods = sorted({p.method for p in points if p.scene == scene})
        colours = plt.cm.tab10(np.linspace(0, 1, 10))
        for i, m in enumerate(methods):
            ps = sorted((p for p in points if p.scene == scene and p.method == m),
                        key=lambda p: p.seconds)
            t = np.array([p.seconds for p in ps])
            c = colours[i % 10]
            label = f"{m[0]}, {m[1]}, {m[2]}"
            ax.loglog(t, [p.rms_err for p in ps], "-", color=c, label=f"{label}: error bar")
            ax.loglog(t, [p.rms_dev for p in ps], "o", color=c, ms=4)
        allp = [p for p in points if p.scene == scene]
        t_all = np.array([p.seconds for p in allp])
        e_all = np.array([p.rms_err for p in allp])
        tt = np.geomspace(t_all.min(), t_all.max(), 10)
        anchor = np.median(e_all * np.sqrt(t_all))
        ax.loglog(tt, anchor / np.sqrt(tt), "k--", lw=1, label=r"$\propto t^{-1/2}$ (N$^{-1/2}$)")
        p0 = allp[0]
        what = ("shells, fluence vs exact transport" if scene == "point"
                else "absorption moments vs exact")
        ax.set_title(f"{scene} scene, g = {p0.g:g}, albedo = {p0.albedo:g}\nRMS relative error "
                     f"over {what}", fontsize=10)
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("trace time [s]")
        ax.set_ylabel("RMS relative error")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, title="lines: error bars; dots: |sim - exact|", title_fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path_stem)
