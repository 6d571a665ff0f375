"""numba and OpenCL agree statistically: chi-square per tally between runs with other seeds.

For g in {0, 0.9, -0.7} x albedo in {0.5, 0.99}, a numba run (seed 41) and an OpenCL run
(seed 42) of each scene; per tally (pencil: radiance, fluence, fluence_uncollided,
irradiance_rho, irradiance_z; point: fluence, irradiance_r) the chi-square of the bin-by-bin
difference over the bins with signal in both is compared with both tails of its reference
distribution. The errors are batch-means estimates with 31 dof each, so the reference for
chi2/dof is F(dof, 31) (as in tests/statistical/test_balance.py) rather than chi2(dof)/dof. A bin with
signal in one run only must be one the other run could have missed (tests/helpers/compare.py), so a
backend that never scores some bins (a phi bin, a rho ring) fails instead of losing them.

False-alarm rate: 1e-4 per tail per tally, 6 x 7 = 42 tallies, two tails: 8.4e-3 for the file
(under normality; seeds are fixed, so a pass is reproducible); plus below 8e-5 per one-sided
bin (tests/helpers/compare.py; these runs have up to ~100). The lower tail catches runs
that are not independent (a seed ignored: chi2 = 0).
"""

import pytest
from scipy import stats

from tests.helpers.compare import compare_results
from tests.conftest import require_opencl, simulate

pytestmark = pytest.mark.opencl

ALPHA = 1e-4
NBATCH = 32
GRIDS = {"pencil": {"n_rho": 5, "n_z": 8, "n_theta": 6, "n_phi": 4},
         "point": {"n_r": 20}}
PHOTONS = {0.5: 150_000, 0.99: 15_000}  # about 5e5 and 7e6 collisions per run


def chi2_both_tails(r1, r2, name):
    c = compare_results(r1, r2, name)
    lo = c.dof * stats.f.ppf(ALPHA, c.dof, NBATCH - 1)
    hi = c.dof * stats.f.ppf(1 - ALPHA, c.dof, NBATCH - 1)
    return c, lo, hi


@pytest.mark.parametrize("scene", ["pencil", "point"])
@pytest.mark.parametrize("albedo", [0.5, 0.99])
@pytest.mark.parametrize("g", [0.0, 0.9, -0.7])
def test_numba_and_opencl_agree(scene, g, albedo):
    require_opencl()
    kw = dict(scene=scene, g=g, albedo=albedo, photons=PHOTONS[albedo], batches=NBATCH,
              grid=GRIDS[scene])
    nb = simulate(backend="numba", seed=41, **kw)
    cl = simulate(backend="opencl", seed=42, **kw)
    assert set(nb.tallies) == set(cl.tallies)
    rows = [(name, *chi2_both_tails(nb, cl, name)) for name in nb.tallies]
    report = "; ".join(f"{n}: {c.describe()}, chi2 in [{lo:.1f}, {hi:.1f}]"
                       for n, c, lo, hi in rows)
    print(f"{scene} g={g} albedo={albedo}: {report}")
    assert all(c.dof > 0 and lo < c.chi2 < hi and c.one_sided_ok() for _, c, lo, hi in rows), \
        report
