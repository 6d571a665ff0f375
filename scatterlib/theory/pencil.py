"""Diffusion approximation of the pencil beam in an infinite medium (cylindrical rho, z).

phi(rho, z) = e^{-z} delta^2(rho) [z > 0]          (exact uncollided line beam)
            + W e^{-R/l}/(4 pi D R),  R = |(rho, z - z_s)|   (diffusion point source)

with D = 1/(3 sigma_t'), l = sqrt(D/sigma_a), z_s = 1/sigma_t' (the classical
dipole's real source; no image source in an infinite medium).

Weight W: the uncollided beam deposits sigma_a int e^{-z} dz = 1 - albedo, the
point source deposits W, so int sigma_a phi dV = 1 gives W = albedo.  (The
classical dipole's albedo' goes with the reduced beam e^{-sigma_t' z}, which
deposits sigma_a/sigma_t'; then albedo' + sigma_a/sigma_t' = 1 too.  Here the
beam is the exact one, so W = albedo.)  docs/theory.md has the moments.

Vector irradiance of the diffuse part: E = -D grad phi = W (1 + R/l) e^{-R/l}/(4 pi R^2) R_hat;
the uncollided beam adds e^{-z} delta^2(rho) z_hat.

Grosjean's approximation of the pencil (:func:`fluence_irradiance_pencil_grosjean`): the same
exact uncollided beam, and the first-collision source where it really is, on the beam's line,
albedo e^{-s} per unit length at depth s, each collision a diffusion point source of
Grosjean's moment-preserving D_G (:mod:`scatterlib.theory.grosjean`; isotropic emission, as in
Grosjean's point-source approximation):

    phi_G(rho, z) = albedo int_0^inf e^{-s} e^{-R_s/l}/(4 pi D_G R_s) ds,  R_s = |(rho, z - s)|,
    E_G = -D_G grad phi_G = albedo int_0^inf e^{-s} (1 + R_s/l) e^{-R_s/l}/(4 pi R_s^3) (rho, z - s) ds,

l = sqrt(D_G / sigma_a). The same energy balance gives the weight albedo. A line source instead
of classical diffusion's point at depth 1/sigma_t': this is the approximation's only change of
the pencil's geometry; the first collisions' forward-peaked emission is not modelled (it enters
only through D_G).
"""

from __future__ import annotations

import math

import numpy as np

from scatterlib.theory._params import TheoryParameterError, reduced
from scatterlib.theory.diffusion import (
    diffusion_coefficient_classical,
    diffusion_flux_ratio,
    diffusion_kernel,
    diffusion_kernel_flux,
    log_diffusion_kernel,
)

__all__ = [
    "pencil_source_depth",
    "pencil_source_weight",
    "fluence_pencil_diffusion",
    "irradiance_pencil_diffusion",
    "log_fluence_pencil_diffusion",
    "irradiance_ratio_pencil_diffusion",
    "fluence_irradiance_pencil_grosjean",
]


def pencil_source_depth(albedo: float, g: float) -> float:
    """Depth z_s = 1/sigma_t' of the diffusion source (classical dipole's real source)."""
    return 1.0 / reduced(albedo, g).sigma_t_reduced


def pencil_source_weight(albedo: float, g: float) -> float:
    """Strength W = albedo of the diffusion source (energy balance with the exact e^{-z} beam)."""
    reduced(albedo, g)  # validates
    return float(albedo)


def _distance(rho, z, zs):
    rho = np.asarray(rho, dtype=float)
    z = np.asarray(z, dtype=float)
    if np.any(rho < 0):
        raise TheoryParameterError("rho must be >= 0")
    R = np.hypot(rho, z - zs)
    if np.any(R <= 0):
        raise TheoryParameterError("the diffusion source point (rho=0, z=z_s) is singular")
    return rho, z, R


def fluence_pencil_diffusion(rho, z, albedo: float, g: float):
    """Diffuse part W e^{-R/l}/(4 pi D R) of the pencil-beam fluence [mfp^-2] (line beam excluded)."""
    zs = pencil_source_depth(albedo, g)
    _, _, R = _distance(rho, z, zs)
    D = diffusion_coefficient_classical(albedo, g)
    return pencil_source_weight(albedo, g) * diffusion_kernel(R, D, 1.0 - albedo)


def irradiance_pencil_diffusion(rho, z, albedo: float, g: float):
    """(E_rho, E_z) = -D grad phi of the diffuse part [mfp^-2] (line beam excluded)."""
    zs = pencil_source_depth(albedo, g)
    rho, z, R = _distance(rho, z, zs)
    D = diffusion_coefficient_classical(albedo, g)
    mag = pencil_source_weight(albedo, g) * diffusion_kernel_flux(R, D, 1.0 - albedo)
    return mag * rho / R, mag * (z - zs) / R


