"""Diffusion theory for the isotropic point source in an infinite medium.

Each formula lives in exactly one function here; grosjean.py and pencil.py
reuse :func:`diffusion_kernel` and the diffusion coefficients.
"""

from __future__ import annotations

import numpy as np

from scatterlib.theory._params import as_positive, check_albedo_g, reduced

__all__ = [
    "diffusion_coefficient_classical",
    "diffusion_coefficient_moment",
    "diffusion_coefficient_deon",
    "diffusion_kernel",
    "log_diffusion_kernel",
    "diffusion_kernel_flux",
    "diffusion_flux_ratio",
    "fluence_diffusion",
]


def diffusion_coefficient_classical(albedo: float, g: float, allow_albedo_one: bool = False) -> float:
    """D = 1/(3 sigma_t'), sigma_t' = 1 - albedo g (finite at albedo 1 when asked for)."""
    return 1.0 / (3.0 * reduced(albedo, g, allow_albedo_one).sigma_t_reduced)


def diffusion_coefficient_moment(albedo: float, g: float) -> float:
    """Moment-preserving Grosjean D_G = (2 - a + g (1 - a)^2) / (3 (1 - a g)).

    It is the D for which uncollided + albedo * diffusion kernel reproduces the
    exact <r^2> = 2/((1-a)(1-a g)) of the absorption position (docs/theory.md).
    """
    albedo, g = check_albedo_g(albedo, g)
    return (2.0 - albedo + g * (1.0 - albedo) ** 2) / (3.0 * (1.0 - albedo * g))


def diffusion_coefficient_deon(albedo: float, g: float) -> float:
    """d'Eon & Irving's modified D = (2 sigma_a + sigma_s') / (3 sigma_t'^2)."""
    p = reduced(albedo, g)
    return (2.0 * p.sigma_a + p.sigma_s_reduced) / (3.0 * p.sigma_t_reduced**2)


def log_diffusion_kernel(r, D: float, sigma_a: float):
    """log of the Green's function of D lap(phi) - sigma_a phi = -delta,
    log(e^{-r/l}/(4 pi D r)) = -r/l - log(4 pi D r), l = sqrt(D/sigma_a): finite where the
    kernel itself underflows (r/l > ~700).
    """
    r = as_positive(r)
    return -r * np.sqrt(sigma_a / D) - np.log(4.0 * np.pi * D * r)


def diffusion_kernel(r, D: float, sigma_a: float):
    """Green's function of D lap(phi) - sigma_a phi = -delta: e^{-r/l}/(4 pi D r), l = sqrt(D/sigma_a).

    Unit source: int sigma_a * kernel dV = 1 for any D.
    """
    return np.exp(log_diffusion_kernel(r, D, sigma_a))


def diffusion_flux_ratio(r, D: float, sigma_a: float):
    """Radial vector irradiance over fluence of the kernel, -D (d phi/dr)/phi = D (1/r + 1/l)."""
    r = as_positive(r)
    return D * (1.0 / r + np.sqrt(sigma_a / D))


def diffusion_kernel_flux(r, D: float, sigma_a: float):
    """Radial vector irradiance -D d/dr of :func:`diffusion_kernel`: (1 + r/l) e^{-r/l}/(4 pi r^2)."""
    return diffusion_flux_ratio(r, D, sigma_a) * diffusion_kernel(r, D, sigma_a)


def fluence_diffusion(r, albedo: float, g: float = 0.0):
    """Classical diffusion phi_D = e^{-sigma_tr r}/(4 pi D r), D = 1/(3 sigma_t'), sigma_tr = sqrt(sigma_a/D)."""
    D = diffusion_coefficient_classical(albedo, g)
    return diffusion_kernel(r, D, 1.0 - float(albedo))
