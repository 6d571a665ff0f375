"""Chandrasekhar's H-function and the half-space albedos (scatterlib.theory.hfunction)."""

import math

import numpy as np
import pytest
from scipy import integrate

from scatterlib.theory.hfunction import h_function, halfspace_albedo, halfspace_diffuse_albedo


@pytest.mark.parametrize("albedo, expected", [(0.5, 0.115225878), (0.9, 0.414947479)])
def test_normal_incidence_reference_values(albedo, expected):
    # R(1) = 1 - sqrt(1 - a) H(a, 1); reference values to 9 digits
    assert halfspace_albedo(albedo, 1.0) == pytest.approx(expected, abs=6e-10)


@pytest.mark.parametrize("albedo", [0.1, 0.5, 0.9, 0.99, 1.0])
def test_zeroth_moment_closed_form(albedo):
    # int_0^1 H dmu = 2 (1 - sqrt(1 - a)) / a (Chandrasekhar 1960, eq. V.18)
    h0, _ = integrate.quad(lambda m: h_function(albedo, m), 0, 1, epsabs=1e-12)
    assert h0 == pytest.approx(2 * (1 - math.sqrt(1 - albedo)) / albedo, rel=1e-9)


def test_limits_and_conservative_case():
    assert h_function(0.7, 0.0) == 1.0
    assert np.all(h_function(0.0, np.linspace(0, 1, 5)) == 1.0)
    # conservative scattering reflects everything; H(1, 1) = 2.9078 (Chandrasekhar's table)
    assert halfspace_albedo(1.0, 0.3) == pytest.approx(1.0, abs=1e-12)
    assert h_function(1.0, 1.0) == pytest.approx(2.90781, abs=1e-5)
    assert halfspace_diffuse_albedo(1.0) == pytest.approx(1.0, abs=1e-9)


def test_h_satisfies_its_integral_equation():
    # H(mu) = 1 + (a/2) mu H(mu) int_0^1 H(mu') / (mu + mu') dmu'
    a = 0.9
    x, w = np.polynomial.legendre.leggauss(200)
    mus = 0.5 * (x + 1)
    wts = 0.5 * w
    H = h_function(a, mus)
    for mu in (0.2, 0.5, 1.0):
        rhs = 1 + 0.5 * a * mu * h_function(a, mu) * np.sum(wts * H / (mu + mus))
        assert h_function(a, mu) == pytest.approx(rhs, rel=1e-6)


def test_rejects_bad_arguments():
    with pytest.raises(ValueError):
        h_function(1.2, 0.5)
    with pytest.raises(ValueError):
        h_function(0.5, 1.5)
