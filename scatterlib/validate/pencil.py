"""Pencil scene: vector irradiance and fluence against the diffusion approximation (seed Fig. 4.3)."""

from __future__ import annotations

import numpy as np

from scatterlib.plotting import pyplot, save_figure
from scatterlib.validate.shares import order_shares

from scatterlib.theory import (
    fluence_pencil_diffusion_bins,
    irradiance_pencil_diffusion_bins,
    pencil_source_depth,
)


def _save(fig, out_base):
    return save_figure(fig, out_base, close=False)


def _src_label(a, g, ze):
    zs = pencil_source_depth(a, g)
    where = "" if ze[0] <= zs <= ze[-1] else " (below the plotted region)"
    return f"diffusion source z = 1/σt' = {zs:.3g} mfp{where}"


def _grid(result):
    re = np.asarray(result.axes["rho"].edges, float)
    ze = np.asarray(result.axes["z"].edges, float)
    return re, ze, 0.5 * (re[1:] + re[:-1]), 0.5 * (ze[1:] + ze[:-1])


def scattered_irradiance(result):
    """Simulated (E_rho, E_z) of the scattered light: the beam's e^{-z} z_hat (= its fluence) removed."""
    t = result.tallies
    e_rho = np.asarray(t["irradiance_rho"].values, float)
    e_z = np.asarray(t["irradiance_z"].values, float)
    if "fluence_uncollided" in t:
        e_z = e_z - np.asarray(t["fluence_uncollided"].values, float)
    return e_rho, e_z


def plot_pencil_irradiance(result, out_base) -> list[str]:
    """Arrows of E on the (rho, z) plane: simulation (left) and -D grad phi of diffusion (right)."""
    plt = pyplot()
    from matplotlib.colors import LogNorm

    a, g = float(result.attrs["albedo"]), float(result.attrs["g"])
    re, ze, rc, zc = _grid(result)
    sim = scattered_irradiance(result)
    dif = irradiance_pencil_diffusion_bins(re, ze, a, g)
    mags = [np.hypot(*sim), np.hypot(*dif)]
    pos = np.concatenate([m[m > 0].ravel() for m in mags])
    norm = LogNorm(vmin=max(pos.min(), pos.max() * 1e-4), vmax=pos.max())
    R, Z = np.meshgrid(rc, zc, indexing="ij")
    fig, axes = plt.subplots(1, 2, figsize=(10, 7.5), sharey=True, constrained_layout=True)
    titles = ["simulation: scattered light $\\vec E=\\int L\\,\\omega\\,d\\Omega$",
              "diffusion: $\\vec E=-D\\nabla\\phi$, source at $z=1/\\sigma_t'$"]
    for ax, (er, ez), mag, title in zip(axes, (sim, dif), mags, titles):
        with np.errstate(invalid="ignore", divide="ignore"):
            ur, uz = er / mag, ez / mag
        q = ax.quiver(R, Z, ur, uz, np.clip(mag, norm.vmin, None), norm=norm, cmap="viridis",
                      angles="xy", scale_units="xy", scale=1.6 / min(np.diff(re)[0], np.diff(ze)[0]),
                      width=0.004, pivot="mid")
        ax.annotate("", xy=(0, min(ze[-1], 0.6 * ze[-1])), xytext=(0, ze[0]),
                    arrowprops=dict(color="tab:orange", lw=3, arrowstyle="->"))
        ax.plot([0], [pencil_source_depth(a, g)], "x", color="tab:red", ms=8, label=_src_label(a, g, ze))
        ax.set_xlim(re[0] - 0.05, re[-1])
        ax.set_ylim(ze[-1], ze[0])  # beam enters from the top
        ax.set_xlabel("ρ, distance from the beam axis [mfp]")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="lower right", fontsize=8)
        ax.set_aspect("equal")
    axes[0].set_ylabel("z, depth along the beam [mfp]  (beam: orange arrow)")
    cb = fig.colorbar(q, ax=axes, shrink=0.8)
    cb.set_label("|E|  [mfp$^{-2}$ per unit source power]  (arrows: direction only)")
    fig.suptitle(f"Vector irradiance of a pencil beam, g = {g:g}, albedo = {a:g}")
    paths = _save(fig, out_base)
    plt.close(fig)
    return paths


