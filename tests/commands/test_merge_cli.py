"""``scatterlib merge`` through its command line, and the full HDF5 round trip.

- Unequal chunk sizes: the merged file holds the photon-weighted means sum(N_c v_c)/N and the
  errors sqrt(sum (N_c/N)^2 e_c^2) of every tally and scalar, recomputed here from the chunk
  files (to rounding), and every attribute is accounted for: the summed ones, chunk, streams,
  the updated config, and every other one equal to the first input's.
- Nested merges ((a + b) + c, a + (b + c)) equal the flat merge a + b + c to rounding, and a
  stream cannot be merged twice through a nested file.
- Every error path: one line ``scatterlib: error: ...``, exit status 2, no traceback, no
  output file (nothing new in the directory).
- The round trip write_result -> read_result keeps every value, error, unit, long name, edge,
  dimension and attribute, and the file's coordinates are HDF5 dimension scales that xarray
  reads as named dimensions.
All deterministic (no statistical test).
"""

from __future__ import annotations

import json
import os
import shutil

import h5py
import numpy as np
import pytest

from scatterlib.cli import main
from scatterlib.io import read_result, write_result
from scatterlib.kernel_params import SCALAR_NAMES
from tests.conftest import simulate

# attributes merge changes; every other one must be the first input's
SUMMED = ("photons", "batches", "events")
CHANGED = set(SUMMED) | {"trace_seconds", "chunk", "streams", "config", "seed", "created_utc"}
CHANGED |= set(SCALAR_NAMES) | {f"{n}_err" for n in SCALAR_NAMES}


@pytest.fixture
def restore_sigterm():
    """The merge command installs signal handlers (cli.unwind_on_sigterm); put pytest's back."""
    import signal
    import sys

    sigs = (signal.SIGTERM, signal.SIGINT, signal.SIGALRM)
    old = [signal.getsignal(s) for s in sigs]
    hook = sys.unraisablehook
    yield
    for s, h in zip(sigs, old):
        signal.signal(s, h)
    sys.unraisablehook = hook


def chunk_files(tmp_path, scene="pencil", photons=(3000, 5000, 7000), seed=7, **kw):
    grid = {"n_rho": 3, "n_z": 4, "n_theta": 4, "n_phi": 3} if scene == "pencil" else {"n_r": 8}
    paths = []
    for c, n in enumerate(photons):
        res = simulate(scene=scene, albedo=0.8, g=0.6, photons=n, seed=seed, chunk=c,
                       batches=8, grid=grid, **kw)
        paths.append(str(write_result(tmp_path / f"{scene}_s{seed}_c{c}.h5", res)))
    return paths


def run_merge(capsys, *argv):
    status = main(["merge", *map(str, argv)])
    return status, capsys.readouterr().err


