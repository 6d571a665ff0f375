"""Lobe models in log space: spherical Gaussian (SG) and double exponential (DE).

Directions are unit vectors in the local frame (rho-hat, phi-hat, z-hat) of a
spatial bin. By symmetry the lobe axis lies in the meridional plane,
``p = (sin theta_p, 0, cos theta_p)`` with ``theta_p`` in (-pi, pi].

Everything is expressed through ``t = 1 - p.omega``, computed without
cancellation as ``|p - omega|^2 / 2`` (``t`` is tiny exactly where sharp lobes
need it accurate), and ``s = sqrt(t)``.

Spherical Gaussian (docs/physics.md, section "Lobe models")::

    log G = log mu - lambda * t

Double exponential, the master's report's form::

    log L = log a + beta * exp(gamma * s)

is degenerate as gamma -> 0 (beta -> infinity at fixed lobe shape). The fits
therefore use the equivalent, regular parameters (log M, kappa, gamma) with
M the peak radiance and kappa the slope of -log L in s at the peak::

    log L = log M - kappa * s * exprel(gamma * s),  exprel(x) = (e^x - 1)/x

    beta = -kappa / gamma,  log a = log M - beta   (the report's parameters; "seed" in
                                                    names such as de_log_seed)

All functions broadcast over their arguments (directions, bins, walkers).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "lobe_axis",
    "one_minus_cos",
    "d_one_minus_cos_dtheta_p",
    "exprel",
    "exprel_prime",
    "sg_log",
    "sg_log_integral",
    "sg_mean_cosine",
    "de_log",
    "de_log_seed",
    "de_seed_from_internal",
    "de_internal_from_seed",
    "de_log_integral",
    "de_mean_cosine",
    "de_shape",
    "logsumexp",
]

LOG_TINY = -745.0  # log of the smallest positive double (subnormal)
S_ANTIPODE = np.sqrt(2.0)  # s = sqrt(1 - p.w) at the antipode, the largest s


def lobe_axis(theta_p):
    """Unit lobe axis p = (sin theta_p, 0, cos theta_p), shape ``theta_p.shape + (3,)``."""
    theta_p = np.asarray(theta_p, dtype=float)
    return np.stack([np.sin(theta_p), np.zeros_like(theta_p), np.cos(theta_p)], axis=-1)


def one_minus_cos(omega, theta_p):
    """t = 1 - p.omega = |p - omega|^2 / 2, free of cancellation near the axis.

    ``omega`` has a last axis of length 3; ``theta_p`` broadcasts against
    ``omega[..., 0]``.
    """
    omega = np.asarray(omega, dtype=float)
    dx = omega[..., 0] - np.sin(theta_p)
    dz = omega[..., 2] - np.cos(theta_p)
    return 0.5 * (dx * dx + omega[..., 1] ** 2 + dz * dz)


def d_one_minus_cos_dtheta_p(omega, theta_p):
    """d t / d theta_p = omega_z sin theta_p - omega_x cos theta_p."""
    omega = np.asarray(omega, dtype=float)
    return omega[..., 2] * np.sin(theta_p) - omega[..., 0] * np.cos(theta_p)


def exprel(x):
    """(e^x - 1)/x, equal to 1 at x = 0, accurate for all x (uses expm1)."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < 1e-8
    safe = np.where(small, 1.0, x)
    return np.where(small, 1.0 + 0.5 * x, np.expm1(safe) / safe)


_EXPREL_PRIME_SERIES = np.array(
    [1 / 2, 1 / 3, 1 / 8, 1 / 30, 1 / 144, 1 / 840, 1 / 5760, 1 / 45360, 1 / 403200]
)


