"""Least squares and emcee on synthetic lobes with known parameters.

Statistical tolerances (fixed seeds, so each test is deterministic; the
false-alarm rates say how often a *correct* implementation would fail for a
random seed):

* Pulls (x_fit - x_true)/sigma_lsq over N = 60 independent draws per case at
  1e6 peak counts, model-based weights: |mean| < 0.5 for sharp and broad lobes
  (the mean of 60 unit normals has sd 0.13: a 3.9 sigma bound, false alarm
  < 1e-4 per parameter for an unbiased fit; the remaining bias measured by
  benchmarks/bench_pulls.py with 150 draws is <= 0.16 sigma, which leaves 2.6
  sd, false alarm < 5e-3 per parameter) and 0.7 < sd < 1.35 (sd of the
  sample sd is 0.09; the band is 3.3 sigma each side plus a 5 % allowance for
  the bias of batch-mean errors; false alarm < 1e-3). With ~20 parameter
  checks the suite's false-alarm rate is < 5 %. Before the model-based
  weights sharp lobes needed |mean| < 0.8 (Neyman bias, docs/lobes.md).
* emcee against least squares in the Gaussian regime: posterior half-widths
  equal the LSQ errors (bound derived in the test's docstring; false alarm
  < 3e-3 for the five parameters).
* The DE shape prior where the data leave the lobe's bend open: the posterior's
  upper tail in eta stays within the prior's (deterministic, fixed seeds; the
  docstring says why the bounds hold).
"""

import numpy as np
import pytest

from scatterlib.lobes import data as D
from scatterlib.lobes import estimate as E
from scatterlib.lobes import flags as FL
from scatterlib.lobes import forward as F
from scatterlib.lobes import lsq, mcmc
from scatterlib.lobes import models as M
from scatterlib.lobes import pipeline as P
from scatterlib.lobes import synthetic as S

GRID = D.AngularGrid.uniform(18, 18, 3)

# (model, variant, true unscaled parameters, fixed axis)
PULL_CASES = [
    ("sg", "fixed", [np.log(20.0), np.log(60.0)], 0.4, "sharp"),
    ("sg", "fixed", [np.log(2.0), np.log(1.5)], -1.0, "broad"),
    ("sg", "free", [np.log(20.0), np.log(60.0), 0.4], None, "sharp"),
    ("sg", "free", [np.log(2.0), np.log(1.5), 2.0], None, "broad"),
    ("de", "fixed", [np.log(20.0), 15.0, 1.0], 0.4, "sharp"),
    ("de", "fixed", [np.log(2.0), 2.0, -0.5], -1.0, "broad"),
    ("de", "free", [np.log(20.0), 15.0, 1.0, 0.4], None, "sharp"),
    ("de", "free", [np.log(2.0), 2.0, -0.5, 2.0], None, "broad"),
]


def _fit_synthetic(spec, x, tp, rng, peak_counts=1e4, grid=GRID):  # noqa: D103
    Lt = S.true_radiance(spec, x, grid, tp)
    L, err = S.batch_noise(Lt, grid, rng, peak_counts=peak_counts)
    data = D.prepare(L, err, grid)
    tp0, x0 = E.start(spec, data, grid)
    if spec.variant == "free":
        x0[-1] = tp0
    return data, lsq.fit(spec, data, grid, x0, theta_p=tp if spec.variant == "fixed" else None)


@pytest.mark.parametrize("case", PULL_CASES, ids=lambda c: f"{c[0]}_{c[1]}_{c[4]}")
def test_lsq_pulls(case):
    model, variant, x, tp, kind = case
    spec = F.ModelSpec(model, variant)
    rng = np.random.default_rng(1000 + PULL_CASES.index(case))
    peak, bias_tol = 1e6, 0.5
    pulls, chi2r = [], []
    for _ in range(60):
        data, r = _fit_synthetic(spec, x, tp, rng, peak_counts=peak)
        assert r.status & ~(FL.UNRESOLVED) == 0, FL.describe(r.status)
        xf = r.x.copy()
        xf[0] += np.log(data.scale)
        pulls.append((xf - np.array(x)) / r.err)
        chi2r.append(r.chi2_red)
    pulls = np.array(pulls)
    assert np.all(np.abs(pulls.mean(axis=0)) < bias_tol), pulls.mean(axis=0)
    sd = pulls.std(axis=0, ddof=1)
    assert np.all((sd > 0.7) & (sd < 1.35)), sd
    # the correct model fits: reduced chi^2 near 1 (bins with counts, Pearson's with the model
    # variances; 150-320 bins with counts, so one chi2_red has sd <= 0.12 and the median of 60
    # <= 0.02: the band is >= 10 sd from 1 on each side, it catches wrong weights, not noise)
    assert 0.8 < np.median(chi2r) < 1.25


