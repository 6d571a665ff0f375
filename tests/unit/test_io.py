"""Atomic HDF5 writing and merging of chunk files."""

import json

import numpy as np
import pytest

from scatterlib.errors import ScatterlibError
from scatterlib.io import atomic_h5, read_result, write_result
from scatterlib.merge import merge_results
from tests.conftest import simulate


def test_failed_write_leaves_nothing(tmp_path):
    target = tmp_path / "out.h5"
    with pytest.raises(RuntimeError):
        with atomic_h5(target) as f:
            f["x"] = np.arange(3)
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def test_nonfinite_tally_is_refused(tmp_path):
    res = simulate(scene="point", albedo=0.5, g=0.0, photons=2000, seed=1)
    bad = type(res)(tallies=dict(res.tallies), axes=res.axes, attrs=dict(res.attrs))
    t = res.tallies["fluence"]
    bad.tallies["fluence"] = type(t)(t.values * np.nan, t.errors, t.dims, t.units, t.long_name)
    with pytest.raises(ScatterlibError):
        write_result(tmp_path / "x.h5", bad)
    assert list(tmp_path.iterdir()) == []


def test_roundtrip(tmp_path):
    res = simulate(scene="pencil", albedo=0.5, g=0.5, photons=2000, seed=1,
                   grid={"n_rho": 3, "n_z": 4, "n_theta": 5, "n_phi": 6})
    back = read_result(write_result(tmp_path / "r.h5", res))
    for name, t in res.tallies.items():
        assert np.array_equal(back.tallies[name].values, t.values)
        assert back.tallies[name].dims == t.dims
    assert back.attrs["mean_z"] == res.attrs["mean_z"]


def test_merge_chunks(tmp_path):
    kw = dict(scene="point", albedo=0.9, g=0.0, photons=20_000, seed=4)
    a, b = simulate(chunk=0, **kw), simulate(chunk=1, **kw)
    m = merge_results([a, b])
    assert m.attrs["photons"] == 40_000
    assert np.allclose(m.tallies["fluence"].values,
                       0.5 * (a.tallies["fluence"].values + b.tallies["fluence"].values))
    assert np.allclose(m.tallies["fluence"].errors,
                       0.5 * np.hypot(a.tallies["fluence"].errors, b.tallies["fluence"].errors))
    assert json.loads(m.attrs["streams"]) == [[4, 0], [4, 1]]
    with pytest.raises(ScatterlibError, match="appears twice"):
        merge_results([a, a])
    other = simulate(scene="point", albedo=0.8, g=0.0, photons=20_000, seed=4, chunk=2)
    with pytest.raises(ScatterlibError, match="albedo"):
        merge_results([a, other])
    # a merged file can be merged again with a further chunk
    c = simulate(chunk=2, **kw)
    mm = merge_results([read_result(write_result(tmp_path / "m.h5", m)), c])
    assert mm.attrs["photons"] == 60_000
