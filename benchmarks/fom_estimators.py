"""Figure of merit of the fluence estimators on the point scene, paired in one process.

    python benchmarks/fom_estimators.py [--photons N] [--repeat R] [--backends numba,opencl]
                                        [--g G] [--albedo A] [--threads T]

For each backend, traces the point scene (default g = 0, albedo 0.9, the convergence
study's reference problem) with the collision and the track-length estimator at the same
photon count, R times with seeds 1..R, the two estimators alternating. For every run it
computes, as the convergence study does (scatterlib.studies.convergence.relative_errors), the
RMS over the shells of the relative standard error against the exact shell-averaged fluence,
and the figure of merit FOM = 1 / (rms_err^2 t) with t the CPU time of the process (all its
threads; a loaded machine disturbs it less than the wall clock) and with t the wall-clock
trace time. It prints each run, then per backend the median FOM of each estimator with its
range and the median of the paired ratios track-length / collision (run r of one estimator
against run r of the other): above 1 the track-length estimator reaches a given accuracy
sooner. The first line names the scatterlib tree measured (PYTHONPATH selects another).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

# run as a script: benchmarks/ is on sys.path
from paired import ratios, run_paired, spread
from scatterlib.config import make_config
from scatterlib.simulate import run_simulation
from scatterlib.studies.convergence import relative_errors

ESTIMATORS = ("collision", "track-length")


def one_run(backend, estimator, photons, seed, g, albedo, threads):
    """(rms_dev, rms_err, cpu seconds, trace seconds) of one point-scene run."""
    cfg = make_config(scene="point", g=g, albedo=albedo, photons=photons, seed=seed,
                      backend=backend, estimator=estimator, weighting="implicit",
                      threads=threads)
    c0 = time.process_time()
    res = run_simulation(cfg)
    cpu = time.process_time() - c0
    dev, err = relative_errors(res)
    return (float(np.sqrt(np.mean(dev ** 2))), float(np.sqrt(np.mean(err ** 2))), cpu,
            float(res.attrs["trace_seconds"]))


def fom(res, _cpu_s, _wall_s) -> tuple[float, float]:
    """(FOM with the CPU time, with the trace time) of a ``one_run`` result: the times it
    measured itself (the simulation only), not the caller's."""
    _, err, cpu, wall = res
    return 1.0 / (err ** 2 * cpu), 1.0 / (err ** 2 * wall)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--photons", type=float, default=1e5)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--backends", default="numba,opencl")
    ap.add_argument("--g", type=float, default=0.0)
    ap.add_argument("--albedo", type=float, default=0.9)
    ap.add_argument("--threads", type=int, default=0, help="numba threads (0: all)")
    args = ap.parse_args(argv)
    import scatterlib

    photons = int(args.photons)
    print(f"# scatterlib {scatterlib.__version__} from {scatterlib.__file__}")
    print(f"# point scene g={args.g} albedo={args.albedo}, {photons} photons, implicit "
          f"capture, {args.repeat} repeats; FOM = 1/(rms_err^2 t)")
    print(f"{'backend':7s} {'estimator':12s} {'seed':>4s} {'rms_dev':>9s} {'rms_err':>9s} "
          f"{'cpu_s':>7s} {'trace_s':>7s} {'FOM_cpu':>9s} {'FOM_wall':>9s}")
    for backend in args.backends.split(","):
        one_run(backend, "collision", 1000, 99, args.g, args.albedo, args.threads)  # warm up
        one_run(backend, "track-length", 1000, 99, args.g, args.albedo, args.threads)
        runs = {est: (lambda r, est=est: one_run(backend, est, photons, r + 1, args.g,
                                                 args.albedo, args.threads))
                for est in ESTIMATORS}

        def show(r, est, res, fom_cpu, fom_wall):
            dev, err, cpu, wall = res
            print(f"{backend:7s} {est:12s} {r + 1:4d} {dev:9.2e} {err:9.2e} {cpu:7.2f} "
                  f"{wall:7.2f} {fom_cpu:9.3g} {fom_wall:9.3g}", flush=True)

        cpu_fom, wall_fom = run_paired(runs, args.repeat, rate=fom, each=show)
        for clock, f in (("cpu", cpu_fom), ("wall", wall_fom)):
            c, t = f["collision"], f["track-length"]
            print(f"# {backend} FOM ({clock}): collision median {spread(c, '.3g')}, "
                  f"track-length median {spread(t, '.3g')}; track/collision "
                  f"median paired {spread(ratios(c, t), '.2f')}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