@pytest.mark.parametrize("scene", ["pencil", "point"])
def test_merge_unequal_chunks(tmp_path, capsys, restore_sigterm, scene):
    paths = chunk_files(tmp_path, scene)
    out = tmp_path / "merged.h5"
    status, err = run_merge(capsys, *paths, "-o", out)
    assert status == 0, err
    assert f"merge: 3 files, {15000:.4g} photons" in err
    ins = [read_result(p) for p in paths]
    m = read_result(out)
    n = np.array([r.attrs["photons"] for r in ins], dtype=float)
    assert list(n) == [3000, 5000, 7000]
    w = n / n.sum()
    assert set(m.tallies) == set(ins[0].tallies)
    for name, t in m.tallies.items():
        vals = sum(wi * r.tallies[name].values for wi, r in zip(w, ins))
        errs = np.sqrt(sum((wi * r.tallies[name].errors) ** 2 for wi, r in zip(w, ins)))
        np.testing.assert_allclose(t.values, vals, rtol=1e-13, atol=0)
        np.testing.assert_allclose(t.errors, errs, rtol=1e-13, atol=0)
        assert (t.dims, t.units, t.long_name) == (ins[0].tallies[name].dims,
                                                  ins[0].tallies[name].units,
                                                  ins[0].tallies[name].long_name)
    for name in SCALAR_NAMES:
        assert m.attrs[name] == pytest.approx(sum(wi * r.attrs[name] for wi, r in zip(w, ins)),
                                              rel=1e-13, abs=1e-300)
        assert m.attrs[f"{name}_err"] == pytest.approx(
            np.sqrt(sum((wi * r.attrs[f"{name}_err"]) ** 2 for wi, r in zip(w, ins))), rel=1e-13)
    assert set(m.attrs) == set(ins[0].attrs) | {"streams"}
    for key in SUMMED:
        assert m.attrs[key] == sum(r.attrs[key] for r in ins), key
    assert m.attrs["trace_seconds"] == pytest.approx(sum(r.attrs["trace_seconds"] for r in ins))
    assert m.attrs["chunk"] == -1 and m.attrs["seed"] == 7
    assert json.loads(m.attrs["streams"]) == [[7, 0], [7, 1], [7, 2]]
    cfg, cfg0 = json.loads(m.attrs["config"]), json.loads(ins[0].attrs["config"])
    assert cfg["photons"] == 15000 and cfg["batches"] == 24
    assert {k: v for k, v in cfg.items() if k not in ("photons", "batches")} == \
        {k: v for k, v in cfg0.items() if k not in ("photons", "batches")}
    for key in set(m.attrs) - CHANGED:
        assert m.attrs[key] == ins[0].attrs[key], key
    for ax, a in m.axes.items():
        assert np.array_equal(a.edges, ins[0].axes[ax].edges)


def test_nested_merges_equal_the_flat_merge(tmp_path, capsys, restore_sigterm):
    a, b, c = chunk_files(tmp_path)
    ab, bc, flat = tmp_path / "ab.h5", tmp_path / "bc.h5", tmp_path / "abc.h5"
    for inputs, out in (((a, b), ab), ((b, c), bc), ((a, b, c), flat)):
        assert run_merge(capsys, *inputs, "-o", out)[0] == 0
    nested = [tmp_path / "ab_c.h5", tmp_path / "a_bc.h5"]
    assert run_merge(capsys, ab, c, "-o", nested[0])[0] == 0
    assert run_merge(capsys, a, bc, "-o", nested[1])[0] == 0
    ref = read_result(flat)
    for path in nested:
        m = read_result(path)
        for name, t in ref.tallies.items():
            np.testing.assert_allclose(m.tallies[name].values, t.values, rtol=1e-13, atol=0)
            np.testing.assert_allclose(m.tallies[name].errors, t.errors, rtol=1e-13, atol=0)
        for key, v in ref.attrs.items():
            if key in ("trace_seconds",) or isinstance(v, float):
                assert m.attrs[key] == pytest.approx(v, rel=1e-13, abs=1e-300), key
            elif key != "created_utc":
                assert m.attrs[key] == v, key
    # a stream merged twice through a nested file is refused
    status, err = run_merge(capsys, ab, b, "-o", tmp_path / "twice.h5")
    assert status == 2 and "seed=7, chunk=1 appears twice" in err
    assert not (tmp_path / "twice.h5").exists()


def test_merge_records_mixed_seeds(tmp_path, capsys, restore_sigterm):
    """Chunks of two seeds: the merged file's seed is -1 (the streams list says which)."""
    a = chunk_files(tmp_path, photons=(2000,), seed=3)[0]
    b = chunk_files(tmp_path, photons=(2000,), seed=4)[0]
    out = tmp_path / "m.h5"
    assert run_merge(capsys, a, b, "-o", out)[0] == 0
    m = read_result(out)
    assert m.attrs["seed"] == -1 and json.loads(m.attrs["streams"]) == [[3, 0], [4, 0]]


def _corrupt(src, dst, edit):
    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        edit(f)
    return dst


