"""Figures of ``scatterlib model check``: parameter surfaces over space and over the medium,
and the cross-validation maps (docs/lobe-model.md)."""

from __future__ import annotations

import math
import os

import numpy as np

from scatterlib.plotting import pyplot, save_figure

from .lobemodel import MODELS

LOBE_NAMES = {"sg": "SG", "de": "DE"}


def _media(model):
    """Three media of the sweep shown in the space figure: low, middle and high g and albedo."""
    g, a = model.g, model.albedo
    return [(g[0], a[len(a) // 2]), (g[len(g) // 2], a[len(a) // 2 - 1]), (g[-2], a[-2])]


def space_figure(model, folder):
    """log10 of the SG sharpness lambda and of the DE slope kappa over (rho', z') in transport
    mfp, beyond the nodes' box (dashed), for three media."""
    plt = pyplot()
    media = _media(model)
    fig, axes = plt.subplots(2, len(media), figsize=(4.2 * len(media), 7.8), squeeze=False,
                             constrained_layout=True)
    rt = np.linspace(0.0, model.rho_t[-1] + 2.0, 90)
    zt = np.linspace(model.z_t[0] - 2.0, model.z_t[-1] + 2.0, 160)
    R, Z = np.meshgrid(rt, zt, indexing="ij")
    box = (model.rho_t[0], model.rho_t[-1], model.z_t[0], model.z_t[-1])
    for col, (g, a) in enumerate(media):
        st = 1.0 - a * g
        for row, (lobe, key, label) in enumerate((("sg", "lambda", "SG log10 lambda"),
                                                  ("de", "kappa", "DE log10 kappa"))):
            p = model.at(g, a, lobe).parameters(R / st, Z / st)
            ax = axes[row, col]
            im = ax.pcolormesh(Z, R, np.log10(np.maximum(p[key], 1e-3)), shading="auto", cmap="viridis")
            ax.plot([box[2], box[3], box[3], box[2]], [box[1], box[1], box[0], box[0]], "w--", lw=0.8)
            fig.colorbar(im, ax=ax, shrink=0.85)
            ax.set_title(f"{label}\ng {g:g}, albedo {a:g}", fontsize=9)
            ax.set_xlabel("z' = sigma_t' z (transport mfp)")
            ax.set_ylabel("rho' (transport mfp)")
    fig.suptitle("Lobe model over space; dashed: the fitted nodes' box (outside it the model "
                 "relaxes to the diffusion limit)", fontsize=10)
    return save_figure(fig, os.path.join(folder, "parameters_space"))


def medium_figure(model, sweep, folder):
    """Model parameters against albedo (one line per g) at three nodes, with the per-bin fits
    (points with 1-sigma bars) they were built from."""
    plt = pyplot()
    nodes = [(0, model.z_t.size // 6), (model.rho_t.size // 4, model.z_t.size // 3),
             (model.rho_t.size // 2, model.z_t.size // 2)]
    fig, axes = plt.subplots(2, len(nodes), figsize=(4.4 * len(nodes), 7.4), squeeze=False,
                             constrained_layout=True)
    u_fine = np.linspace(-math.log1p(-model.albedo[0]), -math.log1p(-model.albedo[-1]), 80)
    a_fine = -np.expm1(-u_fine)
    colours = plt.cm.plasma(np.linspace(0, 0.9, model.g.size))
    fits = {(float(ff.source("g")), float(ff.source("albedo"))): ff for ff, _, _ in sweep}
    for col, (i, j) in enumerate(nodes):
        rt, zt = model.rho_t[i], model.z_t[j]
        for row, (lobe, key, fkey, label) in enumerate((("sg", "lambda", "log_lambda", "SG lambda"),
                                                       ("de", "kappa", "kappa", "DE kappa"))):
            ax = axes[row, col]
            for g, c in zip(model.g, colours):
                vals = [model.at(g, a, lobe).parameters(rt / (1 - a * g), zt / (1 - a * g))[key]
                        for a in a_fine]
                ax.plot(1.0 - a_fine, vals, color=c, lw=1.2, label=f"g {g:g}")
                for a in model.albedo:
                    ff = fits.get((float(g), float(a)))
                    if ff is None:
                        continue
                    v = float(ff.param(lobe, "free", fkey)[i, j])
                    e = float(ff.param(lobe, "free", fkey, "err")[i, j])
                    if not np.isfinite(v):
                        continue
                    if fkey == "log_lambda":
                        v, e = math.exp(v), math.exp(v) * e
                    ax.errorbar(1.0 - a, v, yerr=e if np.isfinite(e) else None, fmt="o", ms=3,
                                color=c, capsize=2)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("1 - albedo")
            ax.set_title(f"{label} at rho' {rt:.2f}, z' {zt:.2f}", fontsize=9)
            if col == 0 and row == 0:
                ax.legend(fontsize=7, ncol=2)
    fig.suptitle("Lobe model against the medium (lines) and the per-bin fits it was built from "
                 "(points, 1 sigma)", fontsize=10)
    return save_figure(fig, os.path.join(folder, "parameters_medium"))


def crossval_figure(model, rows, folder):
    """Maps over (g, albedo): the per-bin fits' chi^2/dof (the baseline), the model's chi^2/dof
    over the fit's with g and with albedo left out, the model's median fluence error with g
    left out, and the fits' own fluence error."""
    plt = pyplot()
    panels = [("in_model", "chi2_red_fit", "chi2/dof of the per-bin fits"),
              ("leave_g_out", "chi2_ratio", "chi2 model / fit, g left out"),
              ("leave_albedo_out", "chi2_ratio", "chi2 model / fit, albedo left out"),
              ("leave_g_out", "fluence_err_model", "|fluence error|, g left out"),
              ("in_model", "fluence_err_fit", "|fluence error| of the per-bin fits")]
    fig, axes = plt.subplots(2, len(panels), figsize=(3.9 * len(panels), 7.6), squeeze=False,
                             constrained_layout=True)
    gi = {float(g): k for k, g in enumerate(model.g)}
    ai = {float(a): k for k, a in enumerate(model.albedo)}
    for row, lobe in enumerate(MODELS):
        for col, (kind, key, title) in enumerate(panels):
            grid = np.full((model.g.size, model.albedo.size), np.nan)
            for r in rows:
                if r["kind"] == kind and r["lobe"] == lobe and r["g"] in gi and r["albedo"] in ai:
                    grid[gi[r["g"]], ai[r["albedo"]]] = r[key]
            ax = axes[row, col]
            log = key.startswith("chi2")
            shown = np.log10(grid) if log else grid
            im = ax.imshow(shown, origin="lower", aspect="auto", cmap="magma_r")
            lo, hi = im.get_clim()
            for (a, b), v in np.ndenumerate(grid):
                if np.isfinite(v):  # dark text on the light half of the colour scale
                    light = np.isfinite(shown[a, b]) and shown[a, b] < 0.5 * (lo + hi)
                    ax.text(b, a, f"{v:.2g}" if log else f"{v:.0%}", ha="center", va="center", fontsize=6,
                            color="k" if light else "w")
            fig.colorbar(im, ax=ax, shrink=0.85, label="log10" if log else None)
            ax.set_xticks(range(model.albedo.size), [f"{a:g}" for a in model.albedo], fontsize=7, rotation=45)
            ax.set_yticks(range(model.g.size), [f"{g:g}" for g in model.g], fontsize=7)
            ax.set_xlabel("albedo")
            ax.set_ylabel("g")
            ax.set_title(f"{LOBE_NAMES[lobe]}: {title}", fontsize=9)
    tests = [r for r in rows if r["kind"] == "test"]
    if tests:
        text = "; ".join(f"{LOBE_NAMES[r['lobe']]} g {r['g']:g} a {r['albedo']:g}: chi2 ratio "
                         f"{r['chi2_ratio']:.2g}, fluence {r['fluence_err_model']:.1%}" for r in tests)
        fig.text(0.5, -0.03, "test media (in no sweep): " + text, ha="center", fontsize=8, wrap=True)
    fig.suptitle("Cross-validation of the lobe model (medians over each medium's usable bins)", fontsize=10)
    return save_figure(fig, os.path.join(folder, "crossval"))


def all_figures(model, sweep, rows, folder) -> list[str]:
    paths = []
    paths += space_figure(model, folder)
    paths += medium_figure(model, sweep, folder)
    paths += crossval_figure(model, rows, folder)
    return [p for p in paths if p.endswith(".png")]
