"""Float64 accumulation at large photon counts: the albedo-0 pencil beam against its exact
bin averages (scatterlib.theory.pencil_uncollided_bin_average), e.g. at 1e9 photons:

    python benchmarks/check_precision.py --photons 1e9 [--backend numba]

Prints the chi-square of all rho-bin-0 fluence bins against the exact values, the largest
deviation in standard errors, and the absorbed fraction and <z> (exactly 1 and 1).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from scipy import stats

from scatterlib.config import make_config
from scatterlib.theory import pencil_uncollided_bin_average
from scatterlib.simulate import run_simulation


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--photons", type=float, default=1e8)
    ap.add_argument("--backend", default="numba")
    ap.add_argument("--batches", type=int, default=64)
    args = ap.parse_args(argv)
    cfg = make_config(scene="pencil", albedo=0.0, g=0.0, photons=int(args.photons), seed=2024,
                      backend=args.backend, batches=args.batches,
                      grid={"n_theta": 1, "n_phi": 1})
    res = run_simulation(cfg, progress=True)
    ax = res.axes
    exact = pencil_uncollided_bin_average(ax["rho"].edges, ax["z"].edges)
    fl = res.tallies["fluence"]
    m = exact > 0
    z = (fl.values[m] - exact[m]) / fl.errors[m]
    chi2 = float(np.sum(z ** 2))
    dof = int(m.sum())
    a = res.attrs
    print(f"photons {a['photons']:.3g}, backend {a['backend']}, {a['trace_seconds']:.1f} s")
    print(f"fluence, rho bin 0, {dof} z bins: chi2/dof = {chi2 / dof:.3f} "
          f"(p = {stats.chi2.sf(chi2, dof):.3f}), max |dev| = {np.abs(z).max():.2f} sigma, "
          f"median rel. error {np.median(fl.errors[m] / exact[m]):.2e}")
    print(f"other bins: max |fluence| = {np.abs(fl.values[~m]).max():.3g} (exact 0)")
    print(f"absorbed = {a['absorbed']!r} (exact 1), mean_z = {a['mean_z']:.8f} "
          f"± {a['mean_z_err']:.2e} (exact 1)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
