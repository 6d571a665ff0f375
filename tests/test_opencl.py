"""OpenCL backend: device handling, same random streams as numba, determinism, fixed point.

- No OpenCL platform: a one-line error naming PoCL and how to install it (CLI too).
- Same stream: photon i's first collisions (position, incoming direction, weight, bin) in the
  OpenCL kernel equal a replay with the numba building blocks (rng, phase, frame): directions,
  weights and bins bitwise, positions to 1e-13 (log may differ by an ulp between libms).
- Same seed as numba: every tally bin agrees to 1e-8 relative (only the 2^-32 fixed-point
  rounding and ulp differences of log separate them); events equal; scalars to 1e-11
  (one azimuth bin: see the comment in the test).
- Same seed on OpenCL: bitwise identical output whatever the work-group or global size.
- Fixed-point overflow guard: a launch whose bound is too large is retraced in halves.
These are deterministic checks (fixed seeds), not statistical ones; the statistical agreement
of the two backends with different seeds is tests/test_opencl_chi2.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scatterlib.errors import ScatterlibError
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
        if name.startswith(("P_", "I_", "T_", "SC_", "SCENE_")) and isinstance(
                getattr(kp, name), int):
            assert f"#define {name} {getattr(kp, name)}\n" in src, name
    # the .cl file itself defines none of them: one source of truth
    body = KERNEL_PATH.read_text()
    assert "#define P_" not in body and "#define T_" not in body


# ---------------------------------------------------------------------------------------
# same random stream as numba


def _replay_impl():
    """Compile (once) the numba replay of a photon's first collisions."""
    from numba import njit

    from scatterlib.frame import random_azimuth, rotate
    from scatterlib.kernel_params import (
        I_ANALOG, I_SCENE, P_ALB, P_CUT2, P_G, SCENE_PENCIL,
    )
    from scatterlib.phase import hg_cos_sin
    from scatterlib.rng import next_uniform, photon_stream
    from scatterlib.tracer_numba import russian_roulette, source_direction, space_bin

    @njit
    def replay(key, photon, par, ipar, rec):
        """The numba tracer's loop with its building blocks, recording each collision."""
        st, gm = photon_stream(key, photon)
        x = y = z = 0.0
        st, ux, uy, uz = source_direction(st, gm, ipar[I_SCENE] == SCENE_PENCIL)
        w = 1.0
        for n in range(rec.shape[0]):
            st, xi = next_uniform(st, gm)
            d = -math.log(xi)
            x += d * ux
            y += d * uy
            z += d * uz
            if x * x + y * y + z * z >= par[P_CUT2]:
                return
            isp, _ = space_bin(x, y, z, par, ipar)
            rec[n, 0], rec[n, 1], rec[n, 2] = x, y, z
            rec[n, 3], rec[n, 4], rec[n, 5] = ux, uy, uz
            rec[n, 6], rec[n, 7] = w, isp
            if ipar[I_ANALOG] != 0:
                st, xi = next_uniform(st, gm)
                if xi >= par[P_ALB]:
                    return
            else:
                w -= (1.0 - par[P_ALB]) * w
            st, w = russian_roulette(st, gm, w, par)
            if w <= 0.0:
                return
            st, xi = next_uniform(st, gm)
            ct, stt = hg_cos_sin(xi, par[P_G])
            st, cp, sp = random_azimuth(st, gm)
            ux, uy, uz = rotate(ux, uy, uz, ct, stt, cp, sp)

    return replay


_REPLAY = []


def replay(key, photon, par, ipar, k):
    """First k collisions of one photon: x, y, z, ux, uy, uz, w, bin (NaN rows after the end)."""
    if not _REPLAY:
        _REPLAY.append(_replay_impl())
    rec = np.full((k, 8), np.nan)
    _REPLAY[0](key, np.int64(photon), par, ipar, rec)
    return rec


