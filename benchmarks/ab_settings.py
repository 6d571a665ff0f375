"""Paired speed comparison of this tree's tracer under two settings, in one process.

    python benchmarks/ab_settings.py --a orders=false --b orders=true
                                     [--backend numba|opencl] [--rounds R] [--photons N]
                                     [--cases 0,1,...]

The cost of an optional tally (the scattering-order tallies, say): for each case of
benchmarks/bench_tracer.py, two backends are built, one with the settings of ``--a`` and one
with those of ``--b`` (``KEY=VALUE`` as for ``scatterlib simulate --set``, repeatable), and
their calls alternate on the same photons (order swapped every round), so both sides see the
same load. Prints collisions per CPU-second of the process (best and median of R rounds;
numba on one thread, PoCL with however many threads it starts: set POCL_MAX_PTHREAD_COUNT=1
for a quieter measurement) and the median of the paired ratios b/a with their range. Each
round also checks that what both sides tally (the first four spatial rows: fluence,
irradiance, uncollided; the radiance of all scattered light; the scalars; the collisions) is
bitwise the same: a setting that only adds tallies must not change the totals.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

# run as a script: benchmarks/ is on sys.path
from bench_tracer import add_case_options, chosen_cases
from paired import Disagree, best_median, ratios, run_paired, spread
from scatterlib.config import apply_assignment, make_config, parse_assignment
from scatterlib.kernel_params import build_params, n_radiance
from scatterlib.rng import run_key
from scatterlib.simulate import batch_layout

TOTAL_ROWS = 4  # T_FLUENCE, T_IRR1, T_IRR2, T_UNCOLLIDED


def runner(backend, settings, case, photons):
    """A call tracing ``photons`` photons in 4 batches; returns (events, totals, scalars)."""
    scene, g, albedo, est, wt, _ = case
    values = dict(scene=scene, g=g, albedo=albedo, estimator=est, weighting=wt,
                  photons=photons, seed=7, backend=backend, batches=4)
    for item in settings:
        apply_assignment(values, *parse_assignment(item))
    cfg = make_config(values)
    par, ipar = build_params(cfg)
    if backend == "numba":
        from scatterlib.tracer_numba import NumbaBackend

        be = NumbaBackend(par, ipar, threads=1)
    else:
        from scatterlib.tracer_opencl import OpenCLBackend

        be = OpenCLBackend(par, ipar)
    starts, counts = batch_layout(cfg.photons, cfg.batches)
    key = np.uint64(run_key(cfg.seed, cfg.chunk))
    n_rad = n_radiance(ipar)

    def run(_round=None):
        events, totals, scalars = 0, [], []
        for tal, rad, sc, ev in be.run(key, starts, counts):
            events += ev
            totals += [tal[:TOTAL_ROWS].ravel().copy(), rad[:n_rad].copy()]
            scalars.append(np.asarray(sc).copy())
        return events, np.concatenate(totals), np.stack(scalars)
    return run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--a", action="append", default=[], metavar="KEY=VALUE",
                    help="settings of side a (repeatable)")
    ap.add_argument("--b", action="append", default=[], metavar="KEY=VALUE",
                    help="settings of side b (repeatable)")
    ap.add_argument("--backend", choices=("numba", "opencl"), default="numba")
    add_case_options(ap, rounds=10, photons=4000)
    args = ap.parse_args(argv)
    print(f"# {args.backend}: a = {' '.join(args.a) or 'defaults'}, b = "
          f"{' '.join(args.b) or 'defaults'}; collisions per CPU-second (M), "
          f"{args.rounds} rounds")
    for ci, case, n in chosen_cases(args):
        run_a = runner(args.backend, args.a, case, n)
        run_b = runner(args.backend, args.b, case, n)
        run_a(), run_b()  # compile, warm up

        def check(r, results):
            (e1, t1, s1), (e2, t2, s2) = results["a"], results["b"]
            if not (e1 == e2 and t1.tobytes() == t2.tobytes() and s1.shape == s2.shape):
                raise Disagree("the totals differ between a and b")
            common = min(s1.shape[-1], s2.shape[-1])
            if s1[..., :common].tobytes() != s2[..., :common].tobytes():
                raise Disagree("the scalars differ between a and b")

        try:
            rates, _ = run_paired({"a": run_a, "b": run_b}, args.rounds, check=check)
        except Disagree as exc:
            print(f"ab_settings: case {ci}: {exc}", file=sys.stderr)
            return 1
        a, b = rates["a"], rates["b"]
        scene, _, _, est, wt, _ = case
        print(f"{ci} {scene:6s} {est:12s} {wt:8s} a {best_median(a)} | b {best_median(b)} | "
              f"b/a median paired {spread(ratios(a, b), width=5)}; totals bitwise equal",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
