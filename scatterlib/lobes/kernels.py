"""Fused numba kernels of the bin-averaged lobes: the least squares' forward model and the
MCMC log-posterior of many walkers at once.

Same formulas as :mod:`scatterlib.lobes.forward` (tested against it). Each evaluation is two
passes: one over every sub-sample point of every bin (the lobe, weighted, and its derivatives,
into scratch arrays), then one over the bins (the sums over each bin's points, the chi^2 and the
Fisher information F = J^T W J of the bin-averaged model, whose log sqrt(det F) is the log of the
Jeffreys prior, :mod:`scatterlib.lobes.mcmc`). The point pass has no branches and no library
calls, so LLVM turns it into SIMD code (AVX2 or AVX-512, 4-8 points per instruction); its
exponential is :func:`exp_fast`, because numba's ``math.exp`` is a scalar libm call (numba
vectorises it only with Intel's SVML, which PyPI's llvmlite does not carry).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

LOG_CLIP = 700.0
MAXP = 4  # parameters at most (DE with a free axis)
# FMA contraction only: no reassociation, so every sum is taken in the order written
FASTMATH = {"contract"}

# ----------------------------------------------------------------------------------------------
# exp without libm
# ----------------------------------------------------------------------------------------------
_LOG2E = 1.4426950408889634
_LN2_HI = 0.6931471803691238  # ln 2 split in two (Cody & Waite 1980): n * _LN2_HI is exact
_LN2_LO = 1.9082149292705877e-10
EXP_MIN = -708.0  # below it exp_fast returns 0 (e^-708 = 3.3e-308, the normal range's edge)
EXP_MAX = 709.0  # above it exp_fast returns e^709 (8.2e307, finite)


@intrinsic
def _f64_from_bits(typingctx, bits):
    """The float64 whose IEEE-754 bit pattern is the int64 ``bits``."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.float64))

    return sig, codegen


@njit(cache=True, nogil=True, inline="always", fastmath=FASTMATH)
def exp_fast(x):
    """e^x within 2 ulp (tests/unit/test_lobes_kernels.py), branch-free so that loops calling it
    vectorise (1.1 ns a value against libm's 5 ns, AVX2); 0 below ``EXP_MIN``, e^709 above
    ``EXP_MAX``, NaN for NaN.

    Cody-Waite reduction x = n ln 2 + r, |r| <= ln(2)/2, the Taylor polynomial of e^r to degree
    13 (truncation error r^14/14! < 2e-17 relative), and 2^n put into the exponent bits.
    """
    y = min(max(x, EXP_MIN), EXP_MAX)
    n = math.floor(y * _LOG2E + 0.5)
    r = (y - n * _LN2_HI) - n * _LN2_LO
    p = 1.0 / 6227020800.0
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    e = p * _f64_from_bits((np.int64(n) + 1023) << 52)
    return 0.0 if x < EXP_MIN else (e if x >= EXP_MIN else x)  # NaN stays NaN


# ----------------------------------------------------------------------------------------------
# One sub-sample point
# ----------------------------------------------------------------------------------------------
@njit(cache=True, nogil=True, inline="always")
def _lobe_constants(is_de, free, x):
    """Constants of one parameter vector x for the passes below: (a, lam, kappa, gamma, series,
    1/gamma, kappa/gamma, sin theta_p, cos theta_p). ``series``: |gamma| < 1e-3, where the DE
    lobe is evaluated by exprel's series (no division by gamma)."""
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


@njit(cache=True, nogil=True, inline="always", fastmath=FASTMATH)
def _log_lobe_point(is_de, free, grad, series, c, omega, tfix, sfix, n):
    """log L at sub-sample point n and, with ``grad``, d log L/dx_1..3 (unused ones 0;
    d log L/dx_0 = 1): (log L, d1, d2, d3). ``c``: :func:`_lobe_constants`; ``series`` its
    series flag, passed as a constant so that each case is a loop of its own."""
    a, lam, kappa, gamma, _, inv_g, c_kg, sp, cp = c
    ox = omega[0, n]
    oz = omega[2, n]
    if free:  # t = 1 - p.omega = |p - omega|^2 / 2, no cancellation near the axis
        dx = ox - sp
        dy = omega[1, n]
        dz = oz - cp
        t = 0.5 * (dx * dx + dy * dy + dz * dz)
    else:
        t = tfix[n]
    d1 = 0.0
    d2 = 0.0
    d3 = 0.0
    if is_de:
        s = math.sqrt(t) if free else sfix[n]
        xg = gamma * s
        if series:  # |gamma s| < 1.5e-3: exprel and its derivative by their series (error < x^5/720)
            er = 1.0 + xg * (0.5 + xg * (1.0 / 6.0 + xg * (1.0 / 24.0 + xg * (1.0 / 120.0))))
            erp = 0.5 + xg * (1.0 / 3.0 + xg * (1.0 / 8.0 + xg * (1.0 / 30.0 + xg * (1.0 / 144.0))))
            ex = 1.0 + xg * er
            lg = a - kappa * s * er
            if grad:
                d1 = -s * er
                d2 = -kappa * s * s * erp
        else:  # kappa s exprel(gamma s) = (kappa/gamma)(e^{gamma s} - 1): no division
            ex = exp_fast(min(xg, LOG_CLIP))
            em1 = ex - 1.0  # relative error eps/|x| where x is tiny, i.e. where it is ~0
            lg = a - c_kg * em1
            if grad:  # d/dkappa = -em1/gamma, d/dgamma = -(kappa/gamma)(s e^x - em1/gamma)
                d1 = -em1 * inv_g
                d2 = -c_kg * (s * ex - em1 * inv_g)
        if grad and free:  # d log L/ds = -kappa e^{gamma s}, ds/dtheta_p = dt/(2 s); 0 on the axis
            half_inv_s = 0.5 / s if s > 1e-150 else 0.0
            d3 = -kappa * ex * (oz * sp - ox * cp) * half_inv_s
    else:
        lg = a - lam * t
        if grad:
            d1 = -lam * t
            if free:
                d2 = -lam * (oz * sp - ox * cp)
    return min(lg, LOG_CLIP), d1, d2, d3


