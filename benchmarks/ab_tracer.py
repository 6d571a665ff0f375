"""Paired speed comparison of this tree's tracers with another tree's, in one process.

    python benchmarks/ab_tracer.py /path/to/other/tree [--backend numba|opencl]
                                   [--rounds R] [--photons N] [--cases 0,1,...] [--rtol X]

On a shared machine two benchmark runs minutes apart see different loads, so this script
loads the other tree's tracer modules (``scatterlib/tracer_numba.py`` or
``scatterlib/tracer_opencl.py`` with its ``kernels/transport.cl``, each with the other tree's
``scatterlib/kernel_params.py``) beside this tree's, and alternates calls of the two
backends on the same photons (order swapped every round). It prints collisions per
CPU-second of the process for each side (best and median of R rounds) and the median of the
paired ratios this/other with their range, and compares the two sides' tallies, scalars and
collisions: bitwise by default (it stops when they differ), or to ``--rtol`` relative (of
each tally's largest bin) when a change is meant to alter the rounding, printing the largest
difference. The cases are those of benchmarks/bench_tracer.py; numba runs on one thread.

Each side runs through its own backend class (``NumbaBackend`` or ``OpenCLBackend`` and its
``run``), so the two trees may differ in kernel arguments and host buffers; the other tree's
tracer imports this tree's rng, phase, frame and errors.
To compare settings of one tree (the cost of an optional tally) use
benchmarks/ab_settings.py.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import sys
from pathlib import Path

import numpy as np

# run as a script: benchmarks/ is on sys.path
from bench_tracer import add_case_options, case_params, chosen_cases
from paired import Disagree, best_median, ratios, run_paired, spread
from scatterlib.rng import run_key


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # numba's cache finds the module by name
    spec.loader.exec_module(module)
    return module


class OtherTree:
    """The other tree's kernel_params and tracer module; ``active()`` puts its kernel_params
    in place of this tree's while its modules import it (at load and in constructors)."""

    def __init__(self, root: Path, backend: str):
        self.params = _load("other_kernel_params", root / "scatterlib" / "kernel_params.py")
        with self.active():
            self.tracer = _load(f"other_tracer_{backend}",
                                root / "scatterlib" / f"tracer_{backend}.py")

    @contextlib.contextmanager
    def active(self):
        saved = sys.modules["scatterlib.kernel_params"]
        sys.modules["scatterlib.kernel_params"] = self.params

        try:
            yield
        finally:
            sys.modules["scatterlib.kernel_params"] = saved


def runner(backend, photons: int, batches: int):
    """A call tracing ``batches`` batches of ``photons`` photons in all; returns (events,
    tallies, scalars) with the batches' tallies and scalar sums concatenated."""
    from scatterlib.simulate import batch_layout

    starts, counts = batch_layout(photons, batches)
    key = np.uint64(run_key(7, 0))

    def run(_round=None):
        out = [(np.concatenate([t.ravel(), r.ravel()]), s.copy(), e)
               for t, r, s, e in backend.run(key, starts, counts)]
        return (sum(o[2] for o in out), np.concatenate([o[0] for o in out]),
                np.stack([o[1] for o in out]))
    return run


def max_rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b| relative to the largest |a| (0 for two zero arrays)."""
    scale = np.abs(a).max()
    return float(np.abs(a - b).max() / scale) if scale > 0 else float(np.abs(b).max())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", type=Path, help="root of the other tree")
    ap.add_argument("--backend", choices=("numba", "opencl"), default="numba")
    add_case_options(ap, rounds=10, photons=4000)
    ap.add_argument("--rtol", type=float, default=0.0,
                    help="accept tallies and scalars that differ by this much relative "
                         "(default 0: bitwise)")
    args = ap.parse_args(argv)
    other = OtherTree(args.other, args.backend)
    if args.backend == "numba":
        import numba

        from scatterlib.tracer_numba import NumbaBackend
        numba.set_num_threads(1)

        def make(module, par, ipar):
            cls = module.NumbaBackend if module is not None else NumbaBackend
            return cls(par, ipar, threads=1)
        batches = 1
    else:
        from scatterlib.tracer_opencl import OpenCLBackend

        def make(module, par, ipar):
            return (module.OpenCLBackend if module is not None else OpenCLBackend)(par, ipar)
        batches = 4
    print(f"# {args.backend}: this tree {Path(__file__).resolve().parent.parent} vs "
          f"{args.other.resolve()}; collisions per CPU-second (M), {args.rounds} rounds")
    for ci, case, n in chosen_cases(args):
        scene, _, _, est, wt, _ = case
        par, ipar = case_params(case)
        with other.active():
            run_other = runner(make(other.tracer, par, ipar), n, batches)
        run_this = runner(make(None, par, ipar), n, batches)
        run_other(), run_this()  # compile, warm up
        worst = 0.0

        def check(r, results):
            nonlocal worst
            (e1, t1, s1), (e2, t2, s2) = results["other"], results["this"]
            if args.rtol == 0.0:
                same = e1 == e2 and t1.tobytes() == t2.tobytes() and s1.tobytes() == s2.tobytes()
            else:
                worst = max(worst, max_rel_diff(t1, t2), max_rel_diff(s1, s2))
                same = e1 == e2 and worst <= args.rtol
            if not same:
                raise Disagree("the two trees give different results"
                               + (f" (relative difference {worst:.3g})" if args.rtol else ""))
        try:
            rates, _ = run_paired({"other": run_other, "this": run_this}, args.rounds,
                                  check=check)
        except Disagree as exc:
            print(f"ab_tracer: case {ci}: {exc}", file=sys.stderr)
            return 1
        o, t = rates["other"], rates["this"]
        agree = "bitwise equal" if args.rtol == 0.0 else f"max rel diff {worst:.2g}"
        print(f"{ci} {scene:6s} {est:12s} {wt:8s} other {best_median(o)} | this "
              f"{best_median(t)} | this/other median paired {spread(ratios(o, t), width=5)}, "
              f"ratio of bests {max(t) / max(o):5.3f}; {agree}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