def exprel_prime(x):
    """d/dx exprel(x) = (x e^x - e^x + 1)/x^2; series sum_n (n+1) x^n/(n+2)! for |x| < 0.1."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < 0.1
    safe = np.where(small, 1.0, x)
    direct = (safe * np.exp(safe) - np.expm1(safe)) / (safe * safe)
    series = np.polynomial.polynomial.polyval(x, _EXPREL_PRIME_SERIES)
    return np.where(small, series, direct)


# ----------------------------------------------------------------------------
# Spherical Gaussian
# ----------------------------------------------------------------------------
def sg_log(t, log_mu, lam):
    """log G = log mu - lambda * t, with t = 1 - p.omega."""
    return log_mu - lam * t


def _log_two_sinh_over(lam):
    """log((1 - exp(-2 lambda)) / lambda), regular at lambda -> 0 (limit log 2)."""
    lam = np.asarray(lam, dtype=float)
    small = lam < 1e-8
    safe = np.where(small, 1.0, lam)
    return np.where(small, np.log(2.0) - lam, np.log(-np.expm1(-2.0 * safe)) - np.log(safe))


def sg_log_integral(log_mu, lam):
    """log of the sphere integral of G: log mu + log(2 pi / lambda) + log(-expm1(-2 lambda)).

    Finite for every lambda >= 0 (4 pi mu at lambda = 0), no overflow at large lambda.
    """
    return log_mu + np.log(2.0 * np.pi) + _log_two_sinh_over(lam)


def sg_mean_cosine(lam):
    """Mean cosine of an SG about its axis, coth(lambda) - 1/lambda (lambda/3 for small lambda)."""
    lam = np.asarray(lam, dtype=float)
    small = lam < 1e-4
    safe = np.where(small, 1.0, lam)
    big = 1.0 / np.tanh(safe) - 1.0 / safe
    return np.where(small, lam / 3.0, big)


# ----------------------------------------------------------------------------
# Double exponential
# ----------------------------------------------------------------------------
def de_log(s, log_m, kappa, gamma):
    """log L = log M - kappa * s * exprel(gamma s), with s = sqrt(1 - p.omega)."""
    return log_m - kappa * s * exprel(gamma * s)


def de_log_seed(s, log_a, beta, gamma):
    """The master's report's form, log L = log a + beta * exp(gamma s) (for reference and tests)."""
    return log_a + beta * np.exp(gamma * s)


GAMMA_TINY = 1e-12


def de_seed_from_internal(log_m, kappa, gamma):
    """(log M, kappa, gamma) -> seed (log a, beta, gamma): beta = -kappa/gamma, log a = log M - beta.

    At |gamma| < 1e-12 the seed parameters do not exist (beta -> infinity); gamma
    is then replaced by +-1e-12 so the result stays finite (and huge).
    """
    gamma = np.asarray(gamma, dtype=float)
    g = np.where(np.abs(gamma) < GAMMA_TINY, np.where(gamma < 0, -GAMMA_TINY, GAMMA_TINY), gamma)
    beta = -np.asarray(kappa, dtype=float) / g
    return log_m - beta, beta, gamma


def de_internal_from_seed(log_a, beta, gamma):
    """Seed (log a, beta, gamma) -> (log M, kappa, gamma): log M = log a + beta, kappa = -beta gamma."""
    return log_a + beta, -beta * gamma, gamma


def logsumexp(a, axis=-1, b=None):
    """log sum(b * exp(a)) along ``axis``, stable, -inf-safe (b > 0)."""
    a = np.asarray(a, dtype=float)
    amax = np.max(a, axis=axis, keepdims=True)
    amax = np.where(np.isfinite(amax), amax, 0.0)
    e = np.exp(a - amax)
    if b is not None:
        e = e * b
    with np.errstate(divide="ignore"):
        out = np.log(np.sum(e, axis=axis, keepdims=True)) + amax
    return np.squeeze(out, axis=axis)


def _de_panels(kappa, gamma, n_panels=24):
    """Geometric panel edges on s in [0, sqrt 2], finest where the lobe drops (scale 1/kappa)."""
    smax = S_ANTIPODE
    # scale on which log L changes by O(1) near the peak
    h = 1.0 / np.maximum(np.abs(kappa) + np.abs(gamma), 1.0)
    h = np.minimum(h, smax) * 0.25
    # edges: 0, h, 2h, 4h, ... capped at smax (geometric ratio chosen to reach smax)
    ratio = np.maximum((smax / h) ** (1.0 / (n_panels - 1)), 1.0 + 1e-12)
    k = np.arange(n_panels)
    edges = h[..., None] * ratio[..., None] ** k
    edges = np.minimum(edges, smax)
    edges[..., -1] = smax
    return np.concatenate([np.zeros(edges.shape[:-1] + (1,)), edges], axis=-1)


_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)


def de_log_integral(log_m, kappa, gamma):
    """log of the sphere integral of the DE lobe.

    With mu = 1 - s^2, dOmega = 2 pi * 2 s ds on s in [0, sqrt 2]::

        log int L dOmega = log M + log(4 pi int_0^sqrt2 s exp(-kappa s exprel(gamma s)) ds)

    evaluated by 12-point Gauss-Legendre on geometric panels (refined near the
    peak at the lobe's own scale) and logsumexp, so it neither overflows nor
    loses sharp lobes. Broadcasts over the parameters.
    """
    log_m, kappa, gamma = np.broadcast_arrays(
        np.asarray(log_m, float), np.asarray(kappa, float), np.asarray(gamma, float)
    )
    edges = _de_panels(kappa, gamma)  # (..., P+1)
    lo, hi = edges[..., :-1], edges[..., 1:]
    half = 0.5 * (hi - lo)
    mid = 0.5 * (hi + lo)
    s = mid[..., None] + half[..., None] * _GL_X  # (..., P, 12)
    w = half[..., None] * _GL_W
    k = kappa[..., None, None]
    gmm = gamma[..., None, None]
    with np.errstate(divide="ignore"):
        logf = np.log(s) - k * s * exprel(gmm * s) + np.log(np.where(w > 0, w, 1.0))
    logf = np.where(w > 0, logf, -np.inf)
    flat = logf.reshape(logf.shape[:-2] + (-1,))
    return log_m + np.log(4.0 * np.pi) + logsumexp(flat, axis=-1)


def de_shape(kappa, gamma):
    """The DE lobe's bend in units of its own width, eta = gamma / (kappa + 1/sqrt 2).

    The slope of -log L in s is kappa e^(gamma s): across s in [0, S] it changes by the factor
    e^(gamma S). Taking for S the lobe's first e-fold, s = 1/kappa, or for a lobe too broad to
    fall by e the whole sphere, s = sqrt 2, smoothly (1/S = kappa + 1/sqrt 2), eta = gamma S
    is the log of that factor: 0 for a pure exponential in s, large and positive for a lobe
    with a flat top and a cliff, negative for a peak on a plateau. The MCMC's shape prior
    (mcmc.McmcSettings.de_shape_scale) is a zero-mean Gaussian in eta.
    """
    return np.asarray(gamma, dtype=float) / (np.asarray(kappa, dtype=float) + 1.0 / S_ANTIPODE)


def de_mean_cosine(kappa, gamma):
    """Mean cosine of a DE lobe about its axis, <p.omega> = 1 - <s^2> (the irradiance over
    the fluence), on the panels of :func:`de_log_integral`; 0 at kappa = 0. Broadcasts."""
    kappa, gamma = np.broadcast_arrays(np.asarray(kappa, float), np.asarray(gamma, float))
    edges = _de_panels(kappa, gamma)
    lo, hi = edges[..., :-1], edges[..., 1:]
    half = 0.5 * (hi - lo)
    s = (0.5 * (hi + lo))[..., None] + half[..., None] * _GL_X
    w = half[..., None] * _GL_W
    logf = -kappa[..., None, None] * s * exprel(gamma[..., None, None] * s)
    logf = logf - np.max(logf, axis=(-2, -1), keepdims=True)
    f = s * np.exp(logf) * w
    return 1.0 - np.sum(f * s * s, axis=(-2, -1)) / np.sum(f, axis=(-2, -1))
