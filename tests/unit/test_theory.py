"""Theory curves against docs/physics.md, energy balance, limits, Case vs Fourier (deterministic)."""

from __future__ import annotations

import numpy as np
import pytest

from scatterlib import theory as th
from scatterlib.errors import ScatterlibError

# docs/physics.md, Point-source fluence: 4 pi r^2 phi at r = 0.1, 1, 4
TABLE = [
    (0.5, 0.0, (1.00934393, 0.737584851, 0.0903544674), 1e-8),
    (0.9, 0.0, (1.12079170, 1.80055811, 1.24538826), 1e-8),
    (0.99, 0.0, (1.15711760, 2.76704661, 5.93253252), 1e-8),
    (0.9, 0.9, (0.9965879, 0.9582228, 0.7805967), 1e-7),  # given to 7 digits
]
R_TABLE = np.array([0.1, 1.0, 4.0])


@pytest.mark.slow
@pytest.mark.parametrize("albedo,g,ref,tol", TABLE)
def test_exact_against_physics_table(albedo, g, ref, tol):
    got = 4 * np.pi * R_TABLE**2 * th.fluence_exact(R_TABLE, albedo, g)
    # the table's last digit is rounded: allow half a unit in it on top of tol
    half_ulp = 0.5 * 10.0 ** (np.floor(np.log10(np.abs(ref))) - (8 if g == 0 else 6))
    assert np.all(np.abs(got - ref) <= tol * np.abs(ref) + half_ulp), got


@pytest.mark.parametrize("albedo,g,ref,tol", TABLE)
def test_fourier_reproduces_table(albedo, g, ref, tol):
    got = 4 * np.pi * R_TABLE**2 * th.fluence_exact_fourier(R_TABLE, albedo, g)
    half_ulp = 0.5 * 10.0 ** (np.floor(np.log10(np.abs(ref))) - (8 if g == 0 else 6))
    assert np.all(np.abs(got - ref) <= tol * np.abs(ref) + half_ulp)


@pytest.mark.parametrize("albedo", [1e-3, 0.1, 0.5, 0.9, 0.99, 0.999, 0.99999])
def test_case_and_fourier_agree_at_g0(albedo):
    r = np.geomspace(1e-3, 50, 60)
    case = th.fluence_exact_case(r, albedo)
    four = th.fluence_exact_fourier(r, albedo, 0.0)
    assert np.max(np.abs(four / case - 1)) < 1e-8


def test_fourier_continued_fraction_not_trivial_at_g0():
    """At g = 0 the fraction has one level; forcing 80 levels exercises the Q recurrence,
    the backward sweep and the deep fractions of the mode scan."""
    r = np.geomspace(1e-3, 50, 30)
    for a in (0.1, 0.9):
        case = th.fluence_exact_case(r, a)
        four = th.fluence_exact_fourier(r, a, 0.0, lmax=80)
        assert np.max(np.abs(four / case - 1)) < 1e-8


def test_albedo_zero_is_uncollided():
    r = np.geomspace(1e-3, 50, 20)
    ref = np.exp(-r) / (4 * np.pi * r**2)
    for g in (0.0, 0.5, -0.3):
        np.testing.assert_allclose(th.fluence_exact(r, 0.0, g), ref, rtol=1e-15)
    # and continuously: tiny albedo approaches it
    np.testing.assert_allclose(th.fluence_exact(r[:10], 1e-9, 0.0), ref[:10], rtol=1e-8)
    np.testing.assert_allclose(th.fluence_exact(r[:10], 1e-9, 0.7), ref[:10], rtol=1e-8)


def test_exact_small_and_large_r_limits():
    a = 0.9
    # r -> 0: uncollided dominates, 4 pi r^2 phi -> 1
    r = np.array([1e-5, 1e-4])
    assert np.all(np.abs(4 * np.pi * r**2 * th.fluence_exact(r, a, 0.0) - 1) < 1e-3)
    # r -> infinity: the discrete Case mode e^{-r/nu0}/(4 pi r nu0 N0)
    nu0 = th.case_discrete_eigenvalue(a)
    N0 = (a * nu0**3 / 2) * (a / (nu0**2 - 1) - 1 / nu0**2)
    r = np.array([40.0, 50.0])
    asym = np.exp(-r / nu0) / (4 * np.pi * r * nu0 * N0)
    np.testing.assert_allclose(th.fluence_exact(r, a, 0.0), asym, rtol=1e-7)  # continuum ~e^{-r}
    # the root itself
    assert abs(a * nu0 * np.arctanh(1 / nu0) - 1) < 1e-14


