"""Once-scattered light (scatterlib.theory.single) against independent computations.

- Point values of the pencil beam against adaptive quadrature over the scattering depth z'
  (the textbook form phi_1 = a int e^{-z'} p e^{-R}/R^2 dz', no change of variables),
  including points 1e-5 mfp from the axis and from the source.
- Point values of the point source against the superposition of pencil beams
  phi_pt(r) = (1/2) int_0^pi phi_pen(r sin b, r cos b) sin b db (a different formula).
- Bin averages of the singular cells (on the axis, around the source) against a brute-force
  double quadrature over (z', psi) with the flight length integrated over the cell segment;
  convergence under refinement of the quadrature.
- Exact totals over all space (a, a g, a <sin psi>, a <cos^2(psi/2) atanh(sin(psi/2))/sin(psi/2)>)
  from bin averages over grids whose tail is bounded below 1e-15.
- A small Monte Carlo of the second collision (fixed seed) against the bin averages:
  chi-square over the bins with >= 20 expected counts below its 0.9999 quantile
  (false alarm 1e-4 per comparison, Poisson counts, Wilson-Hilferty quantile).
- The identity sum over (theta, phi) of radiance x solid angle = fluence, the azimuth
  placement of the delta, on-axis limits, vectorisation and the input errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, stats

from scatterlib import theory as th
from scatterlib.errors import ScatterlibError
from scatterlib.theory import single as single_mod

G_LIST = [0.0, 0.9, -0.7, 0.99, -0.99]


def hg(mu, g):
    """HG phase function written out here, independent of the library's."""
    return (1 - g * g) / (4 * math.pi * (1 + g * g - 2 * g * mu) ** 1.5)


def hg_mean(f, g):
    """<f(psi)> over the HG distribution, by adaptive quadrature in psi with the peak split off."""
    w = max(1 - abs(g), 1e-3)
    pts = sorted({min(math.pi - 1e-9, x) for x in (w * 1e-2, w * 0.1, w, 10 * w, math.pi - 10 * w,
                                                    math.pi - w, math.pi - 0.1 * w) if 0 < x < math.pi})
    val = integrate.quad(lambda p: 2 * math.pi * math.sin(p) * hg(math.cos(p), g) * f(p), 0, math.pi,
                         points=pts, limit=500, epsabs=0, epsrel=1e-13)[0]
    return val


# --------------------------------------------------------------------------- #
# pencil point values
# --------------------------------------------------------------------------- #
def pencil_brute(rho, z, a, g, weight="one"):
    """a int_0^inf e^{-z'} p(cos psi) e^{-R} w / R^2 dz', split finely around z' = z (width rho)."""

    def f(zp):
        R = math.hypot(rho, z - zp)
        mu = (z - zp) / R
        w = {"one": 1.0, "sin": rho / R, "cos": mu}[weight]
        return a * math.exp(-zp - R) * hg(mu, g) * w / R**2

    offsets = rho * np.array([-300, -100, -30, -10, -3, -1, -0.3, 0, 0.3, 1, 3, 10, 30, 100, 300])
    pts = sorted({0.0, max(z, 0.0) + 60.0} | {float(p) for p in z + offsets if p > 0})
    return sum(integrate.quad(f, x0, x1, limit=200, epsabs=0, epsrel=1e-13)[0]
               for x0, x1 in zip(pts[:-1], pts[1:]))


PENCIL_POINTS = [(0.3, 0.5), (1e-3, 0.5), (1e-5, 0.3), (0.05, -0.2), (1e-4, 1e-4), (1e-4, -1e-4),
                 (1e-5, -0.5), (0.2, 0.0), (1.2, 2.9)]


