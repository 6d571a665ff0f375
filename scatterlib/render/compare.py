"""Comparing rendered images with their errors: region by region, and against a reference.

Two renders of the same scene (this renderer's and Mitsuba's, or two seeds) agree when the
differences of their region means are consistent with the regions' standard errors.
:func:`compare_regions` splits the image into blocks, keeps the blocks both renders know to
a relative precision ``rel`` (chosen by precision, never by the difference), and turns each
difference into a normal score: with e_a, e_b the regions' standard errors, built from
per-pixel batch errors with nu_a and nu_b degrees of freedom (batches - 1), the difference
over sqrt(e_a^2 + e_b^2) is Student-t with the Welch-Satterthwaite degrees of freedom of the
summed variances, and is mapped to the normal quantile of the same probability. The sum of
squares of the n scores is then chi^2 with n degrees of freedom. The three channels of a
region come from the same paths and are correlated, so each channel is tested on its own
(regions are independent: pixels are), at a third of the chosen false-alarm rate
(Bonferroni); agreement means every channel's sum stays below its chi^2 quantile.

:func:`rms_error` is the root-mean-square pixel error of an image against a long reference,
with the reference's own variance taken out (for time-to-error measurements).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class RegionComparison:
    """Result of :func:`compare_regions`.

    ``z`` (by, bx, 3) normal scores (NaN where a region was not compared), ``used`` the
    compared regions, ``exact`` the regions both renders know without error (compared for
    equality), per channel (arrays of 3): ``chi2`` the sum of squared scores, ``n`` their
    number, ``threshold`` the chi^2_n quantile at 1 - ``false_alarm`` / 3;
    ``mean_a``/``mean_b``/``err_a``/``err_b`` the region means and errors.
    """
    z: np.ndarray
    used: np.ndarray
    exact: np.ndarray
    exact_equal: bool
    chi2: np.ndarray
    n: np.ndarray
    threshold: np.ndarray
    false_alarm: float
    mean_a: np.ndarray
    mean_b: np.ndarray
    err_a: np.ndarray
    err_b: np.ndarray

    @property
    def agree(self) -> bool:
        return bool(self.exact_equal and np.all(self.n > 0) and
                    np.all(self.chi2 <= self.threshold))


def region_stats(image: np.ndarray, err: np.ndarray, blocks: tuple[int, int], nu: float):
    """Block means, their standard errors and Welch-Satterthwaite pieces.

    Args:
        image, err: (H, W, 3) pixel means and standard errors (pixels independent).
        blocks: (rows, columns) of regions; H and W need not be multiples (edge blocks are
            smaller).
        nu: degrees of freedom of each pixel's error (batches - 1).

    Returns:
        (mean, err, s4) of shape (rows, columns, 3): s4 = sum of (e_p^2 / n^2)^2 / nu, the
        denominator of the Satterthwaite degrees of freedom.
    """
    H, W, _ = image.shape
    by, bx = blocks
    ys = np.linspace(0, H, by + 1).round().astype(int)
    xs = np.linspace(0, W, bx + 1).round().astype(int)
    mean = np.zeros((by, bx, 3))
    var = np.zeros((by, bx, 3))
    s4 = np.zeros((by, bx, 3))
    for i in range(by):
        for j in range(bx):
            v = image[ys[i]:ys[i + 1], xs[j]:xs[j + 1]]
            e = err[ys[i]:ys[i + 1], xs[j]:xs[j + 1]]
            n = v.shape[0] * v.shape[1]
            mean[i, j] = v.mean(axis=(0, 1))
            w = e ** 2 / n ** 2
            var[i, j] = w.sum(axis=(0, 1))
            s4[i, j] = (w ** 2).sum(axis=(0, 1)) / nu
    return mean, np.sqrt(var), s4


def compare_regions(a, b, blocks=(4, 4), rel: float = 0.1, false_alarm: float = 1e-3,
                    nu_a: float | None = None, nu_b: float | None = None) -> RegionComparison:
    """Region-by-region agreement of two renders (:class:`~scatterlib.render.film.Image`).

    Args:
        a, b: the two images (same shape); their ``attrs["batches"]`` give the degrees of
            freedom of the pixel errors unless ``nu_a``/``nu_b`` are given.
        blocks: regions (rows, columns).
        rel: compare a region only where both relative errors are below this.
        false_alarm: probability that two renders of the same expectation fail.

    Returns:
        :class:`RegionComparison`.
    """
    from scipy import stats

    nu_a = float(a.attrs.get("batches", 16)) - 1.0 if nu_a is None else float(nu_a)
    nu_b = float(b.attrs.get("batches", 16)) - 1.0 if nu_b is None else float(nu_b)
    ma, ea, sa = region_stats(a.image, a.image_err, blocks, nu_a)
    mb, eb, sb = region_stats(b.image, b.image_err, blocks, nu_b)
    exact = (ea == 0) & (eb == 0)
    scale = np.maximum(np.abs(ma), np.abs(mb))
    # Mitsuba writes float32: equal up to its rounding
    exact_equal = bool(np.all(np.abs(ma - mb)[exact] <= 1e-6 * scale[exact] + 1e-30))
    used = (ea < rel * np.abs(ma)) & (eb < rel * np.abs(mb)) & ~exact
    var = ea ** 2 + eb ** 2
    z = np.full(ma.shape, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (ma - mb) / np.sqrt(var)
        dof = var ** 2 / (sa + sb)
    if np.any(used):
        # Student-t with Satterthwaite dof -> the normal score of the same tail probability
        p = stats.t.sf(np.abs(t[used]), dof[used])
        z[used] = np.sign(t[used]) * stats.norm.isf(np.maximum(p, 1e-300))
    n = used.sum(axis=(0, 1))
    chi2 = np.nansum(z ** 2, axis=(0, 1))
    threshold = np.array([stats.chi2.isf(false_alarm / 3.0, k) if k else 0.0 for k in n])
    return RegionComparison(z, used, exact, exact_equal, chi2, n, threshold, false_alarm,
                            ma, mb, ea, eb)


def rms_error(image: np.ndarray, reference: np.ndarray,
              reference_err: np.ndarray | None = None) -> float:
    """Root-mean-square pixel error of ``image`` against ``reference`` (all pixels and
    channels), with the reference's variance (mean of its squared errors) subtracted."""
    d2 = float(np.mean((np.asarray(image) - np.asarray(reference)) ** 2))
    if reference_err is not None:
        d2 -= float(np.mean(np.asarray(reference_err) ** 2))
    return math.sqrt(max(d2, 0.0))
