"""Error against run time for each backend, fluence estimator and weighting.

Inputs are the timed simulation files of one convergence sweep: the point scene, whose exact
shell-averaged fluence is known (scatterlib.theory), and the pencil scene, whose absorption
moments are exact (scatterlib.moments). Each method (backend, estimator, weighting) is traced
at one or more photon counts, each count repeated with independent random streams (the
file's ``chunk`` attribute numbers the repeat).

For every file (:class:`Point`):

- ``rms_dev``: RMS over the reference quantities (point: shells; pencil: the four moments) of
  the realised relative deviation (simulation - exact) / exact;
- ``rms_err``: RMS of the estimated relative standard error, err / exact (what the file's
  error bars promise; rms_dev should scatter around it);
- ``fom``: figure of merit 1 / (rms_err^2 * trace_seconds), independent of the photon count
  for a 1/sqrt(N) estimator whose time grows as N: the larger, the sooner a method reaches a
  given accuracy.

Summaries:

- :func:`method_table`: per scene, every method at the scene's table photon count (the
  largest count at which every method of the scene has runs): median FOM with its range over
  the repeats, the rank, and whether the rank against the next method is *resolved*: the two
  methods' FOM ranges are disjoint, and disjoint ranges would be unlikely (probability
  ``p_if_equal`` <= :data:`RESOLVED_P`) if the two methods were equally fast. Under that
  hypothesis the 2n FOM values of two methods with n repeats each are exchangeable, so each
  of the C(2n, n) ways of splitting them is equally likely and disjoint ranges (either way
  round) have probability 2 / C(2n, n): 0.33 for 2 repeats, 0.10 for 3, 0.029 for 4.
- :func:`law_table`: for every method traced at several photon counts, the medians and
  ranges of trace time and error at each count, and the local exponents
  d ln(t) / d ln(N) (1 for a cost proportional to the photons) and d ln(rms_err) / d ln(t)
  (-1/2 for the Monte-Carlo law);
- :func:`law_exponents`: the same exponents fitted over all counts, once per repeat, so that
  their spread is known.
"""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass

import numpy as np

from scatterlib.moments import exact_moments
from scatterlib.plotting import pyplot, save_figure

MOMENTS = ("mean_z", "mean_z2", "mean_rho2", "mean_r2")

# A ranking is stated as resolved only where disjoint FOM ranges would arise by chance with at
# most this probability if the two methods were equally fast (module docstring).
RESOLVED_P = 0.1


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
    repeat: int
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


def figure_of_merit(rms_err: float, seconds: float) -> float:
    """1 / (rms_err^2 * seconds); NaN where either is not positive."""
    return 1.0 / (rms_err ** 2 * seconds) if rms_err > 0 and seconds > 0 else float("nan")


def study_point(path: str, result) -> Point:
    a = result.attrs
    dev, err = relative_errors(result)
    rms_dev = float(np.sqrt(np.mean(dev ** 2)))
    rms_err = float(np.sqrt(np.mean(err ** 2)))
    seconds = float(a["trace_seconds"])
    return Point(str(path), a["scene"], float(a["g"]), float(a["albedo"]), a["backend"],
                 a["estimator"], a["weighting"], int(a["photons"]), int(a["chunk"]), seconds,
                 rms_dev, rms_err, figure_of_merit(rms_err, seconds))


def _runs(points: list[Point]) -> dict[tuple, list[Point]]:
    """Points by (scene, method, photons), repeats in repeat order."""
    runs: dict[tuple, list[Point]] = {}
    for p in points:
        runs.setdefault((p.scene, p.method, p.photons), []).append(p)
    return {k: sorted(v, key=lambda p: p.repeat) for k, v in sorted(runs.items())}


def table_photons(points: list[Point], scene: str) -> int:
    """The largest photon count at which every method of `scene` has runs.

    Raises:
        ValueError: no photon count is shared by all the scene's methods.
    """
    counts = {}
    for p in points:
        if p.scene == scene:
            counts.setdefault(p.method, set()).add(p.photons)
    common = set.intersection(*counts.values()) if counts else set()
    if not common:
        raise ValueError(f"the {scene} scene's methods share no photon count: nothing to rank")
    return max(common)


def p_if_equal(n1: int, n2: int) -> float:
    """Probability of disjoint ranges (either way round) of n1 and n2 exchangeable values."""
    return min(1.0, 2.0 / math.comb(n1 + n2, n1))