def test_starting_estimates_start_close():
    """The master's report's starting estimates land near the truth for lobes of their own
    model (no noise)."""
    grid = D.AngularGrid.uniform(36, 36, 3)
    spec = F.ModelSpec("sg", "free")
    Lt = S.true_radiance(spec, [np.log(5.0), np.log(20.0), 0.6], grid)
    data = D.fold_known_sigma(Lt, 1e-3 * Lt.max() + 1e-2 * Lt, grid)
    tp, x = E.sg_start(data, grid)
    assert tp == pytest.approx(0.6, abs=0.02)
    assert np.exp(x[1]) == pytest.approx(20.0, rel=0.3)
    spec = F.ModelSpec("de", "free")
    Lt = S.true_radiance(spec, [np.log(5.0), 6.0, 0.8, -0.6], grid)
    data = D.fold_known_sigma(Lt, 1e-3 * Lt.max() + 1e-2 * Lt, grid)
    tp, x, seed = E.de_start(data, grid)
    assert abs(tp + 0.6) <= np.pi / 36 + 1e-9  # the peak bin's direction
    assert x[1] == pytest.approx(6.0, rel=0.35) and x[2] == pytest.approx(0.8, abs=0.6)
    assert np.all(np.isfinite(seed))


COVER_GRID = D.AngularGrid.uniform(12, 12, 2)


@pytest.mark.parametrize(
    "model,x", [("sg", [np.log(10.0), np.log(8.0)]), ("de", [np.log(10.0), 4.0, 0.7])], ids=["sg", "de"]
)
def test_mcmc_half_widths_match_lsq_errors(model, x):
    """In the Gaussian regime (known Gaussian errors, 1e5 peak counts: the likelihood is
    quadratic over the posterior and the Jeffreys prior is flat across it) the posterior's
    half-width (p84 - p16)/2 equals the least-squares error sqrt(C_ii).

    Bound: a chain of N_eff >= 48 walkers (50 tau per walker, 2 tau discarded) gives a
    half-width with sd 0.96/sqrt(N_eff) of the true one (sample quantiles of a normal, the
    two quantiles' correlation 0.19): <= 0.055 for the 8-10 walkers here. The mean ratio
    over 12 draws has sd <= 0.016 (0.023 if tau was underestimated 2x); we accept
    |mean - 1| < 0.08 (5 sd, 3.5 at the pessimistic sd: false alarm < 5e-4 per parameter,
    < 3e-3 for the five) and every single ratio within 0.7-1.3 (5.5 sd each). A 20 %
    error-bar bias fails the mean by 2.5x its bound.
    """
    spec = F.ModelSpec(model, "fixed")
    tp = 0.5
    rng = np.random.default_rng(77 if model == "sg" else 78)
    Lt = S.true_radiance(spec, x, COVER_GRID, tp)
    settings = mcmc.McmcSettings(n_tau=50)
    ratios = []
    for k in range(12):
        L, sig = S.gaussian_noise(Lt, COVER_GRID, rng, peak_counts=1e5)
        data = D.fold_known_sigma(L, sig, COVER_GRID)
        xt = np.array(x)
        xt[0] -= np.log(data.scale)
        r = lsq.fit(spec, data, COVER_GRID, xt, theta_p=tp)
        assert r.status == 0, FL.describe(r.status)
        res = mcmc.run(spec, data, COVER_GRID, r, seed=[5, k], settings=settings)
        assert res.converged and res.status == 0
        assert 0.15 < res.acceptance < 0.8
        assert res.steps >= 50 * np.max(res.tau)
        ratios.append(0.5 * (res.p84 - res.p16) / r.err)
    ratios = np.array(ratios)
    assert np.all(np.abs(ratios.mean(axis=0) - 1) < 0.08), ratios.mean(axis=0)
    assert np.all((ratios > 0.7) & (ratios < 1.3)), ratios


