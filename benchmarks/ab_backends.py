"""Paired speed comparison of the numba and the OpenCL tracer of this tree, in one process.

    python benchmarks/ab_backends.py [--rounds R] [--photons N] [--batches B]
                                     [--cases 0,1,...] [--threads T]

For each case of benchmarks/bench_tracer.py both backends trace the same photons (the same
seed, ``B`` batches), their calls alternating (order swapped every round) so that both see
the same load of a shared machine. Prints collisions per CPU-second of the process (numba on
``T`` threads, default 1; PoCL with the threads it starts; best and median of R rounds), the
median of the paired ratios opencl/numba with their range, the same ratio of wall-clock
rates, and checks that the two give the same tallies (to 1e-8 of each tally's largest bin,
as tests/statistical/test_opencl.py does) and the same collisions.
"""

from __future__ import annotations

import argparse
import statistics
import sys

import numpy as np

# run as a script: benchmarks/ is on sys.path
from bench_tracer import add_case_options, case_params, chosen_cases
from paired import Disagree, best_median, ratios, run_paired, spread
from scatterlib.rng import run_key
from scatterlib.simulate import batch_layout


def runner(backend, photons: int, batches: int):
    """A call tracing ``photons`` photons in ``batches`` batches; returns (events, tallies)
    with the batches' tallies concatenated."""
    starts, counts = batch_layout(photons, batches)
    key = np.uint64(run_key(7, 0))

    def run(_round=None):
        out = [(np.concatenate([t.ravel(), r.ravel()]), e)
               for t, r, _, e in backend.run(key, starts, counts)]
        return sum(o[1] for o in out), np.concatenate([o[0] for o in out])
    return run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_case_options(ap, rounds=6, photons=20000)
    ap.add_argument("--batches", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1, help="numba threads")
    args = ap.parse_args(argv)
    import numba

    from scatterlib.tracer_numba import NumbaBackend
    from scatterlib.tracer_opencl import OpenCLBackend

    numba.set_num_threads(args.threads)
    print(f"# numba ({args.threads} thread) vs opencl, {args.rounds} rounds, "
          f"{args.batches} batches; collisions per CPU-second (M)")
    for ci, case, n in chosen_cases(args):
        scene, _, _, est, wt, _ = case
        par, ipar = case_params(case)
        runs = {"numba": runner(NumbaBackend(par, ipar, threads=args.threads), n,
                                args.batches),
                "opencl": runner(OpenCLBackend(par, ipar), n, args.batches)}
        for run in runs.values():
            run()  # compile, warm up

        def check(r, results):
            (e1, t1), (e2, t2) = results["numba"], results["opencl"]
            scale = np.abs(t1).max()
            if e1 != e2 or not np.allclose(t2, t1, rtol=1e-8, atol=1e-10 * scale):
                raise Disagree("numba and opencl differ")

        try:
            cpu, wall = run_paired(runs, args.rounds, check=check)
        except Disagree as exc:
            print(f"ab_backends: case {ci}: {exc}", file=sys.stderr)
            return 1
        a, b = cpu["numba"], cpu["opencl"]
        print(f"{ci} {scene:6s} {est:12s} {wt:8s} numba {best_median(a)} | opencl "
              f"{best_median(b)} | opencl/numba median paired "
              f"{spread(ratios(a, b), width=5)}; "
              f"wall {statistics.median(ratios(wall['numba'], wall['opencl'])):5.3f}; "
              "tallies agree", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
