"""Normalisation of radiance and irradiance: identities and conservation laws that a wrong
solid angle, bin volume or scale factor breaks, for both backends and both weightings.

Radiance, fluence and irradiance share ``tally.finalize``, ``grid.solid_angles`` and the bin
volumes; the tests below rebuild every solid angle and volume from the file's own bin edges
(``theta_edges``, ``phi_edges``, ``rho_edges``, ``z_edges``, ``r_edges``), never from the
library's grid functions, so they do not depend on where the phi bins start.

1. ``test_radiance_sums_to_scattered_fluence``: the collision estimator scores a collision into
   the radiance bin of its incoming direction and into the fluence with the same weight, so in
   every (rho, z) bin sum_{theta,phi} L dOmega = phi - phi_uncollided (phi itself with
   ``include_uncollided``) up to float rounding. Deterministic: no false alarms.
2. ``test_point_gauss_law_against_exact``: Gauss's law for the point source. The power through
   the sphere of radius r is P(r) = 4 pi r^2 E_r(r) = 1 - A(r), A(r) = int_0^r sigma_a phi
   4 pi r'^2 dr' (nothing escapes the 500 mfp cut-off sphere at albedo < 1). The file holds
   shell averages, E_i = (1/V_i) int_{a_i}^{b_i} E_r 4 pi r^2 dr = (1/V_i) int_a^b P(r) dr, so
   the exact relation between shell averages is
       V_i E_i = (b - a) (1 - A(a)) - int_a^b (b - r) sigma_a 4 pi r^2 phi(r) dr,
   evaluated with the exact fluence by quadrature. Per shell a t-test with the batch-means
   error (31 dof); Bonferroni over the shells.
3. ``test_pencil_plane_flux_albedo0_exact``: at albedo 0 the net flux through the plane z is the
   uncollided beam alone, e^{-z} (z > 0); the z-slab average of the plane integral of E_z is
   (e^{-a} - e^{-b}) / (b - a). Chi-square over the slabs (each photon scores one slab, so
   they are independent) below the 1 - 1e-3 quantile of dof * F(dof, 31).
4. ``test_pencil_plane_flux_against_own_absorption``: energy balance below the plane z:
   F(z) = int E_z dA = 1[z > 0] - A(z), A(z) the weight absorbed below z (nothing escapes).
   The uncollided beam's part of A is exact, sigma_a (1 - e^{-z}); the scattered part A_s is
   the simulation's own absorbed weight, sigma_a (phi - phi_uncollided) summed over the bins
   below z. The file holds slab averages, so the relation is between (1/dz) int_slab F dz and
   (1/dz) int_slab A dz; for A_s the latter needs A_s inside the slab, reconstructed to
   O(dz^4) from the slab totals B_k (see :func:`slab_average_of_cumulative`). Both sides come
   from the same photons, so the test uses K independent chunks and a t-test of the chunk
   mean with the chunk spread (K - 1 dof), Bonferroni over the tested 1-mfp slabs.

False-alarm rates (fixed seeds, so a pass is reproducible): 1e-3 per statistical test case
(Bonferroni, valid whatever the correlation between bins, for tests 2 and 4), under normality of the batch or
chunk means; 4 cases (2 backends x 2 weightings) each for tests 2, 3 and 4: 1.2e-2 for the
file. The O(dz^4) reconstruction of test 4 and the light outside its grid bias each tested
slab by less than 0.1 of its error (checked with 10x the photons: over 6 seeds the mean t of
every slab was within +-0.8 and its mean square within 0.4..2).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from scatterlib import theory as th
from scatterlib.io import read_result, write_result
from tests.conftest import simulate
from tests.helpers.geometry import ring_slab_volumes, solid_angles_from_edges

ALPHA = 1e-3       # false-alarm rate per statistical test case
NBATCH = 32        # batches per run: batch-means errors have NBATCH - 1 dof
WEIGHTINGS = ["implicit", "analog"]


def bonferroni_t(n_tests: int, dof: int, alpha: float = ALPHA) -> float:
    """|t| threshold so that n_tests two-sided t-tests alarm together with probability <= alpha."""
    return float(stats.t.ppf(1.0 - alpha / (2 * n_tests), dof))


# --------------------------------------------------------------------------------------------
# 1. radiance integrates to the scattered fluence, bin by bin
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("weighting", WEIGHTINGS)
@pytest.mark.parametrize("include_uncollided", [False, True])
def test_radiance_sums_to_scattered_fluence(backend, weighting, include_uncollided, tmp_path):
    res = simulate(scene="pencil", albedo=0.9, g=0.7, photons=4000, seed=61, backend=backend,
                   weighting=weighting, include_uncollided=include_uncollided,
                   grid={"n_rho": 4, "n_z": 8, "n_theta": 9, "n_phi": 8})
    back = read_result(write_result(tmp_path / "pencil.h5", res))
    ax, t = back.axes, back.tallies
    dom = solid_angles_from_edges(ax["theta"].edges, ax["phi"].edges)
    # the direction bins partition the sphere (else the identity below is not the fluence)
    assert ax["theta"].edges[0] == 0.0 and ax["theta"].edges[-1] == pytest.approx(np.pi)
    assert np.ptp(ax["phi"].edges) == pytest.approx(2 * np.pi)
    assert dom.sum() == pytest.approx(4 * np.pi, rel=1e-14)
    integral = np.einsum("rztp,tp->rz", t["radiance"].values, dom)
    expected = t["fluence"].values - (0.0 if include_uncollided else
                                      t["fluence_uncollided"].values)
    assert np.count_nonzero(expected) > 0.5 * expected.size  # the grid holds light
    # float64 rounding only: about 1e-16 per term, 72 direction bins
    tol = 1e-12 * t["fluence"].values + 1e-300
    bad = np.abs(integral - expected) > tol
    assert not bad.any(), (f"{bad.sum()} bins differ; worst relative deviation "
                           f"{np.max(np.abs(integral - expected) / (expected + 1e-300)):.3g}")


# --------------------------------------------------------------------------------------------
# 2. point source: Gauss's law against the exact fluence
# --------------------------------------------------------------------------------------------
def exact_shell_irradiance(r_edges, albedo: float, g: float) -> np.ndarray:
    """Shell averages of E_r from the exact fluence and Gauss's law (module docstring, 2).

    The integrals over each shell use the library's shell quadrature (th.shell_average, which
    grades the first shell towards r = 0): int_a^b 4 pi r^2 f dr = V * shell_average(f).
    """
    sigma_a = 1.0 - albedo
    e = np.asarray(r_edges, dtype=float)
    out = np.empty(e.size - 1)
    absorbed_below = 0.0                       # A(a) for the current shell
    for i, (a, b) in enumerate(zip(e[:-1], e[1:])):
        vol = 4.0 / 3.0 * np.pi * (b ** 3 - a ** 3)
        shell = [a, b]
        inner = vol * th.shell_average(lambda r: (b - r) * th.fluence_exact(r, albedo, g),
                                       shell)[0]
        out[i] = ((b - a) * (1.0 - absorbed_below) - sigma_a * inner) / vol
        absorbed_below += sigma_a * vol * th.shell_average(
            lambda r: th.fluence_exact(r, albedo, g), shell)[0]
    return out


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_point_gauss_law_against_exact(backend, weighting):
    albedo, g = 0.9, 0.5
    res = simulate(scene="point", albedo=albedo, g=g, photons=40_000, seed=62, backend=backend,
                   weighting=weighting, batches=NBATCH, grid={"r_max": 6.0, "n_r": 30})
    assert res.attrs["escaped"] == 0.0
    edges = res.axes["r"].edges
    exact = exact_shell_irradiance(edges, albedo, g)
    e_r = res.tallies["irradiance_r"]
    t = (e_r.values - exact) / e_r.errors
    limit = bonferroni_t(t.size, NBATCH - 1)   # 4.85 for 30 shells
    worst = int(np.argmax(np.abs(t)))
    assert np.all(np.abs(t) < limit), (
        f"shell {worst} (r = {edges[worst]:.2f}..{edges[worst + 1]:.2f}): E_r "
        f"{e_r.values[worst]:.5g} vs Gauss's law {exact[worst]:.5g} ({t[worst]:+.1f} sigma, "
        f"limit {limit:.2f})")


# --------------------------------------------------------------------------------------------
# 3./4. pencil beam: net flux through the planes z = const
# --------------------------------------------------------------------------------------------
def plane_flux_slab_average(res) -> np.ndarray:
    """(1/dz) int_slab dz int E_z dA over each z slab, from E_z bins and the files' edges."""
    ax = res.axes
    vol = ring_slab_volumes(ax["rho"].edges, ax["z"].edges)
    return (vol * res.tallies["irradiance_z"].values).sum(axis=0) / np.diff(ax["z"].edges)


