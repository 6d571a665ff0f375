"""Under CI a test may not skip (tests/conftest.py): a missing OpenCL device or command fails.

Runs small test files in a subprocess pytest with this suite's conftest, once as a user would
(skips allowed) and once with CI=true, where every skip except a ``ci_may_skip`` one must be a
failure (a skip in the setup phase, e.g. from a skipif mark, reports as an error), xfail stays
xfail, and the OpenCL half of the ``backend`` fixture fails when the OpenCL ICD loader finds no
platform (OCL_ICD_VENDORS pointed at a path that does not exist).
"""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

CONFTEST = Path(__file__).resolve().parents[1] / "conftest.py"

INNER = '''
import pytest


@pytest.mark.skipif(True, reason="no such device")
def test_skipif():
    pass


def test_skip_call():
    pytest.skip("command missing")


@pytest.mark.ci_may_skip
@pytest.mark.skipif(True, reason="planned skip")
def test_planned_skip():
    pass


@pytest.mark.xfail(reason="known", strict=True)
def test_xfail():
    assert False


def test_backend(backend):
    assert backend in ("numba", "opencl")
'''


@pytest.fixture
def inner(pytester, tmp_path):
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makeini("[pytest]\nmarkers =\n    ci_may_skip: planned\n    opencl: device\n")
    pytester.makepyfile(test_inner=INNER)
    return pytester, str(tmp_path / "no_icd_here")


@pytest.mark.slow  # two pytest subprocesses
@pytest.mark.parametrize("ci", ["", "true"])
def test_skips_fail_under_ci(inner, monkeypatch, ci):
    pytester, no_icd = inner
    monkeypatch.setenv("CI", ci)
    monkeypatch.setenv("OCL_ICD_VENDORS", no_icd)  # no OpenCL platform
    result = pytester.runpytest_subprocess("-rA", "-p", "no:cacheprovider")
    if ci:
        # skipif, pytest.skip and the missing device fail; the planned skip does not
        result.assert_outcomes(passed=1, failed=1, errors=2, skipped=1, xfailed=1)
        result.stdout.fnmatch_lines([  # the short test summary, in order
            "ERROR test_inner.py::test_skipif - skipped under CI*no such device*",
            "ERROR test_inner.py::test_backend[[]opencl[]] - *no OpenCL device*not a skip*",
            "FAILED test_inner.py::test_skip_call - skipped under CI*command missing*"])
    else:
        result.assert_outcomes(passed=1, skipped=4, xfailed=1)
