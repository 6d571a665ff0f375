"""Rotation frame (Duff et al. 2017) and the splittable random streams."""

import math

import numpy as np
import pytest
from numba import njit
from scipy import stats

from scatterlib.frame import random_azimuth, rotate
from scatterlib.phase import hg_cos_sin
from scatterlib.rng import next_uniform, photon_stream, run_key, uniforms


@pytest.mark.parametrize("u", [(0, 0, 1), (0, 0, -1), (1e-12, 0, math.sqrt(1 - 1e-24)),
                               (0, 1e-9, -math.sqrt(1 - 1e-18)), (0.6, 0.0, 0.8),
                               (1, 0, 0), (0.5, -0.5, math.sqrt(0.5))])
def test_rotation_has_the_requested_angle_and_unit_length(u):
    rng = np.random.default_rng(1)
    for _ in range(200):
        ct = rng.uniform(-1, 1)
        st = math.sqrt(1 - ct * ct)
        p = rng.uniform(0, 2 * math.pi)
        v = rotate(*u, ct, st, math.cos(p), math.sin(p))
        assert abs(math.fsum(a * a for a in v) - 1) < 1e-14
        assert abs(math.fsum(a * b for a, b in zip(u, v)) - ct) < 1e-12


@njit
def _walk(n, g):
    st, gm = photon_stream(run_key(3, 0), 0)
    ux, uy, uz = 0.0, 0.0, 1.0
    worst = 0.0
    for _ in range(n):
        st, xi = next_uniform(st, gm)
        c, s = hg_cos_sin(xi, g)
        st, cp, sp = random_azimuth(st, gm)
        ux, uy, uz = rotate(ux, uy, uz, c, s, cp, sp)
        worst = max(worst, abs(ux * ux + uy * uy + uz * uz - 1.0))
    return worst


@pytest.mark.parametrize("g", [0.999, -0.999, 0.0])
def test_unit_length_kept_over_many_events(g):
    assert _walk(100_000, g) < 1e-14


@njit
def _azimuths(n):
    st, gm = photon_stream(run_key(5, 0), 0)
    out = np.empty(n)
    for i in range(n):
        st, c, s = random_azimuth(st, gm)
        out[i] = math.atan2(s, c)
    return out


def test_azimuth_uniform():
    """Kolmogorov-Smirnov against U(-pi, pi); false-alarm rate 1e-4."""
    phi = _azimuths(200_000)
    assert stats.kstest(phi, stats.uniform(-math.pi, 2 * math.pi).cdf).pvalue > 1e-4


def test_streams_reproducible_and_distinct():
    a = uniforms(1, 0, 7, 1000)
    assert np.array_equal(a, uniforms(1, 0, 7, 1000))
    for other in (uniforms(2, 0, 7, 1000), uniforms(1, 1, 7, 1000), uniforms(1, 0, 8, 1000)):
        assert not np.any(a == other)
    assert 0 < a.min() and a.max() < 1


def test_streams_uniform_and_uncorrelated():
    """Uniformity (KS) of pooled draws and no correlation between neighbouring photons'
    streams or chunks (|r| < 4.5/sqrt(n)); false-alarm rates about 1e-4 each."""
    draws = np.array([uniforms(9, 0, i, 64) for i in range(4000)])
    assert stats.kstest(draws.ravel(), "uniform").pvalue > 1e-4
    n = draws[:-1].size
    r = np.corrcoef(draws[:-1].ravel(), draws[1:].ravel())[0, 1]
    assert abs(r) < 4.5 / math.sqrt(n)
    other = np.array([uniforms(9, 1, i, 64) for i in range(4000)])
    r2 = np.corrcoef(draws.ravel(), other.ravel())[0, 1]
    assert abs(r2) < 4.5 / math.sqrt(draws.size)