# ----------------------------------------------------------------------------------------------
# The two passes
# ----------------------------------------------------------------------------------------------
@njit(cache=True, nogil=True, inline="always", fastmath=FASTMATH)
def _point_pass(is_de, free, grad, series, c, omega, w, tfix, sfix, wl, wg1, wg2, wg3):
    """wl[n] = w[n] L(omega_n) and, with ``grad``, wg_i[n] = wl[n] d log L/dx_i at every point
    (the vectorised loop)."""
    for n in range(w.shape[0]):
        lg, d1, d2, d3 = _log_lobe_point(is_de, free, grad, series, c, omega, tfix, sfix, n)
        v = w[n] * exp_fast(lg)
        wl[n] = v
        if grad:
            wg1[n] = v * d1
            if is_de or free:
                wg2[n] = v * d2
            if is_de and free:
                wg3[n] = v * d3


@njit(cache=True, nogil=True, inline="always")
def _lobe_points(is_de, free, grad, c, omega, w, tfix, sfix, wl, wg1, wg2, wg3):
    """:func:`_point_pass` with the series flag of ``c`` made a constant."""
    if is_de and c[4]:
        _point_pass(is_de, free, grad, True, c, omega, w, tfix, sfix, wl, wg1, wg2, wg3)
    else:
        _point_pass(is_de, free, grad, False, c, omega, w, tfix, sfix, wl, wg1, wg2, wg3)


@njit(cache=True, nogil=True, inline="always")
def _bin_sums(grad, P, wl, wg1, wg2, wg3, j, K):
    """Bin average m_j of folded bin j (points j K .. j K + K - 1) and, with ``grad``, its
    derivatives: (m, dm/dx_1, dm/dx_2, dm/dx_3) (dm/dx_0 = m)."""
    m = 0.0
    g1 = 0.0
    g2 = 0.0
    g3 = 0.0
    for n in range(j * K, (j + 1) * K):
        m += wl[n]
        if grad:
            g1 += wg1[n]
            if P > 2:
                g2 += wg2[n]
            if P > 3:
                g3 += wg3[n]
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

    P = 2 + is_de + free  # a compile-time constant: the loops over parameters unroll

    @njit(cache=True, nogil=True)
    def predict(x, omega, w, tfix, sfix, m, jac):
        J = m.shape[0]
        K = w.shape[0] // J
        wl = np.empty(w.shape[0])
        wg = np.empty((3, w.shape[0] if grad else 1))
        c = _lobe_constants(is_de, free, x)
        _lobe_points(is_de, free, grad, c, omega, w, tfix, sfix, wl, wg[0], wg[1], wg[2])
        for j in range(J):
            mj, g1, g2, g3 = _bin_sums(grad, P, wl, wg[0], wg[1], wg[2], j, K)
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
        W = X.shape[0]
        J = d.shape[0]
        K = w.shape[0] // J
        wl = np.empty(w.shape[0])
        wg = np.empty((3, w.shape[0] if grad else 1))
        g = np.empty(MAXP)
        Fm = np.empty((MAXP, MAXP))
        Lc = np.empty((MAXP, MAXP))
        for i in range(W):
            c = _lobe_constants(is_de, free, X[i])
            _lobe_points(is_de, free, grad, c, omega, w, tfix, sfix, wl, wg[0], wg[1], wg[2])
            acc = 0.0
            for p in range(P):
                for q in range(P):
                    Fm[p, q] = 0.0
            for j in range(J):
                m, g[1], g[2], g[3] = _bin_sums(grad, P, wl, wg[0], wg[1], wg[2], j, K)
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

    The J bins' K sub-sample points are laid out flat, bin after bin (N = J K): ``omega``
    (3, N) their directions' x, y, z, ``w`` (N,) their weights, ``tfix``, ``sfix`` (N,)
    t = 1 - p.omega and sqrt(t) of the fixed axis (unused, any length, when ``free``);
    :meth:`scatterlib.lobes.forward.Geometry.kernel_args` builds them.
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
    om = np.zeros((3, 1))
    om[2, 0] = 1.0
    w = np.ones(1)
    one = np.zeros(1)
    for is_de in (False, True):
        for free in (False, True):
            P = 2 + is_de + free
            for grad in (False, True):
                predict_bins(is_de, free, grad, np.zeros(P), om, w, one, one, np.zeros(1), np.zeros((1, P)))
                log_posterior_walkers(is_de, free, grad, np.zeros((1, P)), om, w, one, one, np.zeros(1), np.ones(1),
                                      np.zeros(1), np.zeros(1))
