"""Coordinates in which emcee samples a lobe posterior, and their maps to the fitted parameters.

The likelihood, the prior and every stored statistic are defined in the fitted parameters
x of :mod:`scatterlib.lobes.forward`; emcee may walk in other coordinates u = u(x) in which
the posterior is closer to Gaussian (shorter autocorrelation times). The log density in u is
the log density in x plus log |det dx/du| (change of variables), so the posterior, and the
meaning of either prior (flat in x, or Jeffreys, which is invariant), are the same.

* :class:`Identity` (SG, and DE with ``de_coords = "native"``): u = x.
* :class:`Anchors` (DE by default): the lobe's log radiance at three equally spaced values
  of s = sqrt(1 - p.w),

      u = (l0, l1, l2) = (log L(0), log L(h), log L(2h))   [, theta_p]

  with log L(s) = log M - (kappa/gamma)(e^{gamma s} - 1). The data pin down log L where they
  have signal, so the l's are nearly linear functions of the data and nearly Gaussian,
  whereas (kappa, gamma) trade off along a curved ridge (a steeper start with a stronger
  bend draws nearly the same curve). Inverse, in closed form: with a = l0 - l1 and
  b = l1 - l2, b/a = e^{gamma h}, so

      gamma = y / h,  y = log b - log a,   kappa = a / (h exprel(y)),   log M = l0,

  defined for a > 0 and b > 0 (kappa > 0); everything else lies outside the image of the
  bounds and gets log density -inf, as do points whose x is outside the bounds.
  |det dx/du| = 1 / (b h^2 exprel(y)): (l0, l1, l2) -> (l0, a, b) has determinant 1,
  (a, b) -> (a, y) 1/b, and (a, y) -> (kappa, gamma) 1/(h^2 exprel(y)).

The step h is chosen per bin from the least-squares fit by :func:`anchor_step`.
"""

from __future__ import annotations

import numpy as np

from . import forward as F
from . import models as M

ANCHOR_SPAN_QUANTILE = 0.9  # 2h = this quantile of s under the Fisher weights (m/sigma)^2, see anchor_step
H_MIN, H_MAX = 1e-3, M.S_ANTIPODE / 2  # 2h at most the largest s (antipode)


class Identity:
    """Sample the fitted parameters themselves."""

    name = "native"

    def to_sampled(self, x):
        """u(x) for one point x (P,)."""
        return np.array(x, float)

    def jacobian(self, x):
        """du/dx at x, (P, P)."""
        return np.eye(np.size(x))

    def from_sampled(self, U):
        """x(u) and log |det dx/du| for walkers U (W, P): ((W, P), (W,))."""
        U = np.atleast_2d(np.asarray(U, float))
        return U, np.zeros(U.shape[0])


class Anchors:
    """DE in anchor coordinates (log L(0), log L(h), log L(2h) [, theta_p]); see the module text.

    Args:
        h: spacing of the anchors in s (> 0).
        free: whether theta_p is the last parameter (passed through unchanged).

    Raises:
        ValueError: h is not a positive finite number.
    """

    name = "anchor"

    def __init__(self, h: float, free: bool):
        if not (np.isfinite(h) and h > 0):
            raise ValueError("the anchor spacing h must be positive")
        self.h = float(h)
        self.free = bool(free)

    def to_sampled(self, x):
        """u(x): log L at s = 0, h, 2h (and theta_p) for one point x = (log M, kappa, gamma [, theta_p])."""
        x = np.asarray(x, float)
        s = self.h * np.arange(3.0)
        u = M.de_log(s, x[0], x[1], x[2])
        return np.concatenate([u, x[3:]])

    def jacobian(self, x):
        """du/dx at x, (P, P): dl_k/dkappa = -s_k exprel(gamma s_k), dl_k/dgamma = -kappa s_k^2 exprel'(gamma s_k)."""
        x = np.asarray(x, float)
        s = self.h * np.arange(3.0)
        Jm = np.eye(x.size)
        Jm[:3, 0] = 1.0
        Jm[:3, 1] = -s * M.exprel(x[2] * s)
        Jm[:3, 2] = -x[1] * s * s * M.exprel_prime(x[2] * s)
        return Jm

    def from_sampled(self, U):
        """x(u) and log |det dx/du| for walkers U (W, P).

        Rows outside the image of kappa > 0 (l0 <= l1 or l1 <= l2) come back as NaN with
        log |det| = -inf; the caller's bound check rejects them and any x outside the bounds.
        """
        U = np.atleast_2d(np.asarray(U, float))
        h = self.h
        a = U[:, 0] - U[:, 1]
        b = U[:, 1] - U[:, 2]
        ok = (a > 0) & (b > 0)  # False for NaN
        every = bool(ok.all())
        if not every:
            a = np.where(ok, a, 1.0)
            b = np.where(ok, b, 1.0)
        log_b = np.log(b)
        y = log_b - np.log(a)
        er = M.exprel(y)
        X = U.copy()
        X[:, 1] = a / (h * er)
        X[:, 2] = y / h
        logdet = -log_b - np.log(er) - 2.0 * np.log(h)
        if not every:
            X[~ok, :3] = np.nan
            logdet[~ok] = -np.inf
        return X, logdet


def anchor_step(x, geom: F.Geometry, sigma, quantile: float = ANCHOR_SPAN_QUANTILE) -> float:
    """The anchor spacing h of a bin from its least-squares optimum ``x``.

    Bin j carries Fisher information (m_j / sigma_j)^2 about log L at its own s_j (dm/dlog L = m
    for a bin-averaged radiance m). The anchors are spread over the range of s where that
    information lies: 2h = the ``quantile`` of s_j under these weights, so the outer anchor
    sits where the data still constrain the lobe and the inner one in between. Clipped to
    [H_MIN, H_MAX].

    Args:
        x: least-squares DE parameters (log M, kappa, gamma [, theta_p]), scaled units.
        geom: the bin's geometry (used folded bins) with the lobe axis fixed at the fitted one.
        sigma: the errors of the used folded bins, (J,).
        quantile: the information quantile of s placed at 2h, in (0, 1].

    Returns:
        h (float).
    """
    m = F.predict(F.ModelSpec("de", "fixed"), np.asarray(x, float)[:3][None], geom)[0]
    info = (m / np.asarray(sigma, float)) ** 2
    s = np.sum(geom.s * geom.w, axis=-1) / np.sum(geom.w, axis=-1)  # each bin's mean s
    good = np.isfinite(info) & (info > 0)
    if not np.any(good):
        return H_MAX / 2
    order = np.argsort(s[good])
    cum = np.cumsum(info[good][order])
    k = int(np.searchsorted(cum, quantile * cum[-1]))
    s_q = s[good][order][min(k, order.size - 1)]
    return float(np.clip(0.5 * s_q, H_MIN, H_MAX))
