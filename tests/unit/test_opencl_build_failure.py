"""A failed OpenCL kernel build is one line naming the compiler's error; where PoCL does not
know the CPU (PyPI's PoCL on LLVM 14 on e.g. AMD Zen 5), it also says what to install."""

from __future__ import annotations

from types import SimpleNamespace

from scatterlib.tracer_opencl import build_failure

DEVICE = SimpleNamespace(name="pthread-AMD EPYC", platform=SimpleNamespace(name="Portable Computing Language"))

# what pyopencl 2026.1.5 raised on a Zen 5 machine with its own PoCL (paths shortened)
LLVM14_LOG = """clBuildProgram failed: BUILD_PROGRAM_FAILURE - clBuildProgram failed: BUILD_PROGRAM_FAILURE

Build on <pyopencl.Device 'pthread-AMD EPYC' on 'Portable Computing Language' at 0x55>:

error: unknown target CPU 'generic'
Device pthread-AMD EPYC failed to build the program

(options: -I /venv/lib/python3.11/site-packages/pyopencl/cl)"""


def test_unknown_cpu_names_the_error_and_the_system_pocl():
    msg = build_failure(DEVICE, LLVM14_LOG)
    assert "\n" not in msg
    assert msg.startswith("OpenCL kernel build failed on Portable Computing Language: pthread-AMD EPYC")
    assert "error: unknown target CPU 'generic'" in msg
    assert "apt-get install pocl-opencl-icd" in msg and "--backend numba" in msg


def test_another_error_is_named_without_the_hint():
    log = "clBuildProgram failed: BUILD_PROGRAM_FAILURE\n\n<kernel>:3:1: error: use of undeclared identifier 'x'\n\n(options: -I x)\n"
    msg = build_failure(DEVICE, log)
    assert msg.endswith("<kernel>:3:1: error: use of undeclared identifier 'x'")
    assert "apt-get" not in msg