def _radial_integral(f, weight, head=1.0):
    """int_0^inf 4 pi r^2 weight(r) f(r) dr by Gauss-Legendre panels (geometric towards r = 0).

    [0, 1e-6] is added as 1e-6 * weight(0): 4 pi r^2 phi -> 1 there (uncollided light;
    diffusion's 4 pi r^2 phi -> r/D contributes O(1e-12)).
    """
    from numpy.polynomial.legendre import leggauss

    x, w = leggauss(20)
    edges = np.concatenate([np.geomspace(1e-6, 1, 25), np.linspace(1, 40, 79)[1:],
                            np.geomspace(40, 3000, 40)[1:]])
    rr = (0.5 * np.diff(edges)[:, None] * x + 0.5 * (edges[1:] + edges[:-1])[:, None]).ravel()
    ww = (0.5 * np.diff(edges)[:, None] * w).ravel()
    return float(np.sum(ww * 4 * np.pi * rr**2 * weight(rr) * f(rr))) + 1e-6 * weight(0.0) * head


@pytest.mark.parametrize("albedo,g", [(0.1, 0.0), (0.5, 0.0), (0.9, 0.0), (0.99, 0.0),
                                      (0.5, 0.5), (0.9, 0.9), (0.99, 0.9), (0.9, -0.5)])
@pytest.mark.slow
def test_energy_balance_of_every_curve(albedo, g):
    sa = 1 - albedo
    curves = {
        "diffusion": lambda r: th.fluence_diffusion(r, albedo, g),
        "grosjean_moment": lambda r: th.fluence_grosjean(r, albedo, g, "moment"),
        "grosjean_deon": lambda r: th.fluence_grosjean(r, albedo, g, "deon"),
    }
    const = lambda r: sa + 0 * np.asarray(r)
    for name, f in curves.items():
        # 4 pi r^2 phi -> 1 at r -> 0 with the uncollided term (Grosjean), -> 0 without
        tot = _radial_integral(f, const, head=0.0 if name == "diffusion" else 1.0)
        assert abs(tot - 1) < 1e-8, (name, tot)
    tot = _radial_integral(lambda r: th.fluence_exact(r, albedo, g), const)
    assert abs(tot - 1) < 1e-8, tot


@pytest.mark.slow
@pytest.mark.parametrize("albedo,g", [(0.5, 0.0), (0.9, 0.9), (0.5, 0.5), (0.99, 0.9)])
def test_second_moment_of_exact_and_moment_grosjean(albedo, g):
    """int r^2 sigma_a phi dV = <r^2> = 2/((1-a)(1-a g)) (docs/physics.md, Exact moments)."""
    sa = 1 - albedo
    ref = 2 / ((1 - albedo) * (1 - albedo * g))
    got = _radial_integral(lambda r: th.fluence_exact(r, albedo, g), lambda r: sa * np.asarray(r) ** 2)
    assert abs(got / ref - 1) < 1e-8
    got = _radial_integral(lambda r: th.fluence_grosjean(r, albedo, g, "moment"),
                           lambda r: sa * np.asarray(r) ** 2)
    assert abs(got / ref - 1) < 1e-8
    sol = th.exact.hg_discrete_modes(albedo, g)
    assert abs(sol["energy_error"]) < 1e-12 and abs(sol["r2_error"]) < 1e-12


def test_fourier_transform_of_real_space_solution():
    """Forward transform of the collided phi(r) reproduces phi_hat(k) - arctan(k)/k from the fraction."""
    from numpy.polynomial.legendre import leggauss

    a, g = 0.9, 0.9
    x, w = leggauss(24)
    edges = np.concatenate([np.geomspace(1e-6, 1, 40), np.linspace(1, 60, 237)[1:],
                            np.geomspace(60, 1500, 30)[1:]])
    rr = (0.5 * np.diff(edges)[:, None] * x + 0.5 * (edges[1:] + edges[:-1])[:, None]).ravel()
    ww = (0.5 * np.diff(edges)[:, None] * w).ravel()
    coll = th.fluence_exact(rr, a, g) - th.fluence_uncollided(rr)
    for k in (0.05, 0.3, 1.0, 3.0):
        fwd = np.sum(ww * 4 * np.pi * rr**2 * coll * np.sinc(k * rr / np.pi))
        ref = th.phi_hat_hg(k, a, g)[0] - np.arctan(k) / k
        assert abs(fwd / ref - 1) < 1e-6, (k, fwd, ref)
    assert abs(th.phi_hat_hg(0.0, a, g)[0] - 1 / (1 - a)) < 1e-15


