"""Interrupts: Ctrl-C (SIGINT) or SIGTERM (snakemake or a cluster stopping a job) during a long
run ends the process within a few seconds with one line, exit status 130, and nothing at the
output path (no temporary file either).

Latency bound: LATENCY_S = 10 s from the signal to the exit. The numba tracer returns to
Python after each slice of 16384 photons per batch (tracer_numba.SLICE): at the default
g = 0.9, albedo = 0.99 that is 1.6e6 collisions per batch and thread, well under a second of
tracing, plus the unwinding; measured 1.9 s on the 2-core machine under a load of 8. A tracer
that only checks for signals between whole batches (3e6 photons each here) takes minutes.
Each test runs the command in a subprocess, waits for the line saying the work has begun
(``simulate: tracing ...`` once the kernel is compiled or built; merge's first progress line,
``merge: read k/N files``, after 2 s of reading) and 1-2 s more, signals it, and kills it if it is still alive after the bound (the test fails).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import h5py
import pytest

from scatterlib.io import write_result
from tests.conftest import require_opencl, simulate

LATENCY_S = 10.0

# The end of each script below: run its work(args) as a scatterlib command, through
# scatterlib.cli.main (its handlers, its exit statuses).
AS_COMMAND = """
class Parser:
    def parse_args(self, argv):
        class Args:
            func = staticmethod(work)
        return Args()

cli.build_parser = lambda: Parser()
sys.exit(cli.main([]))
"""

# A command whose work is a loop of short steps; the signal arrives while Python runs a
# finalizer (an object's __del__, as h5py's weakref callbacks), where a KeyboardInterrupt is
# "ignored" by Python. Run through scatterlib.cli.main with SIGTERM/SIGINT made reliable.
LOST_INTERRUPT = """
import os, signal, sys, time
import scatterlib.cli as cli

class Finalised:
    def __del__(self):
        os.kill(os.getpid(), getattr(signal, sys.argv[1]))
        for _ in range(10_000):   # the handler runs in here
            pass

def work(args):
    cli.unwind_on_sigterm()
    Finalised()                   # freed at once: __del__ runs, its KeyboardInterrupt is lost
    t0 = time.monotonic()
    while time.monotonic() - t0 < 20:
        time.sleep(0.01)
    print("work finished", file=sys.stderr)
    return 0
"""


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_interrupt_inside_a_finalizer_is_not_lost(tmp_path, sig):
    """Python drops a KeyboardInterrupt raised inside __del__ or a weakref callback (it prints
    "Exception ignored"); merge lost SIGTERM that way about one time in six and ran on. The CLI
    re-raises it until main() catches it: exit 130 within a second, one line, no noise."""
    script = tmp_path / "lost.py"
    script.write_text(LOST_INTERRUPT + AS_COMMAND)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(script), sig], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr == "scatterlib: interrupted; no output was written\n", proc.stderr
    assert time.perf_counter() - t0 < LATENCY_S


# The signal arrives inside a callback from C code that turns the handler's KeyboardInterrupt
# into an exception of its own (h5py's iteration over dimension scales gave a SystemError).
CONVERTED_INTERRUPT = """
import os, signal, sys
import scatterlib.cli as cli

def callback():
    os.kill(os.getpid(), getattr(signal, sys.argv[1]))
    for _ in range(10_000):       # the handler runs in here
        pass

def work(args):
    cli.unwind_on_sigterm()
    try:
        callback()
    except KeyboardInterrupt:
        raise SystemError("<built-in function iterate> returned a result with an exception set")
    print("work finished", file=sys.stderr)
    return 0