@pytest.mark.parametrize("g", G_LIST)
def test_pencil_point_values_against_quadrature_over_depth(g):
    a = 0.7
    rho, z = np.array(PENCIL_POINTS).T
    phi = th.fluence_single_pencil(rho, z, a, g)
    e_rho, e_z = th.irradiance_single_pencil(rho, z, a, g)
    for i, (r, zz) in enumerate(PENCIL_POINTS):
        # quad reaches ~1e-12 here; 1e-9 leaves room for its error estimate
        assert phi[i] == pytest.approx(pencil_brute(r, zz, a, g), rel=1e-9), (r, zz)
        assert e_rho[i] == pytest.approx(pencil_brute(r, zz, a, g, "sin"), rel=1e-9), (r, zz)
        ref_z = pencil_brute(r, zz, a, g, "cos")
        assert abs(e_z[i] - ref_z) <= 1e-9 * phi[i], (r, zz)


@pytest.mark.parametrize("g", [0.9, -0.99])
def test_pencil_radiance_integrates_to_fluence(g):
    """int_0^pi Lambda sin(theta) dtheta = phi_1, Lambda sin theta cos theta -> E_z."""
    a = 0.5
    for rho, z in [(0.3, 0.5), (0.05, -0.2), (1e-3, 0.5)]:
        psi0 = math.atan2(rho, z)
        w = 1 - abs(g)
        pts = [p for p in (psi0 + 1e-6, psi0 + 0.1 * w, psi0 + w, math.pi - w, math.pi - 10 * rho, math.pi - rho)
               if psi0 < p < math.pi]

        def lam(t, k=0):
            v = float(th.radiance_single_pencil(rho, z, t, a, g)) * math.sin(t)
            return v * (math.cos(t) if k else 1.0)

        ref = integrate.quad(lam, psi0, math.pi, points=pts, limit=500, epsabs=0, epsrel=1e-12)[0]
        refz = integrate.quad(lam, psi0, math.pi, args=(1,), points=pts, limit=500, epsabs=0, epsrel=1e-12)[0]
        assert ref == pytest.approx(float(th.fluence_single_pencil(rho, z, a, g)), rel=1e-9)
        assert refz == pytest.approx(float(th.irradiance_single_pencil(rho, z, a, g)[1]), rel=1e-8, abs=1e-12)
    # no light from directions steeper than the one from the source (z' >= 0)
    assert float(th.radiance_single_pencil(0.3, 0.5, 0.9 * math.atan2(0.3, 0.5), a, g)) == 0.0


def test_pencil_axis_limits():
    a, g = 0.5, 0.9
    # 1/rho divergence with coefficient a e^{-z} int_0^pi p dpsi on the beam line
    coef = integrate.quad(lambda p: hg(math.cos(p), g), 0, math.pi, points=[1e-3, 1e-2, 0.1], limit=200)[0]
    for z in (0.3, 2.0):
        rho = 1e-8
        assert rho * float(th.fluence_single_pencil(rho, z, a, g)) == pytest.approx(a * math.exp(-z) * coef, rel=1e-6)
        assert float(th.fluence_single_pencil(0.0, z, a, g)) == math.inf
    # behind the source the limit is finite and continuous
    for z in (-0.5, -2.0):
        lim = float(th.fluence_single_pencil(0.0, z, a, g))
        assert np.isfinite(lim)
        assert lim == pytest.approx(float(th.fluence_single_pencil(1e-7, z, a, g)), rel=1e-6)
        e_rho, e_z = th.irradiance_single_pencil(0.0, z, a, g)
        assert float(e_rho) == 0.0 and float(e_z) == -lim
    e_rho, e_z = th.irradiance_single_pencil(0.0, 1.0, a, g)
    assert float(e_rho) == math.inf and float(e_z) == math.inf
    assert float(th.irradiance_single_pencil(0.0, 1.0, a, -0.5)[1]) == -math.inf
    # small rho: E_z takes the sign of g
    assert float(th.irradiance_single_pencil(1e-9, 1.0, a, -0.5)[1]) < 0
    # no scattering, no once-scattered light (also on the axis)
    assert np.all(th.fluence_single_pencil([0.0, 0.5], [1.0, 1.0], 0.0, g) == 0.0)


