"""Shared helpers for the renderer tests: scene builders and statistics with stated bounds."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from scatterlib.render import parse_scene

# The tests below use fixed seeds. A z-test of an image mean pools the per-pixel batch errors
# of many pixels (64 x 15 degrees of freedom), so z is close to normal: |z| < 4 has a
# false-alarm rate of 6e-5 per test.
Z_MAX = 4.0


def halfspace_scene(albedo, mu=1.0, g=0.0, ior=1.0, spp=1024, res=8, seed=1, rr_depth=5,
                    sigma_t=1.0):
    """Orthographic camera looking at an isotropic half-space under a constant environment
    of radiance 1, from direction cosine ``mu`` to the normal."""
    th = math.acos(mu)
    sa = np.asarray(sigma_t) * (1 - np.asarray(albedo))
    ss = np.asarray(sigma_t) * np.asarray(albedo)
    d = {"unit": "mfp",
         "camera": {"type": "orthographic", "position": [0, -5 * math.sin(th), 5 * math.cos(th)],
                    "look_at": [0, 0, 0], "up": [0, 1, 0] if mu == 1.0 else [0, 0, 1],
                    "width": 1.0, "resolution": [res, res], "spp": spp, "seed": seed},
         "media": {"m": {"sigma_s": np.atleast_1d(ss).tolist() if np.ndim(ss) else float(ss),
                         "sigma_a": np.atleast_1d(sa).tolist() if np.ndim(sa) else float(sa),
                         "g": g}},
         "shapes": [{"type": "halfspace", "point": [0, 0, 0], "normal": [0, 0, 1],
                     "interior": "m", "boundary": {"ior": ior}}],
         "lights": [{"type": "environment", "radiance": 1.0}],
         "integrator": {"type": "path", "rr_depth": rr_depth}}
    return parse_scene(d)


def image_mean(img, channel=0):
    """Mean over all pixels of one channel and its standard error (pixels independent)."""
    v = img.image[..., channel]
    e = img.image_err[..., channel]
    return float(v.mean()), float(math.sqrt((e ** 2).sum()) / v.size)


def pixel_chi2_bound(n, batches=16, sigmas=5.0):
    """Upper bound for sum of z^2 over n pixels whose errors come from ``batches`` batches.

    Each z is Student-t with nu = batches - 1 degrees of freedom: E z^2 = nu / (nu - 2),
    Var z^2 = 2 nu^2 (nu - 1) / ((nu - 2)^2 (nu - 4)). The bound is the mean plus ``sigmas``
    standard deviations of the sum (false-alarm rate below 1e-4 for n >= 16 by the
    one-sided Cantelli bound with the sum's skewness taken into account only loosely: the
    tests use fixed seeds and are far inside it).
    """
    nu = batches - 1
    m = nu / (nu - 2)
    v = 2 * nu * nu * (nu - 1) / ((nu - 2) ** 2 * (nu - 4))
    return n * m + sigmas * math.sqrt(n * v)


def block_z(a, b, blocks=4, rel=0.1):
    """z of two images' block means (blocks x blocks regions), over the blocks where both
    images are known to 10 % (regions are chosen by precision, never by the difference)."""
    def red(img):
        H, W, _ = img.image.shape
        v = img.image.reshape(blocks, H // blocks, blocks, W // blocks, 3).mean(axis=(1, 3))
        e = np.sqrt((img.image_err ** 2).reshape(blocks, H // blocks, blocks, W // blocks, 3)
                    .sum(axis=(1, 3))) / ((H // blocks) * (W // blocks))
        return v, e
    va, ea = red(a)
    vb, eb = red(b)
    exact = (ea == 0) & (eb == 0)             # e.g. the environment seen directly
    assert np.array_equal(va[exact], vb[exact])
    ok = (ea < rel * np.abs(va)) & (eb < rel * np.abs(vb)) & ~exact
    z = (va - vb)[ok] / np.sqrt(ea ** 2 + eb ** 2)[ok]
    return z


def pixel_chi2(image, err, exact, nu):
    """Sum of squared normal scores of (image - exact) / err, each Student-t with ``nu``
    degrees of freedom; returns (chi2, number of pixels, p-value of chi^2_n)."""
    t = (image - exact) / err
    p = stats.t.sf(np.abs(t), nu)
    z = stats.norm.isf(np.maximum(p, 1e-300))
    chi2 = float(np.sum(z ** 2))
    return chi2, t.size, float(stats.chi2.sf(chi2, t.size))
