"""The OpenCL fold's plan (scatterlib.tracer_opencl.fold_ranges; no device needed): every bin
of a launch's tally is folded exactly once, and each total's bin with orders on is folded
together with the once and multiply scattered bins of the same quantity and place."""

from __future__ import annotations

import numpy as np
import pytest

from scatterlib.config import make_config
from scatterlib.kernel_params import (
    R_MULTIPLE, R_SINGLE, T_FLUENCE, T_IRR1, T_IRR2, T_MULTIPLE, T_SINGLE, build_params,
    n_radiance, n_radiance_blocks, n_space, n_spatial_rows,
)
from scatterlib.tracer_opencl import fold_ranges

GRID = {"pencil": {"n_rho": 3, "n_z": 4, "n_theta": 2, "n_phi": 3}, "point": {"n_r": 5}}


@pytest.mark.parametrize("scene", ["pencil", "point"])
@pytest.mark.parametrize("orders", [False, True])
@pytest.mark.parametrize("split", [0, 3])
def test_every_bin_folds_once(scene, orders, split):
    par, ipar = build_params(make_config(scene=scene, orders=orders, order_split=split,
                                         photons=100, grid=GRID[scene]))
    ns, nr = n_space(ipar), n_radiance(ipar)
    n_spatial = n_spatial_rows(ipar) * ns
    n_tally = n_spatial + n_radiance_blocks(ipar) * nr
    alone, totals = fold_ranges(ipar)
    seen = np.zeros(n_tally, int)
    for a, b in alone:
        seen[a:b] += 1
    partner = {}  # a total's bin -> its single and multiple bins
    for a, b, o1, o2 in totals:
        for j in range(a, b):
            seen[[j, j + o1, j + o2]] += 1
            partner[j] = (j + o1, j + o2)
    assert np.all(seen == 1)
    assert bool(totals) == orders
    if orders:  # the right partners: same quantity and bin in the order rows and blocks
        for q in (T_FLUENCE, T_IRR1, T_IRR2):
            for i in range(ns):
                assert partner[q * ns + i] == ((T_SINGLE + q) * ns + i,
                                               (T_MULTIPLE + q) * ns + i)
        for k in range(nr):
            assert partner[n_spatial + k] == (n_spatial + R_SINGLE * nr + k,
                                              n_spatial + R_MULTIPLE * nr + k)
        assert len(partner) == 3 * ns + nr
