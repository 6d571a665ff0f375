"""Extreme-case suite: g in {-0.999, -0.99, 0.99, 0.999} x albedo in
{0, 1e-3, 0.999, 0.9999, 1}, both scenes, both backends.

Fails on any NaN or inf, on a hang (pytest-timeout per case), and on an absorption moment more
than 4 standard errors from the exact moments (docs/physics.md) where it is defined (albedo < 1). For
albedo < 1 the cut-off sphere is put far enough out that nothing escapes (the photons are
absorbed long before; escaped == 0 is asserted), so the exact infinite-medium moments apply.
False alarms: 4 moments x 16 (g, albedo < 1) x 2 scenes = 128 z-tests per backend at 4 sigma,
about 8e-3 per backend under normality; seeds are fixed, so a pass is reproducible.
"""

import numpy as np
import pytest

from scatterlib.moments import exact_moments
from tests.conftest import simulate

G = [-0.999, -0.99, 0.99, 0.999]
ALBEDO = [0.0, 1e-3, 0.999, 0.9999, 1.0]
# Photons per case: implicit capture costs about ln(roulette threshold)/ln(albedo) collisions
# per photon. At albedo 1e-3 and |g| near 1, <rho^2> is carried by rare wide-angle scatterings
# (the HG tail has probability ~ 1 - |g|), so the sample needs many photons (they are cheap:
# about 1.1 collisions each) before the mean and its standard error are trustworthy.
PHOTONS = {0.0: 200_000, 1e-3: 2_000_000, 0.999: 3_000, 0.9999: 600, 1.0: 2_000}
GRID = {"pencil": {"n_rho": 6, "n_z": 8, "n_theta": 12, "n_phi": 8}, "point": {"n_r": 20}}


def run_case(scene, g, albedo, backend):
    cutoff = 30.0 if albedo == 1.0 else 1e7
    return simulate(scene=scene, g=g, albedo=albedo, photons=PHOTONS[albedo], seed=77,
                    cutoff_radius=cutoff, backend=backend, grid=GRID[scene])


@pytest.mark.timeout(180)
@pytest.mark.parametrize("albedo", ALBEDO)
@pytest.mark.parametrize("g", G)
@pytest.mark.parametrize("scene", ["pencil", "point"])
def test_extreme_case(scene, g, albedo, backend):
    res = run_case(scene, g, albedo, backend)
    for name, t in res.tallies.items():
        assert np.all(np.isfinite(t.values)), f"{name} has NaN/inf"
        assert np.all(np.isfinite(t.errors)) and np.all(t.errors >= 0), f"{name}_err"
    a = res.attrs
    for key in ("absorbed", "escaped", "absorbed_outside_grid", "mean_z", "mean_z2",
                "mean_rho2", "mean_r2"):
        assert np.isfinite(a[key]) and np.isfinite(a[f"{key}_err"]), key
    # the bins next to the source (and, for the pencil, on the beam axis) got light
    fl = res.tallies["fluence"].values
    if scene == "pencil":
        iz0 = int(np.searchsorted(res.axes["z"].edges, 0.0, side="right")) - 1
        assert fl[0, iz0] > 0
        assert res.tallies["irradiance_z"].values[0, iz0] > 0
    else:
        assert fl[0] > 0
    exact = exact_moments(scene, albedo, g)
    if exact is None:  # albedo 1: everything leaves through the cut-off sphere
        assert a["absorbed"] == 0.0 and a["escaped"] == pytest.approx(1.0, abs=1e-12)
        return
    assert a["escaped"] == 0.0
    assert abs(a["absorbed"] - 1) <= 4 * a["absorbed_err"] + 1e-12
    for name, x in exact.items():
        err = a[f"{name}_err"]
        if err == 0.0:  # albedo 0 point source: exact zero-variance cases are checked exactly
            assert a[name] == pytest.approx(x, abs=1e-12)
            continue
        z = (a[name] - x) / err
        assert abs(z) < 4, f"{name} = {a[name]:.6g} vs exact {x:.6g} ({z:+.1f} sigma)"
