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
