"""Figures of the lobe fits (the master's report's Figs. 4.5, 4.6, 4.8, 4.9, 4.10 and diagnostics).

Every figure is written as PNG and PDF. Figures plot what the fit file holds (read through
:class:`scatterlib.lobes.fitfile.FitFile`); the one exception, the corner plot, needs the
chains themselves, which the file does not keep: it fits its bin again with
:func:`scatterlib.lobes.pipeline.refit_bin`, the same function and settings (read back from
the file) as ``scatterlib fit``, so its chain is the one the file summarises.

Data in the phi = 0 plane are the phi bins nearest to phi = 0 (the "phi = 0" side,
theta_s = theta) and to phi = pi (theta_s = -theta): on the centred phi grid the one bin
centred there, on the legacy grid (phi = 0 an edge) the two bins beside it; models are shown
as their averages over the same bins, exactly what the fit compared.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from scatterlib.plotting import pyplot, save_figure

from . import forward as F
from .data import AngularGrid
from . import flags as FL
from .fitfile import FitFile, fit_key, fitted_params

BLUE, ORANGE, GREEN = "tab:blue", "tab:orange", "tab:green"


def _nearest(arr, v):
    return int(np.argmin(np.abs(np.asarray(arr) - v)))


@dataclass
class FigureBins:
    lobes: list  # bins of the lobe maps (Figs. 4.5 / 4.10)
    profiles: list  # three bins of Fig. 4.8
    flatten: tuple  # Fig. 4.6 bin
    corner: tuple

    def all_bins(self):
        out = list(dict.fromkeys(list(self.lobes) + list(self.profiles) + [self.flatten, self.corner]))
        return tuple(out)


def figure_bins(rho, z) -> FigureBins:
    """Bins shown in the figures: lobes every ~0.75 mfp, the master's report's Fig. 4.8 and 4.6 locations."""
    rho, z = np.asarray(rho), np.asarray(z)
    rs = sorted({_nearest(rho, r) for r in np.arange(rho.min(), rho.max() + 1e-9, 0.7)} | {len(rho) - 1})
    zs = sorted({_nearest(z, v) for v in np.arange(z.min(), z.max() + 1e-9, 0.75)} | {len(z) - 1})
    lobes = [(i, j) for i in rs for j in zs]
    profiles = [(_nearest(rho, 0.0), _nearest(z, 2.9)), (_nearest(rho, 1.5), _nearest(z, -1.1)),
                (_nearest(rho, 1.5), _nearest(z, 2.9))]
    flatten = (_nearest(rho, 0.075), _nearest(z, 0.0))
    corner = (_nearest(rho, 0.5), _nearest(z, 0.5))
    return FigureBins(lobes, profiles, flatten, corner)


def _save(fig, outdir, name, paths):
    paths.extend(save_figure(fig, os.path.join(outdir, name)))


def plane_bins(grid: AngularGrid) -> tuple[list, list]:
    """(bins at phi = 0, bins at phi = pi): the one bin centred there, or the two beside it
    when the angle is an edge (phi = 0 on the legacy grid)."""
    pc = grid.phi_centre
    d0 = np.abs(np.angle(np.exp(1j * pc)))
    dpi = np.abs(np.angle(np.exp(1j * (pc - np.pi))))
    return (np.flatnonzero(d0 <= d0.min() + 1e-9).tolist(),
            np.flatnonzero(dpi <= dpi.min() + 1e-9).tolist())


class _Ctx:
    """Simulation + fits, with helpers to evaluate the fitted models in any bin."""

    def __init__(self, sim_path, fit_path):
        from .pipeline import FitSettings, read_simulation

        self.fits = FitFile.open(fit_path)
        self.sim = read_simulation(sim_path, self.fits.light)
        self.single = None  # the once-scattered radiance, drawn apart when it was not fitted
        if self.fits.light == "multiple":
            from scatterlib.io import read_result

            t = read_result(sim_path).tallies.get("radiance_single")
            self.single = None if t is None else np.asarray(t.values, float)
        self.settings = FitSettings.from_attrs(self.fits.settings)
        self.grid = AngularGrid(self.sim.theta_edges, self.sim.phi_edges, self.settings.n_sub)
        self.k0, self.kpi = plane_bins(self.grid)

    def has(self, model, variant):
        return self.fits.has(model, variant)

    def model_grid(self, model, variant, i, j):
        """Bin-averaged model on the full (theta, phi) grid (unscaled), or None."""
        if not self.has(model, variant):
            return None
        x, tp = self.fits.fitted_vector(model, variant, i, j)
        if not np.all(np.isfinite(x)):
            return None
        spec = F.ModelSpec(model, variant)
        geom = F.Geometry(self.grid, tp if variant == "fixed" else None)
        return self.grid.unfold(F.predict(spec, x[None], geom)[0])

    def plane(self, arr):
        """(theta_s, values) in the phi = 0 plane from a (theta, phi) array; theta_s in (-pi, pi)."""
        tc = self.grid.theta_centre
        a0 = np.mean(arr[:, self.k0], axis=1)
        api = np.mean(arr[:, self.kpi], axis=1)
        th = np.concatenate([-tc[::-1], tc])
        return th, np.concatenate([api[::-1], a0])


LABEL = {"sg": ("SG", ORANGE), "de": ("DE", GREEN)}
SIM_LABEL = {"multiple": "simulation (scattered twice or more)", "total": "simulation (all scattered)"}


def _models(ctx, variant="fixed"):
    """(model, label, colour) of each model fitted with the ``variant`` axis."""
    return [(m, *LABEL[m]) for m in LABEL if ctx.has(m, variant)]


def fig_lobes(ctx, bins, outdir, paths, variant="fixed"):
    """The master's report's Figs. 4.5 / 4.10: lobes in the phi = 0 plane at their (rho, z) positions."""
    import matplotlib.pyplot as plt

    rho, z = ctx.sim.rho, ctx.sim.z
    fig, axes = plt.subplots(1, 2, figsize=(11, 7), sharey=True)
    size = 0.3
    for ax, power, title in ((axes[0], 1.0, "(a) true shape, each lobe scaled"),
                             (axes[1], 0.25, r"(b) $L^{1/4}$, each lobe scaled")):
        labelled = set()
        for (i, j) in bins:
            L = ctx.sim.radiance[i, j]
            if not np.any(L > 0):
                continue
            curves = [("simulation", BLUE, L)]
            for model, lab, c in _models(ctx, variant):
                m = ctx.model_grid(model, variant, i, j)
                if m is not None:
                    curves.append((lab, c, m))
            th, v = ctx.plane(L)
            k = size / max(np.max(v) ** power, 1e-300)
            for lab, c, arr in curves:
                th, v = ctx.plane(arr)
                r = k * np.clip(v, 0, None) ** power
                xs = np.concatenate([rho[i] + r * np.sin(th), [rho[i] + r[0] * np.sin(th[0])]])
                ys = np.concatenate([z[j] + r * np.cos(th), [z[j] + r[0] * np.cos(th[0])]])
                ax.plot(xs, ys, color=c, lw=1.2 if lab == "simulation" else 1.0,
                        ls="-" if lab == "simulation" else "--", label=None if lab in labelled else lab)
                labelled.add(lab)
            ax.plot(rho[i], z[j], "k.", ms=3)
        ax.annotate("", xy=(0, 0.4), xytext=(0, -0.6),
                    arrowprops=dict(arrowstyle="-|>", color="darkorange", lw=2))
        ax.set_title(title)
        ax.set_xlabel(r"$\rho$ (mfp)  [lobe: $\phi=0$ to the right, $\phi=\pi$ to the left]")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("z (mfp)")
    axes[0].legend(loc="lower right", fontsize=8, title=f"axis: {variant}")
    fig.suptitle(r"Radiance lobes in the $\phi=0$ plane (beam: orange arrow, along +z from the origin); "
                 + {"multiple": "light scattered twice or more"}.get(ctx.fits.light, "all scattered light"))
    _save(fig, outdir, f"lobes_{variant}", paths)


def fig_profiles(ctx, bins, outdir, paths):
    """The master's report's Fig. 4.8: log L against theta and against 1 - cos(theta - theta0)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(bins), 2, figsize=(10, 3.2 * len(bins)))
    axes = np.atleast_2d(axes)
    for row, (i, j) in enumerate(bins):
        L, E = ctx.sim.radiance[i, j], ctx.sim.radiance_err[i, j]
        th, v = ctx.plane(L)
        _, e = ctx.plane(E)
        theta0 = th[np.argmax(v)]
        pos = v > 0
        for col in range(2):
            ax = axes[row, col]
            xd = th if col == 0 else 1 - np.cos(th - theta0)
            ax.errorbar(xd[pos], v[pos], yerr=np.minimum(e[pos], 0.999 * v[pos]), fmt=".", ms=3,
                        color=BLUE, label=SIM_LABEL.get(ctx.fits.light, "simulation"), elinewidth=0.6)
            if ctx.single is not None:  # the ridge at phi = 0 (bin k0 only), not fitted
                s1 = np.zeros_like(v)
                s1[len(v) // 2:] = np.mean(ctx.single[i, j][:, ctx.k0], axis=1)
                on = s1 > 0
                ax.plot(xd[on], s1[on], ls="none", marker="d", ms=3, color="grey",
                        label=r"once scattered ($\phi=0$ ridge, not fitted)")
            for variant, ls in (("fixed", "-"), ("free", ":")):
                for model, lab, c in _models(ctx, variant):
                    m = ctx.model_grid(model, variant, i, j)
                    if m is None:
                        continue
                    _, mv = ctx.plane(m)
                    order = np.argsort(xd)
                    if col == 1:  # two branches (either side of theta0): plot as points
                        ax.plot(xd, mv, ls="none", marker="x" if variant == "fixed" else "+", ms=3, color=c,
                                label=f"{lab} ({variant} axis)")
                    else:
                        ax.plot(xd[order], mv[order], ls=ls, color=c, label=f"{lab} ({variant} axis)")
            ax.set_yscale("log")
            if np.any(pos):  # the SG tails fall by 1e100: show the data's range (and the ridge's)
                top = np.max(v[pos]) if ctx.single is None else max(np.max(v[pos]), np.max(ctx.single[i, j]))
                ax.set_ylim(np.min(v[pos]) / 30, top * 3)
            ax.set_ylabel(r"L (mfp$^{-2}$ sr$^{-1}$)")
            ax.set_xlabel(r"$\theta_s$ (rad; $\phi=\pi$ side negative)" if col == 0 else r"$1-\cos(\theta_s-\theta_0)$")
            ax.grid(alpha=0.3)
            ax.set_title(rf"$\rho$ = {ctx.sim.rho[i]:.2f}, z = {ctx.sim.z[j]:.2f} mfp" +
                         (rf", $\theta_0$ = {theta0:.2f}" if col == 1 else ""), fontsize=9)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(r"Lobes in the $\phi=0$ plane on a log scale (the master's report's Fig. 4.8); zero-count bins not shown")
    fig.tight_layout()
    _save(fig, outdir, "profiles", paths)


def _pmap(ax, ctx, arr, label, cmap="viridis", robust=True, log=False, diverging=False, arrows=None):
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, TwoSlopeNorm

    re, ze = ctx.sim.rho_edges, ctx.sim.z_edges
    a = np.array(arr, float).T
    fin = np.isfinite(a)
    norm = None
    if log:
        fin &= a > 0
    if np.any(fin):
        lo, hi = (np.percentile(a[fin], [2, 98]) if robust else (a[fin].min(), a[fin].max()))
        if log:
            norm = LogNorm(max(lo, 1e-300), max(hi, lo * 1.0001))
        elif diverging:
            lim = max(abs(lo), abs(hi), 1e-12)
            norm = TwoSlopeNorm(0, -lim, lim)
        else:
            norm = plt.Normalize(lo, hi if hi > lo else lo + 1e-12)
    pm = ax.pcolormesh(re, ze, np.where(fin, a, np.nan), cmap=cmap, norm=norm, shading="flat")
    plt.colorbar(pm, ax=ax, label=label, shrink=0.85)
    if arrows is not None:
        rr, zz = np.meshgrid(ctx.sim.rho, ctx.sim.z)
        t = np.array(arrows, float).T
        ax.quiver(rr, zz, np.sin(t), np.cos(t), color="w", scale=30, width=0.004, pivot="mid")
    ax.annotate("", xy=(0, 0.4), xytext=(0, -0.6), arrowprops=dict(arrowstyle="-|>", color="darkorange", lw=2))
    ax.set_xlabel(r"$\rho$ (mfp)")
    ax.set_ylabel("z (mfp)")
    ax.set_aspect("equal")


def fig_params(ctx, outdir, paths, variant="fixed"):
    """The master's report's Fig. 4.9: parameter maps with their least-squares uncertainty maps."""
    import matplotlib.pyplot as plt

    ff = ctx.fits
    for model in LABEL:
        if not ctx.has(model, variant):
            continue
        if model == "sg":
            panels = [("log_mu", r"$\log\mu$ (ln mfp$^{-2}$sr$^{-1}$)", False), ("lambda", r"$\lambda$", True),
                      ("theta_p", r"$\theta_p$ (rad)", False)]
        else:
            panels = [("log_a", r"$\log a$ (ln mfp$^{-2}$sr$^{-1}$)", False), ("beta", r"$\beta$", False),
                      ("gamma", r"$\gamma$", False), ("log_m", r"$\log M$ (peak)", False),
                      ("kappa", r"$\kappa=-\beta\gamma$", False), ("theta_p", r"$\theta_p$ (rad)", False)]
        n = len(panels)
        fig, axes = plt.subplots(2, n, figsize=(3.3 * n, 9))
        for c, (name, label, log) in enumerate(panels):
            v = ff.param(model, variant, name)
            arrows = ff.param(model, variant, "theta_p") if name == "theta_p" else None
            _pmap(axes[0, c], ctx, v, label, log=log, arrows=arrows)
            axes[0, c].set_title(f"{model.upper()} {name}", fontsize=9)
            ev = ff.param(model, variant, name, "err")
            if name == "theta_p" and variant == "fixed":
                axes[1, c].set_axis_off()
                axes[1, c].text(0.5, 0.5, "fixed axis\n(no fit error)", ha="center", transform=axes[1, c].transAxes)
                continue
            _pmap(axes[1, c], ctx, ev, "1-sigma (LSQ)", cmap="magma", log=True)
            axes[1, c].set_title(f"uncertainty of {name}", fontsize=9)
        fig.suptitle(f"{model.upper()} parameters ({variant} axis), least squares; top: values, bottom: errors "
                     "(colour range 2-98 %)")
        fig.tight_layout()
        _save(fig, outdir, f"params_{fit_key(model, variant)}", paths)


def fig_chi2(ctx, outdir, paths, variant="fixed"):
    """Reduced chi^2 of SG and DE, and their ratio (where each model wins)."""
    import matplotlib.pyplot as plt

    if not (ctx.has("sg", variant) and ctx.has("de", variant)):
        return
    ca, cb = (ctx.fits.quantity(m, variant, "chi2_red") for m in ("sg", "de"))
    fig, axes = plt.subplots(1, 3, figsize=(12, 6))
    _pmap(axes[0], ctx, ca, r"$\chi^2_\nu$ SG", log=True, robust=False, cmap="magma")
    _pmap(axes[1], ctx, cb, r"$\chi^2_\nu$ DE", log=True, robust=False, cmap="magma")
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.log10(ca / cb)
    _pmap(axes[2], ctx, r, r"$\log_{10}(\chi^2_{\nu,SG}/\chi^2_{\nu,DE})$ (>0: DE better)", cmap="RdBu_r",
          robust=False, diverging=True)
    for ax, t in zip(axes, ("SG", "DE", "SG vs DE")):
        ax.set_title(t)
    fin = np.isfinite(r)
    fig.suptitle(f"Reduced chi^2 ({variant} axis): DE better in {int(np.sum(r[fin] > 0))} of {int(fin.sum())} bins")
    fig.tight_layout()
    _save(fig, outdir, f"chi2_sg_vs_de_{variant}", paths)


def mcmc_ran(ff, model, variant) -> np.ndarray:
    """(rho, z) mask of the bins where emcee ran for one fit (converged or not, not failed)."""
    if not ff.has(model, variant):
        return np.zeros((len(ff.rho), len(ff.z)), bool)
    ok = np.asarray(ff.quantity(model, variant, "mcmc_converged")) >= 0
    for p in fitted_params(model, variant):
        for stat in ("mcmc_p16", "mcmc_p84"):
            ok &= np.isfinite(ff.param(model, variant, p, stat))
    return ok


def _mcmc_points(ax, ctx, ran, vals, label, cmap, norm, bad):
    """Squares at the centres of the bins ``ran`` coloured by ``vals``, an x where ``bad``."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    re, ze = ctx.sim.rho_edges, ctx.sim.z_edges
    ii, jj = np.nonzero(ran)
    sc = ax.scatter(ctx.sim.rho[ii], ctx.sim.z[jj], c=vals[ii, jj], cmap=cmap, norm=norm, marker="s", s=42,
                    edgecolors="0.3", linewidths=0.4)
    bi, bj = np.nonzero(ran & bad)
    if bi.size:
        ax.scatter(ctx.sim.rho[bi], ctx.sim.z[bj], marker="x", s=42, c="k", linewidths=1.2,
                   label="not converged")
    cb = plt.colorbar(sc, ax=ax, label=label, shrink=0.85)
    if norm is not None:  # five ticks spread evenly over the range, as plain numbers told apart
        ticks = (np.geomspace if isinstance(norm, LogNorm) else np.linspace)(norm.vmin, norm.vmax, 5)
        for digits in range(2, 6):
            labels = [f"{t:.{digits}g}" for t in ticks]
            if len(set(labels)) == len(labels):
                break
        cb.set_ticks(ticks)
        cb.set_ticklabels(labels)
        cb.ax.minorticks_off()
    ax.set_xlim(re[0], re[-1])
    ax.set_ylim(ze[0], ze[-1])
    ax.set_facecolor("0.93")
    ax.set_xlabel(r"$\rho$ (mfp)")
    ax.set_ylabel("z (mfp)")
    ax.set_aspect("equal")


def fig_mcmc(ctx, outdir, paths, variant="fixed"):
    """MCMC uncertainties over (rho, z): per model and fitted parameter, the posterior
    half-width (p84 - p16) / 2 at the bins where emcee ran, and its ratio to the least-squares
    (Jacobian) 1-sigma error; chains that did not converge are marked with an x.

    Written as ``mcmc_<variant>`` only when the fit file holds MCMC results for ``variant``.
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    ff = ctx.fits
    models = [(m, mcmc_ran(ff, m, variant)) for m in LABEL]
    models = [(m, ran) for m, ran in models if ran.any()]
    if not models:
        return
    ncol = max(len(fitted_params(m, variant)) for m, _ in models)
    fig, axes = plt.subplots(2 * len(models), ncol, figsize=(3.4 * ncol, 4.2 * 2 * len(models)), squeeze=False)
    for r, (model, ran) in enumerate(models):
        conv = np.asarray(ff.quantity(model, variant, "mcmc_converged"))
        status = np.nan_to_num(ff.quantity(model, variant, "status")).astype(np.int64)
        bad = (conv == 0) | ((status & FL.MCMC_NOT_CONVERGED) != 0)
        names = fitted_params(model, variant)
        for c in range(len(names), ncol):
            axes[2 * r, c].set_axis_off()
            axes[2 * r + 1, c].set_axis_off()
        for c, name in enumerate(names):
            with np.errstate(invalid="ignore", divide="ignore"):
                half = 0.5 * (ff.param(model, variant, name, "mcmc_p84") - ff.param(model, variant, name, "mcmc_p16"))
                ratio = half / ff.param(model, variant, name, "err")
            h = half[ran]
            pos = h[np.isfinite(h) & (h > 0)]
            hn = None
            if pos.size:  # log scale over a wide range, linear over a narrow one
                lo, hi = pos.min(), pos.max()
                if hi < 1.02 * lo:  # one bin, or all alike: +-10 % around them, not a sliver
                    lo, hi = 0.9 * lo, 1.1 * hi
                hn = LogNorm(lo, hi) if hi > 3 * lo else plt.Normalize(lo, hi)
            _mcmc_points(axes[2 * r, c], ctx, ran, half, "MCMC half-width", "magma", hn, bad)
            axes[2 * r, c].set_title(f"{model.upper()} {name}: (p84 - p16)/2", fontsize=9)
            q = ratio[ran]
            q = q[np.isfinite(q) & (q > 0)]
            lim = max(1.5, float(np.max(np.maximum(q, 1 / q)))) if q.size else 1.5
            # log scale from 1/lim to lim: 1 in the middle, a factor k above and below alike
            _mcmc_points(axes[2 * r + 1, c], ctx, ran, ratio, "MCMC / LSQ (log scale)", "RdBu_r",
                         LogNorm(1.0 / lim, lim), bad)
            axes[2 * r + 1, c].set_title(f"{model.upper()} {name}: MCMC half-width / LSQ error", fontsize=9)
        nb, nbad = int(ran.sum()), int((ran & bad).sum())
        # in the first panel's title, not over its data
        first = axes[2 * r, 0]
        first.set_title(f"{first.get_title()}\n{nb} bin{'s' if nb != 1 else ''}, {nbad} not converged (x)",
                        fontsize=9)
    fig.suptitle(f"MCMC uncertainties ({variant} axis) at the bins where emcee ran (others blank); "
                 "ratio colour scale centred on 1", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.985))
    _save(fig, outdir, f"mcmc_{variant}", paths)


