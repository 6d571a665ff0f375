"""Grosjean's approximation of the pencil beam (scatterlib.theory.pencil.
fluence_irradiance_pencil_grosjean, the renderer's ``field: grosjean``): the line integral
against adaptive quadrature, E = -D_G grad phi by finite differences, the energy balance
int sigma_a phi dV = albedo, and the field's P1 radiance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from scatterlib.theory._params import TheoryParameterError
from scatterlib.theory.beamfield import GrosjeanField, make_field
from scatterlib.theory.grosjean import grosjean_diffusion_coefficient
from scatterlib.theory.pencil import fluence_irradiance_pencil_grosjean as grosjean

MEDIA = [(0.9, 0.5), (0.99, 0.8), (0.3, 0.0), (0.999, 0.95)]


def _direct(rho, z, albedo, g):
    D = grosjean_diffusion_coefficient(albedo, g)
    il = math.sqrt((1 - albedo) / D)
    R = lambda s: math.hypot(rho, z - s)
    k = lambda s: albedo * math.exp(-s - R(s) * il) / (4 * math.pi * D * R(s))
    kf = lambda s: albedo * math.exp(-s - R(s) * il) * (1 + R(s) * il) / (4 * math.pi * R(s) ** 3)
    # break points at the 1/R peak and at a few of its widths, where quad would otherwise
    # struggle for rho ~ 1e-3
    pts = sorted({min(max(z + k * rho, 1e-9), 79.9) for k in (-10, -1, 0, 1, 10)}) if z > -1 else None
    q = lambda f: quad(f, 0, 80, points=pts, limit=2000, epsrel=1e-11, epsabs=0)[0]
    return q(k), q(lambda s: kf(s) * rho), q(lambda s: kf(s) * (z - s))


@pytest.mark.parametrize("albedo, g", MEDIA)
def test_line_integral_matches_adaptive_quadrature(albedo, g):
    """1e-5 (measured worst 1.5e-6), 1e-3 to 20 mfp off the beam, in front of and behind it."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        rho, z = 10 ** rng.uniform(-3, 1.3), rng.uniform(-5, 20)
        got = [float(v) for v in grosjean(rho, z, albedo, g)]
        want = _direct(rho, z, albedo, g)
        for a, b in zip(got, want):
            assert a == pytest.approx(b, rel=1e-5, abs=1e-300), (rho, z)


def test_irradiance_is_minus_d_grad_phi():
    albedo, g = 0.95, 0.7
    D = grosjean_diffusion_coefficient(albedo, g)
    h = 1e-4
    for rho, z in [(0.5, 1.0), (2.0, -1.0), (1.0, 6.0)]:
        _phi, e_r, e_z = (float(v) for v in grosjean(rho, z, albedo, g))
        d_r = (grosjean(rho + h, z, albedo, g)[0] - grosjean(rho - h, z, albedo, g)[0]) / (2 * h)
        d_z = (grosjean(rho, z + h, albedo, g)[0] - grosjean(rho, z - h, albedo, g)[0]) / (2 * h)
        assert e_r == pytest.approx(-D * float(d_r), rel=1e-6)
        assert e_z == pytest.approx(-D * float(d_z), rel=1e-6)


def test_energy_balance():
    """The diffuse part absorbs what the uncollided beam scatters: int sigma_a phi dV = albedo
    (2 pi rho drho dz by Gauss-Legendre on graded panels; 1e-4)."""
    albedo, g = 0.8, 0.5
    x, w = np.polynomial.legendre.leggauss(16)
    def panels(edges):
        a, b = edges[:-1, None], edges[1:, None]
        return (0.5 * (b - a) * (x + 1) + a).ravel(), (0.5 * (b - a) * w).ravel()
    r, wr = panels(np.concatenate([[0.0], np.geomspace(1e-4, 60.0, 40)]))
    z, wz = panels(np.concatenate([-np.geomspace(60.0, 1e-4, 40), [0.0],
                                   np.geomspace(1e-4, 80.0, 44)]))
    phi = grosjean(r[:, None], z[None, :], albedo, g)[0]
    total = np.sum(phi * (2 * math.pi * r * wr)[:, None] * wz[None, :]) * (1 - albedo)
    assert total == pytest.approx(albedo, rel=1e-4)


def test_field_and_errors():
    f = make_field("grosjean", 0.9, 0.6)
    assert isinstance(f, GrosjeanField) and f.orders == "1+" and f.needs_absorption
    phi, e_r, e_z = (float(v) for v in grosjean(math.hypot(0.7, 0.1), 1.3, 0.9, 0.6))
    L = f.radiance(0.7, 0.1, 1.3, 0.0, 0.0, 1.0)
    assert float(L) == pytest.approx((phi + 3 * e_z) / (4 * math.pi), rel=1e-12)
    assert float(f.inscatter(0.7, 0.1, 1.3, 0.0, 0.0, 1.0)) == pytest.approx(
        (phi + 3 * 0.6 * e_z) / (4 * math.pi), rel=1e-12)
    assert grosjean(np.ones((2, 1)), np.ones(3), 0.9, 0.5)[0].shape == (2, 3)
    assert np.isfinite(grosjean(0.0, 2.0, 0.9, 0.5)[0])        # on the line: rho raised to 1e-9
    for bad in [dict(rho=-1.0), dict(albedo=1.0), dict(albedo=0.0)]:
        args = dict(rho=1.0, z=1.0, albedo=0.9, g=0.5) | bad
        with pytest.raises(TheoryParameterError):
            grosjean(args["rho"], args["z"], args["albedo"], args["g"])