def test_de_shape_prior_bounds_the_ridge_the_data_leave_open():
    """A narrow DE lobe seen through a handful of counts (12 x 12 grid, 5 peak counts, true
    kappa 12, gamma 0: eta = 0): the data fix the lobe's fall near the axis but not its bend, so
    without a shape prior the likelihood stays flat along a ridge of growing gamma (a flat top
    with a cliff) out to gamma's bound of 50, eta = gamma / (kappa + 1/sqrt 2) >> 1, and the
    chains wander along it. With the default prior, N(eta; 0, 3^2), the posterior's upper tail
    is the prior's at most: the 95th percentile of eta below 6 (the prior alone: 4.9; where the
    likelihood falls off, less; here at most 2.6), and every chain converges. Four draws, fixed
    seeds, both settings on the same data: without the prior the 95th percentile of eta reaches
    18 and 21 in two of the draws, whose gamma samples go up to 48 (the bound is 50); the check
    asks for > 10."""
    spec = F.ModelSpec("de", "fixed")
    grid = D.AngularGrid.uniform(12, 12, 3)
    x, tp = np.array([np.log(10.0), 12.0, 0.0]), 0.5
    Lt = S.true_radiance(spec, x, grid, tp, n_sub=12)
    p95 = {0.0: [], 3.0: []}
    for seed in range(4):
        L, sig = S.gaussian_noise(Lt, grid, np.random.default_rng(seed), peak_counts=5)
        data = D.fold_known_sigma(L, sig, grid)
        xt = x.copy()
        xt[0] -= np.log(data.scale)
        r = lsq.fit(spec, data, grid, xt, theta_p=tp)
        for scale in p95:
            res = mcmc.run(spec, data, grid, r, seed=[seed], settings=mcmc.McmcSettings(de_shape_scale=scale),
                           keep_samples=True)
            p95[scale].append(np.percentile(M.de_shape(res.samples[:, 1], res.samples[:, 2]), 95))
            if scale > 0:
                assert res.converged, seed
    assert max(p95[3.0]) < 6.0, p95
    assert max(p95[0.0]) > 10.0, p95


STIFF = [
    ("sharp_1e4", "sg", [np.log(50.0), np.log(1e4), 0.3], 1e4),
    ("isotropic", "sg", [np.log(1.0), np.log(1e-3), 0.0], 1e4),
    ("backward", "de", [np.log(3.0), 6.0, 0.5, np.pi], 1e4),
    ("backward_near_pi", "sg", [np.log(3.0), np.log(20.0), -np.pi + 0.02], 1e4),
    ("few_counts", "de", [np.log(3.0), 6.0, 0.5, 1.0], 8.0),
    ("near_isotropic_de", "de", [np.log(1.0), 0.02, 0.1, 0.5], 1e4),
]


@pytest.mark.parametrize("case", STIFF, ids=lambda c: c[0])
def test_stiff_cases_finite_and_flagged(case):
    name, model, x, peak = case
    grid = D.AngularGrid.uniform(18, 18, 3)
    rng = np.random.default_rng(9)
    Lt = S.true_radiance(F.ModelSpec(model, "free"), x, grid)
    L, err = S.batch_noise(Lt, grid, rng, peak_counts=peak)
    st = P.FitSettings(jobs=1, mcmc_settings=mcmc.McmcSettings(max_steps=600))
    P._init_worker(grid.theta_edges, grid.phi_edges, st)
    out = P.fit_bin((0, 0, L, err, None, True))
    bins, starts, fits = P.assemble([out], (1, 1), st)
    if not out.enough:
        # too few bins with counts: flagged, parameters NaN (not fitted with garbage)
        assert name in ("few_counts", "sharp_1e4")
        for model, variant, param in (("sg", "fixed", "log_mu"), ("de", "free", "kappa")):
            assert fits[model, variant].status[0, 0] & FL.NO_SIGNAL
            assert np.isnan(fits[model, variant].param(param)[0, 0])
        if name == "sharp_1e4":  # forced fit anyway: finite, and flagged
            data = D.prepare(L, err, grid)
            for variant in ("fixed", "free"):
                spec = F.ModelSpec("sg", variant)
                tp0, x0 = E.start(spec, data, grid)
                r = lsq.fit(spec, data, grid, x0, theta_p=tp0)
                assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.cov)) and np.isfinite(r.chi2)
                assert r.status & (FL.UNRESOLVED | FL.AT_BOUND | FL.LSQ_FAILED | FL.DEGENERATE)
        return
    # every map of a fitted bin is finite (MCMC values are checked below)
    for arr in (bins.n_nonzero, bins.snr, bins.log_peak, bins.fitted):
        assert np.all(np.isfinite(arr))
    for start in starts.values():
        for n, arr in start.values.items():
            assert np.all(np.isfinite(arr)), (start.model, n)
    for m in fits.values():
        for stat in ("value", "err"):
            for p, arr in m.stats[stat].items():
                assert np.all(np.isfinite(arr)), (m.model, m.variant, p, stat)
        for q in ("chi2", "dof", "chi2_red", "chi2_zero", "width", "nfev", "status", "mcmc_steps",
                  "mcmc_converged"):
            assert np.all(np.isfinite(m.quantity(q))), (m.model, m.variant, q)
        assert np.all(np.isfinite(m.cov))
    for key, fit in out.fits.items():
        r, mc = fit.lsq, fit.mcmc
        assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.cov)) and np.isfinite(r.chi2)
        assert mc is not None
        vals = np.concatenate([mc.median, mc.p16, mc.p84, mc.tau])
        assert np.all(np.isfinite(vals)) or mc.status & FL.MCMC_FAILED, key
        assert -np.pi < r.theta_p <= np.pi
    if name == "isotropic":
        assert out.fits["sg", "fixed"].lsq.status & (FL.AT_BOUND | FL.DEGENERATE)
    if name.startswith("backward"):
        tp = out.fits[model, "free"].lsq.theta_p
        assert abs(np.angle(np.exp(1j * (tp - x[-1])))) < 0.05


