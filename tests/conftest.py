"""Shared fixtures: small simulations, run once per test session and cached; CI's rule on skips.

Under CI (environment variable ``CI`` set to anything but ``""``, ``0``, ``false`` or ``no``;
GitHub Actions and most CI services set ``CI=true``) a test may not skip: a missing OpenCL
device or command must fail the run, not hide the tests that need it. :func:`skip_or_fail`
is the one way for a test to give up, and :func:`pytest_runtest_makereport` turns any other
skip into a failure under CI, unless the test is marked ``ci_may_skip`` (a skip that is part of
CI's plan, e.g. the workflow-output checks before the workflow has run; .ci/run runs them
after it).
"""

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


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def skip_or_fail(msg: str) -> None:
    """Skip this test with ``msg``; under CI fail instead (CI must have what it needs)."""
    if in_ci():
        pytest.fail(f"{msg}; under CI this is a failure, not a skip", pytrace=False)
    pytest.skip(msg)


QUICK_DIR = "unit"  # the quick loop, `pytest -m "not slow"`: tests/unit without its slow marks


def pytest_collection_modifyitems(config, items):
    """Statistical, command and workflow tests are `slow` (outside the quick loop)."""
    for item in items:
        if item.path.parent.name != QUICK_DIR and item.path.parent.parent.name == "tests":
            item.add_marker(pytest.mark.slow)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Under CI, a skip (skipif mark or pytest.skip) is reported as a failure."""
    outcome = yield
    rep = outcome.get_result()
    if (in_ci() and rep.skipped and not hasattr(rep, "wasxfail")
            and item.get_closest_marker("ci_may_skip") is None):
        reason = rep.longrepr[2] if isinstance(rep.longrepr, tuple) else str(rep.longrepr)
        rep.outcome = "failed"
        rep.longrepr = f"skipped under CI, which must not skip: {reason}"


def opencl_available() -> bool:
    try:
        import pyopencl as cl

        return any(p.get_devices() for p in cl.get_platforms())
    except Exception:  # noqa: BLE001 - any failure means no usable device
        return False


BACKENDS = ["numba", pytest.param("opencl", marks=pytest.mark.opencl)]


def require_opencl() -> None:
    """Skip (fail under CI) unless an OpenCL device exists."""
    if not opencl_available():
        skip_or_fail("no OpenCL device (install PoCL: pip install 'pyopencl[pocl]')")


@pytest.fixture(params=BACKENDS)
def backend(request):
    """Parametrise a test over the backends; OpenCL is skipped only when no device exists
    (and fails instead under CI: CI must have one)."""
    if request.param == "opencl":
        require_opencl()
    return request.param