ERRORS = {
    "missing input": (lambda d, a, b: [a, d / "nope.h5"], "no such file"),
    "not hdf5": (lambda d, a, b: [a, _text(d / "junk.h5")], "is not an HDF5 file"),
    "other hdf5": (lambda d, a, b: [a, _corrupt(a, d / "x.h5", _clear_format)],
                   "is not a scatterlib simulation file"),
    "no error data set": (lambda d, a, b: [a, _corrupt(b, d / "x.h5", _del("fluence_err"))],
                          "fluence has no fluence_err"),
    "no edges": (lambda d, a, b: [a, _corrupt(b, d / "x.h5", _del("z_edges"))],
                 "no z_edges"),
    "no config": (lambda d, a, b: [a, _corrupt(b, d / "x.h5", _del_attr("config"))],
                  "no attribute 'config'"),
    "no photons": (lambda d, a, b: [a, _corrupt(b, d / "x.h5", _del_attr("photons"))],
                   "no attribute 'photons'"),
    "no scalar error": (lambda d, a, b: [a, _corrupt(b, d / "x.h5", _del_attr("mean_z_err"))],
                        "no attribute 'mean_z_err'"),
    "config not json": (lambda d, a, b: [a, _corrupt(b, d / "x.h5", _set_attr("config", "{"))],
                        "config attribute is not JSON"),
    "edited bins": (lambda d, a, b: [a, _corrupt(b, d / "x.h5", _scale_edges("z_edges"))],
                    "its z bins differ"),
    "same file twice": (lambda d, a, b: [a, a], "seed=7, chunk=0 appears twice"),
    "other albedo": (lambda d, a, b: [a, _other(d, albedo=0.7)], "inputs differ in albedo"),
    "other grid": (lambda d, a, b: [a, _other(d, grid={"n_rho": 5})], "inputs differ in grid"),
    "other scene": (lambda d, a, b: [a, _other(d, scene="point")], "inputs differ in"),
    "other weighting": (lambda d, a, b: [a, _other(d, weighting="analog")],
                        "inputs differ in weighting"),
}


def _text(path):
    path.write_text("not hdf5")
    return path


def _clear_format(f):
    f.attrs["format"] = "something else"


def _del(name):
    def edit(f):
        del f[name]
    return edit


def _set_attr(name, value):
    def edit(f):
        f.attrs[name] = value
    return edit


def _scale_edges(name):
    def edit(f):
        f[name][...] = 2 * f[name][()]
    return edit


def _del_attr(name):
    def edit(f):
        del f.attrs[name]
    return edit


def _other(d, **kw):
    base = dict(scene="pencil", albedo=0.8, g=0.6, photons=2000, seed=7, chunk=5, batches=8,
                grid={"n_rho": 3, "n_z": 4, "n_theta": 4, "n_phi": 3})
    base.update(kw)
    if base["scene"] == "point":
        base["grid"] = {"n_r": 8}
    return str(write_result(d / "other.h5", simulate(**base)))


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_merge_errors(tmp_path, capsys, restore_sigterm, case):
    a, b = chunk_files(tmp_path, photons=(3000, 5000))
    make, message = ERRORS[case]
    inputs = make(tmp_path, a, b)
    before = set(os.listdir(tmp_path))
    out = tmp_path / "merged.h5"
    status, err = run_merge(capsys, *inputs, "-o", out)
    assert status == 2, err
    assert err.startswith("scatterlib: error: ") and message in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert set(os.listdir(tmp_path)) == before  # no output, no temporary file


@pytest.mark.parametrize("case", ["no inputs", "no output option", "output dir missing",
                                  "output is a directory"])
def test_merge_command_line_errors(tmp_path, capsys, restore_sigterm, case):
    a, b = chunk_files(tmp_path, photons=(3000, 5000))
    argv, message = {
        "no inputs": (["-o", tmp_path / "m.h5"], "the following arguments are required: inputs"),
        "no output option": ([a, b], "the following arguments are required: -o/--output"),
        "output dir missing": ([a, b, "-o", tmp_path / "no" / "m.h5"], "does not exist"),
        "output is a directory": ([a, b, "-o", tmp_path], "is a directory"),
    }[case]
    before = set(os.listdir(tmp_path))
    status, err = run_merge(capsys, *argv)
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert set(os.listdir(tmp_path)) == before