def test_diffusion_and_grosjean_formulas():
    r = np.array([0.5, 2.0])
    a, g = 0.9, 0.5
    D = 1 / (3 * (1 - a * g))
    ref = np.exp(-r * np.sqrt((1 - a) / D)) / (4 * np.pi * D * r)
    np.testing.assert_allclose(th.fluence_diffusion(r, a, g), ref, rtol=1e-15)
    Dm = (2 - a + g * (1 - a) ** 2) / (3 * (1 - a * g))
    Dd = (2 * (1 - a) + a * (1 - g)) / (3 * (1 - a * g) ** 2)
    for var, DG in (("moment", Dm), ("deon", Dd)):
        ref = np.exp(-r) / (4 * np.pi * r**2) + a * np.exp(-r * np.sqrt((1 - a) / DG)) / (4 * np.pi * DG * r)
        np.testing.assert_allclose(th.fluence_grosjean(r, a, g, var), ref, rtol=1e-15)
    # the two variants coincide at g = 0 with D_G = (2 - a)/3
    np.testing.assert_allclose(th.fluence_grosjean(r, a, 0.0, "moment"),
                               th.fluence_grosjean(r, a, 0.0, "deon"), rtol=1e-15)
    assert th.diffusion_coefficient_moment(a, 0.0) == pytest.approx((2 - a) / 3, rel=1e-15)


def test_pencil_diffusion_energy_and_gradient():
    a, g = 0.9, 0.9
    zs = th.pencil_source_depth(a, g)
    assert zs == pytest.approx(1 / (1 - a * g))
    # diffuse part deposits W = albedo; with the beam's 1 - albedo the total is 1
    D = th.diffusion_coefficient_classical(a, g)
    tot = _radial_integral(lambda R: th.diffusion_kernel(R, D, 1 - a), lambda R: (1 - a) + 0 * R, head=0.0)
    assert abs(th.pencil_source_weight(a, g) * tot + (1 - a) - 1) < 1e-8
    # E = -D grad phi by central differences
    rho, z, h = 0.7, 2.3, 1e-5
    er, ez = th.irradiance_pencil_diffusion(rho, z, a, g)
    f = lambda p, q: th.fluence_pencil_diffusion(p, q, a, g)
    assert er == pytest.approx(-D * (f(rho + h, z) - f(rho - h, z)) / (2 * h), rel=1e-7)
    assert ez == pytest.approx(-D * (f(rho, z + h) - f(rho, z - h)) / (2 * h), rel=1e-7)


def test_bin_averages():
    # uncollided beam: only rho bin 0, and sum over bins x volume = int e^{-z} dz over the grid
    re = np.linspace(0, 1.5, 16)
    ze = np.linspace(-1, 3, 41)
    u = th.pencil_uncollided_bin_average(re, ze)
    assert np.all(u[1:] == 0)
    vol = np.pi * np.diff(re**2)[:, None] * np.diff(ze)[None, :]
    assert np.sum(u * vol) == pytest.approx(1 - np.exp(-3), rel=1e-14)
    # shell average of the uncollided fluence is exact: (e^{-a} - e^{-b}) / V
    e = np.array([0.0, 0.15, 1.0, 5.0])
    got = th.shell_average(th.fluence_uncollided, e)
    ref = -np.diff(np.exp(-e)) / (4 / 3 * np.pi * np.diff(e**3))
    np.testing.assert_allclose(got, ref, rtol=1e-7)


def test_errors_are_clear():
    with pytest.raises(ValueError, match="albedo"):
        th.fluence_exact(1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="g"):
        th.fluence_exact(1.0, 0.5, 1.0)
    with pytest.raises(ScatterlibError, match="supported"):
        th.fluence_exact(1.0, 0.5, 0.99)
    with pytest.raises(ValueError, match="r"):
        th.fluence_exact(0.0, 0.5, 0.0)
    with pytest.raises(ValueError, match="variant"):
        th.fluence_grosjean(1.0, 0.5, 0.0, "nope")
    with pytest.raises(ValueError, match="albedo"):
        th.fluence_diffusion(1.0, 1.0, 0.0)