def slab_average_of_step(z_edges, f_antiderivative) -> np.ndarray:
    """(1/dz) int_slab f(z) dz from an antiderivative of f."""
    z = np.asarray(z_edges)
    return np.diff(f_antiderivative(z)) / np.diff(z)


def slab_average_of_cumulative(slab_totals) -> np.ndarray:
    """(1/dz) int_slab A(z) dz for A(z) = int_{-inf}^z a, given slab totals B_k = int_slab a.

    With A_k = sum_{j<k} B_j the value at the slab's lower edge and z_c its centre,
        (1/dz) int_slab A = A_k + B_k / 2 - (1/dz) int_slab (z - z_c) a(z) dz,
    and the first moment is dz^3 a'(z_c) / 12 + O(dz^5) with a'(z_c) = (B_{k+1} - B_{k-1})
    / (2 dz^2) + O(dz^2), so (1/dz) int_slab A = A_k + B_k/2 - (B_{k+1} - B_{k-1})/24 + O(dz^4).
    Slabs outside the grid count as empty (the grid holds the light, see the tests).
    """
    b = np.asarray(slab_totals, dtype=float)
    lower = np.concatenate([[0.0], np.cumsum(b)[:-1]])
    padded = np.concatenate([[0.0], b, [0.0]])
    return lower + b / 2 - (padded[2:] - padded[:-2]) / 24


