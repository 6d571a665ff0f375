"""Absorption moments of both scenes against docs/physics.md (Exact moments), within 4 standard errors.

Each run checks 4 moments (<z>, <z^2>, <rho^2>, <r^2>) plus absorbed + escaped = 1 at 4
sigma: with 8 scene/parameter cases that is 40 z-tests, each with a two-sided false-alarm
rate of 6.3e-5 under normality, 2.5e-3 for the whole file. Seeds are fixed.
"""

import math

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
    assert exact_moments("pencil", 1.0, 0.5) is None


@pytest.mark.parametrize("albedo,g", [(0.3, 0.5)] + [(a, g) for a, g, _ in CASES])
def test_point_mean_r2_from_the_exact_transport_solution(albedo, g):
    """<r^2> of the point source from the exact solution's Fourier transform, independently of
    moments.py: for a radial density, sigma_a phi_hat(k) = int sigma_a phi e^{-ik.x} dV
    = 1 - k^2 <r^2> / 6 + O(k^4), so f(k) = 6 (1 - sigma_a phi_hat(k)) / k^2 = <r^2> + O(k^2)
    and the Richardson combination (4 f(h) - f(2h)) / 3 is <r^2> + O(h^4). The step is a
    hundredth of the inverse diffusion length; rounding (1e-16 / h^2) and truncation are
    below 1e-7 relative for these cases, the tolerance 1e-6."""
    from scatterlib.theory import diffusion_coefficient_classical, phi_hat_hg

    sigma_a = 1.0 - albedo
    ell = math.sqrt(diffusion_coefficient_classical(albedo, g) / sigma_a)
    h = 1e-2 / max(1.0, ell)

    def f(k):
        return 6.0 * (1.0 - sigma_a * phi_hat_hg(k, albedo, g)[0]) / k ** 2

    r2 = (4.0 * f(h) - f(2.0 * h)) / 3.0
    m = exact_moments("point", albedo, g)
    assert m["mean_r2"] == pytest.approx(r2, rel=1e-6)
    assert m["mean_z2"] == pytest.approx(r2 / 3.0, rel=1e-6)  # isotropy: <z^2> = <r^2>/3
    assert m["mean_z"] == 0.0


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