def log_fluence_pencil_diffusion(rho, z, albedo: float, g: float):
    """log of :func:`fluence_pencil_diffusion`, finite where the fluence underflows."""
    zs = pencil_source_depth(albedo, g)
    _, _, R = _distance(rho, z, zs)
    D = diffusion_coefficient_classical(albedo, g)
    return math.log(pencil_source_weight(albedo, g)) + log_diffusion_kernel(R, D, 1.0 - albedo)


def irradiance_ratio_pencil_diffusion(rho, z, albedo: float, g: float):
    """(E_rho, E_z) / phi of the diffuse part: :func:`irradiance_pencil_diffusion` over
    :func:`fluence_pencil_diffusion`, without their underflow far away."""
    zs = pencil_source_depth(albedo, g)
    rho, z, R = _distance(rho, z, zs)
    D = diffusion_coefficient_classical(albedo, g)
    ratio = diffusion_flux_ratio(R, D, 1.0 - albedo)
    return ratio * rho / R, ratio * (z - zs) / R


#: Nodes of each piece of the Grosjean line integral (:func:`_line_nodes`); measured 1.5e-6
#: relative at worst against adaptive quadrature (tests/unit/test_pencil_grosjean.py).
GROSJEAN_NODES = 16


def _line_nodes(r, zz, n):
    """Nodes s and weights (rows: points) of int_0^inf f(s) ds for integrands with a 1/R peak
    of width rho at s = z and e^{-s} decay: s = sc +- w sinh(v) within 1 mfp of sc = max(z, 0)
    (w = rho within [1e-3, 1]), Gauss-Legendre on [0, sc - 1], Gauss-Laguerre beyond sc + 1
    (its weight e^{-t} divided out: the weights are for f itself)."""
    x, wq = np.polynomial.legendre.leggauss(n)
    xl, wl = np.polynomial.laguerre.laggauss(n)
    sc = np.clip(zz, 0.0, None)
    w = np.clip(r, 1e-3, 1.0)
    lo = np.maximum(sc - 1.0, 0.0)
    nodes, weights = [], []
    for far, sign in ((sc - lo, -1.0), (np.ones_like(sc), 1.0)):   # the peak's two sides
        vmax = np.arcsinh(far / w)
        v = 0.5 * vmax * (x + 1.0)
        nodes.append(sc + sign * w * np.sinh(v))
        weights.append(0.5 * vmax * wq * w * np.cosh(v))
    nodes.append(0.5 * lo * (x + 1.0))                              # [0, sc - 1]
    weights.append(0.5 * lo * wq * np.ones_like(sc))
    nodes.append(sc + 1.0 + xl)                                     # [sc + 1, inf)
    weights.append(wl * np.exp(xl) * np.ones_like(sc))
    return np.concatenate(nodes, axis=1), np.concatenate(weights, axis=1)


def fluence_irradiance_pencil_grosjean(rho, z, albedo: float, g: float):
    """(phi_G, E_rho, E_z) of Grosjean's approximation of the pencil beam, the diffuse part
    (module docstring; the uncollided line beam excluded) [mfp^-2].

    Args:
        rho, z: positions (broadcast); rho >= 0. On the beam's line (rho = 0, z > 0) phi_G
            diverges logarithmically: rho is raised to 1e-9 mfp there.
        albedo: in (0, 1) (the diffusion length is infinite at albedo 1).
        g: Henyey-Greenstein anisotropy (through D_G only).

    Raises:
        TheoryParameterError: albedo or g out of range, rho < 0.
    """
    from scatterlib.theory.grosjean import grosjean_diffusion_coefficient

    reduced(albedo, g)  # validates
    if not 0.0 < albedo < 1.0:
        raise TheoryParameterError(f"Grosjean's pencil needs 0 < albedo < 1, got {albedo}")
    rho = np.asarray(rho, dtype=float)
    if np.any(rho < 0):
        raise TheoryParameterError("rho must be >= 0")
    rho, z = np.broadcast_arrays(np.maximum(rho, 1e-9), np.asarray(z, dtype=float))
    D = grosjean_diffusion_coefficient(albedo, g)
    inv_l = math.sqrt((1.0 - albedo) / D)
    flat_r, flat_z = rho.ravel(), z.ravel()
    out = np.zeros((3, flat_r.size))
    for a in range(0, flat_r.size, 16384):               # bounded temporaries
        r, zz = flat_r[a:a + 16384, None], flat_z[a:a + 16384, None]
        s, wts = _line_nodes(r, zz, GROSJEAN_NODES)
        R = np.hypot(r, zz - s)
        base = wts * albedo * np.exp(-s - R * inv_l) / (4.0 * math.pi * R)
        flux = base * (1.0 + R * inv_l) / (R * R)
        out[0, a:a + 16384] = np.sum(base, axis=1) / D
        out[1, a:a + 16384] = np.sum(flux * r, axis=1)
        out[2, a:a + 16384] = np.sum(flux * (zz - s), axis=1)
    return tuple(o.reshape(rho.shape) for o in out)
