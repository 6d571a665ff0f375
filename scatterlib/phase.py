"""Henyey-Greenstein phase function: pdf beside its sampler.

``mu`` is the cosine between incoming and outgoing propagation directions. The sampler is
the cancellation-free inversion of docs/physics.md, "Henyey-Greenstein phase function": it
returns 1 - mu and 1 + mu directly, so 1 - mu keeps full relative precision at g = 0.999 and
no g = 0 branch is needed. :func:`hg_sample` and :func:`hg_cos_sin` have OpenCL twins of the
same names in ``scatterlib/kernels/transport.cl`` (:mod:`scatterlib.mirror`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, vectorize


@vectorize(["float64(float64, float64)"], cache=True)
def hg_pdf(mu, g):
    """p(mu) per steradian: (1 - g^2) / (4 pi (1 + g^2 - 2 g mu)^1.5); integrates to 1 over 4 pi.

    A numpy ufunc that numba kernels call directly (the renderer's MIS weights use it)."""
    q = 1.0 + g * g - 2.0 * g * mu
    return (1.0 - g * g) / (4.0 * math.pi * q * math.sqrt(q))


def hg_cdf(mu, g):
    """P(cos <= mu) of the HG distribution (closed form), for sampler tests."""
    mu = np.asarray(mu, dtype=float)
    if g == 0.0:
        return 0.5 * (mu + 1.0)
    return (1.0 - g * g) / (2.0 * g) * (1.0 / np.sqrt(1.0 + g * g - 2.0 * g * mu) - 1.0 / (1.0 + g))


@njit(cache=True)
def hg_sample(xi, g):
    """Map a uniform xi in (0, 1) to (1 - mu, 1 + mu) of a Henyey-Greenstein cosine.

    d = (1 - g)(1 - xi) + (1 + g) xi
    1 - mu = 2 (1 - g)^2 (1 - xi) (1 + g xi) / d^2
    1 + mu = 2 (1 + g)^2 xi ((1 - g)(1 - xi) + xi) / d^2
    """
    d = (1.0 - g) * (1.0 - xi) + (1.0 + g) * xi
    inv_d2 = 1.0 / (d * d)
    omm = 2.0 * (1.0 - g) * (1.0 - g) * (1.0 - xi) * ((1.0 + g) * xi + (1.0 - xi)) * inv_d2
    opm = 2.0 * (1.0 + g) * (1.0 + g) * xi * ((1.0 - g) * (1.0 - xi) + xi) * inv_d2
    return omm, opm


@njit(cache=True)
def hg_cos_sin(xi, g):
    """(cos theta, sin theta) of a sampled HG deflection, each from its accurate side."""
    omm, opm = hg_sample(xi, g)
    mu = 1.0 - omm if omm < opm else opm - 1.0
    return mu, math.sqrt(omm * opm)


@vectorize(["float64(float64, float64)"], cache=True)
def hg_one_minus_mu(xi, g):
    """Vectorised 1 - mu of the sampler (numpy ufunc), for tests."""
    return hg_sample(xi, g)[0]


@vectorize(["float64(float64, float64)"], cache=True)
def hg_mu(xi, g):
    """Vectorised mu of the sampler (numpy ufunc), for tests."""
    return hg_cos_sin(xi, g)[0]
