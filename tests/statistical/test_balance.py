"""Energy balance and estimator consistency.

- Point scene: the integral of sigma_a phi over the shells plus the weight absorbed outside
  the grid plus the escaped weight is 1 (within 4 sigma; false alarm 6e-5 per case). With
  implicit capture and the collision estimator the grid part equals the absorbed weight inside
  the grid exactly, photon by photon.
- The track-length and collision estimators of fluence, and analog and implicit weighting,
  agree bin by bin: chi-square of the difference over the bins with signal in both runs below
  the 0.9999 quantile of chi2(dof) (false alarm 1e-4 per comparison; errors are batch-means
  estimates with 31 dof, whose inflation of chi2 by about 7 % is allowed for by using the
  quantile of dof * F(dof, 31) instead); a bin with signal in one run only must be one the
  other run could have missed (tests/helpers/compare.py: false alarm below 8e-5 per such bin; the
  pencil comparisons have up to ~400 sparse one-sided bins, mostly at levels far below the
  limit, where the bound is loose).
"""

import numpy as np
import pytest
from scipy import stats

from scatterlib.cli.inspect import grid_absorption
from tests.helpers.compare import compare_results
from tests.conftest import simulate


@pytest.mark.parametrize("albedo,g", [(0.5, 0.0), (0.9, 0.5), (0.99, 0.0)])
def test_point_energy_balance(albedo, g, backend):
    res = simulate(scene="point", albedo=albedo, g=g, photons=100_000, seed=5, backend=backend)
    a = res.attrs
    grid = grid_absorption(res)
    assert grid == pytest.approx(a["absorbed"] - a["absorbed_outside_grid"], rel=1e-9)
    total = grid + a["absorbed_outside_grid"] + a["escaped"]
    err = np.hypot(a["absorbed_err"], a["escaped_err"])
    assert abs(total - 1) < 4 * err + 1e-12


def assert_agree(r1, r2, name, nbatches=32):
    """Tally ``name`` of two independent runs agrees: chi2 over the bins with signal in both
    below the 0.9999 quantile, bins with signal in one run only such that the other run could
    have missed them (tests/helpers/compare.py)."""
    c = compare_results(r1, r2, name)
    limit = c.dof * stats.f.ppf(0.9999, c.dof, nbatches - 1)
    assert c.dof > 0 and c.chi2 < limit and c.one_sided_ok(), (name, c.describe(), limit)
    return c


@pytest.mark.parametrize("scene,albedo,g", [("point", 0.9, 0.0), ("pencil", 0.9, 0.9),
                                             ("point", 0.5, -0.7)])
def test_track_length_agrees_with_collision(scene, albedo, g, backend):
    kw = dict(scene=scene, albedo=albedo, g=g, photons=60_000, backend=backend,
              grid={"n_theta": 2, "n_phi": 2} if scene == "pencil" else {})
    coll = simulate(seed=21, estimator="collision", **kw)
    track = simulate(seed=22, estimator="track-length", **kw)
    assert_agree(coll, track, "fluence")
    # the point of the track-length estimator: smaller errors (same photon count)
    et, ec = track.tallies["fluence"].errors, coll.tallies["fluence"].errors
    m = (et > 0) & (ec > 0)
    assert np.median(et[m] / ec[m]) < 1.0


@pytest.mark.parametrize("scene,albedo,g", [("point", 0.5, 0.0), ("pencil", 0.9, 0.5)])
def test_analog_agrees_with_implicit(scene, albedo, g, backend):
    # a coarse spatial grid (40 bins x 16 directions, ~1500 collisions per bin): on the default
    # 600 x 16 bins most hold a few collisions, and a bin one run never scores (a skipped phi
    # bin) cannot be told from one it missed by chance
    kw = dict(scene=scene, albedo=albedo, g=g, photons=100_000, backend=backend,
              grid={"n_rho": 5, "n_z": 8, "n_theta": 4, "n_phi": 4} if scene == "pencil" else {})
    imp = simulate(seed=31, weighting="implicit", **kw)
    ana = simulate(seed=32, weighting="analog", **kw)
    assert set(imp.tallies) == set(ana.tallies)
    for name in imp.tallies:
        assert_agree(imp, ana, name)


def test_albedo0_pencil_matches_exact_uncollided_bins(backend):
    """Albedo 0: fluence = uncollided beam, known exactly per bin. 2e6 photons; chi2 over the
    rho-bin-0 column below the 0.9999 quantile (false alarm 1e-4); all other bins exactly 0."""
    from scatterlib.theory import pencil_uncollided_bin_average

    res = simulate(scene="pencil", albedo=0.0, g=0.0, photons=2_000_000, seed=8,
                   backend=backend, grid={"n_theta": 1, "n_phi": 1})
    ax = res.axes
    exact = pencil_uncollided_bin_average(ax["rho"].edges, ax["z"].edges)
    fl = res.tallies["fluence"]
    m = exact > 0
    chi2 = float(np.sum((fl.values[m] - exact[m]) ** 2 / fl.errors[m] ** 2))
    assert chi2 < int(m.sum()) * stats.f.ppf(0.9999, int(m.sum()), 31)
    assert np.all(fl.values[~m] == 0)
    assert np.array_equal(res.tallies["fluence_uncollided"].values, fl.values)
    assert res.attrs["absorbed"] == pytest.approx(1.0, abs=1e-12)
    assert np.all(res.tallies["radiance"].values == 0)  # nothing scattered
