"""Absorption moments of both scenes against docs/physics.md (Exact moments), within 4 standard errors.

Each run checks 4 moments (<z>, <z^2>, <rho^2>, <r^2>) plus absorbed + escaped = 1 at 4
sigma: with 8 scene/parameter cases that is 40 z-tests, each with a two-sided false-alarm
rate of 6.3e-5 under normality, 2.5e-3 for the whole file. Seeds are fixed.
"""

import pytest

from scatterlib.moments import exact_moments
from tests.conftest import simulate

CASES = [(0.5, 0.0, 200_000), (0.9, 0.9, 200_000), (0.99, 0.9, 60_000), (0.5, -0.7, 200_000)]
COARSE = {"pencil": {"n_theta": 2, "n_phi": 2}, "point": {}}


def test_exact_moment_reference_values():
    """The example of docs/physics.md: albedo 0.9, g 0.9."""
    m = exact_moments("pencil", 0.9, 0.9)
    assert m["mean_z"] == pytest.approx(5.26316, abs=1e-5)
    assert m["mean_z2"] == pytest.approx(60.98272, abs=1e-5)
    assert m["mean_rho2"] == pytest.approx(44.28044, abs=1e-5)
    assert exact_moments("point", 0.3, 0.5)["mean_r2"] == exact_moments("pencil", 0.3, 0.5)["mean_r2"]
    assert exact_moments("pencil", 1.0, 0.5) is None


@pytest.mark.parametrize("scene", ["pencil", "point"])
@pytest.mark.parametrize("albedo,g,photons", CASES)
def test_absorption_moments(scene, albedo, g, photons, backend):
    res = simulate(scene=scene, albedo=albedo, g=g, photons=photons, seed=101,
                   backend=backend, grid=COARSE[scene])
    a = res.attrs
    exact = exact_moments(scene, albedo, g)
    assert a["escaped"] == 0.0
    for name, x in exact.items():
        z = (a[name] - x) / a[f"{name}_err"]
        assert abs(z) < 4, f"{name}: {a[name]} vs exact {x} ({z:+.1f} sigma)"
    assert abs(a["absorbed"] - 1) < 4 * a["absorbed_err"] + 1e-12
