"""Fused numba kernel for the MCMC log-likelihood (chi^2 of many walkers at once).

Same formulas as :mod:`scatterlib.lobes.forward`; one pass over the
sub-sample points per walker without temporaries (the numpy version spends
most of its time allocating and re-reading ``(walkers, J, K)`` arrays).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

LOG_CLIP = 700.0


@njit(cache=True, nogil=True)
def chi2_walkers(is_de, free, X, omega, w, tfix, sfix, d, isig, out):
    """out[i] = sum_j ((m_j(X[i]) - d_j) * isig_j)^2 for every walker i."""
    W = X.shape[0]
    J, K = w.shape
    for i in range(W):
        a = X[i, 0]
        lam = 0.0
        kappa = 0.0
        gamma = 0.0
        if is_de:
            kappa = X[i, 1]
            gamma = X[i, 2]
        else:
            lam = math.exp(X[i, 1])
        sp = 0.0
        cp = 1.0
        if free:
            tp = X[i, X.shape[1] - 1]
            sp = math.sin(tp)
            cp = math.cos(tp)
        acc = 0.0
        for j in range(J):
            m = 0.0
            for k in range(K):
                if free:
                    dx = omega[j, k, 0] - sp
                    dy = omega[j, k, 1]
                    dz = omega[j, k, 2] - cp
                    t = 0.5 * (dx * dx + dy * dy + dz * dz)
                else:
                    t = tfix[j, k]
                if is_de:
                    s = math.sqrt(t) if free else sfix[j, k]
                    x = gamma * s
                    if abs(x) < 1e-3:  # series, error < x^4/120 relative
                        er = 1.0 + x * (0.5 + x * (1.0 / 6.0 + x * (1.0 / 24.0)))
                    else:  # cancellation costs < 1e-13 relative here
                        er = (math.exp(x) - 1.0) / x
                    lg = a - kappa * s * er
                else:
                    lg = a - lam * t
                if lg > LOG_CLIP:
                    lg = LOG_CLIP
                m += w[j, k] * math.exp(lg)
            r = (m - d[j]) * isig[j]
            acc += r * r
        out[i] = acc
    return out


def warm_up():
    """Compile (or load from cache) the kernel once, e.g. before forking workers."""
    X = np.zeros((1, 4))
    om = np.zeros((1, 1, 3))
    om[0, 0, 2] = 1.0
    w = np.ones((1, 1))
    out = np.zeros(1)
    chi2_walkers(True, True, X, om, w, np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1), np.ones(1), out)
