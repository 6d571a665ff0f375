"""Bias of the least-squares lobe fits: mean pulls on synthetic lobes with known parameters.

    python benchmarks/bench_pulls.py [--draws 200] [--peaks 1e4,1e5,1e6] [--weights model,data]

For a sharp and a broad lobe of each model (axis fixed at its true direction, 18 x 18
direction grid, 3 x 3 sub-samples) and each peak count, ``--draws`` independent noisy
tallies (:func:`scatterlib.lobes.synthetic.batch_noise`: weighted counts in 32 batches, the
tracer's batch-means errors) are fitted from the master's report's starting estimate with
each weighting, and the table shows, per parameter, the mean pull (x_fit - x_true)/sigma_lsq
and (in brackets) the standard deviation of the pulls. The mean of N unit-normal pulls has
the standard error 1/sqrt(N) (0.07 for 200 draws).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from scatterlib.lobes import data as D
from scatterlib.lobes import estimate as E
from scatterlib.lobes import forward as F
from scatterlib.lobes import lsq
from scatterlib.lobes import synthetic as S

GRID = D.AngularGrid.uniform(18, 18, 3)
# (name, model, true unscaled parameters, axis); the lobes of docs/lobes.md's bias table
CASES = [
    ("SG sharp (lambda 60)", "sg", [np.log(20.0), np.log(60.0)], 0.4),
    ("SG broad (lambda 1.5)", "sg", [np.log(2.0), np.log(1.5)], -1.0),
    ("DE sharp (kappa 15, gamma 1)", "de", [np.log(20.0), 15.0, 1.0], 0.4),
    ("DE broad (kappa 2, gamma -0.5)", "de", [np.log(2.0), 2.0, -0.5], -1.0),
]


def pulls(model, x, tp, peak, weights, draws, seed, order_slope=S.ORDER_SLOPE):
    """(draws, P) pulls of the fixed-axis fit and the number of fits with a status bit."""
    spec = F.ModelSpec(model, "fixed")
    rng = np.random.default_rng(seed)
    Lt = S.true_radiance(spec, x, GRID, tp)
    out, flagged = [], 0
    for _ in range(draws):
        L, err = S.batch_noise(Lt, GRID, rng, peak_counts=peak, order_slope=order_slope)
        data = D.prepare(L, err, GRID)
        _, x0 = E.start(spec, data, GRID)
        r = lsq.fit(spec, data, GRID, x0, theta_p=tp, weights=weights)
        flagged += r.status != 0
        xf = r.x.copy()
        xf[0] += np.log(data.scale)
        out.append((xf - np.array(x)) / r.err)
    return np.array(out), flagged


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--peaks", default="1e4,1e5,1e6")
    ap.add_argument("--weights", default="model,data")
    ap.add_argument("--order-slope", type=float, default=S.ORDER_SLOPE,
                    help="spread of the count weights (synthetic.batch_noise; 0: equal weights)")
    ap.add_argument("--cases", default="0,1,2,3", help="indices into CASES")
    a = ap.parse_args()
    peaks = [float(p) for p in a.peaks.split(",")]
    weights = a.weights.split(",")
    print(f"{a.draws} draws per cell; mean pull [sd of the pulls]; standard error of a mean "
          f"{1 / np.sqrt(a.draws):.2f}")
    for name, model, x, tp in [CASES[int(k)] for k in a.cases.split(",")]:
        names = F.ModelSpec(model, "fixed").param_names
        for w in weights:
            cells = []
            t0 = time.perf_counter()
            for k, peak in enumerate(peaks):
                p, flagged = pulls(model, x, tp, peak, w, a.draws, seed=[7, k, CASES.index((name, model, x, tp))],
                                      order_slope=a.order_slope)
                cells.append(f"{peak:.0e}: " + ", ".join(f"{n} {m:+.2f} [{s:.2f}]" for n, m, s in
                                                          zip(names, p.mean(axis=0), p.std(axis=0, ddof=1)))
                             + (f" ({flagged} flagged)" if flagged else ""))
            print(f"{name:31s} {w:5s} | " + " | ".join(cells) + f"   ({time.perf_counter() - t0:.0f} s)",
                  flush=True)


if __name__ == "__main__":
    main()
