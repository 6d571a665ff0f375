"""Fused numba kernels of the bin-averaged lobes: the least squares' forward model and the
MCMC log-posterior of many walkers at once.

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


@njit(cache=True, nogil=True, inline="always")
def _lobe_constants(is_de, free, x):
    """Constants of one parameter vector x for the loops below: (a, lam, kappa, gamma, series,
    1/gamma, kappa/gamma, sin theta_p, cos theta_p)."""
    P = x.shape[0]
    lam = 0.0
    kappa = 0.0
    gamma = 0.0
    series = False
    inv_g = 0.0
    c_kg = 0.0
    if is_de:
        kappa = x[1]
        gamma = x[2]
        series = abs(gamma) < 1e-3
        if not series:
            inv_g = 1.0 / gamma
            c_kg = kappa * inv_g
    else:
        lam = math.exp(x[1])
    sp = 0.0
    cp = 1.0
    if free:
        sp = math.sin(x[P - 1])
        cp = math.cos(x[P - 1])
    return x[0], lam, kappa, gamma, series, inv_g, c_kg, sp, cp


@njit(cache=True, nogil=True, inline="always")
def _log_lobe_point(is_de, free, grad, c, omega, tfix, sfix, j, k):
    """log L at sub-sample point k of folded bin j and, with ``grad``, d log L/dx_1..3
    (unused ones 0; d log L/dx_0 = 1): (log L, d1, d2, d3). ``c``: :func:`_lobe_constants`."""
    a, lam, kappa, gamma, series, inv_g, c_kg, sp, cp = c
    ox = omega[j, k, 0]
    oz = omega[j, k, 2]
    if free:
        dx = ox - sp
        dy = omega[j, k, 1]
        dz = oz - cp
        t = 0.5 * (dx * dx + dy * dy + dz * dz)
    else:
        t = tfix[j, k]
    d1 = 0.0
    d2 = 0.0
    d3 = 0.0
    if is_de:
        s = math.sqrt(t) if free else sfix[j, k]
        if series:  # |gamma s| < 1.5e-3 everywhere
            er, erp, ex = _exprel_and_prime(gamma * s)
            lg = a - kappa * s * er
            if grad:
                d1 = -s * er
                d2 = -kappa * s * s * erp
        else:  # kappa s exprel(gamma s) = (kappa/gamma)(e^{gamma s} - 1): no division
            xg = gamma * s
            ex = math.exp(xg) if xg < LOG_CLIP else math.exp(LOG_CLIP)
            em1 = ex - 1.0  # relative error eps/|x| where x is tiny, i.e. where it is ~0
            lg = a - c_kg * em1
            if grad:  # d/dkappa = -em1/gamma, d/dgamma = -(kappa/gamma)(s e^x - em1/gamma)
                d1 = -em1 * inv_g
                d2 = -c_kg * (s * ex - em1 * inv_g)
        if grad and free and s > 1e-150:  # d log L/ds = -kappa e^{gamma s}, ds/dtheta_p = dt/(2 s)
            d3 = -kappa * ex * (oz * sp - ox * cp) / (2.0 * s)
    else:
        lg = a - lam * t
        if grad:
            d1 = -lam * t
            if free:
                d2 = -lam * (oz * sp - ox * cp)
    if lg > LOG_CLIP:
        lg = LOG_CLIP
    return lg, d1, d2, d3


@njit(cache=True, nogil=True, inline="always")
def _bin_average(is_de, free, grad, c, omega, w, tfix, sfix, j):
    """Bin average m_j over the sub-sample points of folded bin j and, with ``grad``, its
    derivatives: (m, dm/dx_1, dm/dx_2, dm/dx_3) (dm/dx_0 = m)."""
    m = 0.0
    g1 = 0.0
    g2 = 0.0
    g3 = 0.0
    for k in range(w.shape[1]):
        lg, d1, d2, d3 = _log_lobe_point(is_de, free, grad, c, omega, tfix, sfix, j, k)
        wl = w[j, k] * math.exp(lg)
        m += wl
        if grad:
            g1 += wl * d1
            g2 += wl * d2
            g3 += wl * d3
    return m, g1, g2, g3


@njit(cache=True, nogil=True, inline="always")
def _log_sqrt_det(Fm, Lc, P):
    """log sqrt(det F) of the symmetric P x P matrix in the lower triangle of Fm, by Cholesky
    into Lc; -inf where F is not positive definite."""
    ld = 0.0
    for p in range(P):
        for q in range(p + 1):
            v = Fm[p, q]
            for r_ in range(q):
                v -= Lc[p, r_] * Lc[q, r_]
            if p == q:
                if not (v > 0.0) or not math.isfinite(v):
                    return -math.inf
                Lc[p, p] = math.sqrt(v)
                ld += math.log(Lc[p, p])
            else:
                Lc[p, q] = v / Lc[q, q]
    return ld


def _make_kernels(is_de, free, grad):
    """The two kernels compiled for one (model, axis, derivatives) case. The flags are
    compile-time constants of the closures, so every branch on them is resolved at compile time
    (twice as fast as run-time flags, measured); numba caches each closure separately."""

    @njit(cache=True, nogil=True)
    def predict(x, omega, w, tfix, sfix, m, jac):
        P = x.shape[0]
        c = _lobe_constants(is_de, free, x)
        for j in range(w.shape[0]):
            mj, g1, g2, g3 = _bin_average(is_de, free, grad, c, omega, w, tfix, sfix, j)
            m[j] = mj
            if grad:
                jac[j, 0] = mj
                jac[j, 1] = g1
                if P > 2:
                    jac[j, 2] = g2
                if P > 3:
                    jac[j, 3] = g3

    @njit(cache=True, nogil=True)
    def posterior(X, omega, w, tfix, sfix, d, isig, chi2, logprior):
        W, P = X.shape
        g = np.empty(MAXP)
        Fm = np.empty((MAXP, MAXP))
        Lc = np.empty((MAXP, MAXP))
        for i in range(W):
            c = _lobe_constants(is_de, free, X[i])
            acc = 0.0
            for p in range(P):
                for q in range(P):
                    Fm[p, q] = 0.0
            for j in range(w.shape[0]):
                m, g[1], g[2], g[3] = _bin_average(is_de, free, grad, c, omega, w, tfix, sfix, j)
                r = (m - d[j]) * isig[j]
                acc += r * r
                if grad:  # Fisher information of the bin averages
                    g[0] = m
                    iv = isig[j] * isig[j]
                    for p in range(P):
                        gp = g[p] * iv
                        for q in range(p + 1):
                            Fm[p, q] += gp * g[q]
            chi2[i] = acc
            logprior[i] = _log_sqrt_det(Fm, Lc, P) if grad else 0.0

    return predict, posterior


_KERNELS = {}


def _kernels(is_de, free, grad):
    key = (bool(is_de), bool(free), bool(grad))
    if key not in _KERNELS:
        _KERNELS[key] = _make_kernels(*key)
    return _KERNELS[key]


def predict_bins(is_de, free, grad, x, omega, w, tfix, sfix, m, jac):
    """Bin averages m[j] of the lobe with parameters x (scaled units) at every folded bin j;
    with ``grad`` also jac[j, p] = dm_j/dx_p (the least squares' forward model).

    ``omega`` (J, K, 3) and ``w`` (J, K) are the sub-sample directions and weights, ``tfix``,
    ``sfix`` (J, K) t = 1 - p.w and sqrt(t) of the fixed axis (unused, any shape, when ``free``).
    """
    _kernels(is_de, free, grad)[0](x, omega, w, tfix, sfix, m, jac)


def log_posterior_walkers(is_de, free, jeffreys, X, omega, w, tfix, sfix, d, isig, chi2, logprior):
    """chi2[i] = sum_j ((m_j(X[i]) - d_j) isig_j)^2; with ``jeffreys``,
    logprior[i] = log sqrt(det sum_j isig_j^2 dm_j/dX dm_j/dX^T) (-inf where F is not positive
    definite), else 0. Arguments as in :func:`predict_bins`.
    """
    _kernels(is_de, free, jeffreys)[1](X, omega, w, tfix, sfix, d, isig, chi2, logprior)
    return chi2


def warm_up():
    """Compile (or load from cache) the kernels once, e.g. before forking workers."""
    om = np.zeros((1, 1, 3))
    om[0, 0, 2] = 1.0
    w = np.ones((1, 1))
    one = np.zeros((1, 1))
    for is_de in (False, True):
        for free in (False, True):
            P = 2 + is_de + free
            for grad in (False, True):
                predict_bins(is_de, free, grad, np.zeros(P), om, w, one, one, np.zeros(1), np.zeros((1, P)))
                log_posterior_walkers(is_de, free, grad, np.zeros((1, P)), om, w, one, one, np.zeros(1), np.ones(1),
                                      np.zeros(1), np.zeros(1))
