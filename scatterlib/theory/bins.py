"""Bin averages of theory curves, to compare with binned simulation tallies.

Simulation values are bin averages (docs/file-format.md): a point shell
[r0, r1] holds (1/V) int 4 pi r^2 phi dr, V = 4/3 pi (r1^3 - r0^3); a pencil
cell holds (1/V) int 2 pi rho phi drho dz, V = pi (rho1^2 - rho0^2)(z1 - z0).
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial.legendre import leggauss

from scatterlib.theory.pencil import (
    fluence_pencil_diffusion,
    irradiance_pencil_diffusion,
)

__all__ = [
    "shell_average",
    "cell_average",
    "pencil_uncollided_bin_average",
    "fluence_pencil_diffusion_bins",
    "irradiance_pencil_diffusion_bins",
]


def _edges(e, name):
    e = np.asarray(e, dtype=float)
    if e.ndim != 1 or e.size < 2 or np.any(np.diff(e) <= 0) or e[0] < 0:
        raise ValueError(f"{name} edges must be increasing, >= 0, at least two")
    return e


def shell_average(func, r_edges, n: int = 24, panels: int = 4):
    """Shell averages of a radial function: (1/V_i) int_{shell i} 4 pi r^2 func(r) dr.

    Gauss-Legendre with ``panels`` x ``n`` nodes per shell, the first shell split
    geometrically towards r = 0 (r^2 phi has r log r terms there).
    """
    e = _edges(r_edges, "r")
    x, w = leggauss(n)
    out = np.empty(e.size - 1)
    x2, w2 = leggauss(2)
    for i, (a, b) in enumerate(zip(e[:-1], e[1:])):
        if a == 0.0:
            # [0, 1e-4 b]: 4 pi r^2 phi is ~constant there, a 2-point rule keeps nodes >= 2e-5 b
            sub = b * np.geomspace(1e-4, 1.0, 6 * panels)
            head_r = 0.5e-4 * b * (1.0 + x2)
            head_w = 0.5e-4 * b * w2
        else:
            sub = np.linspace(a, b, panels + 1)
            head_r = head_w = np.empty(0)
        rr = (0.5 * np.diff(sub)[:, None] * x[None, :] + 0.5 * (sub[:-1] + sub[1:])[:, None]).ravel()
        ww = (0.5 * np.diff(sub)[:, None] * w[None, :]).ravel()
        rr = np.concatenate([head_r, rr])
        ww = np.concatenate([head_w, ww])
        vol = 4.0 / 3.0 * np.pi * (b**3 - a**3)
        out[i] = np.sum(ww * 4.0 * np.pi * rr**2 * func(rr)) / vol
    return out


def cell_average(func, rho_edges, z_edges, n: int = 12):
    """Cell averages (1/V) int 2 pi rho func(rho, z) drho dz on a (rho, z) grid, shape (n_rho, n_z).

    ``func(rho, z)`` takes broadcastable arrays; it may return a tuple of arrays.
    """
    re = _edges(rho_edges, "rho")
    ze = np.asarray(z_edges, dtype=float)
    x, w = leggauss(n)
    rn = 0.5 * np.diff(re)[:, None] * x[None, :] + 0.5 * (re[:-1] + re[1:])[:, None]  # (nr, n)
    rw = 0.5 * np.diff(re)[:, None] * w[None, :] * 2.0 * np.pi * rn
    zn = 0.5 * np.diff(ze)[:, None] * x[None, :] + 0.5 * (ze[:-1] + ze[1:])[:, None]  # (nz, n)
    zw = 0.5 * np.diff(ze)[:, None] * w[None, :]
    vol = np.pi * np.diff(re**2)[:, None] * np.diff(ze)[None, :]
    R = rn[:, None, :, None]
    Z = zn[None, :, None, :]
    vals = func(R, Z)
    wts = rw[:, None, :, None] * zw[None, :, None, :]
    if isinstance(vals, tuple):
        return tuple(np.sum(v * wts, axis=(2, 3)) / vol for v in vals)
    return np.sum(vals * wts, axis=(2, 3)) / vol


def pencil_uncollided_bin_average(rho_edges, z_edges):
    """Bin average of the uncollided line beam e^{-z} delta^2(rho) (z > 0): non-zero in rho bin 0 only."""
    re = _edges(rho_edges, "rho")
    ze = np.asarray(z_edges, dtype=float)
    out = np.zeros((re.size - 1, ze.size - 1))
    if re[0] == 0.0:
        lo = np.clip(ze[:-1], 0.0, None)
        hi = np.clip(ze[1:], 0.0, None)
        out[0] = (np.exp(-lo) - np.exp(-hi)) / (np.pi * re[1] ** 2 * np.diff(ze))
    return out


def fluence_pencil_diffusion_bins(rho_edges, z_edges, albedo: float, g: float, n: int = 12):
    """Bin averages of the full diffusion approximation (line beam + diffuse point source)."""
    diffuse = cell_average(lambda r, z: fluence_pencil_diffusion(r, z, albedo, g), rho_edges, z_edges, n)
    return pencil_uncollided_bin_average(rho_edges, z_edges) + diffuse


def irradiance_pencil_diffusion_bins(rho_edges, z_edges, albedo: float, g: float, n: int = 12,
                                     include_uncollided: bool = False):
    """Bin averages of (E_rho, E_z) = -D grad phi of the diffuse part (+ the beam's e^{-z} z_hat if asked)."""
    e_rho, e_z = cell_average(lambda r, z: irradiance_pencil_diffusion(r, z, albedo, g),
                              rho_edges, z_edges, n)
    if include_uncollided:
        e_z = e_z + pencil_uncollided_bin_average(rho_edges, z_edges)
    return e_rho, e_z