def _sample_grid(ctx, arr, omega):
    """Value of the (theta, phi) bin containing each direction omega[..., 3] (nearest-bin lookup)."""
    g = ctx.grid
    th = np.arccos(np.clip(omega[..., 2], -1, 1))
    ph = g.phi_edges[0] + np.mod(np.arctan2(omega[..., 1], omega[..., 0]) - g.phi_edges[0],
                                 2 * np.pi)  # in the grid's span (centred grid: from -dphi/2)
    it = np.clip(np.searchsorted(g.theta_edges, th) - 1, 0, g.n_theta - 1)
    ip = np.clip(np.searchsorted(g.phi_edges, ph) - 1, 0, g.n_phi - 1)
    return arr[it, ip]


def fig_flatten(ctx, b, outdir, paths):
    """The master's report's Fig. 4.6: the lobe in the meridional plane and across it (flattening)."""
    import matplotlib.pyplot as plt

    i, j = b
    L = ctx.sim.radiance[i, j]
    variant = "fixed" if ctx.has("sg", "fixed") else "free"
    if not ctx.has("sg", variant):
        return
    x, _ = ctx.fits.fitted_vector("sg", variant, i, j)
    if not np.all(np.isfinite(x)):
        return
    # cut through the data's own peak direction (the DE starting axis), not a fitted axis
    th, v = ctx.plane(L)
    tp = float(th[np.argmax(v)])
    p = np.array([np.sin(tp), 0.0, np.cos(tp)])
    e1 = np.array([np.cos(tp), 0.0, -np.sin(tp)])  # in the meridional plane, perpendicular to p
    e2 = np.array([0.0, 1.0, 0.0])  # perpendicular to the meridional plane
    a = np.linspace(-np.pi, np.pi, 721)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.8))
    models = _models(ctx, variant)
    for col, (e, name) in enumerate(((e1, r"meridional plane ($\phi=0$, XZ)"), (e2, r"transverse plane (through $p$, $\perp\ \phi=0$)"))):
        om = np.cos(a)[:, None] * p + np.sin(a)[:, None] * e
        v = _sample_grid(ctx, L, om)
        ax = axes[col]
        ax.plot(v * np.sin(a), v * np.cos(a), color=BLUE, label="simulation (bin values)")
        for model, lab, c in models:
            m = ctx.model_grid(model, variant, i, j)
            if m is not None:
                mv = _sample_grid(ctx, m, om)
                ax.plot(mv * np.sin(a), mv * np.cos(a), color=c, ls="--", label=f"{lab} ({variant} axis)")
        ax.set_xlim(np.array([-1, 1]) * max(np.max(np.abs(v * np.sin(a))), 1e-300) * 1.1)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel(r"L sin$\alpha$ (mfp$^{-2}$sr$^{-1}$), $\alpha$ = angle from $p$")
        ax.set_ylabel(r"L cos$\alpha$ along $p$")
        ax.grid(alpha=0.3)
        axes[2].plot(np.degrees(a), v, color=BLUE if col == 0 else "navy", ls="-" if col == 0 else "-.",
                     label=f"simulation, {'meridional' if col == 0 else 'transverse'}")
    for model, lab, c in models:
        m = ctx.model_grid(model, variant, i, j)
        if m is not None:
            axes[2].plot(np.degrees(a), _sample_grid(ctx, m, np.cos(a)[:, None] * p + np.sin(a)[:, None] * e1),
                         color=c, ls="--", label=f"{lab}, meridional")
    axes[0].legend(fontsize=7)
    axes[2].set_xlim(-60, 60)
    axes[2].set_xlabel(r"angle from the lobe axis $p$ (deg)")
    axes[2].set_ylabel(r"L (mfp$^{-2}$sr$^{-1}$)")
    axes[2].legend(fontsize=7)
    axes[2].grid(alpha=0.3)
    axes[2].set_title("wider in the meridional plane = flattened lobe", fontsize=10)
    fig.suptitle(rf"Lobe at $\rho$ = {ctx.sim.rho[i]:.3f}, z = {ctx.sim.z[j]:.3f} mfp (the master's report's Fig. 4.6), "
                 rf"cut through the peak direction $\theta$ = {tp:.2f} rad")
    fig.tight_layout()
    _save(fig, outdir, "flattening", paths)