def test_vectorised_shapes():
    rho = np.linspace(0.1, 1, 4)[:, None]
    z = np.linspace(-1, 2, 3)[None, :]
    assert th.fluence_single_pencil(rho, z, 0.5, 0.3).shape == (4, 3)
    er, ez = th.irradiance_single_pencil(rho, z, 0.5, 0.3)
    assert er.shape == ez.shape == (4, 3)
    assert th.radiance_single_pencil(rho[..., None], z[..., None], np.linspace(0, np.pi, 5), 0.5, 0.3).shape == (4, 3, 5)
    assert th.fluence_single_point(np.ones((2, 3)), 0.5, 0.3).shape == (2, 3)
    # elementwise equals scalar calls
    v = th.fluence_single_pencil(rho, z, 0.5, 0.3)
    assert v[2, 1] == float(th.fluence_single_pencil(float(rho[2, 0]), float(z[0, 1]), 0.5, 0.3))


# --------------------------------------------------------------------------- #
# point source
# --------------------------------------------------------------------------- #
def pencil_superposition(r, a, g, panels):
    """(1/2) int_0^pi [phi, E.r_hat]_pencil(r sin b, r cos b) sin b db by Gauss-Legendre on a graded b grid."""
    x, w = np.polynomial.legendre.leggauss(20)
    q = 0.5 ** np.arange(1, panels)
    br = np.unique(np.concatenate([np.linspace(0, np.pi, panels + 1), 0.5 * np.pi * q, np.pi - 0.5 * np.pi * q]))
    h = 0.5 * np.diff(br)[:, None]
    b = (br[:-1, None] + h * (x + 1)).ravel()
    wb = (h * w).ravel()
    phi = th.fluence_single_pencil(r * np.sin(b), r * np.cos(b), a, g)
    er, ez = th.irradiance_single_pencil(r * np.sin(b), r * np.cos(b), a, g)
    return (0.5 * np.sum(wb * np.sin(b) * phi),
            0.5 * np.sum(wb * np.sin(b) * (er * np.sin(b) + ez * np.cos(b))))


@pytest.mark.slow
@pytest.mark.parametrize("g", G_LIST)
def test_point_source_against_pencil_superposition(g):
    """The isotropic source is a mixture of pencils; the library's point formula is another route."""
    a = 0.6
    for r in (1e-3, 0.1, 1.0, 5.0):
        ref = pencil_superposition(r, a, g, 32)
        if r == 5.0:  # the reference itself is converged (hardest case: E_r has cancellations)
            finer = pencil_superposition(r, a, g, 64)
            assert ref[0] == pytest.approx(finer[0], rel=1e-12)
            assert ref[1] == pytest.approx(finer[1], rel=1e-10)
        assert float(th.fluence_single_point(r, a, g)) == pytest.approx(ref[0], rel=1e-9), r
        assert float(th.irradiance_single_point(r, a, g)) == pytest.approx(ref[1], rel=1e-9, abs=1e-12 * ref[0]), r


def test_point_source_limits():
    a, g = 0.5, 0.9
    assert float(th.fluence_single_point(0.0, a, g)) == math.inf
    assert float(th.irradiance_single_point(0.0, a, g)) == math.inf
    # r phi_1 -> a int_0^pi p(cos psi) psi/2 dpsi as r -> 0
    coef = integrate.quad(lambda p: hg(math.cos(p), g) * p / 2, 0, math.pi, points=[1e-2, 0.1], limit=200)[0]
    assert 1e-7 * float(th.fluence_single_point(1e-7, a, g)) == pytest.approx(a * coef, rel=1e-6)
    # g -> 1 tends to the uncollided-like a e^{-r}/(4 pi r)
    r = 0.7
    v = float(th.fluence_single_point(r, a, 0.999))
    assert v == pytest.approx(a * math.exp(-r) / (4 * math.pi * r), rel=2e-3)


