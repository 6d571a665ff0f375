"""Fused numba kernel for the MCMC log-posterior of many walkers at once.

Same formulas as :mod:`scatterlib.lobes.forward` (tested against it); one pass over the
sub-sample points per walker without temporaries (the numpy version spends most of its
time allocating and re-reading ``(walkers, J, K)`` arrays). The pass gives both the
chi^2 and the Fisher information F = J^T W J of the bin-averaged model, whose
log sqrt(det F) is the log of the Jeffreys prior (:mod:`scatterlib.lobes.mcmc`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

LOG_CLIP = 700.0
MAXP = 4  # parameters at most (DE with a free axis)


@njit(cache=True, nogil=True, inline="always")
def _exprel_and_prime(x):
    """exprel(x) = (e^x - 1)/x and its derivative (e^x - exprel)/x; series for |x| < 1e-3."""
    if abs(x) < 1e-3:  # errors < x^4/120 and x^4/144 (relative)
        er = 1.0 + x * (0.5 + x * (1.0 / 6.0 + x * (1.0 / 24.0)))
        erp = 0.5 + x * (1.0 / 3.0 + x * (1.0 / 8.0 + x * (1.0 / 30.0)))
        return er, erp, 1.0 + x * er
    ex = math.exp(x) if x < LOG_CLIP else math.exp(LOG_CLIP)
    er = math.expm1(x) / x if x < LOG_CLIP else ex / x
    return er, (ex - er) / x, ex


@njit(cache=True, nogil=True)
def log_posterior_walkers(is_de, free, jeffreys, X, omega, w, tfix, sfix, d, isig, chi2, logprior):
    """chi2[i] = sum_j ((m_j(X[i]) - d_j) isig_j)^2; with ``jeffreys``,
    logprior[i] = log sqrt(det sum_j isig_j^2 dm_j/dX dm_j/dX^T) (-inf where F is not positive
    definite), else 0.

    ``tfix``, ``sfix`` are t = 1 - p.w and sqrt(t) at the sub-sample points of the fixed axis
    (unused when ``free``).
    """
    W, P = X.shape
    J, K = w.shape
    g = np.empty(MAXP)
    Fm = np.empty((MAXP, MAXP))
    Lc = np.empty((MAXP, MAXP))
    for i in range(W):
        a = X[i, 0]
        lam = 0.0
        kappa = 0.0
        gamma = 0.0
        series = False
        inv_g = 0.0
        c_kg = 0.0
        if is_de:
            kappa = X[i, 1]
            gamma = X[i, 2]
            series = abs(gamma) < 1e-3
            if not series:
                inv_g = 1.0 / gamma
                c_kg = kappa * inv_g
        else:
            lam = math.exp(X[i, 1])
        sp = 0.0
        cp = 1.0
        if free:
            tp = X[i, P - 1]
            sp = math.sin(tp)
            cp = math.cos(tp)
        acc = 0.0
        for p in range(P):
            for q in range(P):
                Fm[p, q] = 0.0
        for j in range(J):
            m = 0.0
            for p in range(P):
                g[p] = 0.0
            for k in range(K):
                ox = omega[j, k, 0]
                oz = omega[j, k, 2]
                if free:
                    dx = ox - sp
                    dy = omega[j, k, 1]
                    dz = oz - cp
                    t = 0.5 * (dx * dx + dy * dy + dz * dz)
                else:
                    t = tfix[j, k]
                if is_de:
                    s = math.sqrt(t) if free else sfix[j, k]
                    if series:  # |gamma s| < 1.5e-3 everywhere
                        er, erp, ex = _exprel_and_prime(gamma * s)
                        lg = a - kappa * s * er
                    else:  # kappa s exprel(gamma s) = (kappa/gamma)(e^{gamma s} - 1): no division
                        x = gamma * s
                        ex = math.exp(x) if x < LOG_CLIP else math.exp(LOG_CLIP)
                        em1 = ex - 1.0  # relative error eps/|x| where x is tiny, i.e. where it is ~0
                        lg = a - c_kg * em1
                else:
                    lg = a - lam * t
                if lg > LOG_CLIP:
                    lg = LOG_CLIP
                wl = w[j, k] * math.exp(lg)
                m += wl
                if jeffreys:
                    g[0] += wl
                    if is_de:
                        if series:
                            g[1] -= wl * s * er
                            g[2] -= wl * kappa * s * s * erp
                        else:  # d/dkappa = -em1/gamma, d/dgamma = -(kappa/gamma)(s e^x - em1/gamma)
                            g[1] -= wl * em1 * inv_g
                            g[2] -= wl * c_kg * (s * ex - em1 * inv_g)
                        if free and s > 1e-150:
                            dt = oz * sp - ox * cp
                            g[3] -= wl * kappa * ex * dt / (2.0 * s)
                    else:
                        g[1] -= wl * lam * t
                        if free:
                            g[2] -= wl * lam * (oz * sp - ox * cp)
            r = (m - d[j]) * isig[j]
            acc += r * r
            if jeffreys:
                iv = isig[j] * isig[j]
                for p in range(P):
                    gp = g[p] * iv
                    for q in range(p + 1):
                        Fm[p, q] += gp * g[q]
        chi2[i] = acc
        if not jeffreys:
            logprior[i] = 0.0
            continue
        # log sqrt(det F) by Cholesky (lower triangle of Fm)
        ld = 0.0
        ok = True
        for p in range(P):
            for q in range(p + 1):
                v = Fm[p, q]
                for r_ in range(q):
                    v -= Lc[p, r_] * Lc[q, r_]
                if p == q:
                    if not (v > 0.0) or not math.isfinite(v):
                        ok = False
                        break
                    Lc[p, p] = math.sqrt(v)
                    ld += math.log(Lc[p, p])
                else:
                    Lc[p, q] = v / Lc[q, q]
            if not ok:
                break
        logprior[i] = ld if ok else -math.inf
    return chi2


def warm_up():
    """Compile (or load from cache) the kernel once, e.g. before forking workers."""
    om = np.zeros((1, 1, 3))
    om[0, 0, 2] = 1.0
    w = np.ones((1, 1))
    one = np.zeros((1, 1))
    log_posterior_walkers(True, True, True, np.zeros((1, 4)), om, w, one, one, np.zeros(1), np.ones(1),
                          np.zeros(1), np.zeros(1))