def uncollided_flux_antiderivative(z):
    """int e^{-z'} 1[z' > 0] dz' from 0 to z: the uncollided beam's net flux."""
    zp = np.clip(z, 0.0, None)
    return 1.0 - np.exp(-zp)


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_pencil_plane_flux_albedo0_exact(backend, weighting):
    res = simulate(scene="pencil", albedo=0.0, g=0.0, photons=300_000, seed=63, backend=backend,
                   weighting=weighting, batches=NBATCH,
                   grid={"n_rho": 3, "z_min": -1.0, "z_max": 4.0, "n_z": 25, "n_theta": 1,
                         "n_phi": 1})
    ax = res.axes
    flux = plane_flux_slab_average(res)
    exact = slab_average_of_step(ax["z"].edges, uncollided_flux_antiderivative)
    vol = ring_slab_volumes(ax["rho"].edges, ax["z"].edges)
    err = np.sqrt(((vol * res.tallies["irradiance_z"].errors) ** 2).sum(axis=0)) / np.diff(
        ax["z"].edges)   # only the rho bin on the axis holds light at albedo 0: exact error
    assert np.all(flux[exact == 0] == 0)
    m = exact > 0
    t = (flux[m] - exact[m]) / err[m]
    # each photon collides once, in one slab: the slabs' counts are multinomial, independent
    # but for a covariance -p_i p_j of order 1e-2 here, so sum t^2 follows dof * F(dof, 31)
    dof = int(m.sum())
    limit = dof * stats.f.ppf(1 - ALPHA, dof, NBATCH - 1)
    assert np.sum(t ** 2) < limit, (np.round(t, 1), limit)


PLANE_GRID = {"rho_max": 16.0, "n_rho": 2, "z_min": -10.0, "z_max": 15.0, "n_z": 125,
              "n_theta": 1, "n_phi": 1}
PLANE_CHUNKS = 16
PLANE_TESTED = (-3.0, 5.0)   # 1-mfp slabs between these depths are tested


def plane_flux_balance(res, albedo: float) -> np.ndarray:
    """Per z slab: slab average of (net flux - (1[z > 0] - absorbed below z))."""
    ax = res.axes
    z = ax["z"].edges
    sigma_a = 1.0 - albedo
    vol = ring_slab_volumes(ax["rho"].edges, z)
    t = res.tallies
    scattered_abs = sigma_a * (vol * (t["fluence"].values - t["fluence_uncollided"].values)).sum(0)
    # 1[z > 0] - sigma_a (1 - e^{-z}) for z > 0: antiderivative z+ - sigma_a (z+ - (1 - e^{-z+}))
    source_minus_unc_abs = slab_average_of_step(
        z, lambda zz: np.clip(zz, 0, None) - sigma_a * (np.clip(zz, 0, None)
                                                       - uncollided_flux_antiderivative(zz)))
    return plane_flux_slab_average(res) - (source_minus_unc_abs
                                           - slab_average_of_cumulative(scattered_abs))


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_pencil_plane_flux_against_own_absorption(backend, weighting):
    """Albedo 0.5, g = 0.5. The grid (rho < 16, -10 < z < 15) holds all but ~1e-5 of the
    absorbed weight below the tested planes (a run on a 40-mfp grid absorbed 3e-6 beyond
    rho = 15 and 9e-6 below z = -10), far below the chunk errors (>= 1e-4); the test checks
    that the weight absorbed outside the grid stays below 1e-4."""
    albedo, g = 0.5, 0.5
    runs = [simulate(scene="pencil", albedo=albedo, g=g, photons=2500, seed=64, chunk=c,
                     backend=backend, weighting=weighting, batches=4, grid=PLANE_GRID)
            for c in range(PLANE_CHUNKS)]
    outside = np.mean([r.attrs["absorbed_outside_grid"] for r in runs])
    assert outside < 1e-4, outside
    d = np.array([plane_flux_balance(r, albedo) for r in runs])        # (chunks, slabs)
    centres = runs[0].axes["z"].centres
    width = np.diff(runs[0].axes["z"].edges)[0]
    per = int(round(1.0 / width))                                       # fine slabs per mfp
    lo = int(np.searchsorted(centres, PLANE_TESTED[0]))
    hi = int(np.searchsorted(centres, PLANE_TESTED[1]))
    groups = d[:, lo:hi].reshape(PLANE_CHUNKS, -1, per).mean(axis=2)   # 1-mfp slab averages
    mean = groups.mean(axis=0)
    err = groups.std(axis=0, ddof=1) / np.sqrt(PLANE_CHUNKS)
    t = mean / err
    limit = bonferroni_t(t.size, PLANE_CHUNKS - 1)                      # 5.12 for 8 slabs
    assert np.all(np.abs(t) < limit), (np.round(t, 2), limit)
