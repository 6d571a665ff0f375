"""Region integrals and shares of the fluence by scattering order (scatterlib.validate.shares)
against exact results.

- All space (a grid large enough to hold the light, rho < 20 and |z| < 20 mfp at albedo 0.5):
  the light scattered exactly k times has ∫φ_k dV = a^k and the share a^k (1 - a) of the total
  1/(1 - a) (k or more: a^k/(1 - a) and a^k), for k = 0 (uncollided), 1, 2, 3 and >= 4. What the
  grid misses is below 1e-6 of each (diffusion decay e^{-kappa r}, kappa ~ 1 per mfp, over 20 mfp;
  the beam's e^{-20}), far below the errors.
- Near the source (bins with centre r < 1 mfp of the default 15 x 40 grid): the once-scattered
  integral against the exact bin averages of scatterlib.theory.fluence_single_pencil_bins.

Each comparison is a z-test at 4 sigma with the tables' errors, which are upper bounds of the
standard error (sum of bin errors x volumes: Cauchy-Schwarz, whatever the correlation between
bins), so each has a false-alarm rate of at most 2 Phi(-4) = 6.3e-5; 5 integrals + 5 shares + 1
near-source integral: at most 7e-4 for the file (union bound). Fixed seeds, so a pass is
reproducible. With implicit capture a photon's weights a^0, a^1, ... are fixed until Russian
roulette, so the all-space integrals vary only through the roulette and land far inside the
bounds (seen: within 3e-4 relative, bounds ~1-3 %): there the bound is loose, not the test
wrong. Power: the bounds are asserted small (a few per cent of the exact value), so a
wrong normalisation of that size would fail. The crossing helper is tested on exact inputs.
"""

from __future__ import annotations

import numpy as np
import pytest

from scatterlib.validate.shares import crossing, region_masks, region_share_rows, single_dominance_rows
from tests.conftest import simulate

Z = 4.0
ALBEDO = 0.5
LARGE = {"rho_max": 20.0, "n_rho": 10, "z_min": -20.0, "z_max": 20.0, "n_z": 20, "n_theta": 2, "n_phi": 2}


@pytest.fixture(scope="module")
def large():
    return simulate(scene="pencil", g=0.6, albedo=ALBEDO, photons=20_000, seed=11, order_split=4,
                    grid=LARGE)


def test_all_space_integrals_and_shares(large):
    rows = [r for r in region_share_rows(large) if r["region"] == "grid"]
    assert [(r["order"], r["or_more"]) for r in rows] == [(0, 0), (1, 0), (2, 0), (3, 0), (4, 1)]
    a = ALBEDO
    for r in rows:
        k = r["order"]
        exact = a ** k / (1 - a) if r["or_more"] else a ** k
        share = a ** k if r["or_more"] else a ** k * (1 - a)
        assert r["all_space_integral"] == pytest.approx(exact, rel=1e-14)
        assert r["all_space_share"] == pytest.approx(share, rel=1e-14)
        assert abs(r["integral"] - exact) < Z * r["integral_err"], r
        assert abs(r["share"] - share) < Z * r["share_err"], r
        assert r["integral_err"] < 0.05 * exact and r["share_err"] < 0.1 * share, r  # power
    total = rows[0]["region_integral"]
    assert abs(total - 1 / (1 - a)) < Z * rows[0]["region_integral_err"]


def test_near_source_once_scattered_against_theory():
    from scatterlib.theory import fluence_single_pencil_bins
    from scatterlib.validate.shares import bin_volumes

    res = simulate(scene="pencil", g=0.9, albedo=ALBEDO, photons=20_000, seed=12,
                   grid={"n_theta": 2, "n_phi": 2})
    row = next(r for r in region_share_rows(res) if r["region"] == "near" and r["order"] == 1)
    near = region_masks(res)["near"]
    exact_bins = fluence_single_pencil_bins(res.axes["rho"].edges, res.axes["z"].edges, ALBEDO, 0.9)
    exact = float(np.sum(np.where(near, bin_volumes(res) * exact_bins, 0.0)))
    assert abs(row["integral"] - exact) < Z * row["integral_err"], (row["integral"], exact)
    assert row["integral_err"] < 0.1 * exact  # power
    # the region is the sphere r < 1 of bin centres: 10 rho columns x 20 z rows hold some
    assert 0 < row["n_bins"] < near.size


def test_crossing_on_exact_inputs():
    x = np.array([0.5, 1.5, 2.5, 3.5])
    ones = np.ones(4)
    # ln(single/multiple) = 1, 0.5, -0.5, -1: crosses halfway between 1.5 and 2.5
    dist, status, resolved = crossing(x, np.exp([1, 0.5, -0.5, -1]), ones, 0.1 * ones)
    assert (dist, status, resolved) == (pytest.approx(2.0), "crossed", True)
    assert crossing(x, 2 * ones, ones, 0.5 * ones) == (3.5, "single_throughout", False)
    assert crossing(x, 0.5 * ones, ones, 0.1 * ones) == (0.5, "multiple_throughout", True)
    status = crossing(x, np.zeros(4), ones, ones)[1]
    assert status == "no_light"
    # bins without light are skipped, not read as a change of sign
    dist, status, _ = crossing(x, np.array([np.e, 0, 1 / np.e, 1]), ones, 0.1 * ones)
    assert status == "crossed" and dist == pytest.approx(1.5)


def test_single_dominance_rows(large):
    rows = single_dominance_rows(large)
    assert [r["direction"] for r in rows] == ["axis", "radial"]
    for r in rows:
        assert r["first_centre"] <= r["distance"] <= r["last_centre"], r
