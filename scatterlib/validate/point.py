"""Point scene: simulated shell-averaged fluence against the theory curves."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scatterlib.plotting import pyplot, save_figure
from scipy import stats

from scatterlib.theory import (
    fluence_diffusion,
    fluence_exact,
    fluence_grosjean,
    shell_average,
)

# name -> (legend label naming the formula, function(r, albedo, g))
MODELS = {
    "diffusion": (r"classical diffusion $e^{-\sigma_{tr} r}/(4\pi D r)$, $D=1/(3\sigma_t')$",
                  lambda r, a, g: fluence_diffusion(r, a, g)),
    "grosjean_moment": (r"Grosjean, moment $D_G=\frac{2-\alpha+g(1-\alpha)^2}{3(1-\alpha g)}$",
                        lambda r, a, g: fluence_grosjean(r, a, g, "moment")),
    "grosjean_deon": (r"Grosjean, d'Eon $D=\frac{2\sigma_a+\sigma_s'}{3\sigma_t'^2}$",
                      lambda r, a, g: fluence_grosjean(r, a, g, "deon")),
}
EXACT_LABEL = "exact transport (Case / Fourier CF)"
NEAR_MAX = 1.0   # "near the source": shell centre r < 1 mfp
FAR_MIN = 2.0    # "far": shell centre r > 2 mfp


@dataclass
class PointComparison:
    """Shell averages of every curve on one simulation file's grid."""

    path: str
    albedo: float
    g: float
    photons: float
    r: np.ndarray
    r_edges: np.ndarray
    sim: np.ndarray
    sim_err: np.ndarray
    exact: np.ndarray
    models: dict = field(default_factory=dict)   # name -> shell averages

    def rows(self) -> list[dict]:
        """Table rows: each model's and the simulation's error against exact."""
        near = self.r < NEAR_MAX
        far = self.r > FAR_MIN
        out = []
        for name, vals in list(self.models.items()) + [("simulation", self.sim)]:
            rel = vals / self.exact - 1.0
            row = {
                "file": self.path, "g": self.g, "albedo": self.albedo, "model": name,
                "max_abs_rel_err_near": _maxabs(rel[near]),
                "rms_rel_err_near": _rms(rel[near]),
                "max_abs_rel_err_far": _maxabs(rel[far]),
                "rms_rel_err_far": _rms(rel[far]),
                "chi2": np.nan, "dof": 0, "chi2_per_dof": np.nan, "p_value": np.nan,
            }
            if name == "simulation":
                c2, dof = chi2_against_exact(self.sim, self.sim_err, self.exact)
                row.update(chi2=c2, dof=dof, chi2_per_dof=c2 / dof if dof else np.nan,
                           p_value=float(stats.chi2.sf(c2, dof)) if dof else np.nan)
            out.append(row)
        return out


def _maxabs(x):
    return float(np.max(np.abs(x))) if x.size else float("nan")


def _rms(x):
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def chi2_against_exact(sim, err, exact_avg) -> tuple[float, int]:
    """chi^2 = sum ((sim - exact)/err)^2 over bins with err > 0; dof = their number (nothing fitted)."""
    sim = np.asarray(sim, float)
    err = np.asarray(err, float)
    ok = np.isfinite(sim) & np.isfinite(err) & (err > 0)
    z = (sim[ok] - np.asarray(exact_avg, float)[ok]) / err[ok]
    return float(np.sum(z * z)), int(ok.sum())


def compare_point(result, path: str = "") -> PointComparison:
    """Shell-average the exact solution and the approximations on the file's r grid."""
    a = float(result.attrs["albedo"])
    g = float(result.attrs["g"])
    edges = np.asarray(result.axes["r"].edges, float)
    flu = result.tallies["fluence"]
    exact = shell_average(lambda r: fluence_exact(r, a, g), edges)
    models = {name: shell_average(lambda r, f=f: f(r, a, g), edges) for name, (_, f) in MODELS.items()}
    return PointComparison(path, a, g, float(result.attrs.get("photons", np.nan)),
                           np.asarray(result.axes["r"].centres, float), edges,
                           np.asarray(flu.values, float), np.asarray(flu.errors, float),
                           exact, models)


_STYLES = {"exact": "-", "diffusion": "--", "grosjean_moment": "-.", "grosjean_deon": ":"}