def fig_corner(ctx, b, outdir, paths):
    """Corner plot of the DE (fixed axis) posterior in one bin: the chain of ``scatterlib fit``
    for that bin, run again with its samples kept (:func:`scatterlib.lobes.pipeline.refit_bin`)."""
    import dataclasses

    import corner
    import matplotlib.pyplot as plt

    from .pipeline import refit_bin

    i, j = b
    model = "de" if ctx.has("de", "fixed") else ("sg" if ctx.has("sg", "fixed") else None)
    if model is None:
        return
    settings = dataclasses.replace(ctx.settings, models=(model,), variants=("fixed",), mcmc_variants=("fixed",))
    res = refit_bin(ctx.sim, settings, i, j, keep_samples=True)
    fit = res.fits.get((model, "fixed"))
    if fit is None or fit.mcmc is None or fit.mcmc.samples is None:
        return
    r, mc = fit.lsq, fit.mcmc
    spec = r.spec
    s = mc.samples.copy()
    s[:, 0] += res.log_scale
    xl = r.x.copy()
    xl[0] += res.log_scale
    labels = [{"log_m": r"$\log M$", "kappa": r"$\kappa$", "gamma": r"$\gamma$", "log_mu": r"$\log\mu$",
               "log_lambda": r"$\log\lambda$"}[n] for n in spec.param_names]
    fig = corner.corner(s, labels=labels, truths=xl, truth_color=ORANGE, quantiles=[0.16, 0.5, 0.84],
                        show_titles=True, title_fmt=".4f")
    fig.suptitle(rf"{spec.model.upper()} posterior ({spec.variant} axis) at $\rho$ = {ctx.sim.rho[i]:.2f}, "
                 rf"z = {ctx.sim.z[j]:.2f} mfp; orange: least squares; "
                 rf"$\tau_{{max}}$ = {np.max(mc.tau):.0f}, {mc.steps} steps, acc. {mc.acceptance:.2f}",
                 y=1.03, fontsize=9)
    _save(fig, outdir, f"corner_{fit_key(model, 'fixed')}", paths)
    plt.close("all")