def _spread(values) -> tuple[float, float, float]:
    v = np.asarray(values, dtype=float)
    return float(np.median(v)), float(v.min()), float(v.max())


def method_table(points: list[Point]) -> list[dict]:
    """One row per (scene, method) at the scene's table photon count, best FOM first.

    Columns: the method, photons and repeats; medians of time, error and deviation; the FOM's
    median, min and max over the repeats and its median's ratio to the scene's best; rank
    (1 = largest median FOM); ``resolved_vs_next`` ("yes"/"no"; empty in the last row) with
    ``p_if_equal`` (see the module docstring).
    """
    rows = []
    runs = _runs(points)
    for scene in sorted({p.scene for p in points}):
        n = table_photons(points, scene)
        here = [(m, ps) for (s, m, count), ps in runs.items() if s == scene and count == n]
        stats = []
        for m, ps in here:
            fom = _spread([p.fom for p in ps])
            stats.append((fom[0], m, ps, fom))
        stats.sort(key=lambda s: -s[0])
        best = stats[0][0]
        for rank, (_, m, ps, fom) in enumerate(stats, 1):
            row = {
                "scene": scene, "g": ps[0].g, "albedo": ps[0].albedo,
                "backend": m[0], "estimator": m[1], "weighting": m[2],
                "photons": n, "repeats": len(ps),
                "seconds_median": _spread([p.seconds for p in ps])[0],
                "rms_err_median": _spread([p.rms_err for p in ps])[0],
                "rms_dev_median": _spread([p.rms_dev for p in ps])[0],
                "fom_median": fom[0], "fom_min": fom[1], "fom_max": fom[2],
                "fom_ratio_to_best": fom[0] / best, "rank": rank,
                "resolved_vs_next": "", "p_if_equal": "",
            }
            if rank < len(stats):
                nxt = stats[rank]
                p = p_if_equal(len(ps), len(nxt[2]))
                disjoint = fom[1] > nxt[3][2]
                row["resolved_vs_next"] = "yes" if disjoint and p <= RESOLVED_P else "no"
                row["p_if_equal"] = p
            rows.append(row)
    return rows


def _law_runs(points: list[Point]) -> dict[tuple, list[tuple[int, list[Point]]]]:
    """(scene, method) -> [(photons, repeats)], for methods traced at several photon counts."""
    law: dict[tuple, list] = {}
    for (scene, m, n), ps in _runs(points).items():
        law.setdefault((scene, m), []).append((n, ps))
    return {k: v for k, v in law.items() if len(v) > 1}


LAW_COLUMNS = ("scene", "backend", "estimator", "weighting", "photons", "repeats",
               "seconds_median", "seconds_min", "seconds_max", "rms_err_median", "rms_err_min",
               "rms_err_max", "rms_dev_median", "fom_median", "fom_min", "fom_max",
               "time_exponent", "error_exponent")


def law_table(points: list[Point]) -> list[dict]:
    """One row per (scene, method, photons) of every method traced at several photon counts.

    Medians and ranges over the repeats of time, error and FOM; the local exponents between
    this photon count and the previous one (from the medians; empty in a method's first row):
    ``time_exponent`` = d ln(t) / d ln(N) and ``error_exponent`` = d ln(rms_err) / d ln(t).
    """
    rows = []
    for (scene, m), series in _law_runs(points).items():
        prev = None
        for n, ps in series:
            t = _spread([p.seconds for p in ps])
            e = _spread([p.rms_err for p in ps])
            f = _spread([p.fom for p in ps])
            row = {
                "scene": scene, "backend": m[0], "estimator": m[1], "weighting": m[2],
                "photons": n, "repeats": len(ps),
                "seconds_median": t[0], "seconds_min": t[1], "seconds_max": t[2],
                "rms_err_median": e[0], "rms_err_min": e[1], "rms_err_max": e[2],
                "rms_dev_median": _spread([p.rms_dev for p in ps])[0],
                "fom_median": f[0], "fom_min": f[1], "fom_max": f[2],
                "time_exponent": "", "error_exponent": "",
            }
            if prev is not None:
                n0, t0, e0 = prev
                row["time_exponent"] = math.log(t[0] / t0) / math.log(n / n0)
                row["error_exponent"] = (math.log(e[0] / e0) / math.log(t[0] / t0)
                                         if t[0] != t0 else float("nan"))
            prev = (n, t[0], e[0])
            rows.append(row)
    return rows


