"""Collisions per second of each scene and backend, with the full tally on.

    python benchmarks/bench_tracer.py [--photons N] [--threads T] [--backends numba,opencl]
                                      [--repeat R] [--set KEY=VALUE ...]

Prints one line per (scene, backend, estimator, weighting): collisions per second of wall
time (best of R runs after a warm-up that compiles the kernels), the ratio to the first line,
and collisions per CPU-second of the process (all its threads, PoCL's included; best of R),
which a loaded machine disturbs much less than the wall-clock rate. Compare ratios measured
in the same run, or CPU rates of runs interleaved in time; the first line names the
scatterlib tree measured (set PYTHONPATH to another tree's root to measure that one).
"""

from __future__ import annotations

import argparse
import sys
import time

from scatterlib.config import apply_assignment, make_config, parse_assignment
from scatterlib.errors import ScatterlibError
from scatterlib.kernel_params import build_params
from scatterlib.simulate import run_simulation

CASES = [  # (scene, g, albedo, estimator, weighting, photon factor)
    ("pencil", 0.9, 0.99, "collision", "implicit", 1.0),
    ("pencil", 0.9, 0.99, "track-length", "implicit", 1.0),
    ("pencil", 0.9, 0.99, "collision", "analog", 4.0),
    ("point", 0.0, 0.9, "collision", "implicit", 10.0),
    ("point", 0.0, 0.9, "track-length", "implicit", 10.0),
]


def add_case_options(ap: argparse.ArgumentParser, rounds: int, photons: float) -> None:
    """The options of the paired A/B scripts (benchmarks/ab_*.py) that pick the CASES:
    --rounds, --photons (of the first case, the others scaled by their factor), --cases."""
    ap.add_argument("--rounds", type=int, default=rounds)
    ap.add_argument("--photons", type=float, default=photons,
                    help="photons of the pencil alpha=0.99 case (others scaled as in "
                         "bench_tracer)")
    ap.add_argument("--cases", default="all", help="comma list of case numbers, or all")


def chosen_cases(args):
    """(number, case, photons) of each case that ``args.cases`` ("all" or a comma list of
    numbers) picks, the photons ``args.photons`` times the case's factor."""
    chosen = range(len(CASES)) if args.cases == "all" else map(int, args.cases.split(","))
    for ci in chosen:
        yield ci, CASES[ci], int(args.photons * CASES[ci][5])


def case_params(case):
    """(par, ipar) kernel parameters of one of the CASES (seed 7)."""
    scene, g, albedo, est, wt, _ = case
    return build_params(make_config(scene=scene, g=g, albedo=albedo, estimator=est,
                                    weighting=wt, photons=1000, seed=7))


def rate(backend, scene, g, albedo, estimator, weighting, photons, threads, repeat,
         settings=()):
    """(collisions per wall second, per CPU-second, device), best of ``repeat`` runs;
    ``settings``: extra KEY=VALUE settings (as ``scatterlib simulate --set``)."""
    best = best_cpu = 0.0
    for _ in range(repeat):
        values = dict(scene=scene, g=g, albedo=albedo, photons=photons, seed=7,
                      backend=backend, estimator=estimator, weighting=weighting,
                      threads=threads, batches=32)
        for item in settings:
            apply_assignment(values, *parse_assignment(item))
        cfg = make_config(values)
        cpu0 = time.process_time()
        res = run_simulation(cfg)
        cpu = time.process_time() - cpu0
        best = max(best, res.attrs["events"] / res.attrs["trace_seconds"])
        best_cpu = max(best_cpu, res.attrs["events"] / max(cpu, 1e-9))
    return best, best_cpu, res.attrs.get("device", "")


def scene_settings(items, scene):
    """The KEY=VALUE items that apply to ``scene``: plain ones and SCENE:KEY=VALUE ones."""
    out = []
    for item in items:
        head, sep, rest = item.partition(":")
        if not sep or "=" in head:
            out.append(item)
        elif head == scene:
            out.append(rest)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--photons", type=float, default=1e5,
                    help="photons of the pencil alpha=0.99 case (others scaled)")
    ap.add_argument("--threads", type=int, default=0, help="numba threads (0: all)")
    ap.add_argument("--backends", default="numba,opencl")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cases", default="all", help="comma list of case numbers, or all")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="extra setting of every run, e.g. orders=false (repeatable; "
                         "SCENE:KEY=VALUE for one scene's runs)")
    args = ap.parse_args(argv)
    cases = CASES if args.cases == "all" else [CASES[int(i)] for i in args.cases.split(",")]
    ref = None
    import scatterlib

    print(f"# scatterlib {scatterlib.__version__} from {scatterlib.__file__}")
    print(f"{'backend':8s} {'scene':7s} {'g':>5s} {'albedo':>6s} {'estimator':13s} "
          f"{'weighting':9s} {'Mcoll/s':>8s} {'ratio':>6s} {'Mcoll/cpu-s':>11s}  device")
    for backend in args.backends.split(","):
        for scene, g, albedo, est, wt, fac in cases:
            photons = int(args.photons * fac)
            try:
                extra = scene_settings(args.set, scene)
                # warm-up: compiles / builds the kernel
                rate(backend, scene, g, albedo, est, wt, 1000, args.threads, 1, extra)
                r, r_cpu, dev = rate(backend, scene, g, albedo, est, wt, photons,
                                     args.threads, args.repeat, extra)
            except ScatterlibError as exc:
                print(f"{backend:8s} {scene:7s} skipped: {exc}")
                continue
            ref = ref or r
            print(f"{backend:8s} {scene:7s} {g:5.2f} {albedo:6.3f} {est:13s} {wt:9s} "
                  f"{r / 1e6:8.2f} {r / ref:6.2f} {r_cpu / 1e6:11.2f}  {dev}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
