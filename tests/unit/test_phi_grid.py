"""The phi grid centred on phi = 0, the order settings and how files record them.

- grid.phi_edges: centred (default) edges -dphi/2, ..., 2 pi - dphi/2; legacy 0, ..., 2 pi;
  the file's phi axis carries them and says which (attribute edges_layout); the tracer's
  bin of a direction agrees with the file's edges.
- orders / order_split: validated, one-line errors; the order axis of fluence_order.
- lobes: the mirror fold phi <-> 2 pi - phi pairs bin k with n - k on the centred grid (bins
  0 and n/2 are their own mirror images) and k with n - 1 - k on the legacy grid; the figure
  code picks the bins at phi = 0 and pi and looks directions up in either layout.
All deterministic.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scatterlib.config import make_config
from scatterlib.errors import ScatterlibError
from scatterlib.grid import phi_edges, phi_layout


def test_phi_edges_layouts():
    n = 36
    d = 2 * math.pi / n
    centred = phi_edges({"n_phi": n, "phi_edges": "centred"})
    legacy = phi_edges({"n_phi": n, "phi_edges": "legacy"})
    np.testing.assert_allclose(centred, -d / 2 + d * np.arange(n + 1), rtol=0, atol=1e-14)
    assert legacy[0] == 0.0 and legacy[-1] == 2 * math.pi
    assert phi_layout(centred) == "centred" and phi_layout(legacy) == "legacy"
    assert make_config().grid["phi_edges"] == "centred"


@pytest.mark.parametrize("layout", ["centred", "legacy"])
def test_tracer_phi_bin_matches_file_edges(layout):
    """direction_bin puts a direction at azimuth phi into the file's bin holding phi, for
    azimuths away from the edges by 1e-9, all around the circle (and phi = 0 exactly: bin 0
    of the centred grid)."""
    from scatterlib.kernel_params import build_params
    from scatterlib.tracer_numba import direction_bin

    cfg = make_config(grid={"n_theta": 4, "n_phi": 8, "phi_edges": layout})
    par, ipar = build_params(cfg)
    edges = phi_edges(cfg.grid)
    nph = cfg.grid["n_phi"]
    for k in range(nph):
        for frac in (1e-9, 0.5, 1 - 1e-9):
            phi = edges[k] + frac * (edges[k + 1] - edges[k])
            # at position (x, y) = (1, 0) the local radial direction is +x
            ux, uy = 0.6 * math.cos(phi), 0.6 * math.sin(phi)
            b = direction_bin(1.0, 0.0, 1.0, ux, uy, 0.8, par, ipar)
            assert b % nph == k, (layout, k, frac)
    b0 = direction_bin(1.0, 0.0, 1.0, 0.6, 0.0, 0.8, par, ipar) % nph
    assert b0 == 0  # centred: the bin around 0; legacy: the edge 0 starts bin 0
    tiny_below = direction_bin(1.0, 0.0, 1.0, 0.6, -1e-300, 0.8, par, ipar) % nph
    assert tiny_below == (0 if layout == "centred" else nph - 1)


@pytest.mark.slow
def test_file_records_phi_layout_and_order_axis(tmp_path):
    import h5py
    import xarray as xr

    from scatterlib.cli import main
    from scatterlib.io import read_result

    out = tmp_path / "o.h5"
    assert main(["simulate", "--photons", "300", "-o", str(out), "--quiet",
                 "--set", "grid.n_theta=4", "--set", "grid.n_phi=6",
                 "--set", "order_split=3"]) == 0
    with h5py.File(out) as f:
        assert f["phi_edges"].attrs["edges_layout"] == "centred"
        assert f["phi"].attrs["edges_layout"] == "centred"
        np.testing.assert_allclose(f["phi_edges"][()], phi_edges({"n_phi": 6,
                                                                 "phi_edges": "centred"}))
        assert f["order"][()].tolist() == [1, 2, 3] and f["order"].dtype.kind == "i"
        assert "order_edges" not in f
    res = read_result(out)
    assert res.axes["phi"].attrs["edges_layout"] == "centred"
    assert res.axes["order"].size == 3 and res.tallies["fluence_order"].dims[0] == "order"
    ds = xr.open_dataset(out, engine="h5netcdf")
    assert ds["fluence_order"].dims == ("order", "rho", "z")
    assert ds["radiance_single"].dims == ("rho", "z", "theta", "phi")
    ds.close()
    legacy = tmp_path / "legacy.h5"
    assert main(["simulate", "--photons", "300", "-o", str(legacy), "--quiet",
                 "--set", "grid.n_theta=4", "--set", "grid.n_phi=6",
                 "--set", "grid.phi_edges=legacy", "--set", "orders=false"]) == 0
    res = read_result(legacy)
    assert res.axes["phi"].attrs["edges_layout"] == "legacy"
    assert res.axes["phi"].edges[0] == 0.0 and "radiance_single" not in res.tallies


@pytest.mark.parametrize("settings,message", [
    ({"grid": {"phi_edges": "middle"}}, "invalid grid.phi_edges: unknown value 'middle'"),
    ({"scene": "point", "grid": {"phi_edges": "centred"}}, "invalid grid.phi_edges"),
    ({"orders": "maybe"}, "invalid orders: expected true or false"),
    ({"order_split": 1}, "invalid order_split: must be 0 (off) or an integer in [2, 100]"),
    ({"order_split": 2.5}, "invalid order_split: expected an integer"),
    ({"order_split": 101}, "invalid order_split"),
])
def test_bad_order_and_phi_settings(settings, message):
    with pytest.raises(ScatterlibError) as exc:
        make_config(settings)
    assert str(exc.value).startswith(message), str(exc.value)


def test_orders_defaults_per_scene():
    assert make_config(scene="pencil").orders is True
    assert make_config(scene="point").orders is False
    assert make_config(scene="point", orders=True).orders is True
    assert make_config({"scene": "pencil", "orders": "false"}).orders is False


def test_cli_bad_setting_one_line(tmp_path, capsys):
    from scatterlib.cli import main

    out = tmp_path / "o.h5"
    assert main(["simulate", "--photons", "10", "-o", str(out), "--quiet",
                 "--set", "orders=perhaps"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("scatterlib: error: invalid orders")
    assert not out.exists()


@pytest.mark.parametrize("n", [4, 7, 36])
def test_lobes_mirror_fold_on_both_layouts(n):
    from scatterlib.lobes.data import AngularGrid

    te = np.linspace(0, np.pi, 5)
    for layout in ("centred", "legacy"):
        g = AngularGrid(te, phi_edges({"n_phi": n, "phi_edges": layout}), 2)
        assert g.foldable
        pairs = dict(zip(g.keep.tolist(), g.partner.tolist()))
        full = {**pairs, **{v: k for k, v in pairs.items()}}
        assert sorted(full) == list(range(n))  # every bin is folded onto exactly one
        expected = {k: (n - k) % n if layout == "centred" else n - 1 - k for k in range(n)}
        assert full == expected, layout
        # a mirror-symmetric radiance survives fold + unfold unchanged
        phi_c = g.phi_centre
        sym = np.cos(te[:-1])[:, None] ** 2 + 1 + np.cos(phi_c)[None, :]
        from scatterlib.lobes.data import fold_known_sigma

        data = fold_known_sigma(sym, np.ones_like(sym), g)
        np.testing.assert_allclose(g.unfold(data.d) * data.scale, sym, rtol=1e-12)
        assert data.chi2_const == pytest.approx(0.0, abs=1e-20)


def test_figure_bins_at_phi_0_and_pi():
    """lobes.figures: the phi = 0 plane is bin 0 alone on the centred grid (bins 0 and n-1
    on the legacy one); phi = pi is bin n/2 (bins n/2 - 1 and n/2); direction look-up finds
    the bin of a direction in either layout, phi just below 0 included."""
    from scatterlib.lobes import figures as FG
    from scatterlib.lobes.data import AngularGrid

    n = 8
    te = np.linspace(0, np.pi, 5)
    for layout, k0, kpi in (("centred", [0], [4]), ("legacy", [0, 7], [3, 4])):
        grid = AngularGrid(te, phi_edges({"n_phi": n, "phi_edges": layout}), 2)
        assert FG.plane_bins(grid) == (k0, kpi)
        ctx = FG._Ctx.__new__(FG._Ctx)  # only the grid: _sample_grid reads nothing else
        ctx.grid = grid
        arr = np.arange(4 * n, dtype=float).reshape(4, n)
        for phi, k in ((-1e-6, 0 if layout == "centred" else n - 1), (1e-6, 0),
                       (1.0, 1), (2 * np.pi - 1e-6, 0 if layout == "centred" else n - 1)):
            om = np.array([[np.sin(1.0) * np.cos(phi), np.sin(1.0) * np.sin(phi), np.cos(1.0)]])
            assert FG._sample_grid(ctx, arr, om)[0] == arr[1, k], (layout, phi)
