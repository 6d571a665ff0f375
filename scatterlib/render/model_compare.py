"""Error measures of a model render against a Monte-Carlo ground truth (benchmarks/compare_model.py).

* :func:`relative_rms`: sqrt( (mean (M - G)^2 - mean err_G^2) / mean G^2 ) over the pixels
  with signal (G above ``floor`` x max G and above 3 err_G): the ground truth's own noise is
  subtracted (:func:`scatterlib.render.compare.rms_error`), and also returned on its own.
* :func:`radial_profile`: the mean over annuli of image radius around a pixel position (the
  halo's radial profile) and :func:`profile_error`, the RMS of M/G - 1 over the annuli where
  the ground truth's profile is known to 10 %.
* :func:`time_to_error`: the light tracer's error falls as c / sqrt(time); c from renders at
  two times, and the time at which it would reach a given error.
"""

from __future__ import annotations

import math

import numpy as np

from scatterlib.render.compare import rms_error


def signal_mask(gt: np.ndarray, gt_err: np.ndarray, floor: float = 1e-3) -> np.ndarray:
    """Pixels with signal: gt > floor * max(gt) and gt > 3 gt_err."""
    return (gt > floor * float(np.max(gt))) & (gt > 3.0 * gt_err)


def relative_rms(model: np.ndarray, gt: np.ndarray, gt_err: np.ndarray, mask: np.ndarray):
    """(relative RMS error with the ground truth's noise subtracted, the ground truth's own
    relative RMS noise) over ``mask``.

    Args:
        model, gt, gt_err: images of one channel (same shape).
        mask: boolean pixels to use (:func:`signal_mask`).

    Returns:
        (error, noise), both relative to the RMS of gt over the mask.
    """
    scale = math.sqrt(float(np.mean(gt[mask] ** 2)))
    err = rms_error(model[mask], gt[mask], gt_err[mask]) / scale
    noise = math.sqrt(float(np.mean(gt_err[mask] ** 2))) / scale
    return err, noise


def radial_profile(img: np.ndarray, centre: tuple[float, float], n_bins: int, r_max: float,
                   err: np.ndarray | None = None):
    """Mean of ``img`` over annuli of pixel radius around ``centre`` (column, row, in pixel
    units, continuous).

    Returns:
        (r centres, profile, profile standard error or None); NaN where an annulus is empty.
    """
    H, W = img.shape
    yy, xx = np.mgrid[0:H, 0:W]
    r = np.hypot(xx + 0.5 - centre[0], yy + 0.5 - centre[1])
    edges = np.linspace(0.0, r_max, n_bins + 1)
    idx = np.digitize(r.ravel(), edges) - 1
    ok = (idx >= 0) & (idx < n_bins)
    cnt = np.bincount(idx[ok], minlength=n_bins).astype(float)
    s = np.bincount(idx[ok], weights=img.ravel()[ok], minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        prof = s / cnt
        perr = None
        if err is not None:
            v = np.bincount(idx[ok], weights=(err.ravel()[ok]) ** 2, minlength=n_bins)
            perr = np.sqrt(v) / cnt
    return 0.5 * (edges[1:] + edges[:-1]), prof, perr


def profile_error(model_prof, gt_prof, gt_perr) -> float:
    """RMS of model/gt - 1 over annuli where gt is known to 10 % (gt_perr < 0.1 gt)."""
    ok = np.isfinite(gt_prof) & (gt_prof > 0) & (gt_perr < 0.1 * gt_prof)
    return float(np.sqrt(np.mean((model_prof[ok] / gt_prof[ok] - 1.0) ** 2)))


def time_to_error(times, errors, target: float):
    """Fit e = c / sqrt(t) to (times, errors) (least squares in e^2 t) and return
    (c, the time to reach ``target``, the exponent measured between the first and last point)."""
    t = np.asarray(times, dtype=float)
    e = np.asarray(errors, dtype=float)
    c = math.sqrt(float(np.mean(e * e * t)))
    slope = float(np.log(e[-1] / e[0]) / np.log(t[-1] / t[0])) if len(t) > 1 else float("nan")
    return c, (c / target) ** 2 if target > 0 else float("inf"), slope
