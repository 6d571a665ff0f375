"""One synthetic bin fitted by least squares, for the MCMC tests: a lobe with known Gaussian
errors (1e5 peak counts, the Gaussian regime) on a 12 x 12 direction grid."""

from __future__ import annotations

import numpy as np

from scatterlib.lobes import data as D
from scatterlib.lobes import forward as F
from scatterlib.lobes import lsq
from scatterlib.lobes import synthetic as S

GRID = D.AngularGrid.uniform(12, 12, 2)


def fitted_bin(model: str, variant: str, x, seed: int, theta_p: float = 0.5):
    """(spec, data, grid, least-squares result) of the lobe ``x`` (true axis ``theta_p``, a
    fitted parameter for ``variant`` free) under noise drawn with ``seed``; the fit must be
    clean (status 0)."""
    spec = F.ModelSpec(model, variant)
    x = np.asarray(x, float)
    L, sig = S.gaussian_noise(S.true_radiance(spec, x, GRID, theta_p), GRID, np.random.default_rng(seed),
                              peak_counts=1e5)
    data = D.fold_known_sigma(L, sig, GRID)
    xt = x.copy()
    xt[0] -= np.log(data.scale)
    r = lsq.fit(spec, data, GRID, xt, theta_p=None if variant == "free" else theta_p)
    assert r.status == 0
    return spec, data, GRID, r
