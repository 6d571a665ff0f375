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
import time

import numpy as np

from bench_tracer import CASES  # run as a script, benchmarks/ is on sys.path
from scatterlib.config import make_config
from scatterlib.kernel_params import build_params
from scatterlib.rng import run_key
from scatterlib.simulate import batch_layout


def runner(backend, photons: int, batches: int):
    """A call tracing ``photons`` photons in ``batches`` batches; returns (events, tallies)
    with the batches' tallies concatenated."""
    starts, counts = batch_layout(photons, batches)
    key = np.uint64(run_key(7, 0))

    def run():
        out = [(np.concatenate([t.ravel(), r.ravel()]), e)
               for t, r, _, e in backend.run(key, starts, counts)]
        return sum(o[1] for o in out), np.concatenate([o[0] for o in out])
    return run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--photons", type=float, default=20000,
                    help="photons of the pencil alpha=0.99 case (others scaled as in "
                         "bench_tracer)")
    ap.add_argument("--batches", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1, help="numba threads")
    ap.add_argument("--cases", default="all", help="comma list of case numbers, or all")
    args = ap.parse_args(argv)
    import numba

    from scatterlib.tracer_numba import NumbaBackend
    from scatterlib.tracer_opencl import OpenCLBackend

    numba.set_num_threads(args.threads)
    chosen = range(len(CASES)) if args.cases == "all" else map(int, args.cases.split(","))
    print(f"# numba ({args.threads} thread) vs opencl, {args.rounds} rounds, "
          f"{args.batches} batches; collisions per CPU-second (M)")
    for ci in chosen:
        scene, g, albedo, est, wt, factor = CASES[ci]
        cfg = make_config(scene=scene, g=g, albedo=albedo, estimator=est, weighting=wt,
                          photons=1000, seed=7)
        par, ipar = build_params(cfg)
        n = int(args.photons * factor)
        runs = {"numba": runner(NumbaBackend(par, ipar, threads=args.threads), n,
                                args.batches),
                "opencl": runner(OpenCLBackend(par, ipar), n, args.batches)}
        for run in runs.values():
            run()  # compile, warm up
        cpu: dict[str, list[float]] = {"numba": [], "opencl": []}
        wall: dict[str, list[float]] = {"numba": [], "opencl": []}
        for r in range(args.rounds):
            results = {}
            order = list(runs.items())
            for side, run in (order if r % 2 == 0 else order[::-1]):
                c0, w0 = time.process_time(), time.perf_counter()
                results[side] = run()
                cpu[side].append(results[side][0] / (time.process_time() - c0) / 1e6)
                wall[side].append(results[side][0] / (time.perf_counter() - w0) / 1e6)
            (e1, t1), (e2, t2) = results["numba"], results["opencl"]
            scale = np.abs(t1).max()
            if e1 != e2 or not np.allclose(t2, t1, rtol=1e-8, atol=1e-10 * scale):
                print(f"ab_backends: case {ci}: numba and opencl differ", file=sys.stderr)
                return 1
        a, b = cpu["numba"], cpu["opencl"]
        ratios = [y / x for x, y in zip(a, b)]
        wall_ratios = [y / x for x, y in zip(wall["numba"], wall["opencl"])]
        print(f"{ci} {scene:6s} {est:12s} {wt:8s} numba best {max(a):6.2f} median "
              f"{statistics.median(a):6.2f} | opencl best {max(b):6.2f} median "
              f"{statistics.median(b):6.2f} | opencl/numba median paired "
              f"{statistics.median(ratios):5.3f} [{min(ratios):.3f}, {max(ratios):.3f}]; "
              f"wall {statistics.median(wall_ratios):5.3f}; tallies agree", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