def plot_pencil_fluence_ratio(result, out_base) -> list[str]:
    """Map of phi_sim / phi_diffusion (both bin averages, uncollided beam included in both)."""
    plt = pyplot()
    from matplotlib.colors import LogNorm

    a, g = float(result.attrs["albedo"]), float(result.attrs["g"])
    re, ze, rc, zc = _grid(result)
    sim = np.asarray(result.tallies["fluence"].values, float)
    dif = fluence_pencil_diffusion_bins(re, ze, a, g)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = sim / dif
    finite = ratio[np.isfinite(ratio) & (ratio > 0)]
    dex = float(np.nanmax(np.abs(np.log10(finite)))) if finite.size else 0.3
    span = float(np.clip(10 ** (np.ceil(dex * 4) / 4), 2.0, 1000.0))  # symmetric about ratio 1
    norm = LogNorm(vmin=1 / span, vmax=span)
    fig, ax = plt.subplots(figsize=(6.5, 7.5), constrained_layout=True)
    m = ax.pcolormesh(re, ze, np.where(ratio > 0, ratio, np.nan).T, norm=norm, cmap="RdBu_r",
                      shading="flat")
    try:
        ax.contour(rc, zc, ratio.T, levels=[1.0], colors="k", linewidths=1.0)
    except (ValueError, TypeError):
        pass
    ax.plot([0], [pencil_source_depth(a, g)], "x", color="k", ms=8, label=_src_label(a, g, ze))
    ax.set_ylim(ze[-1], ze[0])
    ax.set_xlabel("ρ, distance from the beam axis [mfp]")
    ax.set_ylabel("z, depth along the beam [mfp]")
    ax.legend(loc="lower right", fontsize=8)
    cb = fig.colorbar(m, ax=ax)
    cb.set_label("φ simulation / φ diffusion  (black line: ratio 1)")
    ax.set_title(f"Pencil-beam fluence against diffusion\n(line beam $e^{{-z}}\\delta^2(\\rho)$ + point source), "
                 f"g = {g:g}, albedo = {a:g}", fontsize=10)
    paths = _save(fig, out_base)
    plt.close(fig)
    return paths


def plot_pencil_order_shares(result, out_base) -> list[str]:
    """Maps over (rho, z) of each scattering order's share of the fluence; the cyan line is
    where the once-scattered light carries as much as all higher orders together (drawn where
    that ratio is known to 30 %)."""
    plt = pyplot()

    a, g = float(result.attrs["albedo"]), float(result.attrs["g"])
    re, ze, rc, zc = _grid(result)
    labels, shares = order_shares(result)
    t = result.tallies
    single = np.asarray(t["fluence_single"].values, float)
    multiple = np.asarray(t["fluence_multiple"].values, float)
    n = len(labels)
    fig, axes = plt.subplots(1, n, figsize=(2.9 * n + 1.0, 6.2), sharey=True, constrained_layout=True,
                             squeeze=False)
    for ax, lab, sh in zip(axes[0], labels, shares):
        m = ax.pcolormesh(re, ze, sh.T, vmin=0, vmax=1, cmap="magma", shading="flat")
        with np.errstate(divide="ignore", invalid="ignore"):
            lr = np.log(single / multiple)
            rel = np.hypot(t["fluence_single"].errors / single, t["fluence_multiple"].errors / multiple)
        lr = np.where(rel < 0.3, lr, np.nan)  # the line only where the ratio is known to 30 %
        if np.any(np.isfinite(lr) & (lr > 0)) and np.any(np.isfinite(lr) & (lr < 0)):
            ax.contour(rc, zc, np.where(np.isfinite(lr), lr, np.nan).T, levels=[0.0], colors="c",
                       linewidths=1.2)
        ax.set_ylim(ze[-1], ze[0])
        ax.set_xlabel("ρ [mfp]")
        ax.set_title(lab, fontsize=10)
    axes[0, 0].set_ylabel("z, depth along the beam [mfp]")
    cb = fig.colorbar(m, ax=axes, shrink=0.8)
    cb.set_label("share of the fluence (bin averages)")
    fig.suptitle(f"Fluence by scattering order, pencil beam, g = {g:g}, albedo = {a:g}; cyan line: "
                 "once-scattered = all higher orders (once scattered dominates on the axis side)",
                 fontsize=10)
    paths = _save(fig, out_base)
    plt.close(fig)
    return paths