# --------------------------------------------------------------------------- #
# bin averages: singular cells, refinement, totals, identities
# --------------------------------------------------------------------------- #
def cell_brute(r0, r1, z0, z1, a, g, weight="one"):
    """(1/V) a int dz' e^{-z'} int dOmega p int_{flight in cell} e^{-s} ds w, by nested adaptive quad."""
    vol = math.pi * (r1**2 - r0**2) * (z1 - z0)

    def inner(psi, zp):
        sn, cs = math.sin(psi), math.cos(psi)
        lo, hi = r0 / sn, r1 / sn
        if cs > 0:
            lo, hi = max(lo, (z0 - zp) / cs), min(hi, (z1 - zp) / cs)
        elif cs < 0:
            lo, hi = max(lo, (z1 - zp) / cs), min(hi, (z0 - zp) / cs)
        if hi <= lo:
            return 0.0
        w = {"one": 1.0, "sin": sn, "cos": cs}[weight]
        return 2 * math.pi * sn * hg(cs, g) * w * (math.exp(-lo) - math.exp(-hi))

    def outer(zp):
        kinks = {math.atan2(r, z - zp) for r in (r0, r1) for z in (z0, z1)}
        pts = sorted(p for p in kinks | {1e-6, 1e-4, 1e-2, math.pi - 1e-2, math.pi - 1e-4} if 0 < p < math.pi)
        return math.exp(-zp) * integrate.quad(inner, 0, math.pi, args=(zp,), points=pts, limit=400,
                                              epsabs=0, epsrel=1e-11)[0]

    zpts = [p for p in (z0, z1) if p > 0]
    v = integrate.quad(outer, 0, max(z1, 0) + 40, points=zpts or None, limit=400, epsabs=1e-15, epsrel=1e-10)[0]
    return a * v / vol


