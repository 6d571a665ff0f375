"""Goodness-of-fit of simulated bin averages against an exact curve, with correlated bins.

Shell tallies of one run are strongly positively correlated (a photon's path
crosses many shells), so sum(z_i^2) over bins is *not* chi^2_n distributed: in
practice chi^2/dof of a correct run scatters between ~0.5 and ~2.5 for 40 shells.
Given K independent runs (chunks), two tests with stated false-alarm rates:

* :func:`hotelling_test` -- Hotelling T^2 on p aggregated bins: exact
  F(p, K-p) distribution for Gaussian chunk means, any correlation.
* :func:`chi2_per_dof_test` -- chi^2/dof of the chunk mean against exact with a
  Satterthwaite (scaled chi^2) reference distribution whose effective dof uses
  the chunk-estimated correlation matrix (approximate false-alarm rate).
"""

from __future__ import annotations

import numpy as np
from scipy import stats


def aggregate_shells(values, r_edges, n_groups: int):
    """Volume-weighted averages over n_groups consecutive groups of shells (last axis)."""
    values = np.asarray(values, float)
    e = np.asarray(r_edges, float)
    vol = np.diff(e**3)
    idx = np.array_split(np.arange(vol.size), n_groups)
    return np.stack([np.sum(values[..., i] * vol[i], axis=-1) / vol[i].sum() for i in idx], axis=-1)


def hotelling_test(chunks, exact):
    """T^2 = K (m - mu)^T S^-1 (m - mu); F = (K-p)/(p(K-1)) T^2 ~ F(p, K-p). Returns (T2, F, p_value)."""
    x = np.asarray(chunks, float)
    K, p = x.shape
    if K <= p:
        raise ValueError("need more chunks than bins for Hotelling T^2")
    d = x.mean(axis=0) - np.asarray(exact, float)
    S = np.cov(x, rowvar=False)
    t2 = float(K * d @ np.linalg.solve(S, d))
    F = (K - p) / (p * (K - 1)) * t2
    return t2, F, float(stats.f.sf(F, p, K - p))


def chi2_per_dof_test(chunks, exact):
    """chi^2/dof of the chunk mean with chunk-spread errors; Satterthwaite p-value.

    Returns (chi2_per_dof, effective_dof, p_value).
    """
    x = np.asarray(chunks, float)
    K, n = x.shape
    m = x.mean(axis=0)
    se = x.std(axis=0, ddof=1) / np.sqrt(K)
    z = (m - np.asarray(exact, float)) / se
    chi2 = float(np.sum(z * z))
    R = np.corrcoef(x, rowvar=False)
    tr2 = float(np.sum(R * R))           # tr(R^2) >= n; sampling noise makes it conservative
    infl = (K - 1) / (K - 3)             # E[t_{K-1}^2]
    scale = infl * tr2 / n
    nu = n * n / tr2
    return chi2 / n, nu, float(stats.chi2.sf(chi2 / scale, nu))
