"""Extreme parameters finish with finite values (a hang fails through pytest-timeout)."""

import numpy as np
import pytest

from tests.conftest import simulate


@pytest.mark.timeout(120)
@pytest.mark.parametrize("albedo,g,weighting", [
    (0.0, 0.9, "implicit"), (0.0, 0.9, "analog"), (1.0, 0.0, "implicit"), (1.0, 0.9, "analog"),
    (0.9, 0.999, "implicit"), (0.9, -0.999, "implicit"), (1.0, -0.999, "implicit"),
])
@pytest.mark.parametrize("scene", ["pencil", "point"])
def test_extreme_cases_finite(scene, albedo, g, weighting, backend):
    res = simulate(scene=scene, albedo=albedo, g=g, weighting=weighting, photons=2000,
                   seed=9, cutoff_radius=30.0, backend=backend,
                   grid={"n_theta": 8, "n_phi": 8} if scene == "pencil" else {})
    for name, t in res.tallies.items():
        assert np.all(np.isfinite(t.values)) and np.all(np.isfinite(t.errors)), name
        assert np.all(t.errors >= 0)
    a = res.attrs
    for key in ("absorbed", "escaped", "mean_z", "mean_r2"):
        assert np.isfinite(a[key]) and np.isfinite(a[f"{key}_err"])
    total = a["absorbed"] + a["escaped"]
    assert abs(total - 1) < 4 * np.hypot(a["absorbed_err"], a["escaped_err"]) + 1e-12
    if albedo == 1.0:
        assert a["absorbed"] == 0.0 and a["escaped"] == pytest.approx(1.0)
    if albedo == 0.0:  # no scattering: absorbed at the first collision
        assert a["absorbed"] == pytest.approx(1.0) and a["events"] == a["photons"]
        if scene == "pencil":
            assert a["mean_z"] == pytest.approx(1.0, abs=4 * a["mean_z_err"])