def _slope(x, y) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def law_exponents(points: list[Point]) -> dict[tuple, dict[str, tuple[float, float, float]]]:
    """(scene, method) -> {"time": .., "error": ..}: least-squares slopes of ln(t) on ln(N)
    and of ln(rms_err) on ln(t) over all photon counts, one fit per repeat index; each as
    (median, min, max) over the repeats present at every count."""
    out = {}
    for key, series in _law_runs(points).items():
        common = set.intersection(*({p.repeat for p in ps} for _, ps in series))
        fits = {"time": [], "error": []}
        for r in sorted(common):
            chosen = [next(p for p in ps if p.repeat == r) for _, ps in series]
            n = [p.photons for p in chosen]
            t = [p.seconds for p in chosen]
            fits["time"].append(_slope(n, t))
            fits["error"].append(_slope(t, [p.rms_err for p in chosen]))
        if common:
            out[key] = {k: _spread(v) for k, v in fits.items()}
    return out


def write_csv(path, rows: list[dict], columns=None) -> None:
    """Rows as CSV, floats with 6 significant digits; `columns` name the header when there
    are no rows (default: the first row's keys)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns or rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def points_as_rows(points: list[Point]) -> list[dict]:
    return [asdict(p) for p in sorted(points, key=lambda p: (p.scene, p.method, p.photons,
                                                             p.repeat))]


def _label(m) -> str:
    return f"{m[0]}, {m[1]}, {m[2]}"


def _bars(values, centre):
    """Asymmetric error-bar lengths (below, above) from a centre to the min and max."""
    v = np.asarray(values, dtype=float)
    return [[centre - v.min()], [v.max() - centre]]


def _decade_limits(ax, axis: str, values) -> None:
    """Log axis limits at whole decades around `values`, so that labelled major ticks show;
    minor ticks unlabelled."""
    from matplotlib.ticker import NullFormatter

    v = np.asarray([x for x in values if x > 0], dtype=float)
    lo, hi = 10.0 ** np.floor(np.log10(v.min())), 10.0 ** np.ceil(np.log10(v.max()))
    if hi <= lo:
        hi = lo * 10
    (ax.set_xlim if axis == "x" else ax.set_ylim)(lo, hi)
    getattr(ax, f"{axis}axis").set_minor_formatter(NullFormatter())


def plot(points: list[Point], path_stem: str) -> list[str]:
    """Top: error against trace time per scene (law methods over photon counts, every method
    at the table count), medians with min-max bars, and the t^(-1/2) law. Bottom: the FOM of
    every method at the table count, median with min-max bars, best first."""
    plt = pyplot()
    from matplotlib.lines import Line2D

    scenes = sorted({p.scene for p in points})
    runs = _runs(points)
    law = _law_runs(points)
    exps = law_exponents(points)
    table = method_table(points)
    methods = sorted({p.method for p in points})
    colours = dict(zip(methods, plt.cm.tab10(np.arange(len(methods)) % 10)))
    markers = {m: "osD^vP*Xhp<>"[i % 12] for i, m in enumerate(methods)}
    fig, axes = plt.subplots(2, len(scenes), figsize=(6.6 * len(scenes), 10.4), squeeze=False,
                             gridspec_kw={"height_ratios": [1.25, 1]})
    for col, scene in enumerate(scenes):
        ax = axes[0, col]
        n_tab = table_photons(points, scene)
        anchor_t, anchor_e = [], []
        for (s, m), series in law.items():
            if s != scene:
                continue
            c = colours[m]
            t_med = [_spread([p.seconds for p in ps])[0] for _, ps in series]
            e_med = [_spread([p.rms_err for p in ps])[0] for _, ps in series]
            ex = exps.get((s, m), {}).get("error")
            slope = (f"\n    d ln(err)/d ln(t) = {ex[0]:.3f} [{ex[1]:.3f}, {ex[2]:.3f}] over "
                     "repeats" if ex else "")
            ax.plot(t_med, e_med, "-", color=c, lw=1.2,
                    label=f"{_label(m)}: N = {series[0][0]:,}..{series[-1][0]:,}{slope}")
            for (n, ps), tm, em in zip(series, t_med, e_med):
                ax.errorbar([tm], [em], xerr=_bars([p.seconds for p in ps], tm),
                            yerr=_bars([p.rms_err for p in ps], em), fmt=markers[m], color=c,
                            ms=4, capsize=2, lw=0.8)
                ax.plot([p.seconds for p in ps], [p.rms_dev for p in ps], markers[m], mfc="none",
                        color=c, ms=5, alpha=0.6)
            anchor_t += [p.seconds for _, ps in series for p in ps]
            anchor_e += [p.rms_err for _, ps in series for p in ps]
        for (s, m, n), ps in runs.items():
            if s != scene or n != n_tab or (s, m) in law:
                continue
            c = colours[m]
            tm = _spread([p.seconds for p in ps])[0]
            em = _spread([p.rms_err for p in ps])[0]
            ax.errorbar([tm], [em], xerr=_bars([p.seconds for p in ps], tm),
                        yerr=_bars([p.rms_err for p in ps], em), fmt=markers[m], color=c, ms=5,
                        capsize=2, lw=0.8, label=f"{_label(m)}: N = {n:,}")
            ax.plot([p.seconds for p in ps], [p.rms_dev for p in ps], markers[m], mfc="none",
                    color=c, ms=5, alpha=0.6)
        allp = [p for p in points if p.scene == scene]
        if not anchor_t:  # no law method: anchor the line on every run
            anchor_t = [p.seconds for p in allp]
            anchor_e = [p.rms_err for p in allp]
        t_all = np.array([p.seconds for p in allp])
        tt = np.geomspace(t_all.min() / 2, t_all.max() * 2, 10)
        k = np.median(np.array(anchor_e) * np.sqrt(anchor_t))
        ax.plot(tt, k / np.sqrt(tt), "k--", lw=1, label=r"$\propto t^{-1/2}$ through the law runs")
        ax.set_xscale("log")
        ax.set_yscale("log")
        p0 = allp[0]
        what = ("shell fluence vs exact transport" if scene == "point"
                else "absorption moments vs exact")
        ax.set_title(f"{scene} scene, g = {p0.g:g}, albedo = {p0.albedo:g}\nRMS relative error "
                     f"over the {what}", fontsize=10)
        _decade_limits(ax, "x", t_all)
        _decade_limits(ax, "y", [p.rms_err for p in allp] + [p.rms_dev for p in allp])
        ax.set_xlabel("trace time t [s] (median, bars: min-max over repeats)")
        ax.set_ylabel("RMS relative error (dimensionless)")
        ax.grid(True, which="both", alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()
        handles.append(Line2D([], [], marker="o", mfc="none", color="grey", ls=""))
        labels.append("open: realised RMS |sim - exact| / exact, each repeat")
        # the law runs from upper left to lower right: the upper right stays empty
        ax.legend(handles, labels, fontsize=6.5, loc="upper right",
                  title="filled: RMS error bar (median, min-max)", title_fontsize=7)

        ax = axes[1, col]
        rows = [r for r in table if r["scene"] == scene]
        y = np.arange(len(rows))[::-1]
        for yi, r in zip(y, rows):
            m = (r["backend"], r["estimator"], r["weighting"])
            ax.errorbar([r["fom_median"]], [yi], xerr=[[r["fom_median"] - r["fom_min"]],
                                                       [r["fom_max"] - r["fom_median"]]],
                        fmt=markers[m], color=colours[m], ms=5, capsize=3)
            if r["resolved_vs_next"]:
                mark = ">" if r["resolved_vs_next"] == "yes" else "~"
                ax.annotate(mark, (1.01, yi - 0.5), xycoords=("axes fraction", "data"),
                            fontsize=9, va="center")
        ax.set_yticks(y)
        ax.set_yticklabels([f"{r['rank']}. {r['backend']}, {r['estimator']}, {r['weighting']}"
                            for r in rows], fontsize=7)
        ax.set_xscale("log")
        _decade_limits(ax, "x", [r["fom_min"] for r in rows] + [r["fom_max"] for r in rows])
        ax.set_ylim(-0.7, len(rows) - 0.3)
        ax.set_xlabel(r"figure of merit $1/(\mathrm{rms\_err}^2\, t)$ [1/s] "
                      "(median, bars: min-max)")
        ax.set_title(f"N = {n_tab:,} photons, {rows[0]['repeats']} repeats; right margin: "
                     f"'>' ranking vs next resolved (p <= {RESOLVED_P:g}), '~' not", fontsize=9)
        ax.grid(True, which="both", axis="x", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path_stem)
