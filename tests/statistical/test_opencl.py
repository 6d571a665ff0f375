"""OpenCL backend: device handling, same random streams as numba, determinism, fixed point.

- No OpenCL platform: a one-line error naming PoCL and how to install it (CLI too).
- Same photons: with path recording on (numba's ``path`` argument, the kernel's RECORD_PATH)
  both backends record the same collisions of the same photons: directions, weights and bins
  bitwise, positions to 1e-13 (log may differ by an ulp between libms), per-photon
  collisions exactly and scalars to 1e-12. No third copy of the transport loop.
- Same seed as numba: every tally bin agrees to 1e-8 relative (only the 2^-32 fixed-point
  rounding and ulp differences of log separate them) and the same bins are non-empty; events
  equal; scalars to 1e-11; with one phi bin and with the default 36 x 36 direction grid.
- Same seed on OpenCL: bitwise identical output whatever the work-group or global size.
- Fixed-point overflow guard: a launch whose bound is too large is retraced in halves.
These are deterministic checks (fixed seeds), not statistical ones; the statistical agreement
of the two backends with different seeds is tests/statistical/test_opencl_chi2.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from scatterlib.errors import ScatterlibError
from scatterlib.kernel_params import I_NPH
from tests.conftest import opencl_available

pytestmark = pytest.mark.opencl

needs_device = pytest.mark.skipif(not opencl_available(), reason="no OpenCL device")


@pytest.fixture
def no_platform(monkeypatch):
    import pyopencl as cl

    def none():
        raise cl.LogicError("clGetPlatformIDs failed: PLATFORM_NOT_FOUND_KHR")

    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    monkeypatch.setattr(cl, "get_platforms", none)


def test_no_platform_one_line_error(no_platform, tmp_path, capsys):
    from scatterlib.cli import main
    from scatterlib.tracer_opencl import select_device

    with pytest.raises(ScatterlibError, match="no OpenCL platform or device") as exc:
        select_device()
    assert 'pip install "pyopencl[pocl]"' in str(exc.value)
    out = tmp_path / "o.h5"
    status = main(["simulate", "--photons", "100", "--backend", "opencl", "-o", str(out),
                   "--quiet"])
    err = capsys.readouterr().err
    assert status == 2 and "PoCL" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()
    # numba keeps working without OpenCL
    assert main(["simulate", "--photons", "100", "-o", str(out), "--quiet"]) == 0


def test_bad_pyopencl_ctx_one_line_error(monkeypatch):
    from scatterlib.tracer_opencl import select_device

    monkeypatch.setenv("PYOPENCL_CTX", "7:7")
    with pytest.raises(ScatterlibError, match="PYOPENCL_CTX"):
        select_device()


def test_kernel_gets_every_index_constant():
    from scatterlib import kernel_params as kp
    from scatterlib.tracer_opencl import KERNEL_PATH, kernel_source

    src = kernel_source()
    for name in dir(kp):
        if name.startswith(("P_", "I_", "T_", "R_", "SC_", "SCENE_", "PATH_")) and isinstance(
                getattr(kp, name), int):
            assert f"#define {name} {getattr(kp, name)}\n" in src, name
    # the .cl file itself defines none of them: one source of truth
    body = KERNEL_PATH.read_text()
    assert "#define P_" not in body and "#define T_" not in body and "#define PATH_" not in body


@needs_device
def test_pocl_cpu_builds_with_the_c_library_log():
    """On PoCL's CPU device the kernel is built with the C library's log (the one numba
    calls) only if that build passes its smoke test; a failure there silently selects the
    portable build with OpenCL's log, whose paths differ from numba's by an ulp. The smoke
    test must pass on its own (it once died of a missing import, swallowed by the fallback)."""
    from scatterlib.tracer_opencl import _import_cl, _smoke_test, kernel_source, pocl_cpu
    from scatterlib.tracer_opencl import select_device

    device = select_device()
    if not pocl_cpu(device):
        pytest.skip("the C library's log is used on PoCL's CPU device only")
    cl = _import_cl()
    ctx = cl.Context([device])
    prg = cl.Program(ctx, kernel_source(0, True)).build()
    _smoke_test(ctx, cl.CommandQueue(ctx), prg)  # raises on failure


# ---------------------------------------------------------------------------------------
# same photons as numba: recorded paths


PATH_CASES = [  # (scene, g, albedo, weighting, estimator)
    ("pencil", 0.9, 0.9, "implicit", "collision"),
    ("pencil", -0.7, 0.5, "analog", "collision"),
    ("pencil", -0.999, 0.99, "implicit", "track-length"),
    ("point", 0.999, 0.3, "implicit", "collision"),
    ("point", 0.0, 0.9, "analog", "track-length"),
]


@needs_device
@pytest.mark.parametrize("scene,g,albedo,weighting,estimator", PATH_CASES)
def test_recorded_paths_match_numba(scene, g, albedo, weighting, estimator):
    """Both backends trace the same photons (same seed and chunk) with path recording on;
    every recorded collision must agree: incoming directions, weights, spatial bins and theta
    bins bitwise, positions to 1e-13 relative (the free path's log may differ by an ulp
    between math libraries; on PoCL both call the C library's log and agree to the bit), phi
    bins bitwise wherever the positions agree to the bit; per photon the collision count
    exactly and the scalars to 1e-12."""
    from scatterlib.config import make_config
    from scatterlib.kernel_params import (
        PATH_DIRECTION, PATH_SPACE, PATH_UX, PATH_W, PATH_X, PATH_Z, build_params,
    )
    from scatterlib.rng import run_key
    from scatterlib.tracer_numba import NumbaBackend
    from scatterlib.tracer_opencl import OpenCLBackend

    cfg = make_config(scene=scene, g=g, albedo=albedo, weighting=weighting,
                      estimator=estimator, seed=77, chunk=3)
    par, ipar = build_params(cfg)
    key = np.uint64(run_key(cfg.seed, cfg.chunk))
    k, first, n = 12, 1000, 200
    nb_path, nb_scalars, nb_events = NumbaBackend(par, ipar, record_path=k).trace_paths(
        key, first, n)
    cl_path, cl_scalars, cl_events = OpenCLBackend(par, ipar, record_path=k).trace_paths(
        key, first, n)
    assert nb_path.shape == cl_path.shape == (n, k, nb_path.shape[2])
    np.testing.assert_array_equal(cl_events, nb_events)
    np.testing.assert_array_equal(np.isnan(cl_path), np.isnan(nb_path))
    rows = ~np.isnan(nb_path[..., PATH_X])
    assert rows.sum() > 2 * n  # more than two recorded collisions per photon on average
    nb, cl = nb_path[rows], cl_path[rows]
    np.testing.assert_array_equal(cl[:, PATH_UX:PATH_W + 1], nb[:, PATH_UX:PATH_W + 1])
    np.testing.assert_array_equal(cl[:, PATH_SPACE], nb[:, PATH_SPACE])
    np.testing.assert_allclose(cl[:, PATH_X:PATH_Z + 1], nb[:, PATH_X:PATH_Z + 1],
                               rtol=1e-13, atol=1e-14)
    nph = int(ipar[I_NPH])
    nb_dir, cl_dir = nb[:, PATH_DIRECTION], cl[:, PATH_DIRECTION]
    np.testing.assert_array_equal(cl_dir // nph, nb_dir // nph)  # theta bins (-1 stays -1)
    same_position = np.all(cl[:, PATH_X:PATH_Z + 1] == nb[:, PATH_X:PATH_Z + 1], axis=1)
    np.testing.assert_array_equal(cl_dir[same_position], nb_dir[same_position])
    if scene == "pencil":  # the direction bins were really recorded
        assert (nb_dir >= 0).sum() > n and len(np.unique(nb_dir)) > 5
    np.testing.assert_allclose(cl_scalars, nb_scalars, rtol=1e-12, atol=1e-300)


# ---------------------------------------------------------------------------------------
# same seed as numba: the tallies themselves


SAME_SEED = [
    dict(scene="pencil", g=0.9, albedo=0.9),
    dict(scene="pencil", g=0.5, albedo=0.9, estimator="track-length"),
    dict(scene="pencil", g=-0.7, albedo=0.7, weighting="analog", include_uncollided=True),
    dict(scene="point", g=0.0, albedo=0.9),
    dict(scene="point", g=0.9, albedo=0.5, estimator="track-length"),
]
SMALL_GRID = {"n_rho": 6, "n_z": 10, "n_theta": 6, "n_phi": 1}
DEFAULT_DIRECTION_GRID = {"n_rho": 6, "n_z": 10}  # n_theta, n_phi: the defaults, 36 x 36


def _assert_same_tallies(kw, grid, photons):
    from tests.conftest import simulate

    nb = simulate(backend="numba", photons=photons, seed=13, grid=grid, **kw)
    cl = simulate(backend="opencl", photons=photons, seed=13, grid=grid, **kw)
    assert cl.attrs["events"] == nb.attrs["events"]
    assert "OpenCL" in cl.attrs["device"]
    for name in ("absorbed", "escaped", "absorbed_outside_grid", "mean_z", "mean_z2",
                 "mean_rho2", "mean_r2", "mean_scatterings"):
        for s in ("", "_err"):
            assert cl.attrs[name + s] == pytest.approx(nb.attrs[name + s], rel=1e-11,
                                                       abs=1e-300), name + s
    for name, t in nb.tallies.items():
        o = cl.tallies[name]
        assert np.abs(t.values).max() > 0, name
        # the same bins have signal on both sides: a bin only one backend scores fails
        np.testing.assert_array_equal(o.values != 0, t.values != 0, err_msg=name)
        scale = np.abs(t.values).max()
        np.testing.assert_allclose(o.values, t.values, rtol=1e-8, atol=1e-10 * scale,
                                   err_msg=name)
        np.testing.assert_allclose(o.errors, t.errors, rtol=1e-6, atol=1e-10 * scale,
                                   err_msg=name)
    return nb


@needs_device
@pytest.mark.parametrize("kw", SAME_SEED, ids=lambda kw: "-".join(map(str, kw.values())))
def test_same_seed_same_tallies_as_numba(kw):
    grid = SMALL_GRID if kw["scene"] == "pencil" else {"n_r": 20, "r_max": 5.0}
    _assert_same_tallies(kw, grid, 3000)


@needs_device
@pytest.mark.parametrize("phi_edges", ["centred", "legacy"])
@pytest.mark.parametrize("kw", [SAME_SEED[0], SAME_SEED[2]],
                         ids=lambda kw: "-".join(map(str, kw.values())))
def test_same_seed_same_tallies_default_direction_grid(kw, phi_edges):
    """The default 36 x 36 direction grid: every (theta, phi) bin is scored by both backends
    or by neither. Centred phi bins (the default): bin 0 holds the once-scattered light of the
    meridional plane (radiance_single nowhere else). Legacy edges: that light lies on the edge
    phi = 0, in bin 0 or 35 by the sign of a rounding residual, which both must share."""
    nb = _assert_same_tallies(kw, dict(DEFAULT_DIRECTION_GRID, phi_edges=phi_edges), 3000)
    rad = nb.tallies["radiance"].values
    assert rad.shape[-2:] == (36, 36)
    phi_scored = (rad != 0).any(axis=tuple(range(rad.ndim - 1)))
    assert phi_scored.all()  # the comparison covers every phi bin


# ---------------------------------------------------------------------------------------
# determinism on one device


def _run_backend(kw, photons=4000, batches=4, **backend_kw):
    from scatterlib.config import make_config
    from scatterlib.kernel_params import build_params
    from scatterlib.rng import run_key
    from scatterlib.simulate import batch_layout
    from scatterlib.tracer_opencl import OpenCLBackend

    cfg = make_config(seed=5, photons=photons, batches=batches, **kw)
    par, ipar = build_params(cfg)
    be = OpenCLBackend(par, ipar, **backend_kw)
    starts, counts = batch_layout(cfg.photons, cfg.batches)
    key = np.uint64(run_key(cfg.seed, cfg.chunk))
    return [(t.copy(), r.copy(), s.copy(), e) for t, r, s, e in be.run(key, starts, counts)]


def _assert_bitwise(a, b):
    assert len(a) == len(b)
    for (t1, r1, s1, e1), (t2, r2, s2, e2) in zip(a, b):
        assert e1 == e2
        for u, v in ((t1, t2), (r1, r2), (s1, s2)):
            assert u.tobytes() == v.tobytes()


@needs_device
@pytest.mark.parametrize("kw", [
    dict(scene="pencil", g=0.9, albedo=0.95, grid={"n_theta": 6, "n_phi": 6}),
    dict(scene="point", g=0.3, albedo=0.9, estimator="track-length"),
    dict(scene="point", g=0.3, albedo=0.9, orders=True, order_split=3),
])
def test_same_seed_bitwise_whatever_work_group_size(kw):
    """The same tallies bitwise whatever the work-group and global sizes, with private
    tallies (a copy per work-item) or one shared tally, and with the batch tallies in host
    memory or copied."""
    ref = _run_backend(kw, local_size=1, global_size=3, private_tally=False)
    for local, glob in ((4, 64), (16, 32), (2, 1000)):
        for private in (False, True):
            _assert_bitwise(ref, _run_backend(kw, local_size=local, global_size=glob,
                                              private_tally=private))
    # the batch tallies mapped in host memory or copied from the device
    for zero_copy in (False, True):
        _assert_bitwise(ref, _run_backend(kw, zero_copy=zero_copy))
    # launches of another size: the same up to the rounding of the float64 partial sums
    other = _run_backend(kw, local_size=1, global_size=3, launch_photons=700)
    for (t1, r1, s1, e1), (t2, r2, s2, e2) in zip(ref, other):
        assert e1 == e2
        np.testing.assert_allclose(t1, t2, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(s1, s2, rtol=1e-12)


@needs_device
def test_private_tallies_equal_the_shared_tally():
    """Private tallies (a copy per work-item, plain adds) give the shared tally's sums
    bitwise: a work-item adding into another's copy would lose updates in a race. The case
    has many work-items adding into few bins (the on-axis radiance bins of the uncollided
    beam, every one of 20000 photons): with the radiance of all work-items added into the
    first copy (a bug this test caught), 38 of 60 batches of 15 repeated runs differed."""
    kw = dict(scene="pencil", g=-0.7, albedo=0.7, weighting="analog", include_uncollided=True,
              grid={"n_rho": 6, "n_z": 10, "n_theta": 6, "n_phi": 1})
    shared = _run_backend(kw, photons=20000, private_tally=False)
    for _ in range(3):
        _assert_bitwise(shared, _run_backend(kw, photons=20000, private_tally=True))


@needs_device
def test_overflow_guard_splits_launches(monkeypatch):
    import scatterlib.tracer_opencl as tcl

    kw = dict(scene="pencil", g=0.9, albedo=0.9, grid={"n_theta": 4, "n_phi": 4})
    ref = _run_backend(kw, photons=400, batches=2)
    monkeypatch.setattr(tcl, "BOUND_LIMIT", 20.0)  # pretend the int64 range were tiny
    split = _run_backend(kw, photons=400, batches=2)
    for (t1, r1, s1, e1), (t2, r2, s2, e2) in zip(ref, split):
        assert e1 == e2
        np.testing.assert_allclose(t1, t2, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(r1, r2, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(s1, s2, rtol=1e-12)
    monkeypatch.setattr(tcl, "BOUND_LIMIT", 1e-3)  # not even one photon fits: a clear error
    with pytest.raises(ScatterlibError, match="fixed-point"):
        _run_backend(kw, photons=10, batches=2)