"""


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_interrupt_turned_into_another_error_is_an_interrupt(tmp_path, sig):
    """Whatever exception a signal's KeyboardInterrupt became on its way through C code, the
    command ends as interrupted: one line, exit 130, no traceback (merge once printed a
    SystemError traceback and died of the re-raise timer's SIGALRM)."""
    script = tmp_path / "converted.py"
    script.write_text(CONVERTED_INTERRUPT + AS_COMMAND)
    proc = subprocess.run([sys.executable, str(script), sig], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr == "scatterlib: interrupted; no output was written\n", proc.stderr


def interrupt(argv, sig, cwd, started, settle):
    """Start ``scatterlib argv``, wait for a stderr line containing ``started`` and ``settle``
    seconds more, send ``sig``; return (exit status, stderr, seconds from signal to exit)."""
    proc = subprocess.Popen([sys.executable, "-m", "scatterlib", *argv], cwd=cwd,
                            stderr=subprocess.PIPE, text=True)
    try:
        # wait for the line saying the work has begun (after the SIGTERM handler is set and,
        # for simulate, after the kernel was compiled or built)
        while started not in (line := proc.stderr.readline()):
            assert line, f"no line {started!r} on stderr"
        time.sleep(settle)
        assert proc.poll() is None, "finished before the signal: make the run longer"
        t0 = time.perf_counter()
        proc.send_signal(getattr(signal, sig))
        try:
            err = proc.communicate(timeout=LATENCY_S)[1]
        except subprocess.TimeoutExpired:
            err = None
        if err is None:
            proc.kill()
            proc.communicate()
            pytest.fail(f"still running {LATENCY_S:g} s after {sig}", pytrace=False)
        return proc.returncode, err, time.perf_counter() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


OPENCL_LATENCY = pytest.mark.xfail(
    strict=True, reason="the OpenCL backend waits for a whole enqueued batch (every launch of "
    "it) in one blocking event wait, so a signal is handled minutes later (185 s measured on the "
    "2-core development machine)")


@pytest.mark.slow
@pytest.mark.parametrize("backend,sig", [
    # SIGINT and SIGTERM have the same handler (scatterlib.cli._terminate; both checked by
    # test_interrupt_inside_a_finalizer_is_not_lost): one signal per backend
    ("numba", "SIGINT"),
    pytest.param("opencl", "SIGTERM", marks=[pytest.mark.opencl, OPENCL_LATENCY])])
def test_simulate_stops_within_seconds(tmp_path, backend, sig):
    if backend == "opencl":
        require_opencl()
    status, err, latency = interrupt(["simulate", "--photons", "1e8", "--backend", backend,
                                      "-o", "out.h5"], sig, tmp_path, "simulate: tracing", settle=2.0)
    assert status == 130, err
    assert "Traceback" not in err and "no output was written" in err, err
    assert os.listdir(tmp_path) == []
    assert latency < LATENCY_S


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGTERM"])  # SIGINT takes the same path (KeyboardInterrupt)
def test_merge_stops_within_seconds(tmp_path, sig):
    """A merge of 3000 chunk files (copies of one small point-scene file with distinct chunk
    indices), the signal 0.2 s after the first progress line (which comes after 2 s of reading).
    Reading 1500 files took 20-30 s on the first development machine but ~3.5 s on a newer one,
    where a signal 1 s after that line came as the merge ended (a race, not a test of the
    interrupt); 3000 files read for ~7 s there, so the signal lands in the middle of it."""
    res = simulate(scene="point", albedo=0.5, g=0.0, photons=500, seed=2, batches=4,
                   grid={"n_r": 5})
    src = write_result(tmp_path / "c0.h5", res)
    inputs = tmp_path / "in"
    inputs.mkdir()
    names = []
    for c in range(3000):
        dst = inputs / f"c{c}.h5"
        shutil.copy(src, dst)
        with h5py.File(dst, "a") as f:
            f.attrs["chunk"] = c
        names.append(f"in/c{c}.h5")
    os.unlink(src)
    status, err, latency = interrupt(["merge", *names, "-o", "merged.h5"], sig, tmp_path,
                                     "merge: read ", settle=0.2)
    assert status == 130, err
    assert "Traceback" not in err and "no output was written" in err, err
    assert os.listdir(tmp_path) == ["in"]
    assert latency < LATENCY_S
