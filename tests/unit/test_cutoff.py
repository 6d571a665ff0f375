"""The cut-off sphere's bias at albedo 1 against its diffusion estimate (theory/cutoff.py).

Two runs at cut-off radii 20 and 40 mfp (independent seeds): the measured fluence difference
in 10 shells (r < 10) must match the predicted phi_20 - phi_40; chi2 below dof * F(0.9999;
dof, 31) (false-alarm rate 1e-4 per g, batch-means errors with 31 dof). The files' attribute
``cutoff_fluence_bias`` (the estimate at 1 mfp) must predict the measured difference in each of
the three shells r < 3, where the albedo-1 bias is a uniform offset: a t-test per shell with
the Bonferroni bound for 3 shells at 1e-3 per g (t with 31 dof, conservative for the
difference of two runs' batch means); and it must equal the closed form of the albedo-1
offset, -1 / (4 pi D R_e) with D = 1 / (3 (1 - g)), R_e = R + 0.7104 / (1 - g).
"""

import numpy as np
import pytest
from scipy import stats

from scatterlib.theory import cutoff_fluence_bias
from tests.conftest import simulate


@pytest.mark.slow
@pytest.mark.parametrize("g", [0.0, 0.9])
def test_albedo1_cutoff_bias_matches_diffusion_estimate(g):
    kw = dict(scene="point", albedo=1.0, g=g, photons=40_000, grid={"n_r": 10, "r_max": 10.0})
    near, far = simulate(seed=3, cutoff_radius=20.0, **kw), simulate(seed=4, cutoff_radius=40.0, **kw)
    a, b = near.tallies["fluence"], far.tallies["fluence"]
    r = near.axes["r"].centres
    pred = cutoff_fluence_bias(r, 1.0, g, 20.0) - cutoff_fluence_bias(r, 1.0, g, 40.0)
    chi2 = float(np.sum((a.values - b.values - pred) ** 2 / (a.errors ** 2 + b.errors ** 2)))
    assert chi2 < len(r) * stats.f.ppf(0.9999, len(r), 31), chi2
    assert near.attrs["escaped"] == pytest.approx(1.0)
    # the attribute predicts the measured offset near the source
    attr_diff = near.attrs["cutoff_fluence_bias"] - far.attrs["cutoff_fluence_bias"]
    inner = r < 3.0
    t = (a.values - b.values - attr_diff)[inner] / np.hypot(a.errors, b.errors)[inner]
    limit = stats.t.ppf(1 - 1e-3 / (2 * inner.sum()), 31)
    assert np.all(np.abs(t) < limit), (t, limit)
    # and is the albedo-1 offset of diffusion theory, written out here
    for run, radius in ((near, 20.0), (far, 40.0)):
        closed = -3.0 * (1.0 - g) / (4 * np.pi * (radius + 0.7104 / (1.0 - g)))
        assert run.attrs["cutoff_fluence_bias"] == pytest.approx(closed, rel=1e-12)


def test_cutoff_bias_limits():
    r = np.array([0.5, 2.0])
    # albedo 1: uniform offset -1/(4 pi D R_e), D = 1/3 at g = 0, R_e = R + 0.7104
    assert np.allclose(cutoff_fluence_bias(r, 1.0, 0.0, 100.0), -3 / (4 * np.pi * 100.7104))
    # absorbing medium, R >> diffusion length: negligible
    assert np.all(np.abs(cutoff_fluence_bias(r, 0.9, 0.0, 500.0)) < 1e-200)
    # continuous as albedo -> 1 (relative correction about R_e / diffusion length = 9e-5 here)
    assert np.allclose(cutoff_fluence_bias(r, 1 - 1e-12, 0.0, 50.0),
                       cutoff_fluence_bias(r, 1.0, 0.0, 50.0), rtol=1e-3)
