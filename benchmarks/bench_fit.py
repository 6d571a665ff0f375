"""Benchmark of the lobe fits on the default pencil grid (15 x 40 bins, 36 x 36 directions).

    python benchmarks/bench_fit.py [SIM.h5] [--jobs N] [--mcmc-bins 100] [--profile]

Without SIM.h5 a g = 0.9, albedo 0.5 pencil simulation (1e6 photons) is traced
first. Prints the wall time of least squares for both models (fixed and free
axis) over every bin, and of emcee for ``--mcmc-bins`` bins and both models;
``--profile`` adds a cProfile summary of a serial run on a sub-grid.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import tempfile
import time

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("sim", nargs="?")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--mcmc-bins", type=int, default=100)
    ap.add_argument("--profile", action="store_true")
    a = ap.parse_args()
    from scatterlib.cli import main as cli
    from scatterlib.lobes import pipeline as P
    from scatterlib.lobes.fitfile import fit_key

    sim_path = a.sim
    if sim_path is None:
        sim_path = os.path.join(tempfile.mkdtemp(), "pencil.h5")
        cli(["simulate", "--scene", "pencil", "--g", "0.9", "--albedo", "0.5", "--photons", "1e6", "--seed", "1",
             "-o", sim_path, "--quiet"])
    sim = P.read_simulation(sim_path)
    print(f"grid {sim.radiance.shape}, jobs {a.jobs}, cpus {os.cpu_count()}")
    for variants in (("fixed",), ("fixed", "free")):
        st = P.FitSettings(variants=variants, mcmc="none", jobs=a.jobs)
        t0 = time.perf_counter()
        maps = P.fit_all(sim, st, progress=False)
        dt = time.perf_counter() - t0
        n = int(maps.bins.fitted.sum())
        print(f"LSQ  sg+de {'+'.join(variants):10s}: {dt:6.1f} s for {n} fitted bins "
              f"({dt / max(n, 1) * 1e3 * a.jobs:.0f} ms per bin per core)  [target < 30 s]")
    nr, nz = sim.radiance.shape[:2]
    fitted = np.argwhere(maps.bins.fitted > 0)
    pick = fitted[np.linspace(0, len(fitted) - 1, min(a.mcmc_bins, len(fitted))).astype(int)]
    for variants in (("fixed",), ("free",)):
        st = P.FitSettings(variants=variants, mcmc="list", mcmc_bins=tuple(map(tuple, pick)), jobs=a.jobs,
                           mcmc_variants=variants)
        sub = P.SimData(**{**sim.__dict__})
        t0 = time.perf_counter()
        m = P.fit_all(sub, st, progress=False)
        dt = time.perf_counter() - t0
        fits = {fit_key(*mv): mm for mv, mm in m.fits.items()}
        conv = {k: int(np.sum(mm.mcmc_converged == 1)) for k, mm in fits.items()}
        steps = {k: float(np.mean(mm.mcmc_steps[m.mcmc_selected])) for k, mm in fits.items()}
        print(f"MCMC sg+de {variants[0]:10s}: {dt:6.1f} s for {len(pick)} bins (incl. LSQ of all bins); "
              f"converged {conv}; mean steps {steps}  [target < 180 s]")
    if a.profile:
        st = P.FitSettings(mcmc="list", mcmc_bins=((5, 20),), jobs=1)
        P._init_worker(sim.theta_edges, sim.phi_edges, st)
        tasks = [(i, j, sim.radiance[i, j], sim.radiance_err[i, j], sim.irradiance_at(i, j), (i, j) == (5, 20))
                 for i in range(0, nr, 3) for j in range(0, nz, 4)]
        pr = cProfile.Profile()
        pr.enable()
        for t in tasks:
            P.fit_bin(t)
        pr.disable()
        pstats.Stats(pr, stream=sys.stdout).sort_stats("tottime").print_stats(15)


if __name__ == "__main__":
    main()
