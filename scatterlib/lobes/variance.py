"""Model-based variances of a bin's radiance: the weights of the least squares.

Weighting each angular bin by its own batch-means error (Neyman's chi^2) biases the fit: a
bin that fluctuated low also got a small error, so it pulls the model down harder than a bin
that fluctuated high pulls it up; sharp lobes, whose bins hold few counts, were biased by up
to 1.6 sigma at 1e4 peak counts. The cure is a variance that depends on the *model*, not on
the bin's own fluctuation (iteratively re-weighted least squares; quasi-likelihood, Wedderburn
1974, McCullagh and Nelder 1989, ch. 9): the estimating equation
sum_j (L_j - m_j) dm_j/dx / V_j = 0 has zero expectation at the true parameters whenever V_j
does not depend on L_j.

The variance law. A tally bin sums the scores of a Poisson number of counts of weight w, so
Var(L_j) = m_j q_j with q_j = E[w^2]/E[w] / dOmega_j, the radiance of one
"count-equivalent". With equal weights q_j dOmega_j is one constant; with implicit capture the
weights differ with the scattering order, and so may q_j across a lobe. The per-bin ratio
err_j^2 / L_j does *not* do as q_j: a heavy count raises err_j^2 and L_j together, so weights
1 / (err_j^2 / L_j m_j) still favour low fluctuations (a 2-3 sigma bias on synthetic weighted
counts, :func:`scatterlib.lobes.synthetic.batch_noise`). We therefore use the smooth law

    V_j = phi * m_j ** power / dOmega_j,   at least one count, (c / dOmega_j)^2,

with (log phi, power) fitted to the bin's batch-means variances err_j^2, which are unbiased
estimates of V_j (E[err_j^2] = V_j for independent batches), by a gamma quasi-likelihood
regression with log link on log m_j (McCullagh and Nelder 1989, sec. 8.3): the regressor is
the *model* m_j, so a bin's fluctuation enters its own weight only through two numbers it
shares with hundreds of bins. Equal-weight counts give power = 1, phi = c. Bins expected to
hold less than one count are left out of the regression and carry the one-count floor (the
noise floor a zero-count bin gets in :mod:`scatterlib.lobes.data`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

POWER_RANGE = (0.5, 2.0)  # the fitted power is clipped into this range
MIN_BINS = 8  # fewer bins with >= 1 expected count: power 1 (equal-weight counts)


@dataclass(frozen=True)
class VarianceModel:
    """Var(L_j) = exp(log_phi) m_j^power / dOmega_j, floored at (count_weight / dOmega_j)^2."""

    log_phi: float
    power: float
    count_weight: float  # c, the weight of one count times dOmega (scaled units)

    def __call__(self, m, solid_angle):
        """Variances (shaped like ``m``) of bins with model radiance ``m`` and these solid angles."""
        m = np.maximum(np.asarray(m, float), 0.0)
        with np.errstate(divide="ignore", over="ignore", under="ignore", invalid="ignore"):
            v = np.exp(self.log_phi + self.power * np.log(m)) / solid_angle
        floor = (self.count_weight / solid_angle) ** 2
        return np.maximum(np.where(np.isfinite(v), v, 0.0), floor)


def fit_variance_model(m, err, solid_angle, use, count_weight: float) -> VarianceModel:
    """Fit (log phi, power) of :class:`VarianceModel` to the batch-means variances ``err**2``.

    Args:
        m: model radiance per angular bin (theta, phi), in the units of ``err``.
        err: the file's standard errors (0 in bins without counts: they count, E[err^2] = V).
        solid_angle: solid angle of each bin.
        use: bins in the fit.
        count_weight: c, the weight of one count times dOmega (:func:`data.noise_floor_constant`).

    Returns:
        The law, phi = sum(err^2 dOmega) / sum(m^power) (the quasi-likelihood estimate of phi
        for that power). With fewer than ``MIN_BINS`` bins expected to hold a count, or no
        spread in log m: power 1; a power outside ``POWER_RANGE`` is clipped into it.
    """
    m = np.asarray(m, float)
    y = np.asarray(err, float) ** 2 * solid_angle  # E[y] = phi m^power
    sel = use & (m > 0) & (m * solid_angle >= count_weight)  # >= one expected count
    if count_weight <= 0 or not np.any(sel):
        return VarianceModel(float(np.log(max(count_weight, 1e-300))), 1.0, count_weight)
    lm, ys = np.log(m[sel]), y[sel]
    if np.count_nonzero(sel) < MIN_BINS or np.ptp(lm) < 0.5 or not np.any(ys > 0):
        return _with_power(1.0, lm, ys, count_weight)
    # The two quasi-likelihood score equations: phi(power) = sum(y) / sum(m^power) in closed
    # form, then sum_j (y_j / mu_j - 1) log m_j = 0 for the power, by Brent's method on the
    # bracket POWER_RANGE (a root outside it is clipped to its end).
    lc = lm - np.mean(lm)  # centred: the same root, better conditioned

    def score(power):
        e = np.exp(power * lc)
        return np.sum((ys / (np.sum(ys) / np.sum(e)) / e - 1.0) * lc)

    lo, hi = POWER_RANGE
    s_lo, s_hi = score(lo), score(hi)
    if s_lo * s_hi > 0:
        power = lo if abs(s_lo) < abs(s_hi) else hi
    elif s_lo == 0 or s_hi == 0:
        power = lo if s_lo == 0 else hi
    else:
        power = brentq(score, lo, hi, xtol=1e-12, rtol=4 * np.finfo(float).eps)
    return _with_power(power, lm, ys, count_weight)


def _with_power(power, lm, ys, count_weight):
    """phi for a given power: sum(y) / sum(m^power), the quasi-likelihood score for phi."""
    phi = np.sum(ys) / np.sum(np.exp(power * lm))
    log_phi = float(np.log(phi)) if phi > 0 else float(np.log(max(count_weight, 1e-300)))
    return VarianceModel(log_phi, power, count_weight)