def test_zero_bins_excluded_policy():
    spec = F.ModelSpec("sg", "fixed")
    rng = np.random.default_rng(3)
    Lt = S.true_radiance(spec, [np.log(20.0), np.log(60.0)], GRID, 0.4)
    L, err = S.batch_noise(Lt, GRID, rng, peak_counts=1e4)
    for policy in D.ZERO_POLICIES:
        data = D.prepare(L, err, GRID, policy)
        assert np.all(data.sigma[data.used] > 0) and np.all(np.isfinite(data.d))
        r = lsq.fit(spec, data, GRID, [0.0, np.log(30.0)], theta_p=0.4)
        assert np.exp(r.x[1]) == pytest.approx(60.0, rel=0.1)
    empty = D.prepare(np.zeros_like(L), np.zeros_like(L), GRID)
    assert empty.n_nonzero == 0 and np.all(np.isfinite(empty.sigma))


def test_log_residuals_option():
    spec = F.ModelSpec("de", "fixed")
    rng = np.random.default_rng(5)
    data, r_lin = _fit_synthetic(spec, [np.log(20.0), 15.0, 1.0], 0.4, rng)
    r_log = lsq.fit(spec, data, GRID, r_lin.x, theta_p=0.4, residuals="log")
    assert np.all(np.abs(r_log.x - r_lin.x) < 5 * r_lin.err)
    # with fixed weights (the file's errors) the reported chi^2 is the linear objective, which
    # linear least squares minimises (with model-based weights each fit's chi^2 has its own weights)
    d_lin = lsq.fit(spec, data, GRID, r_lin.x, theta_p=0.4, weights="data")
    d_log = lsq.fit(spec, data, GRID, r_lin.x, theta_p=0.4, residuals="log", weights="data")
    assert d_log.chi2 >= d_lin.chi2 * 0.999


def _optimal_under_own_weights(spec, r, grid):
    """How far (in LSQ errors) one more solve under the result's own weights moves it."""
    geom = F.Geometry(grid, r.theta_p if spec.variant == "fixed" else None, mask=r.data.used)
    x2, _, failed = lsq._solve(spec, r.data, geom, r.x, "linear", 200)
    assert not failed
    return float(np.max(np.abs(x2 - r.x) / r.err))


def test_model_weights_end_at_an_optimum_of_their_own_weights():
    """The result's weights are the ones MCMC samples, so the result must be the optimum under
    them. Two lobes on different axes (sharp at 0.44 rad, broad at 0.82, as the multiply
    scattered light near a beam behaves) fitted by one free-axis SG: re-weighting jumps between
    the two lobes for ever (before: every fit ended > 1000 errors from the optimum of its own
    weights, flagged lsq_failed); the fit keeps the one-step estimate (flag one_step_weights),
    which is that optimum. A correct single lobe still settles (no flag). Deterministic (fixed
    seeds); the bound 0.05 errors is the solver's tolerance, not a statistical one."""
    grid = D.AngularGrid.uniform(36, 36, 2)
    spec = F.ModelSpec("sg", "free")
    one = F.ModelSpec("sg", "fixed")
    for seed in range(3):
        rng = np.random.default_rng(seed)
        L = (S.true_radiance(one, [0.0, np.log(300.0)], grid, 0.44)
             + S.true_radiance(one, [-2.5, np.log(35.0)], grid, 0.82))
        Ln, err = S.batch_noise(L, grid, rng, peak_counts=1e5)
        r = lsq.fit(spec, D.prepare(Ln, err, grid), grid, [-1.0, 4.0, 0.6])
        assert r.status & FL.ONE_STEP_WEIGHTS and not r.status & FL.LSQ_FAILED
        assert _optimal_under_own_weights(spec, r, grid) < 0.05
    for seed in range(3):
        data, r = _fit_synthetic(spec, [np.log(20.0), np.log(60.0), 0.4], None, np.random.default_rng(seed), 1e5)
        assert not r.status & (FL.ONE_STEP_WEIGHTS | FL.LSQ_FAILED)
        assert _optimal_under_own_weights(spec, r, GRID) < 0.05
