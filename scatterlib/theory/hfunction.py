"""Chandrasekhar's H-function for isotropic scattering and the half-space albedos it gives.

For a half-space of single-scattering albedo ``a`` (isotropic scattering, index-matched
boundary), Chandrasekhar (1960, "Radiative Transfer", chapter V) gives the function H(a, mu)
as the solution of H(mu) = 1 + (a/2) mu H(mu) int_0^1 H(mu') / (mu + mu') dmu'. This module uses
its closed integral form (valid for 0 <= a <= 1, 0 <= mu <= 1):

    H(a, mu) = exp[ -(mu / pi) int_0^{pi/2} ln(1 - a t cot t) / (cos^2 t + mu^2 sin^2 t) dt ].

Collimated light falling at direction cosine ``mu`` on the half-space is reflected (all
orders, all outgoing directions) with probability

    R(mu) = 1 - sqrt(1 - a) H(a, mu),

and by reciprocity R(mu) is also the radiance seen from direction mu when the half-space
lies under a constant environment of radiance 1. Averaged over diffuse (cosine-weighted)
incidence: R_d = 2 int_0^1 R(mu) mu dmu = 1 - 2 sqrt(1 - a) H_1 with H_1 = int_0^1 H mu dmu.
Checks with closed forms: H(a, 0) = 1 and H_0 = int_0^1 H dmu = 2 (1 - sqrt(1 - a)) / a.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import integrate

__all__ = ["h_function", "halfspace_albedo", "halfspace_diffuse_albedo"]


def _check_albedo(albedo: float) -> float:
    a = float(albedo)
    if not 0.0 <= a <= 1.0:
        raise ValueError(f"albedo must lie in [0, 1], got {albedo}")
    return a


def _log_term(t: float, a: float) -> float:
    """ln(1 - a t cot t), with t cot t -> 1 - t^2/3 at small t and -> 0 at pi/2."""
    if t < 1e-4:
        tcot = 1.0 - t * t / 3.0 - t ** 4 / 45.0
    else:
        tcot = t / math.tan(t)
    return math.log1p(-a * tcot) if a * tcot < 1.0 else -math.inf


def _h_scalar(a: float, mu: float) -> float:
    if mu == 0.0 or a == 0.0:
        return 1.0
    if a == 1.0:
        # ln(1 - t cot t) ~ ln(t^2/3) has an integrable singularity at t = 0: split it off.
        # ln(1 - t cot t) = ln(t^2 / 3) + ln(3 (1 - t cot t) / t^2), the second part smooth.
        def smooth(t):
            if t < 1e-3:
                q = 1.0 + t * t / 15.0  # 3 (1 - t cot t) / t^2 = 1 + t^2/15 + O(t^4)
            else:
                q = 3.0 * (1.0 - t / math.tan(t)) / (t * t)
            return math.log(q) / (math.cos(t) ** 2 + mu * mu * math.sin(t) ** 2)

        def singular(t):
            return math.log(t * t / 3.0) / (math.cos(t) ** 2 + mu * mu * math.sin(t) ** 2)

        i1, _ = integrate.quad(smooth, 0.0, math.pi / 2, epsabs=1e-14, epsrel=1e-13, limit=200)
        i2, _ = integrate.quad(singular, 0.0, math.pi / 2, epsabs=1e-14, epsrel=1e-13,
                               limit=200, points=[1e-6, 1e-3])
        return math.exp(-(mu / math.pi) * (i1 + i2))

    def f(t):
        return _log_term(t, a) / (math.cos(t) ** 2 + mu * mu * math.sin(t) ** 2)

    # The integrand is sharply peaked near t = pi/2 when mu is small (width ~ mu).
    pts = [math.pi / 2 - min(10 * mu, 0.5), math.pi / 2 - min(mu, 0.1)]
    val, _ = integrate.quad(f, 0.0, math.pi / 2, epsabs=1e-15, epsrel=1e-13, limit=400,
                            points=pts)
    return math.exp(-(mu / math.pi) * val)


def h_function(albedo: float, mu) -> np.ndarray | float:
    """Chandrasekhar's H(albedo, mu) for isotropic scattering.

    Args:
        albedo: single-scattering albedo in [0, 1].
        mu: direction cosine(s) in [0, 1] (scalar or array).

    Returns:
        H with the shape of ``mu`` (a float for scalar ``mu``).

    Raises:
        ValueError: albedo or mu outside [0, 1].
    """
    a = _check_albedo(albedo)
    m = np.asarray(mu, dtype=float)
    if np.any((m < 0.0) | (m > 1.0)) or not np.all(np.isfinite(m)):
        raise ValueError("mu must lie in [0, 1]")
    out = np.array([_h_scalar(a, float(x)) for x in m.ravel()]).reshape(m.shape)
    return float(out) if out.ndim == 0 else out


def halfspace_albedo(albedo: float, mu) -> np.ndarray | float:
    """R(mu) = 1 - sqrt(1 - albedo) H(albedo, mu): total reflectance of an index-matched
    isotropically scattering half-space for collimated incidence at cosine ``mu``; equally
    the radiance seen from direction ``mu`` under a constant environment of radiance 1."""
    a = _check_albedo(albedo)
    return 1.0 - math.sqrt(1.0 - a) * h_function(a, mu)


def halfspace_diffuse_albedo(albedo: float) -> float:
    """R_d = 2 int_0^1 R(mu) mu dmu = 1 - 2 sqrt(1 - albedo) int_0^1 H(albedo, mu) mu dmu."""
    a = _check_albedo(albedo)
    h1, _ = integrate.quad(lambda m: _h_scalar(a, m) * m, 0.0, 1.0, epsabs=1e-13, epsrel=1e-12)
    return 1.0 - 2.0 * math.sqrt(1.0 - a) * h1
