"""In-scattering of the lobe models: (p * L)(omega) = int p_HG(omega . omega') L(omega') d omega'.

What the renderer needs to gather the lobe model's light along a camera ray (the source of the
next scattering, docs/lobe-model.md, "In-scattering of a lobe"). Both lobes are zonal about
their axis p (functions of t = 1 - p . omega alone, :mod:`scatterlib.lobes.models`), and the
Henyey-Greenstein phase function is zonal about omega, so p * L is zonal about p: a function
F(Theta) of the angle Theta between omega and p. With theta' the angle of omega' from p and
phi' its azimuth about p,

    F(Theta) = int_0^pi L(theta') sin(theta') K_g(theta', Theta) d theta',
    K_g(theta', Theta) = int_0^{2 pi} p_HG(cos theta' cos Theta + sin theta' sin Theta cos phi') d phi'
                       = (1 - g^2) / (4 pi) * 4 E(m) / ((A - B) sqrt(A + B)),

A - B = (1 - g)^2 + 4 g sin^2((theta' - Theta)/2), A + B = (1 - g)^2 + 4 g sin^2((theta' + Theta)/2),
m = 2B / (A + B), E the complete elliptic integral of the second kind (parameter m, scipy's
``ellipe``). The azimuthal integral follows from int_0^pi (a - b cos phi)^{-3/2} d phi =
2 E(m) / ((a - b) sqrt(a + b)), m = 2b / (a + b) (substitute phi = pi - 2u and use
int_0^{pi/2} (1 - m sin^2 u)^{-3/2} du = E(m) / (1 - m); Byrd & Friedman, Handbook of Elliptic
Integrals, 1971); the tests check K against a direct quadrature.

The normalised shape Fhat = F / int L d Omega depends on the lobe's shape parameters (SG:
lambda; DE: kappa, gamma) and on Theta. :class:`LobeInscatter` tabulates log Fhat for one g on
a grid of those (built once per g in about a second: the quadrature over theta' is one
matrix product) and interpolates it linearly; the grid in Theta is graded as sqrt(w^2 + Theta^2),
w = 1 - g, the scale on which log p_HG bends. Outside the table's shape range Fhat is held at
its edge, where it has reached its limits (an isotropic lobe: 1/(4 pi); a lobe much narrower
than the phase function: p_HG(cos Theta)). Accuracy against direct quadrature: tested (about
1e-3 relative; the lobe model itself is good to 10 %).

Functions take the fit files' parameter names (:meth:`MediumLobes.parameters`).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.polynomial.legendre import leggauss
from scipy.interpolate import RegularGridInterpolator
from scipy.special import ellipe

from scatterlib.lobes import models as M

__all__ = ["hg_azimuthal_kernel", "LobeInscatter", "lobe_inscatter"]

FOUR_PI = 4.0 * math.pi
# table axes (module docstring); shapes outside are held at the edges
SG_LOG_LAMBDA = np.arange(-7.0, 12.0 + 1e-9, 0.1)
DE_KAPPA_EPS = 1e-2
DE_LOG_KAPPA = np.arange(math.log(DE_KAPPA_EPS), 8.5 + 1e-9, 0.1)
DE_GAMMA = 3.0 * np.sinh(np.linspace(-math.asinh(50.0 / 3.0), math.asinh(50.0 / 3.0), 81))
# Theta grid: steps THETA_STEP sqrt(w^2 + Theta^2), w = 1 - |g| (about uniform in asinh(Theta / w))
THETA_STEP = 0.04
THETA_MAX_STEP = 0.02    # and no step wider than this (rad)
# quadrature over theta': one set of Gauss-Legendre panels for every Theta, uniform ones no
# wider than half the phase function's peak width (1 - g) (the kernel's peak sits at
# theta' = Theta), and panels graded toward theta' = 0 (sharp lobes)
_NODES = 4
_RATIO = 0.5
_DEPTH_ZERO = 16          # toward theta' = 0: down to pi 2^-16 ~ 5e-5 rad


def hg_azimuthal_kernel(theta_s, theta, g: float):
    """K_g(theta', Theta): the Henyey-Greenstein phase function integrated over the azimuth of
    omega' about an axis at angles theta' (omega') and Theta (omega) (module docstring; the
    formula there is for g >= 0, g < 0 uses p_g(x) = p_-g(-x))."""
    theta_s, theta = np.broadcast_arrays(np.asarray(theta_s, float), np.asarray(theta, float))
    if g < 0.0:        # p_g(x) = p_-g(-x): omega reflected, Theta -> pi - Theta
        theta, g = math.pi - theta, -g
    w2 = (1.0 - g) ** 2
    amb = w2 + 4.0 * g * np.sin(0.5 * (theta_s - theta)) ** 2
    apb = w2 + 4.0 * g * np.sin(0.5 * (theta_s + theta)) ** 2
    m = np.clip(2.0 * (apb - amb) / (2.0 * apb), 0.0, 1.0) if g != 0.0 else np.zeros_like(amb)
    return (1.0 - g * g) / FOUR_PI * 4.0 * ellipe(m) / (amb * np.sqrt(apb))


def _theta_grid(g: float) -> np.ndarray:
    """Theta nodes in [0, pi], steps THETA_STEP sqrt(w^2 + Theta^2) (w = 1 - |g|), at most
    THETA_MAX_STEP."""
    w = max(1.0 - abs(g), 1e-3)
    th = [0.0]
    while th[-1] < math.pi:
        th.append(th[-1] + min(THETA_MAX_STEP, THETA_STEP * math.hypot(w, th[-1])))
    th = np.array(th)
    return th * (math.pi / th[-1])


def _quadrature(g: float):
    """Nodes and weights over theta' in [0, pi] (module docstring)."""
    width = min(0.5 * max(1.0 - abs(g), 1e-3), math.pi / 16.0)
    n_uniform = int(math.ceil(math.pi / width))
    breaks = np.unique(np.concatenate([np.linspace(0.0, math.pi, n_uniform + 1),
                                       math.pi * _RATIO ** np.arange(1, _DEPTH_ZERO + 1)]))
    x, w = leggauss(_NODES)
    a = breaks[:-1, None]
    h = 0.5 * (breaks[1:, None] - a)
    return (a + h * (x + 1.0)).ravel(), (h * w).ravel()


def _unit_lobe(model: str, shape: np.ndarray, theta_s: np.ndarray) -> np.ndarray:
    """L(theta') of unit peak for each shape row: SG shape[:, 0] = log lambda; DE shape[:, 0] =
    log(kappa + eps), shape[:, 1] = gamma. Returns (n_shape, *theta_s.shape)."""
    t = 2.0 * np.sin(0.5 * theta_s) ** 2
    ex = (slice(None),) + (None,) * theta_s.ndim
    if model == "sg":
        return np.exp(-np.exp(shape[:, 0])[ex] * t)
    kappa = np.maximum(np.exp(shape[:, 0]) - DE_KAPPA_EPS, 0.0)[ex]
    s = np.sqrt(t)
    return np.exp(M.de_log(s, 0.0, kappa, shape[:, 1][ex]))


class LobeInscatter:
    """Tabulated in-scattering of one lobe model through one Henyey-Greenstein phase function.

    Args:
        model: ``"sg"`` or ``"de"``.
        g: the phase function's anisotropy.
    """

    def __init__(self, model: str, g: float):
        if model not in ("sg", "de"):
            raise ValueError(f"unknown lobe model {model!r}")
        self.model, self.g = model, float(g)
        theta = _theta_grid(self.g)
        nodes, weights = _quadrature(self.g)
        wsin = weights * np.sin(nodes)
        kern = wsin * hg_azimuthal_kernel(nodes, theta[:, None], self.g)      # (n_theta, n)
        axes = (SG_LOG_LAMBDA,) if model == "sg" else (DE_LOG_KAPPA, DE_GAMMA)
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))
        lobe = _unit_lobe(model, grid, nodes)                                # (k, n)
        integral = 2.0 * math.pi * lobe @ wsin      # sphere integral of the unit-peak lobe
        f = lobe @ kern.T
        shape = tuple(len(ax) for ax in axes)
        self.theta = theta
        self._log_fhat = RegularGridInterpolator(
            axes + (theta,), np.log(f / integral[:, None]).reshape(shape + (theta.size,)))
        self._log_integral = RegularGridInterpolator(axes, np.log(integral).reshape(shape))
        self._lo = np.array([ax[0] for ax in axes] + [0.0])
        self._hi = np.array([ax[-1] for ax in axes] + [math.pi])

    def _shape(self, p: dict) -> list[np.ndarray]:
        if self.model == "sg":
            return [np.log(np.maximum(p["lambda"], 1e-300))]
        return [np.log(p["kappa"] + DE_KAPPA_EPS), np.asarray(p["gamma"], float)]

    def log_fhat(self, p: dict, theta) -> np.ndarray:
        """log Fhat(Theta) of the normalised lobe ``p`` (fit files' names; broadcast with
        theta, the angle between omega and the lobe axis)."""
        cols = np.broadcast_arrays(*self._shape(p), np.asarray(theta, float))
        pts = np.stack([c.ravel() for c in cols], axis=-1)
        return self._log_fhat(np.clip(pts, self._lo, self._hi)).reshape(cols[0].shape)

    def log_integral(self, p: dict) -> np.ndarray:
        """log int L d Omega of the lobe ``p`` (SG: closed form; DE: the table, its edge in
        kappa extended as kappa^-2, the narrow lobe's law)."""
        if self.model == "sg":
            return M.sg_log_integral(p["log_mu"], p["lambda"])
        cols = np.broadcast_arrays(*self._shape(p))
        pts = np.stack([c.ravel() for c in cols], axis=-1)
        clipped = np.clip(pts, self._lo[:-1], self._hi[:-1])
        beyond = np.maximum(pts[:, 0] - self._hi[0], 0.0)     # log kappa past the table
        out = self._log_integral(clipped) - 2.0 * beyond
        return p["log_m"] + out.reshape(cols[0].shape)

    def log_inscatter(self, p: dict, theta) -> np.ndarray:
        """log (p * L)(omega) of the lobe ``p`` (amplitude included), theta the angle between
        omega and the lobe's axis."""
        return self.log_integral(p) + self.log_fhat(p, theta)


@functools.lru_cache(maxsize=8)
def lobe_inscatter(model: str, g: float) -> LobeInscatter:
    """The table of ``model`` at ``g``, built once per process."""
    return LobeInscatter(model, g)
