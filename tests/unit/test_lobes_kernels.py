"""The lobe kernels' own exponential (scatterlib.lobes.kernels.exp_fast) against libm.

The kernels' values and Jacobians against the numpy forward model are tested in
tests/unit/test_lobes_models.py.
"""

import math

import numpy as np
from numba import njit

from scatterlib.lobes import kernels


@njit(cache=True)
def _exp_fast_array(x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = kernels.exp_fast(x[i])
    return out


def test_exp_fast_is_within_two_ulp_of_libm():
    """Deterministic: random arguments over the whole range, near 0 and at the argument
    reduction's seams (odd multiples of ln(2)/2, where the nearest n changes)."""
    rng = np.random.default_rng(0)
    seams = (2 * np.arange(-1021, 1023) + 1) * math.log(2) / 2
    x = np.concatenate([rng.uniform(-708, 709, 200_000), rng.uniform(-1e-3, 1e-3, 10_000),
                        np.nextafter(seams, -np.inf), np.nextafter(seams, np.inf),
                        [0.0, -0.0, 1.0, -1.0, -708.0, 709.0]])
    x = x[(x >= kernels.EXP_MIN) & (x <= kernels.EXP_MAX)]
    ref = np.exp(x)
    ulps = np.abs(_exp_fast_array(x) - ref) / np.spacing(ref)
    assert np.max(ulps) <= 2.0
    assert _exp_fast_array(np.array([0.0]))[0] == 1.0


def test_exp_fast_edges():
    """0 below the normal range, finite e^709 above the cap, NaN kept."""
    got = _exp_fast_array(np.array([-708.5, -1e5, -np.inf, 710.0, 1e300, np.inf, np.nan]))
    assert np.all(got[:3] == 0.0)
    assert np.all(got[3:6] == _exp_fast_array(np.array([709.0]))[0])
    assert np.isfinite(got[3]) and np.isnan(got[6])