_FIGURE_TASKS: list = []  # the figures of the make_figures call under way, for its forked workers


def _draw_figure(i):
    """Figure task ``i`` of :data:`_FIGURE_TASKS`; returns the paths it wrote."""
    paths = []
    _FIGURE_TASKS[i](paths)
    return paths


def make_figures(sim_path, fit_path, outdir, jobs: int = 1):
    """Write every figure of the fits in ``fit_path`` (of ``sim_path``) to ``outdir``, the
    figures shared among ``jobs`` worker processes (where they can be forked; else serially).

    Returns:
        The paths written (PNG and PDF of each figure), in the same order for any ``jobs``.
    """
    from scatterlib.workers import fork_available, map_in_workers

    pyplot()  # headless backend before any figure
    os.makedirs(outdir, exist_ok=True)
    ctx = _Ctx(sim_path, fit_path)
    fb = figure_bins(ctx.sim.rho, ctx.sim.z)
    ok = np.argwhere(ctx.fits.bin("fitted") > 0)
    if ok.size == 0:
        return []

    def nearest_fitted(b):
        r2 = (ctx.sim.rho[ok[:, 0]] - ctx.sim.rho[b[0]]) ** 2 + (ctx.sim.z[ok[:, 1]] - ctx.sim.z[b[1]]) ** 2
        return tuple(int(v) for v in ok[np.argmin(r2)])

    fb.flatten, fb.corner = nearest_fitted(fb.flatten), nearest_fitted(fb.corner)
    fb.profiles = [nearest_fitted(b) for b in fb.profiles]
    tasks = []  # the slowest first (the parameter maps, then the MCMC maps), so no worker idles at the end
    for variant in ("fixed", "free"):
        if ctx.has("sg", variant) or ctx.has("de", variant):
            tasks += [lambda paths, v=variant: fig_params(ctx, outdir, paths, v),
                      lambda paths, v=variant: fig_mcmc(ctx, outdir, paths, v),
                      lambda paths, v=variant: fig_chi2(ctx, outdir, paths, v),
                      lambda paths, v=variant: fig_lobes(ctx, fb.lobes, outdir, paths, v)]
    tasks += [lambda paths: fig_profiles(ctx, fb.profiles, outdir, paths),
              lambda paths: fig_corner(ctx, fb.corner, outdir, paths),
              lambda paths: fig_flatten(ctx, fb.flatten, outdir, paths)]
    _FIGURE_TASKS[:] = tasks
    done = None
    try:
        if jobs > 1 and fork_available():
            done = map_in_workers(_draw_figure, range(len(tasks)), min(jobs, len(tasks)), what="figure worker")
            return [p for paths in done for p in paths]
        return [p for i in range(len(tasks)) for p in _draw_figure(i)]
    finally:
        if done is not None:
            done.close()  # stops the workers where an interrupt came between two figures
        _FIGURE_TASKS.clear()