SOURCE_CELL = (0.0, 0.1, 0.0, 0.1)
AXIS_CELL = (0.0, 0.1, 0.5, 0.6)
BEHIND_CELL = (0.0, 0.1, -0.1, 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("g", G_LIST)
def test_singular_cells_against_brute_force(g):
    a = 0.999 if g in (0.9, -0.99) else 0.5
    cells = [SOURCE_CELL, AXIS_CELL] + ([BEHIND_CELL] if g in (-0.7, -0.99) else [])
    for c in cells:
        got = th.fluence_single_pencil_bins(c[:2], c[2:], a, g)[0, 0]
        # the brute force reaches ~1e-12 (measured); 1e-9 allows for its error estimate
        assert got == pytest.approx(cell_brute(*c, a, g), rel=1e-9), c
    if g in (0.9, -0.99):
        er, ez = th.irradiance_single_pencil_bins(SOURCE_CELL[:2], SOURCE_CELL[2:], a, g)
        assert er[0, 0] == pytest.approx(cell_brute(*SOURCE_CELL, a, g, "sin"), rel=1e-9)
        assert ez[0, 0] == pytest.approx(cell_brute(*SOURCE_CELL, a, g, "cos"), rel=1e-9)


DEFAULT_RHO = np.linspace(0, 1.5, 16)
DEFAULT_Z = np.linspace(-1, 3, 41)
DEFAULT_THETA = np.linspace(0, np.pi, 37)


@pytest.mark.parametrize("g", G_LIST)
@pytest.mark.parametrize("a", [0.5, 0.999])
def test_bins_converged_under_refinement(g, a, monkeypatch):
    """Default quadrature against twice the nodes, deeper grading and finer uniform panels."""
    re, ze = DEFAULT_RHO[:3], DEFAULT_Z[8:13]  # rho 0-0.2, z -0.2..0.2 (axis, source) + the axis at z 0.5-0.6
    ze = np.concatenate([ze, [0.5, 0.6]])
    base_f = th.fluence_single_pencil_bins(re, ze, a, g)
    base_e = th.irradiance_single_pencil_bins(re, ze, a, g)
    base_t = th.fluence_single_pencil_theta_bins(re, ze, DEFAULT_THETA, a, g)
    base_p = th.fluence_single_point_bins(np.linspace(0, 0.5, 6), a, g)
    monkeypatch.setattr(single_mod, "_DEPTH_BINS", 30)
    monkeypatch.setattr(single_mod, "_N_UNIFORM", 32)
    monkeypatch.setattr(single_mod, "_DEPTH_INNER", 32)
    fine_f = th.fluence_single_pencil_bins(re, ze, a, g, n=32)
    fine_e = th.irradiance_single_pencil_bins(re, ze, a, g, n=32)
    fine_t = th.fluence_single_pencil_theta_bins(re, ze, DEFAULT_THETA, a, g, n=32)
    fine_p = th.fluence_single_point_bins(np.linspace(0, 0.5, 6), a, g, n=24)
    m = np.abs(fine_f) > 0
    assert np.max(np.abs(base_f[m] / fine_f[m] - 1)) < 1e-10  # asked: 1e-6; measured ~1e-14
    for b, f in zip(base_e, fine_e):
        assert np.max(np.abs(b - f) / fine_f) < 1e-10
    assert np.max(np.abs(base_t - fine_t) / fine_f[..., None]) < 1e-10
    assert np.max(np.abs(base_p / fine_p - 1)) < 1e-9  # point source, n = 12: ~1e-11


def big_pencil_grid():
    """Covers all but < 2e-16 of the light: P(s > 40) + P(z' + s > 40) <= 42 e^{-40}."""
    re = np.concatenate([np.linspace(0, 2, 21), np.geomspace(2.5, 40, 13)])
    core = np.linspace(-3, 5, 41)
    ze = np.concatenate([-np.geomspace(40, 4, 10), core, np.geomspace(6, 40, 10)])
    return re, ze


@pytest.mark.slow
@pytest.mark.parametrize("g", G_LIST)
def test_pencil_totals_exact(g):
    a = 0.8
    re, ze = big_pencil_grid()
    vol = math.pi * np.diff(re**2)[:, None] * np.diff(ze)[None, :]
    f = th.fluence_single_pencil_bins(re, ze, a, g)
    er, ez = th.irradiance_single_pencil_bins(re, ze, a, g)
    # collision density of the once-scattered light: a (sigma_t = 1)
    assert np.sum(f * vol) == pytest.approx(a, rel=1e-10)
    # mean displacement of one unit flight along z: a g; radially: a <sin psi>
    assert np.sum(ez * vol) == pytest.approx(a * g, abs=1e-10)
    assert np.sum(er * vol) == pytest.approx(a * hg_mean(math.sin, g), rel=1e-9)
    # the default grid holds less: strictly between 0 and the total
    fd = th.fluence_single_pencil_bins(DEFAULT_RHO, DEFAULT_Z, a, g)
    vd = math.pi * np.diff(DEFAULT_RHO**2)[:, None] * np.diff(DEFAULT_Z)[None, :]
    assert 0 < np.sum(fd * vd) < a


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")  # the inner quad hits round-off at 1e-12
@pytest.mark.parametrize("g", G_LIST)
def test_point_totals_exact(g):
    a = 0.8
    e = np.concatenate([np.linspace(0, 2, 41), np.geomspace(2.5, 45, 30)])  # tail < 46 e^{-45}
    vol = 4 / 3 * math.pi * np.diff(e**3)
    f = th.fluence_single_point_bins(e, a, g)
    er = th.irradiance_single_point_bins(e, a, g)
    assert np.sum(f * vol) == pytest.approx(a, rel=1e-10)
    # int E_r dV = a (E|x_2| - E|x_1|) = a <cos^2(psi/2) atanh(sin(psi/2))/sin(psi/2)> (docs)
    disp = hg_mean(lambda p: math.cos(p / 2) ** 2 * math.asinh(math.tan(p / 2)) / math.sin(p / 2)
                   if p > 1e-8 else 1.0, g)
    assert np.sum(er * vol) == pytest.approx(a * disp, rel=1e-9)
    # cross-check of that formula by a 1-d quadrature of E|x_2| with independent exponential lengths:
    # E sqrt(u^2 + v^2 + 2 u v mu) = 2 int_0^1 sqrt(1 - 2(1 - mu) t(1 - t)) dt
    ex2 = hg_mean(lambda p: 2 * integrate.quad(lambda t: math.sqrt(1 - 2 * (1 - math.cos(p)) * t * (1 - t)),
                                               0, 1, points=[0.5], epsabs=0, epsrel=1e-12)[0], g) if g in (0.0, 0.9) else None
    if ex2 is not None:
        assert ex2 - 1 == pytest.approx(disp, rel=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("g", [0.9, -0.99])
def test_theta_bins_and_radiance_sum_to_fluence(g):
    a = 0.5
    f = th.fluence_single_pencil_bins(DEFAULT_RHO, DEFAULT_Z, a, g)
    band = th.fluence_single_pencil_theta_bins(DEFAULT_RHO, DEFAULT_Z, DEFAULT_THETA, a, g)
    # different panels (theta edges as extra break points): agreement tests the quadrature
    assert np.max(np.abs(band.sum(-1) / f - 1)) < 1e-12
    n_phi = 36
    dphi = 2 * np.pi / n_phi
    for phi_edges, edge in [(np.linspace(-dphi / 2, 2 * np.pi - dphi / 2, n_phi + 1), "split"),
                            (np.linspace(0, 2 * np.pi, n_phi + 1), "split"),
                            (np.linspace(0, 2 * np.pi, n_phi + 1), "above")]:
        L = th.radiance_single_pencil_bins(DEFAULT_RHO, DEFAULT_Z, DEFAULT_THETA, phi_edges, a, g, on_edge=edge)
        assert L.shape == (15, 40, 36, n_phi)
        d_omega = -np.diff(np.cos(DEFAULT_THETA))[:, None] * np.diff(phi_edges)[None, :]
        assert np.max(np.abs(np.sum(L * d_omega, axis=(2, 3)) / f - 1)) < 1e-12
        nonzero = np.flatnonzero(L.reshape(-1, n_phi).any(axis=0))
        assert list(nonzero) == {"split": [0] if phi_edges[0] < 0 else [0, n_phi - 1], "above": [0]}[edge]


def test_azimuth_delta_shares():
    d = 2 * np.pi / 8
    centred = np.linspace(-d / 2, 2 * np.pi - d / 2, 9)
    assert list(th.azimuth_delta_shares(centred)) == [1, 0, 0, 0, 0, 0, 0, 0]
    legacy = np.linspace(0, 2 * np.pi, 9)
    assert list(th.azimuth_delta_shares(legacy)) == [0.5, 0, 0, 0, 0, 0, 0, 0.5]
    assert list(th.azimuth_delta_shares(legacy, "above")) == [1, 0, 0, 0, 0, 0, 0, 0]
    assert list(th.azimuth_delta_shares(legacy, "below")) == [0, 0, 0, 0, 0, 0, 0, 1]
    # symmetric grid [-pi, pi] with an even number of bins: 0 is an interior edge
    sym = np.linspace(-np.pi, np.pi, 9)
    assert list(th.azimuth_delta_shares(sym)) == [0, 0, 0, 0.5, 0.5, 0, 0, 0]
    # a partial range without 0 holds nothing; one shifted by 2 pi finds it
    assert not th.azimuth_delta_shares([1.0, 2.0, 3.0]).any()
    assert list(th.azimuth_delta_shares([6.0, 6.5, 7.0])) == [1, 0]
    with pytest.raises(th.TheoryParameterError):
        th.azimuth_delta_shares(np.linspace(0, 7, 5))
    with pytest.raises(th.TheoryParameterError):
        th.azimuth_delta_shares(legacy, "first")


# --------------------------------------------------------------------------- #
# Monte Carlo of the second collision
# --------------------------------------------------------------------------- #
def chi2_poisson(counts, expected, min_expected=20):
    """chi2 = sum (n - mu)^2/mu over bins with mu >= min_expected, and its 0.9999 quantile."""
    m = expected >= min_expected
    chi2 = float(np.sum((counts[m] - expected[m]) ** 2 / expected[m]))
    dof = int(m.sum())
    return chi2, dof, float(stats.chi2.ppf(0.9999, dof))


def hg_cos(rng, n, g):
    """Textbook inverse-CDF HG sampling (float64 is fine at |g| <= 0.99 for this test)."""
    xi = rng.random(n)
    if g == 0:
        return 2 * xi - 1
    s = (1 - g * g) / (1 - g + 2 * g * xi)
    return np.clip((1 + g * g - s * s) / (2 * g), -1, 1)


@pytest.mark.slow
@pytest.mark.parametrize("a,g", [(0.5, 0.9), (0.999, -0.7), (0.5, 0.99)])
def test_pencil_bins_against_monte_carlo(a, g):
    rng = np.random.default_rng(20240610)
    n = 1_000_000
    zp = rng.exponential(size=n)  # first collisions of the beam
    mu = hg_cos(rng, n, g)  # once-scattered direction (polar angle from +z)
    s = rng.exponential(size=n)  # flight to the second collision
    sn = np.sqrt((1 - mu) * (1 + mu))
    rho, z, theta = s * sn, zp + s * mu, np.arccos(mu)
    vol = math.pi * np.diff(DEFAULT_RHO**2)[:, None] * np.diff(DEFAULT_Z)[None, :]
    counts = np.histogramdd(np.c_[rho, z, theta], bins=(DEFAULT_RHO, DEFAULT_Z, DEFAULT_THETA))[0]
    # each sample scores a/(n V) (collision estimator, implicit capture weight a)
    band = th.fluence_single_pencil_theta_bins(DEFAULT_RHO, DEFAULT_Z, DEFAULT_THETA, a, g)
    expected = band * n * vol[..., None] / a
    chi2, dof, lim = chi2_poisson(counts, expected)
    assert dof > 500 and chi2 < lim, (chi2, dof, lim)
    f = th.fluence_single_pencil_bins(DEFAULT_RHO, DEFAULT_Z, a, g)
    chi2, dof, lim = chi2_poisson(counts.sum(-1), f * n * vol / a)
    assert chi2 < lim, (chi2, dof, lim)
    # the singular cells (rho < 0.1, z in [-0.1, 0.1]) individually: |z| < 4.5 (false alarm 1.4e-5 for two)
    for j in (9, 10):
        c, e = counts[0, j].sum(), f[0, j] * n * vol[0, j] / a
        assert abs(c - e) < 4.5 * math.sqrt(e), (j, c, e)
    # E_z: the score a cos(theta)/(n V); variance from the sum of squares
    er, ez = th.irradiance_single_pencil_bins(DEFAULT_RHO, DEFAULT_Z, a, g)
    sz = np.histogramdd(np.c_[rho, z], bins=(DEFAULT_RHO, DEFAULT_Z), weights=mu)[0]
    sz2 = np.histogramdd(np.c_[rho, z], bins=(DEFAULT_RHO, DEFAULT_Z), weights=mu * mu)[0]
    m = counts.sum(-1) >= 20
    chi2 = float(np.sum((sz[m] - ez[m] * n * vol[m] / a) ** 2 / sz2[m]))
    assert chi2 < stats.chi2.ppf(0.9999, int(m.sum())), chi2


@pytest.mark.slow
@pytest.mark.parametrize("a,g", [(0.5, 0.9), (0.999, -0.99)])
def test_point_bins_against_monte_carlo(a, g):
    rng = np.random.default_rng(7)
    n = 1_000_000
    r1 = rng.exponential(size=n)  # first collision distance (direction +z by symmetry)
    mu = hg_cos(rng, n, g)
    s = rng.exponential(size=n)
    r2 = np.sqrt(np.maximum(r1 * r1 + s * s + 2 * r1 * s * mu, 0))
    cos_out = (r1 * mu + s) / np.where(r2 > 0, r2, 1)  # omega . r_hat at the second collision
    e = np.linspace(0, 10, 51)
    vol = 4 / 3 * math.pi * np.diff(e**3)
    counts = np.histogram(r2, bins=e)[0]
    f = th.fluence_single_point_bins(e, a, g)
    chi2, dof, lim = chi2_poisson(counts, f * n * vol / a)
    assert dof > 20 and chi2 < lim, (chi2, dof, lim)
    er = th.irradiance_single_point_bins(e, a, g)
    s1 = np.histogram(r2, bins=e, weights=cos_out)[0]
    s2 = np.histogram(r2, bins=e, weights=cos_out**2)[0]
    m = counts >= 20
    chi2 = float(np.sum((s1[m] - er[m] * n * vol[m] / a) ** 2 / s2[m]))
    assert chi2 < stats.chi2.ppf(0.9999, int(m.sum())), chi2


# --------------------------------------------------------------------------- #
# scattering orders, errors
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("a", [0.1, 0.5, 0.999])
def test_scattering_order_facts(a):
    n = np.arange(0, 200_000)
    p = th.scattering_order_probability(n, a)
    assert p.sum() == pytest.approx(1.0, rel=1e-12)
    assert np.sum(n * p) == pytest.approx(th.mean_scatterings(a), rel=1e-10)
    assert th.mean_scatterings(a) == pytest.approx(a / (1 - a))
    assert th.mean_scatterings(0.5) != 1 / 0.5  # the "1/albedo" of the master's report is wrong


@pytest.mark.parametrize("call", [
    lambda: th.fluence_single_pencil(0.1, 0.1, 0.5, 1.0),
    lambda: th.fluence_single_pencil(0.1, 0.1, 0.5, -1.0),
    lambda: th.fluence_single_pencil(0.1, 0.1, 1.2, 0.5),
    lambda: th.fluence_single_pencil(0.1, 0.1, -0.1, 0.5),
    lambda: th.fluence_single_pencil(-0.1, 0.1, 0.5, 0.5),
    lambda: th.fluence_single_pencil(np.nan, 0.1, 0.5, 0.5),
    lambda: th.irradiance_single_pencil(0.1, np.inf, 0.5, 0.5),
    lambda: th.radiance_single_pencil(0.0, 0.1, 1.0, 0.5, 0.5),
    lambda: th.radiance_single_pencil(0.1, 0.1, 4.0, 0.5, 0.5),
    lambda: th.fluence_single_point(-1.0, 0.5, 0.5),
    lambda: th.fluence_single_pencil_bins([-0.1, 0.1], [0, 1], 0.5, 0.5),
    lambda: th.fluence_single_pencil_bins([0.1, 0.1], [0, 1], 0.5, 0.5),
    lambda: th.fluence_single_pencil_theta_bins([0, 0.1], [0, 1], [0, 4], 0.5, 0.5),
    lambda: th.fluence_single_point_bins([0.2, 0.1], 0.5, 0.5),
    lambda: th.radiance_single_pencil_bins([0, 0.1], [0, 1], [0, 3.0], [0, 7.0], 0.5, 0.5),
    lambda: th.scattering_order_probability(1.5, 0.5),
    lambda: th.mean_scatterings(1.0),
])
def test_bad_input_raises_clear_error(call):
    with pytest.raises(ScatterlibError):
        call()


def test_albedo_one_allowed_and_finite():
    v = th.fluence_single_pencil_bins(DEFAULT_RHO[:3], DEFAULT_Z[9:12], 1.0, 0.5)
    assert np.all(np.isfinite(v)) and np.all(v > 0)
