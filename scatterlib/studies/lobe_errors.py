"""Statistical uncertainty of fitted lobe parameters against photon count.

From fit files of the same (g, albedo) traced with different photon counts: the
least-squares standard error of each fitted parameter and, where MCMC ran, the half-width
of the 68 % interval ((p84 - p16) / 2), in chosen bins, against photons. A 1/sqrt(N)
estimator halves its error for 4x the photons: the figure draws that slope through the
largest run.
"""

from __future__ import annotations

import numpy as np

from scatterlib.lobes.fitfile import MODELS, FitFile, shape_params
from scatterlib.plotting import pyplot, save_figure


def collect(fit_paths: list[str], bins: list[tuple[int, int]], variant: str = "fixed"):
    """Rows of (photons, model, param, bin, value, lsq_err, mcmc_halfwidth, status).

    Raises:
        ScatterlibError: a file is no readable fit file.
        IndexError: a bin lies outside a file's grid.
    """
    rows = []
    for path in fit_paths:
        ff = FitFile.open(path)
        n = int(ff.source("photons"))
        for model in MODELS:
            if not ff.has(model, variant):
                continue
            status = ff.quantity(model, variant, "status")
            for (i, j) in bins:
                for p in shape_params(model):
                    hw = float("nan")
                    if ff.has_param(model, variant, p, "mcmc_p84"):
                        hi = float(ff.param(model, variant, p, "mcmc_p84")[i, j])
                        lo = float(ff.param(model, variant, p, "mcmc_p16")[i, j])
                        hw = 0.5 * (hi - lo)
                    rows.append({"photons": n, "model": model, "param": p,
                                 "rho": float(ff.rho[i]), "z": float(ff.z[j]), "i_rho": i, "i_z": j,
                                 "value": float(ff.param(model, variant, p)[i, j]),
                                 "lsq_err": float(ff.param(model, variant, p, "err")[i, j]),
                                 "mcmc_halfwidth": hw, "status": int(status[i, j])})
    return rows


def plot(rows: list[dict], path_stem: str) -> list[str]:
    plt = pyplot()

    bins = sorted({(r["i_rho"], r["i_z"]) for r in rows})
    models = [m for m in MODELS if any(r["model"] == m for r in rows)]
    fig, axes = plt.subplots(len(models), len(bins), figsize=(5.2 * len(bins), 3.8 * len(models)),
                             squeeze=False)
    for mi, model in enumerate(models):
        for bi, b in enumerate(bins):
            ax = axes[mi][bi]
            rs = [r for r in rows if r["model"] == model and (r["i_rho"], r["i_z"]) == b]
            for k, p in enumerate(shape_params(model)):
                pts = sorted((r for r in rs if r["param"] == p), key=lambda r: r["photons"])
                n = np.array([r["photons"] for r in pts], float)
                e = np.array([r["lsq_err"] for r in pts])
                ok = np.isfinite(e) & (e > 0)
                if not ok.any():
                    continue
                c = f"C{k}"
                ax.loglog(n[ok], e[ok], "o-", color=c, label=f"{p} (least squares)")
                hw = np.array([r["mcmc_halfwidth"] for r in pts])
                okm = np.isfinite(hw) & (hw > 0)
                if okm.any():
                    ax.loglog(n[okm], hw[okm], "s", mfc="none", color=c, label=f"{p} (emcee 68%/2)")
                last = np.flatnonzero(ok)[-1]
                ax.loglog(n, e[last] * np.sqrt(n[last] / n), ":", color=c, lw=1)
            if rs:
                ax.set_title(f"{model.upper()} ({'spherical Gaussian' if model == 'sg' else 'double exponential'}), "
                             f"bin rho = {rs[0]['rho']:.2f}, z = {rs[0]['z']:.2f} mfp", fontsize=9)
            ax.set_xlabel("photons")
            ax.set_ylabel("1-sigma uncertainty (parameter units)")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7, title=r"dotted: $\propto N^{-1/2}$", title_fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path_stem)
