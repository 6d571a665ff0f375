"""Shared fixtures: small simulations, run once per test session and cached."""

from __future__ import annotations

import functools
import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


def simulate(**kw):
    """Run (or reuse) a simulation with these settings; returns a Result."""
    grid = kw.pop("grid", None)
    items = tuple(sorted(kw.items()))
    if grid:
        items += (("grid", tuple(sorted(grid.items()))),)
    return _cached_sim_grid(items)


@functools.lru_cache(maxsize=None)
def _cached_sim_grid(items):
    from scatterlib.config import make_config
    from scatterlib.simulate import run_simulation

    values = {k: (dict(v) if k == "grid" else v) for k, v in items}
    return run_simulation(make_config(values))


def opencl_available() -> bool:
    try:
        import pyopencl as cl

        return any(p.get_devices() for p in cl.get_platforms())
    except Exception:  # noqa: BLE001 - any failure means no usable device
        return False


BACKENDS = ["numba", pytest.param("opencl", marks=pytest.mark.opencl)]


@pytest.fixture(params=BACKENDS)
def backend(request):
    """Parametrise a test over the backends; OpenCL is skipped only when no device exists
    (and fails instead when the environment variable CI is set: CI must have one)."""
    if request.param == "opencl" and not opencl_available():
        msg = "no OpenCL device (install PoCL: pip install 'pyopencl[pocl]')"
        if os.environ.get("CI"):
            pytest.fail(f"{msg}; CI must have one")
        pytest.skip(msg)
    return request.param
