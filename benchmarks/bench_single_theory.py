"""Timing of the once-scattered theory (scatterlib.theory.single) on the default grids.

    python benchmarks/bench_single_theory.py [--g 0.9] [--albedo 0.5] [--repeat 3]

Pencil: rho 0-1.5 in 15 bins, z -1..3 in 40 bins, theta 36 bins, phi 36 bins (centred on 0);
point: r 0-10 in 50 shells. Prints the best of --repeat wall times of each call, and the
relative change of the singular cells under refinement of the quadrature.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def best(fun, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fun()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--g", type=float, default=0.9)
    ap.add_argument("--albedo", type=float, default=0.5)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    from scatterlib import theory as th

    re, ze = np.linspace(0, 1.5, 16), np.linspace(-1, 3, 41)
    te = np.linspace(0, np.pi, 37)
    dphi = 2 * np.pi / 36
    pe = np.linspace(-dphi / 2, 2 * np.pi - dphi / 2, 37)
    r_edges = np.linspace(0, 10, 51)
    alb, g, rep = a.albedo, a.g, a.repeat
    rho_pts = np.linspace(0.01, 1.5, 100)[:, None]
    z_pts = np.linspace(-1, 3, 100)[None, :]
    cases = [
        ("fluence_single_pencil_bins (15 x 40)", lambda: th.fluence_single_pencil_bins(re, ze, alb, g)),
        ("irradiance_single_pencil_bins (15 x 40)", lambda: th.irradiance_single_pencil_bins(re, ze, alb, g)),
        ("fluence_single_pencil_theta_bins (15 x 40 x 36)",
         lambda: th.fluence_single_pencil_theta_bins(re, ze, te, alb, g)),
        ("radiance_single_pencil_bins (15 x 40 x 36 x 36)",
         lambda: th.radiance_single_pencil_bins(re, ze, te, pe, alb, g)),
        ("fluence_single_pencil, 1e4 points", lambda: th.fluence_single_pencil(rho_pts, z_pts, alb, g)),
        ("fluence_single_point_bins (50 shells)", lambda: th.fluence_single_point_bins(r_edges, alb, g)),
        ("irradiance_single_point_bins (50 shells)", lambda: th.irradiance_single_point_bins(r_edges, alb, g)),
        ("fluence_single_point, 100 points", lambda: th.fluence_single_point(np.linspace(0.01, 10, 100), alb, g)),
    ]
    print(f"albedo {alb}, g {g}, best of {rep}")
    for name, fun in cases:
        t, _ = best(fun, rep)
        print(f"  {name:52s} {t:8.3f} s")
    f16 = th.fluence_single_pencil_bins(re[:2], ze[9:12], alb, g)
    f32 = th.fluence_single_pencil_bins(re[:2], ze[9:12], alb, g, n=32)
    print(f"  singular cells (rho < 0.1, z -0.1..0.2): max |n=16 / n=32 - 1| = {np.max(np.abs(f16 / f32 - 1)):.1e}")


if __name__ == "__main__":
    main()