def plot_point_group(comps: list[PointComparison], out_base) -> list[str]:
    """Seed Fig. 4.2: 4 pi r^2 phi against r for each albedo at one g, with a deviation panel per albedo."""
    from matplotlib.lines import Line2D

    plt = pyplot()

    comps = sorted(comps, key=lambda c: c.albedo)
    g = comps[0].g
    n = len(comps)
    fig = plt.figure(figsize=(max(9.0, 3.2 * n), 8.5), constrained_layout=True)
    gs = fig.add_gridspec(2, n, height_ratios=[1.6, 1.0])
    top = fig.add_subplot(gs[0, :])
    colors = plt.cm.viridis(np.linspace(0.0, 0.85, n))
    rmin = min(c.r_edges[1] * 0.5 for c in comps)
    rmax = max(c.r_edges[-1] for c in comps)
    rr = np.geomspace(max(rmin, 1e-3), rmax, 300)
    for c, col in zip(comps, colors):
        w = 4 * np.pi * rr**2
        top.plot(rr, w * fluence_exact(rr, c.albedo, c.g), _STYLES["exact"], color=col, lw=1.8)
        for name, (_, f) in MODELS.items():
            if c.g == 0.0 and name == "grosjean_deon":
                continue  # identical to the moment variant at g = 0
            top.plot(rr, w * f(rr, c.albedo, c.g), _STYLES[name], color=col, lw=1.2)
        # shell mean of 4 pi r^2 phi over r: phi_avg V / dr (comparable with the curves)
        wc = (4.0 / 3.0) * np.pi * np.diff(c.r_edges**3) / np.diff(c.r_edges)
        top.errorbar(c.r, wc * c.sim, yerr=2 * wc * c.sim_err, fmt="o", ms=3, color=col,
                     mfc="white", elinewidth=1, capsize=0)
    top.set_xscale("log")
    top.set_yscale("log")
    ylo = min(np.nanmin((4 * np.pi * c.r**2 * c.exact)[c.exact > 0]) for c in comps)
    yhi = max(np.nanmax(4 * np.pi * c.r**2 * c.exact) for c in comps)
    top.set_ylim(max(ylo * 0.5, 1e-8), yhi * 2.0)
    top.set_xlim(rr[0], rr[-1])
    top.set_xlabel("distance from the source r [mfp]")
    top.set_ylabel(r"$4\pi r^2\,\phi(r)$  [dimensionless; $\phi$ in mfp$^{-2}$]")
    top.set_title(f"Isotropic point source in an infinite medium, Henyey-Greenstein g = {g:g}")
    h_alb = [Line2D([], [], color=col, lw=2, label=f"albedo {c.albedo:g}") for c, col in zip(comps, colors)]
    h_mod = [Line2D([], [], color="k", ls=_STYLES["exact"], label=EXACT_LABEL)]
    h_mod += [Line2D([], [], color="k", ls=_STYLES[k], label=lab) for k, (lab, _) in MODELS.items()
              if not (g == 0.0 and k == "grosjean_deon")]
    if g == 0.0:
        h_mod[-1].set_label(h_mod[-1].get_label() + "  (= d'Eon at g = 0)")
    h_mod += [Line2D([], [], color="k", marker="o", mfc="white", ls="none",
                     label=r"simulation (shell mean of $4\pi r^2\phi$, $\pm2\sigma$)")]
    leg1 = top.legend(handles=h_alb, loc="lower left", fontsize=9)
    top.add_artist(leg1)
    top.legend(handles=h_mod, loc="lower center", fontsize=8.5, framealpha=0.9)
    for i, (c, col) in enumerate(zip(comps, colors)):
        ax = fig.add_subplot(gs[1, i])
        band = 2 * c.sim_err / c.exact
        ax.fill_between(c.r, -band, band, color=col, alpha=0.25, step="mid", lw=0,
                        label=r"simulation $\pm2\sigma$")
        ax.plot(c.r, c.sim / c.exact - 1, "o", ms=2.5, color=col, label="simulation")
        for name, vals in c.models.items():
            if c.g == 0.0 and name == "grosjean_deon":
                continue
            ax.plot(c.r, vals / c.exact - 1, _STYLES[name], color="k", lw=1.1)
        ax.axhline(0, color="0.5", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("symlog", linthresh=1e-3, linscale=0.6)
        ax.set_ylim(-1.0, 1.0)
        ax.set_xlabel("r [mfp]")
        if i == 0:
            ax.set_ylabel("(curve − exact) / exact\n(shell averages)")
        ax.set_title(f"albedo {c.albedo:g}", fontsize=10)
        ax.grid(alpha=0.3, which="both")
    return save_figure(fig, out_base)
