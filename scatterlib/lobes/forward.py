"""Bin-averaged forward models with analytic Jacobians, vectorised over walkers.

A *variant* is ``fixed`` (lobe axis given, e.g. by the master's report's estimate)
or ``free`` (theta_p fitted too). Parameters are in the units of the scaled
data (radiance divided by the bin's peak S), so amplitudes are O(1) and the
linear-space exponentials can neither overflow nor lose the whole lobe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels
from . import models as M
from .data import AngularGrid

LOG_CLIP = 700.0  # exp() argument cap; scaled data peak at 1, so only absurd trial points hit it

MODELS = ("sg", "de")
VARIANTS = ("fixed", "free")

# Bounds of the fitted parameters (scaled units). theta_p is unbounded (wrapped afterwards).
LOG_LAMBDA_BOUNDS = (np.log(1e-3), np.log(1e5))
LOG_AMP_BOUNDS = (-60.0, 60.0)
KAPPA_BOUNDS = (0.0, 1e5)
GAMMA_BOUNDS = (-50.0, 50.0)


@dataclass(frozen=True)
class ModelSpec:
    model: str
    variant: str

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}")
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}")

    @property
    def key(self) -> str:
        return f"{self.model}_{self.variant}"

    @property
    def param_names(self) -> tuple[str, ...]:
        base = ("log_mu", "log_lambda") if self.model == "sg" else ("log_m", "kappa", "gamma")
        return base + (("theta_p",) if self.variant == "free" else ())

    @property
    def derived_names(self) -> tuple[str, ...]:
        """Parameters derived from the fitted ones: SG lambda; DE the master's report's
        (log a, beta)."""
        return ("lambda",) if self.model == "sg" else ("log_a", "beta")

    @property
    def n_params(self) -> int:
        return len(self.param_names)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self.model == "sg":
            lo, hi = [LOG_AMP_BOUNDS[0], LOG_LAMBDA_BOUNDS[0]], [LOG_AMP_BOUNDS[1], LOG_LAMBDA_BOUNDS[1]]
        else:
            lo = [LOG_AMP_BOUNDS[0], KAPPA_BOUNDS[0], GAMMA_BOUNDS[0]]
            hi = [LOG_AMP_BOUNDS[1], KAPPA_BOUNDS[1], GAMMA_BOUNDS[1]]
        if self.variant == "free":
            lo, hi = lo + [-np.inf], hi + [np.inf]
        return np.array(lo, float), np.array(hi, float)

    @property
    def amplitude_index(self) -> int:
        return 0

    @property
    def periodic_index(self) -> int | None:
        return self.n_params - 1 if self.variant == "free" else None


class Geometry:
    """Sub-sample directions and weights of one spatial bin (folded), plus a fixed axis."""

    def __init__(self, grid: AngularGrid, theta_p: float | None = None, mask=None):
        omega, w = grid.omega_sub, grid.w_sub
        if mask is not None:
            omega, w = omega[mask], w[mask]
        self.omega = np.ascontiguousarray(omega, dtype=float)  # (J, K, 3)
        self.w = np.ascontiguousarray(w, dtype=float)  # (J, K)
        self.theta_p = theta_p
        if theta_p is not None:
            self.t = M.one_minus_cos(self.omega, theta_p)
            self.s = np.sqrt(self.t)
        else:
            self.t = self.s = np.zeros((1, 1))  # the kernels' unused fixed-axis arrays
        # the kernels' flat layout: every bin's K points in a row, x, y, z as separate rows
        self._flat = (np.ascontiguousarray(self.omega.reshape(-1, 3).T), self.w.ravel(),
                      self.t.ravel(), self.s.ravel())

    def kernel_args(self, spec: ModelSpec):
        """(omega (3, N), w, t, s (N,)) for the kernels of :mod:`scatterlib.lobes.kernels`
        evaluating ``spec``: the J bins' K sub-sample points flat, N = J K.

        Raises:
            ValueError: the fixed variant on a geometry without an axis.
        """
        if spec.variant == "fixed" and self.theta_p is None:
            raise ValueError("the fixed variant needs a Geometry with theta_p")
        return self._flat

    def axis_terms(self, spec: ModelSpec, X):
        """t, s (W, J, K) and, for the free variant, dt/dtheta_p."""
        if spec.variant == "fixed":
            return self.t[None], self.s[None], None
        tp = X[:, -1][:, None, None]
        t = M.one_minus_cos(self.omega[None], tp)
        dt = M.d_one_minus_cos_dtheta_p(self.omega[None], tp)
        return t, np.sqrt(t), dt


def log_lobe(spec: ModelSpec, X, geom: Geometry, grad: bool = False):
    """log L at every sub-sample point, (W, J, K); with grad, also d log L / dX, (P, W, J, K)."""
    X = np.atleast_2d(np.asarray(X, float))
    t, s, dt = geom.axis_terms(spec, X)
    if spec.model == "sg":
        log_mu = X[:, 0][:, None, None]
        lam = np.exp(X[:, 1])[:, None, None]
        logl = M.sg_log(t, log_mu, lam)
        if not grad:
            return logl
        g = [np.broadcast_to(1.0, logl.shape), -lam * t]
        if dt is not None:
            g.append(-lam * dt)
        return logl, g
    log_m = X[:, 0][:, None, None]
    kappa = X[:, 1][:, None, None]
    gamma = X[:, 2][:, None, None]
    x = gamma * s
    er = M.exprel(x)
    logl = log_m - kappa * s * er
    if not grad:
        return logl
    g = [np.broadcast_to(1.0, logl.shape), -s * er, -kappa * s * s * M.exprel_prime(x)]
    if dt is not None:
        # d logL/ds = -kappa e^{gamma s}; ds/dtheta_p = dt / (2 s)
        ssafe = np.where(s > 1e-150, s, 1.0)
        ds = np.where(s > 1e-150, dt / (2 * ssafe), 0.0)
        g.append(-kappa * np.exp(np.minimum(x, LOG_CLIP)) * ds)
    return logl, g


def predict(spec: ModelSpec, X, geom: Geometry, jac: bool = False):
    """Bin-averaged model (W, J) in scaled units; with jac also dm/dX, (W, J, P)."""
    if not jac:
        logl = log_lobe(spec, X, geom)
        L = np.exp(np.minimum(logl, LOG_CLIP))
        return np.einsum("wjk,jk->wj", L, geom.w)
    logl, g = log_lobe(spec, X, geom, grad=True)
    L = np.exp(np.minimum(logl, LOG_CLIP))
    wl = L * geom.w[None]
    m = wl.sum(axis=-1)
    J = np.stack([np.sum(wl * gi, axis=-1) for gi in g], axis=-1)
    return m, J


def predict_one(spec: ModelSpec, x, geom: Geometry, jac: bool = False):
    """:func:`predict` of one parameter vector by the fused numba kernel
    (:func:`scatterlib.lobes.kernels.predict_bins`, tested against :func:`predict`): m (J,) and,
    with jac, dm/dx (J, P). The least squares' forward model (about 20x faster than numpy)."""
    x = np.ascontiguousarray(x, dtype=float)
    nj = geom.w.shape[0]
    m = np.empty(nj)
    J = np.empty((nj, x.size)) if jac else np.empty((1, x.size))
    kernels.predict_bins(spec.model == "de", spec.variant == "free", jac, x, *geom.kernel_args(spec), m, J)
    return (m, J) if jac else m


def predict_centres(spec: ModelSpec, x, omega, scale: float = 1.0, theta_p: float | None = None):
    """Model radiance (unscaled) at arbitrary directions ``omega[..., 3]`` (no bin averaging)."""
    x = np.asarray(x, float)
    tp = x[-1] if spec.variant == "free" else theta_p
    t = M.one_minus_cos(omega, tp)
    if spec.model == "sg":
        logl = M.sg_log(t, x[0], np.exp(x[1]))
    else:
        logl = M.de_log(np.sqrt(t), x[0], x[1], x[2])
    return np.exp(np.minimum(logl, LOG_CLIP)) * scale


def log_integral(spec: ModelSpec, x, log_scale: float = 0.0):
    """log of the model's sphere integral (unscaled units)."""
    if spec.model == "sg":
        return M.sg_log_integral(x[0] + log_scale, np.exp(x[1]))
    return M.de_log_integral(x[0] + log_scale, x[1], x[2])
