"""The master's report's starting estimates (its section 4.2), per spatial bin.

Spherical Gaussian: p = E/|E| (the vector irradiance of the *scattered* light),
then log mu and lambda from a weighted linear regression of log L on
t = 1 - p.omega (log G = log mu - lambda t).

Double exponential (the report's steps 1-4):
1. p and M from the peak bin (theta_p negative when the peak lies at phi ~ pi).
2. gamma = 2 log[(log L(w2) - log L(w1)) / (log L(w1) - log M)], p.w1 = 3/4, p.w2 = 0
   (log L at those cosines: weighted mean over the bins with counts nearest in t).
3. log a by the linear regression log L - log M e^{gamma s} = log a (1 - e^{gamma s}).
4. beta = log M - log a.
Step 3 is solved in the regular form log L - log M = -kappa s exprel(gamma s),
kappa = -beta gamma, which has the same residuals (so the same estimate) and
survives gamma = 0.

The regressions are weighted by the log-space inverse variance (L/sigma)^2 of
each bin with counts (the report's were unweighted; with Monte-Carlo noise the
unweighted version is dominated by bins holding one or two photons).
All inputs are the *scaled, folded* data of :func:`scatterlib.lobes.data.prepare`.
"""

from __future__ import annotations

import numpy as np

from . import forward as F
from . import models as M
from .data import AngularGrid, LobeData


def wrap_angle(a):
    """Wrap to (-pi, pi]."""
    a = np.asarray(a, float)
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def irradiance_from_data(data: LobeData, grid: AngularGrid):
    """(E_rho, E_z) of the scaled data: sum of d omega dOmega over folded bins."""
    om = grid.omega_folded
    sa = grid.solid_angle_folded
    d = np.where(data.used, data.d, 0.0)
    return float(np.sum(d * om[:, 0] * sa)), float(np.sum(d * om[:, 2] * sa))


def axis_from_irradiance(e_rho, e_z):
    """theta_p of p = E/|E| (0 if E vanishes)."""
    if not (np.isfinite(e_rho) and np.isfinite(e_z)) or (e_rho == 0 and e_z == 0):
        return 0.0
    return float(np.arctan2(e_rho, e_z))


def _weights(data):
    pos = data.used & (data.d > 0)
    w = np.where(pos, (data.d / data.sigma) ** 2, 0.0)
    return pos, w


def sg_start(data: LobeData, grid: AngularGrid, irradiance=None):
    """The report's SG estimate: (theta_p, x = [log_mu, log_lambda]) in scaled units."""
    e = irradiance if irradiance is not None else irradiance_from_data(data, grid)
    theta_p = axis_from_irradiance(*e)
    t = M.one_minus_cos(grid.omega_folded, theta_p)
    pos, w = _weights(data)
    lam, log_mu = 1.0, 0.0
    if np.count_nonzero(pos) >= 2:
        y = np.log(np.where(pos, data.d, 1.0))
        sw = np.sum(w)
        tm, ym = np.sum(w * t) / sw, np.sum(w * y) / sw
        var = np.sum(w * (t - tm) ** 2)
        if var > 0:
            slope = np.sum(w * (t - tm) * (y - ym)) / var
            lam = -slope
            log_mu = ym + lam * tm
    lo, hi = F.LOG_LAMBDA_BOUNDS
    if not np.isfinite(lam) or lam <= np.exp(lo):
        lam = 1.0
    log_lam = float(np.clip(np.log(lam), lo + 1e-6, hi - 1e-6))
    if not np.isfinite(log_mu):
        log_mu = 0.0
    log_mu = float(np.clip(log_mu, F.LOG_AMP_BOUNDS[0] + 1e-6, F.LOG_AMP_BOUNDS[1] - 1e-6))
    return theta_p, np.array([log_mu, log_lam])


def _log_l_near(t, target, logd, w, pos):
    """Weighted mean of log L over bins with counts whose t is nearest ``target``."""
    if not np.any(pos):
        return np.nan
    dist = np.abs(t - target)
    dist = np.where(pos, dist, np.inf)
    dmin = np.min(dist)
    sel = pos & (dist <= dmin + 0.02)
    return float(np.sum(w[sel] * logd[sel]) / np.sum(w[sel]))


def de_start(data: LobeData, grid: AngularGrid):
    """The report's DE estimate: (theta_p, x = [log_m, kappa, gamma]) in scaled units.

    Also returns the report's parameters (log a, beta, gamma) in scaled units.
    """
    om = grid.omega_folded
    d = np.where(data.used, data.d, -np.inf)
    j = int(np.argmax(d))
    theta_c = float(np.arccos(np.clip(om[j, 2], -1, 1)))
    theta_p = theta_c if om[j, 0] >= 0 else -theta_c
    pos, w = _weights(data)
    if not np.any(pos):
        x = np.array([0.0, 1.0, 0.0])
        return theta_p, x, np.array(M.de_seed_from_internal(*x))
    log_m = float(np.log(data.d[j]))
    t = M.one_minus_cos(om, theta_p)
    s = np.sqrt(t)
    logd = np.log(np.where(pos, data.d, 1.0))
    l1 = _log_l_near(t, 0.25, logd, w, pos)
    l2 = _log_l_near(t, 1.0, logd, w, pos)
    gamma = 0.0
    with np.errstate(all="ignore"):
        ratio = (l2 - l1) / (l1 - log_m)
        if np.isfinite(ratio) and ratio > 0:
            gamma = 2.0 * np.log(ratio)
    if not np.isfinite(gamma):
        gamma = 0.0
    gamma = float(np.clip(gamma, F.GAMMA_BOUNDS[0] + 1e-6, F.GAMMA_BOUNDS[1] - 1e-6))
    z = s * M.exprel(gamma * s)
    y = logd - log_m
    den = np.sum(w * z * z)
    kappa = float(-np.sum(w * z * y) / den) if den > 0 else 1.0
    if not np.isfinite(kappa):
        kappa = 1.0
    kappa = float(np.clip(kappa, F.KAPPA_BOUNDS[0] + 1e-6, F.KAPPA_BOUNDS[1] - 1e-6))
    x = np.array([log_m, kappa, gamma])
    return theta_p, x, np.array(M.de_seed_from_internal(*x))


def start(spec: F.ModelSpec, data: LobeData, grid: AngularGrid, irradiance=None):
    """Starting (theta_p, x0) for ``spec``: free variants append theta_p to x0."""
    if spec.model == "sg":
        theta_p, x = sg_start(data, grid, irradiance)
    else:
        theta_p, x, _ = de_start(data, grid)
    if spec.variant == "free":
        x = np.append(x, theta_p)
    return theta_p, x
