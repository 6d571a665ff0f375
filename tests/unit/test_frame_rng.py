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


def _duff_basis(u):
    """(b1, b2) of Duff et al. 2017, Listing 3 ("Building an Orthonormal Basis, Revisited"),
    written out here from the paper: the frame in which rotate's azimuth is measured."""
    x, y, z = u
    sign = math.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    return (np.array([1.0 + sign * x * x * a, sign * b, -sign * x]),
            np.array([b, sign + y * y * a, -y]))


AZIMUTH_DIRECTIONS = [(0, 0, 1), (0, 0, -1), (1e-12, 0, math.sqrt(1 - 1e-24)),
                      (0, 1e-9, -math.sqrt(1 - 1e-18)), (0.6, 0.0, 0.8), (1, 0, 0),
                      (0.5, -0.5, math.sqrt(0.5)), (-0.36, 0.48, -0.8)]


@pytest.mark.parametrize("u", AZIMUTH_DIRECTIONS)
def test_rotation_has_the_requested_azimuth(u):
    """The new direction's azimuth about the old one is the sampled one, geometrically.

    (a) Frame-free: for one polar angle and two azimuths p1, p2, the projections of the two
    new directions onto the plane normal to u make the signed angle p2 - p1 about u (right-
    handed): a rotate that ignored the azimuth (angle 0) or turned it the other way (angle
    p1 - p2) fails. (b) In the Duff frame (b1, b2, u), right-handed and orthonormal, the new
    direction is cos(t) u + sin(t) (cos(p) b1 + sin(p) b2), i.e. atan2(v.b2, v.b1) = p.
    Tolerances: 1e-12 rad, rounding of unit vectors (|u| = 1 to 1e-16) through a few products.
    """
    u = np.array(u, dtype=float)
    u /= np.linalg.norm(u)
    b1, b2 = _duff_basis(u)
    assert np.allclose([b1 @ b1, b2 @ b2, b1 @ b2, b1 @ u, b2 @ u], [1, 1, 0, 0, 0], atol=1e-14)
    assert np.allclose(np.cross(b1, b2), u, atol=1e-14)
    rng = np.random.default_rng(2)
    for _ in range(200):
        ct = rng.uniform(-0.99, 0.99)
        st = math.sqrt(1 - ct * ct)
        p1, p2 = rng.uniform(-math.pi, math.pi, 2)
        v1 = np.array(rotate(*u, ct, st, math.cos(p1), math.sin(p1)))
        v2 = np.array(rotate(*u, ct, st, math.cos(p2), math.sin(p2)))
        q1, q2 = v1 - (v1 @ u) * u, v2 - (v2 @ u) * u
        angle = math.atan2(np.cross(q1, q2) @ u, q1 @ q2)
        assert abs(math.remainder(angle - (p2 - p1), 2 * math.pi)) < 1e-12, (angle, p2 - p1)
        got = math.atan2(v1 @ b2, v1 @ b1)
        assert abs(math.remainder(got - p1, 2 * math.pi)) < 1e-12, (got, p1)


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