# --------------------------------------------------------------------------------------------
# the HDF5 round trip
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scene", ["pencil", "point"])
def test_hdf5_round_trip_keeps_everything(tmp_path, scene):
    grid = {"n_rho": 3, "n_z": 4, "n_theta": 5, "n_phi": 6} if scene == "pencil" else {"n_r": 7}
    res = simulate(scene=scene, albedo=0.5, g=0.5, photons=2000, seed=1, grid=grid)
    path = write_result(tmp_path / "r.h5", res)
    back = read_result(path)
    assert set(back.tallies) == set(res.tallies)
    for name, t in res.tallies.items():
        b = back.tallies[name]
        assert np.array_equal(b.values, t.values) and np.array_equal(b.errors, t.errors), name
        assert (b.dims, b.units, b.long_name) == (t.dims, t.units, t.long_name), name
    assert set(back.axes) == set(res.axes)
    for name, ax in res.axes.items():
        b = back.axes[name]
        assert np.array_equal(b.edges, ax.edges) and (b.units, b.long_name) == (ax.units,
                                                                               ax.long_name)
    assert set(back.attrs) == set(res.attrs) | {"format", "format_version"}
    for key, v in res.attrs.items():
        got = back.attrs[key]
        assert got == (int(v) if isinstance(v, bool) else v), key
        assert type(got) is (int if isinstance(v, bool) else type(v)), (key, type(got))
    with h5py.File(path, "r") as f:
        for name, ax in res.axes.items():
            assert f[name].is_scale and f[f"{name}_edges"].is_scale
            np.testing.assert_array_equal(f[name][()], ax.centres)
            assert f[name].attrs["units"] == ax.units
        for name, t in res.tallies.items():
            for ds in (f[name], f[f"{name}_err"]):
                assert [len(ds.dims[i]) for i in range(ds.ndim)] == [1] * ds.ndim, ds.name
                assert [ds.dims[i][0].name.lstrip("/") for i in range(ds.ndim)] == list(t.dims)
                assert ds.attrs["units"] == t.units
            assert f[f"{name}_err"].attrs["long_name"] == f"standard error of {name}"
    import xarray as xr

    with xr.open_dataset(path, engine="h5netcdf") as ds:
        for name, t in res.tallies.items():
            assert ds[name].dims == t.dims
            np.testing.assert_array_equal(ds[name].values, t.values)
        for name, ax in res.axes.items():
            np.testing.assert_array_equal(ds[name].values, ax.centres)
            assert ds[f"{name}_edges"].dims == (f"{name}_edges",)
        assert ds.attrs["config"] == res.attrs["config"]


@pytest.mark.parametrize("what", ["error", "units", "scale", "shape"])
def test_read_result_refuses_incomplete_files(tmp_path, capsys, what):
    """Files with a part missing: one line through `scatterlib inspect`, exit status 2."""
    res = simulate(scene="pencil", albedo=0.5, g=0.5, photons=2000, seed=1,
                   grid={"n_rho": 3, "n_z": 4, "n_theta": 5, "n_phi": 6})
    path = write_result(tmp_path / "r.h5", res)
    with h5py.File(path, "a") as f:
        if what == "error":
            del f["irradiance_z_err"]
        elif what == "units":
            del f["radiance"].attrs["units"]
        elif what == "scale":
            f["fluence"].dims[1].detach_scale(f["z"])
        else:
            data = f["fluence"][()]
            del f["fluence"]
            f["fluence"] = data[:, :-1]
            f["fluence"].attrs.update({"units": "mfp^-2", "long_name": "x"})
            f["fluence"].dims[0].attach_scale(f["rho"])
            f["fluence"].dims[1].attach_scale(f["z"])
    assert main(["inspect", str(path)]) == 2
    err = capsys.readouterr().err
    assert "incomplete scatterlib simulation file" in err and len(err.strip().splitlines()) == 1