@needs_device
@pytest.mark.parametrize("scene,g,albedo,weighting", [
    ("pencil", 0.9, 0.9, "implicit"), ("pencil", -0.7, 0.5, "analog"),
    ("point", 0.999, 0.3, "implicit"), ("pencil", -0.999, 0.99, "implicit"),
])
def test_first_collisions_match_numba_stream(scene, g, albedo, weighting):
    from scatterlib.config import make_config
    from scatterlib.kernel_params import build_params
    from scatterlib.rng import run_key
    from scatterlib.tracer_opencl import OpenCLBackend

    cfg = make_config(scene=scene, g=g, albedo=albedo, weighting=weighting, seed=77, chunk=3)
    par, ipar = build_params(cfg)
    key = np.uint64(run_key(cfg.seed, cfg.chunk))
    k, first, n = 12, 1000, 64
    ocl = OpenCLBackend(par, ipar, record_path=k).trace_paths(key, first, n)
    ref = np.stack([replay(key, first + i, par, ipar, k) for i in range(n)])
    assert np.array_equal(np.isnan(ocl), np.isnan(ref))
    m = ~np.isnan(ref[..., 0])
    assert m.sum() > n  # more than one collision per photon on average
    np.testing.assert_array_equal(ocl[m][:, 3:], ref[m][:, 3:])  # direction, weight, bin
    np.testing.assert_allclose(ocl[m][:, :3], ref[m][:, :3], rtol=1e-13, atol=1e-14)


# ---------------------------------------------------------------------------------------
# same seed as numba: the tallies themselves


SAME_SEED = [
    dict(scene="pencil", g=0.9, albedo=0.9),
    dict(scene="pencil", g=0.5, albedo=0.9, estimator="track-length"),
    dict(scene="pencil", g=-0.7, albedo=0.7, weighting="analog", include_uncollided=True),
    dict(scene="point", g=0.0, albedo=0.9),
    dict(scene="point", g=0.9, albedo=0.5, estimator="track-length"),
]


@needs_device
@pytest.mark.parametrize("kw", SAME_SEED, ids=lambda kw: "-".join(map(str, kw.values())))
def test_same_seed_same_tallies_as_numba(kw):
    from tests.conftest import simulate

    # n_phi = 1: once-scattered pencil light lies exactly in the meridional plane (phi = 0
    # or pi), where the phi bin is decided by the sign of a rounding residual, which an ulp
    # of log flips; phi binning is covered statistically by test_opencl_chi2.py
    grid = {"n_rho": 6, "n_z": 10, "n_theta": 6, "n_phi": 1} if kw["scene"] == "pencil" \
        else {"n_r": 20, "r_max": 5.0}
    nb = simulate(backend="numba", photons=3000, seed=13, grid=grid, **kw)
    cl = simulate(backend="opencl", photons=3000, seed=13, grid=grid, **kw)
    assert cl.attrs["events"] == nb.attrs["events"]
    assert "OpenCL" in cl.attrs["device"]
    for name in ("absorbed", "escaped", "absorbed_outside_grid", "mean_z", "mean_z2",
                 "mean_rho2", "mean_r2"):
        for s in ("", "_err"):
            assert cl.attrs[name + s] == pytest.approx(nb.attrs[name + s], rel=1e-11,
                                                       abs=1e-300), name + s
    for name, t in nb.tallies.items():
        o = cl.tallies[name]
        assert np.abs(t.values).max() > 0, name
        scale = np.abs(t.values).max()
        np.testing.assert_allclose(o.values, t.values, rtol=1e-8, atol=1e-10 * scale,
                                   err_msg=name)
        np.testing.assert_allclose(o.errors, t.errors, rtol=1e-6, atol=1e-10 * scale,
                                   err_msg=name)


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
])
def test_same_seed_bitwise_whatever_work_group_size(kw):
    ref = _run_backend(kw, local_size=1, global_size=3)
    for local, glob in ((4, 64), (16, 32), (2, 1000)):
        _assert_bitwise(ref, _run_backend(kw, local_size=local, global_size=glob))
    # launches of another size: the same up to the rounding of the float64 partial sums
    other = _run_backend(kw, local_size=1, global_size=3, launch_photons=700)
    for (t1, r1, s1, e1), (t2, r2, s2, e2) in zip(ref, other):
        assert e1 == e2
        np.testing.assert_allclose(t1, t2, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(s1, s2, rtol=1e-12)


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
