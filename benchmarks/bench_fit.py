"""Benchmark of the lobe fits on the default pencil grid (15 x 40 bins, 36 x 36 directions).

    python benchmarks/bench_fit.py [SIM.h5] [--jobs N] [--mcmc-bins 100] [--sweep-point] [--profile]
                                   [--skip-lsq] [--models sg,de] [--de-coords anchor|native]
                                   [--anchor-quantile Q] [--light total|multiple]

Without SIM.h5 a g = 0.9, albedo 0.5 pencil simulation (1e6 photons, with the order tallies) is
traced first. ``--light`` picks the light fitted: ``total`` (all scattered light, the default, as
in the benchmark's earlier numbers) or ``multiple`` (the once-scattered ridge left out, what the
sweep fits by default; needs a SIM.h5 traced with ``--set order_split=4``).
Prints

* LSQ: the wall time of least squares for both models (fixed axis, then fixed and free axis)
  over every bin;
* MCMC: emcee in ``--mcmc-bins`` bins spread over the fitted ones, both models and both
  variants in one run: wall time and CPU time (this process and its workers) of the whole
  run and of the same bins without emcee (the difference is emcee's), and per (model,
  variant) the converged chains, the autocorrelation time tau (median and 90th percentile of
  each chain's largest tau over its parameters) and the mean chain length;
* ``--sweep-point``: CPU seconds of emcee at one sweep point, i.e. ``scatterlib fit``'s
  default MCMC bins (every 3rd rho and 4th z bin plus the figure bins), both models and
  variants, minus the same fit without emcee;
* ``--profile``: a cProfile summary of a serial run on a sub-grid.

``--models`` restricts the MCMC part to some models; ``--de-coords`` and ``--anchor-quantile``
set the DE sampling coordinates (docs/lobes.md, "MCMC"; trees before them do not know these).

Only the pipeline's API is used, so the same script times an older tree too
(``PYTHONPATH=OLD_TREE python benchmarks/bench_fit.py``; the imported path is printed).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import resource
import sys
import tempfile
import time

import numpy as np


def cpu_seconds() -> float:
    """CPU time of this process and of its finished (joined) worker processes."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def timed(fn, *args):
    w0, c0 = time.perf_counter(), cpu_seconds()
    out = fn(*args)
    return out, time.perf_counter() - w0, cpu_seconds() - c0


def sub_simulation(P, sim, bins):
    """The bins ``bins`` of ``sim`` as a (len(bins), 1) grid (so only they are fitted)."""
    ii, jj = bins[:, 0], bins[:, 1]
    irr = None if sim.irradiance is None else sim.irradiance[ii, jj][:, None]
    return P.SimData(sim.radiance[ii, jj][:, None], sim.radiance_err[ii, jj][:, None], sim.rho[ii], sim.z[:1],
                     sim.rho_edges, sim.z_edges[:2], sim.theta_edges, sim.phi_edges, irr, sim.attrs, sim.path)


def run_bins(P, sim, settings, extra=()):
    """BinResults of every bin of ``sim`` (MCMC where ``settings`` and ``extra`` say)."""
    sel = P.mcmc_mask(sim.radiance.shape[:2], settings, extra)
    return P._run_tasks(sim, settings, P._bin_tasks(sim, sel), lambda n: None)


