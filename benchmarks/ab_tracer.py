"""Paired speed comparison of this tree's tracers with another tree's, in one process.

    python benchmarks/ab_tracer.py /path/to/other/tree [--backend numba|opencl]
                                   [--rounds R] [--photons N] [--cases 0,1,...]

On a shared machine two benchmark runs minutes apart see different loads, so this script
loads the other tree's ``scatterlib/tracer_numba.py`` (as a second module) or its
``scatterlib/kernels/transport.cl`` (as a second OpenCL program, with this tree's generated
header) beside this tree's, and alternates calls of the two on the same photons (order
swapped every round). It prints collisions per CPU-second of the process for each side (best
and median of R rounds) and the median of the paired ratios this/other with their range, and
checks that both sides give bitwise the same tallies, scalars and collisions (it stops when
they differ). The cases are those of benchmarks/bench_tracer.py; numba runs on one thread.

Both trees must share the driver's signature: numba ``trace_batches(key, starts, counts, par,
ipar, spatial_tally, radiance_tally, scalar_sums, events, crossings_len, reset)`` and the
``transport`` kernel's arguments, and the layout of kernel_params (tally rows, scalars,
parameters: true from the scattering-order tallies on; the other tree's tracer imports this
tree's rng, phase, frame and kernel_params). To compare settings of one tree (the cost of an
optional tally) use benchmarks/ab_settings.py.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from bench_tracer import CASES  # run as a script, benchmarks/ is on sys.path
from scatterlib.config import make_config
from scatterlib.kernel_params import (
    NSC, build_params, crossings_buffer_len, n_radiance, n_radiance_blocks, n_space,
    n_spatial_rows,
)
from scatterlib.rng import run_key


def numba_runner(module, par, ipar, photons):
    """A call tracing one batch of ``photons`` photons; returns (events, tally, scalars)."""
    tal = np.zeros((1, n_spatial_rows(ipar), n_space(ipar)))
    rad = np.zeros((1, n_radiance_blocks(ipar) * n_radiance(ipar)))
    sc = np.zeros((1, 2, NSC))
    ev = np.zeros(1, np.int64)
    starts, counts = np.array([0], np.int64), np.array([photons], np.int64)
    key = np.uint64(run_key(7, 0))
    length = crossings_buffer_len(ipar)

    def run():
        module.trace_batches(key, starts, counts, par, ipar, tal, rad, sc, ev, length, True)
        return int(ev[0]), np.concatenate([tal.ravel(), rad.ravel()]), sc.copy()
    return run


def opencl_runners(other_cl: Path, par, ipar, photons):
    """(other, this): calls tracing 4 batches of ``photons`` photons with either kernel."""
    import pyopencl as cl

    from scatterlib.simulate import batch_layout
    from scatterlib.tracer_opencl import KERNEL_PATH, OpenCLBackend, kernel_source

    be = OpenCLBackend(par, ipar)
    this_src = kernel_source(0, libm_log=True)
    other_src = this_src.replace(KERNEL_PATH.read_text(), other_cl.read_text())
    kernels = [cl.Kernel(cl.Program(be.ctx, s).build(), "transport")
               for s in (other_src, this_src)]
    starts, counts = batch_layout(photons, 4)
    key = np.uint64(run_key(7, 0))

    def runner(kernel):
        def run():
            be.kernel = kernel
            out = [(t.ravel().copy(), r.copy(), s.copy(), e)
                   for t, r, s, e in be.run(key, starts, counts)]
            return (sum(o[3] for o in out), np.concatenate([np.concatenate(o[:2]) for o in out]),
                    np.stack([o[2] for o in out]))
        return run
    return runner(kernels[0]), runner(kernels[1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", type=Path, help="root of the other tree")
    ap.add_argument("--backend", choices=("numba", "opencl"), default="numba")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--photons", type=float, default=4000,
                    help="photons of the pencil alpha=0.99 case (others scaled as in "
                         "bench_tracer)")
    ap.add_argument("--cases", default="all", help="comma list of case numbers, or all")
    args = ap.parse_args(argv)
    if args.backend == "numba":
        import numba

        import scatterlib.tracer_numba as this
        spec = importlib.util.spec_from_file_location(
            "other_tracer_numba", args.other / "scatterlib" / "tracer_numba.py")
        other = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(other)
        numba.set_num_threads(1)
    chosen = range(len(CASES)) if args.cases == "all" else map(int, args.cases.split(","))
    print(f"# {args.backend}: this tree {Path(__file__).resolve().parent.parent} vs "
          f"{args.other.resolve()}; collisions per CPU-second (M), {args.rounds} rounds")
    for ci in chosen:
        scene, g, albedo, est, wt, factor = CASES[ci]
        cfg = make_config(scene=scene, g=g, albedo=albedo, estimator=est, weighting=wt,
                          photons=1000, seed=7)
        par, ipar = build_params(cfg)
        n = int(args.photons * factor)
        if args.backend == "numba":
            run_other, run_this = numba_runner(other, par, ipar, n), numba_runner(this, par,
                                                                                  ipar, n)
        else:
            run_other, run_this = opencl_runners(
                args.other / "scatterlib" / "kernels" / "transport.cl", par, ipar, n)
        run_other(), run_this()  # compile, warm up
        rates: dict[str, list[float]] = {"other": [], "this": []}
        for r in range(args.rounds):
            results = {}
            order = [("other", run_other), ("this", run_this)]
            for side, run in (order if r % 2 == 0 else order[::-1]):
                c0 = time.process_time()
                results[side] = run()
                rates[side].append(results[side][0] / (time.process_time() - c0) / 1e6)
            (e1, t1, s1), (e2, t2, s2) = results["other"], results["this"]
            if not (e1 == e2 and t1.tobytes() == t2.tobytes() and s1.tobytes() == s2.tobytes()):
                print(f"ab_tracer: case {ci}: the two trees give different results",
                      file=sys.stderr)
                return 1
        o, t = rates["other"], rates["this"]
        ratios = [b / a for a, b in zip(o, t)]
        print(f"{ci} {scene:6s} {est:12s} {wt:8s} other best {max(o):6.2f} median "
              f"{statistics.median(o):6.2f} | this best {max(t):6.2f} median "
              f"{statistics.median(t):6.2f} | this/other median paired "
              f"{statistics.median(ratios):5.3f} [{min(ratios):.3f}, {max(ratios):.3f}], "
              f"ratio of bests {max(t) / max(o):5.3f}; bitwise equal", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
