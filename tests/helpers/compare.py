"""Bin-by-bin comparison of two independent runs' tallies (tests/statistical/test_balance.py,
tests/statistical/test_opencl_chi2.py), without dropping the bins where only one run has signal.

Bins with signal (a non-zero value) in both runs enter the chi-square of the difference,
sum (v1 - v2)^2 / (e1^2 + e2^2), whose reference distribution is dof * F(dof, nb - 1) for
batch-means errors with nb - 1 dof (the callers pick the quantiles). Dropping the bins where
only one run has signal, as these tests once did, lets a backend that never scores some bins
(a phi bin skipped, a rho ring lost) pass. Such a bin must instead be one the empty run could
plausibly have missed:

    |v| - 4 e  <=  LAMBDA u_empty,

v, e the value and error of the run with signal, u_empty what one collision of weight 1 adds to
that bin in the empty run (tests/helpers/geometry.score_unit: every score is at most u). Rationale: if
the true mean exceeded LAMBDA u, the empty run expected more than LAMBDA = 10 scoring
collisions there, and none happened with probability about e^-10 = 4.5e-5 (Poisson; exact
where a photon scores a bin at most once, which is the case in the sparse bins this concerns);
that the true mean lies below v - 4 e has probability 3.2e-5 (normal). So a one-sided bin
alarms with probability below 8e-5 whatever the two estimators (analog and implicit capture
reach sparse bins with very different weights, so a rule on |v| / e alone, fine for identical
estimators, alarms there). A skipped bin in a populated region holds hundreds of units.
Bins where a run has signal but zero error (every batch the same) fail.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ONE_SIDED_Z = 4.0
LAMBDA = 10.0
# e^-LAMBDA + P(normal > 4): the false-alarm bound per one-sided bin
ONE_SIDED_FALSE_ALARM = 8e-5


@dataclass
class Comparison:
    chi2: float             # over the bins with signal in both runs
    dof: int                # number of those bins
    one_sided: int          # bins with signal in one run only
    worst_excess: float     # largest (|v| - 4 e) / u_empty among them (-inf if none)
    zero_error: int         # bins with signal but zero error in a run (must be 0)

    def one_sided_ok(self) -> bool:
        return self.zero_error == 0 and self.worst_excess <= LAMBDA

    def describe(self) -> str:
        return (f"chi2 {self.chi2:.1f} over {self.dof} bins; {self.one_sided} bins with signal "
                f"in one run only, largest (|v| - 4 sigma) {self.worst_excess:.3g} units of one "
                f"score in the empty run (limit {LAMBDA:g}); {self.zero_error} bins with signal "
                "and zero error")


def compare(t1, t2, unit1, unit2) -> Comparison:
    """Compare tallies (``values``, ``errors``) of two independent runs; ``unit1``, ``unit2``:
    per bin, what one score of weight 1 adds in each run (tests/helpers/geometry.score_unit)."""
    v1, e1, v2, e2 = t1.values, t1.errors, t2.values, t2.errors
    u1, u2 = np.broadcast_to(unit1, v1.shape), np.broadcast_to(unit2, v2.shape)
    s1, s2 = v1 != 0, v2 != 0
    both = s1 & s2
    zero_error = int(np.count_nonzero((s1 & (e1 <= 0)) | (s2 & (e2 <= 0))))
    ok = both & (e1 > 0) & (e2 > 0)
    chi2 = float(np.sum((v1[ok] - v2[ok]) ** 2 / (e1[ok] ** 2 + e2[ok] ** 2)))
    only = s1 ^ s2
    v = np.where(s1, v1, v2)[only]
    e = np.where(s1, e1, e2)[only]
    u_empty = np.where(s1, u2, u1)[only]
    excess = (np.abs(v) - ONE_SIDED_Z * e) / u_empty
    return Comparison(chi2, int(ok.sum()), int(only.sum()),
                      float(excess.max()) if excess.size else -np.inf, zero_error)


def compare_results(r1, r2, name: str) -> Comparison:
    """:func:`compare` of tally ``name`` of two results."""
    from tests.helpers.geometry import score_unit

    return compare(r1.tallies[name], r2.tallies[name], score_unit(r1, name), score_unit(r2, name))