def chain_table(results, models, variants):
    rows = []
    for model in models:
        for variant in variants:
            chains = [r.fits[model, variant].mcmc for r in results
                      if (model, variant) in r.fits and r.fits[model, variant].mcmc is not None]
            if not chains:
                continue
            tau = np.array([np.max(c.tau) for c in chains])  # NaN for a failed chain
            conv = sum(bool(c.converged) for c in chains)
            steps = np.mean([c.steps for c in chains])
            secs = [getattr(c, "seconds", np.nan) for c in chains]
            failed = int(np.count_nonzero(~np.isfinite(tau)))
            cpu = f"{np.mean(secs):.2f} s" if np.all(np.isfinite(secs)) else "n/a"
            rows.append(f"  {model}_{variant:5s}: converged {conv:3d}/{len(chains)}, tau median {np.nanmedian(tau):6.1f} "
                        f"p90 {np.nanpercentile(tau, 90):6.1f} max {np.nanmax(tau):7.1f}, mean steps {steps:6.0f}, "
                        f"CPU per chain {cpu}" + (f", {failed} failed" if failed else ""))
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("sim", nargs="?")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--mcmc-bins", type=int, default=100)
    ap.add_argument("--sweep-point", action="store_true")
    ap.add_argument("--skip-lsq", action="store_true", help="no full-grid LSQ timing")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--models", default="sg,de", help="models of the MCMC part, comma-separated")
    ap.add_argument("--de-coords", help="DE sampling coordinates (anchor or native)")
    ap.add_argument("--anchor-quantile", type=float, help="2h = this Fisher-weighted quantile of s")
    ap.add_argument("--light", default="total", help="light fitted: total or multiple")
    a = ap.parse_args()
    import scatterlib
    from scatterlib.cli import main as cli
    from scatterlib.lobes import pipeline as P

    print(f"scatterlib from {os.path.dirname(scatterlib.__file__)}")
    sim_path = a.sim
    if sim_path is None:
        sim_path = os.path.join(tempfile.mkdtemp(), "pencil.h5")
        cli(["simulate", "--scene", "pencil", "--g", "0.9", "--albedo", "0.5", "--photons", "1e6", "--seed", "1",
             "--set", "order_split=4", "-o", sim_path, "--quiet"])
    sim = P.read_simulation(sim_path, light=a.light)
    print(f"light {a.light}, grid {sim.radiance.shape}, jobs {a.jobs}, cpus {os.cpu_count()}, load {os.getloadavg()[0]:.1f}")
    variants = ("fixed", "free")
    models = tuple(a.models.split(","))
    mc_kw = {k: v for k, v in (("de_coords", a.de_coords), ("anchor_quantile", a.anchor_quantile)) if v is not None}
    mc_settings = P.MC.McmcSettings(**mc_kw)
    if not a.skip_lsq:
        for vs in (("fixed",), variants):
            st = P.FitSettings(variants=vs, mcmc="none", jobs=a.jobs)
            maps, dt, cpu = timed(P.fit_all, sim, st, (), False)
            n = int(maps.bins.fitted.sum())
            print(f"LSQ  sg+de {'+'.join(vs):11s}: {dt:6.1f} s wall, {cpu:6.1f} s CPU for {n} fitted bins "
                  f"({cpu / max(n, 1) * 1e3:.0f} ms CPU per bin)")
    # the MCMC bins: spread evenly over the bins with enough signal
    st = P.FitSettings(models=("sg",), variants=("fixed",), mcmc="none", jobs=a.jobs)
    fitted = np.argwhere(P.fit_all(sim, st, progress=False).bins.fitted > 0)
    pick = fitted[np.linspace(0, len(fitted) - 1, min(a.mcmc_bins, len(fitted))).astype(int)]
    sub = sub_simulation(P, sim, pick)
    base = P.FitSettings(models=models, variants=variants, mcmc="none", jobs=a.jobs)
    _, w0, c0 = timed(run_bins, P, sub, base)
    full = P.FitSettings(models=models, variants=variants, mcmc="all", jobs=a.jobs, mcmc_variants=variants,
                         mcmc_settings=mc_settings)
    results, w1, c1 = timed(run_bins, P, sub, full)
    print(f"MCMC {'+'.join(models)} fixed+free {mc_kw or ''}, {len(pick)} bins: {w1:6.1f} s wall, {c1:6.1f} s CPU; without emcee "
          f"{w0:5.1f} s wall, {c0:5.1f} s CPU; emcee {w1 - w0:6.1f} s wall, {c1 - c0:6.1f} s CPU")
    print("\n".join(chain_table(results, models, variants)))
    if a.sweep_point:
        from scatterlib.lobes.figures import figure_bins

        extra = figure_bins(sim.rho, sim.z).all_bins()
        st0 = P.FitSettings(mcmc="none", jobs=a.jobs)
        st1 = P.FitSettings(jobs=a.jobs)
        _, w0, c0 = timed(run_bins, P, sim, st0)
        res, w1, c1 = timed(run_bins, P, sim, st1, extra)
        n = int(P.mcmc_mask(sim.radiance.shape[:2], st1, extra).sum())
        print(f"sweep point (default MCMC bins: {n}, 4 chains each): fit {w1:6.1f} s wall, {c1:6.1f} s CPU; "
              f"without emcee {w0:5.1f} s wall, {c0:5.1f} s CPU; emcee {c1 - c0:6.1f} CPU s")
        print("\n".join(chain_table(res, models, variants)))
    if a.profile:
        nr, nz = sim.radiance.shape[:2]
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
