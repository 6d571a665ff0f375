"""Weighted least squares of one lobe with ``scipy.optimize.least_squares``.

Residual space. The default (``linear``) is r_j = (m_j - L_j)/sigma_j over every
(folded) angular bin in use: this is the likelihood the Monte-Carlo errors
actually describe (batch means are close to Gaussian in linear space), it
handles zero-count bins through the noise floor, and its chi^2 is the honest
one. ``log`` fits r_j = (log m_j - log L_j) L_j/sigma_j over bins with counts
only: equivalent to linear for small relative errors, it weights the dim
"diffuse" tail of the lobe as strongly as the peak, but it is biased where a
bin holds few photons and cannot use zero bins. Either way the reported
chi^2 (and covariance) is the linear weighted one at the optimum found, with
the full (unfolded) number of degrees of freedom.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from . import flags as FL
from . import forward as F
from . import models as M
from .data import AngularGrid, LobeData, reweight
from .variance import fit_variance_model
from .estimate import wrap_angle

RESIDUAL_SPACES = ("linear", "log")
WEIGHTS = ("model", "data")  # model-based variances (IRLS) or the file's own errors
IRLS_TOL = 0.01  # re-weighting stops when no parameter moves by more than this many errors
IRLS_MAX_ITER = 10
IRLS_GROWTH = 3.0  # a re-weighting step over 3x the one before: not contracting (no fixed point)
COND_MAX = 1e10  # singular-value ratio beyond which a fit is flagged DEGENERATE


@dataclass
class FitResult:
    """Least-squares result of one (model, variant) in one spatial bin."""

    spec: F.ModelSpec
    x: np.ndarray  # parameters (scaled units; add log(scale) to the amplitude)
    cov: np.ndarray
    chi2: float  # sum over bins with counts, errors as given in the file
    dof: int  # bins with counts - parameters
    status: int
    nfev: int
    theta_p: float  # lobe axis used (fixed) or fitted (free), wrapped to (-pi, pi]
    width: float = np.nan  # angle (rad) at which log L drops by 1 from the axis
    chi2_zero: float = np.nan  # sum over zero-count bins of (model / noise floor)^2
    objective: float = np.nan  # the full (unfolded) linear chi^2 the optimiser saw (its weights)
    data: LobeData | None = None  # the bin's data with the weights of this result (MCMC samples it)
    iterations: int = 0  # re-weightings (model-based weights)

    @property
    def chi2_red(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else np.nan

    @property
    def err(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.cov), 0, None))


def clip_into(x, lo, hi, rel=1e-9):
    """Clip x strictly inside finite bounds (infinite bounds leave x alone); NaN -> 0."""
    x = np.where(np.isfinite(x), np.asarray(x, float), 0.0)
    finite = np.isfinite(lo) & np.isfinite(hi)
    pad = np.where(finite, rel * np.where(finite, hi - lo, 0.0), 0.0)
    return np.clip(x, np.where(finite, lo + pad, -np.inf), np.where(finite, hi - pad, np.inf))


def lobe_width(spec: F.ModelSpec, x) -> float:
    """Angle from the axis where log L has dropped by 1 (pi if it never does)."""
    if spec.model == "sg":
        lam = np.exp(x[1])
        t1 = 1.0 / lam
    else:
        kappa, gamma = x[1], x[2]
        if kappa <= 0:
            return float(np.pi)
        arg = 1.0 + gamma / kappa
        if arg <= 0:
            return float(np.pi)
        s1 = np.log(arg) / gamma if abs(gamma) > 1e-12 else 1.0 / kappa
        t1 = s1 * s1
    if not np.isfinite(t1) or t1 >= 2:
        return float(np.pi)
    return float(np.arccos(1.0 - t1))


def covariance_from_jacobian(J):
    """(J^T J)^-1 by SVD; near-null directions get a huge but finite variance."""
    _, sv, vt = np.linalg.svd(J, full_matrices=False)
    smax = sv[0] if sv.size and np.isfinite(sv[0]) and sv[0] > 0 else 1.0
    floor = smax / COND_MAX
    degenerate = bool(np.any(~np.isfinite(sv)) or np.any(sv < floor))
    svc = np.maximum(np.nan_to_num(sv, nan=0.0, posinf=smax), floor)
    cov = (vt.T / svc**2) @ vt
    return cov, degenerate


def chi2_linear(spec, x, data: LobeData, geom: F.Geometry):
    """Full (unfolded) linear weighted chi^2 of parameters x, and the weighted Jacobian."""
    d, sig = data.d[data.used], data.sigma[data.used]
    m, J = F.predict_one(spec, x, geom, jac=True)
    r = (m - d) / sig
    return float(r @ r) + data.chi2_const, J / sig[:, None]


def _solve(spec, data: LobeData, geom: F.Geometry, x0, residuals: str, max_nfev: int, wlog=None):
    """One ``least_squares`` run with the weights of ``data``: (x, nfev, failed)."""
    d, sig = data.d[data.used], data.sigma[data.used]
    lo, hi = spec.bounds
    last = [None, None, None]  # x, m, dm/dx: trf asks for the Jacobian at the x it just evaluated

    def model(x):
        if last[0] is None or not np.array_equal(x, last[0]):
            last[1], last[2] = F.predict_one(spec, x, geom, jac=True)
            last[0] = np.array(x, float)
        return last[1], last[2]

    if residuals == "log":
        pos = d > 0
        logd = np.log(np.where(pos, d, 1.0))
        wlog = np.where(pos, d / sig if wlog is None else wlog, 0.0)

        def fun(x):
            return (np.log(np.maximum(model(x)[0], 1e-300)) - logd) * wlog

        def jac(x):
            m, J = model(x)
            return J / np.maximum(m, 1e-300)[:, None] * wlog[:, None]
    else:

        def fun(x):
            return (model(x)[0] - d) / sig

        def jac(x):
            return model(x)[1] / sig[:, None]

    try:
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            res = least_squares(
                fun, x0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                ftol=1e-8, xtol=1e-8, gtol=1e-8,  # 1e-10 moves results < 0.1 sigma, costs 25 %
                max_nfev=max_nfev,
            )
        x, nfev, failed = res.x, int(res.nfev), res.status <= 0 or not np.all(np.isfinite(res.x))
    except (ValueError, np.linalg.LinAlgError, FloatingPointError):
        x, nfev, failed = np.array(x0, float), 0, True
    if not np.all(np.isfinite(x)):
        x = np.array(x0, float)
    return x, nfev, bool(failed)


def model_weighted(spec, x, data: LobeData, grid: AngularGrid, theta_p=None) -> LobeData:
    """``data`` re-weighted with the model-based variances of parameters x
    (:mod:`scatterlib.lobes.variance`: the law fitted to the file's variances against m(x))."""
    geom = F.Geometry(grid, theta_p if spec.variant == "fixed" else None)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        m = grid.unfold(F.predict_one(spec, x, geom))
    m = np.where(np.isfinite(m), m, 0.0)
    law = fit_variance_model(m, data.err, grid.solid_angle, data.use, data.count_weight)
    return reweight(data, grid, law(m, grid.solid_angle))


def fit(
    spec: F.ModelSpec,
    data: LobeData,
    grid: AngularGrid,
    x0,
    theta_p: float | None = None,
    residuals: str = "linear",
    max_nfev: int = 200,
    weights: str = "model",
) -> FitResult:
    """Least-squares fit of one bin. ``theta_p`` is the fixed axis (fixed variant).

    ``weights="model"`` (default): iteratively re-weighted least squares with the
    model-based variances of :mod:`scatterlib.lobes.variance`, starting from a
    fit with the file's errors and re-weighting at the current parameters until no
    parameter moves by more than ``IRLS_TOL`` of its error (at most ``IRLS_MAX_ITER``
    re-weightings). Where the iteration reaches no fixed point (a two-cycle, a step over
    ``IRLS_GROWTH`` times the one before, or ``IRLS_MAX_ITER`` re-weightings) the one-step estimate is kept and
    flagged ``one_step_weights``. ``weights="data"``: the
    file's own errors (Neyman's chi^2; biased for sharp lobes, docs/lobes.md). Data with
    known errors (:func:`scatterlib.lobes.data.fold_known_sigma`) keep them either way.
    The returned ``FitResult.data`` holds the weights of the result (what MCMC samples).
    """
    if residuals not in RESIDUAL_SPACES:
        raise ValueError(f"residuals must be one of {RESIDUAL_SPACES}")
    if weights not in WEIGHTS:
        raise ValueError(f"weights must be one of {WEIGHTS}")
    if spec.variant == "fixed" and theta_p is None:
        raise ValueError("the fixed variant needs theta_p")
    tp_fixed = theta_p if spec.variant == "fixed" else None
    geom = F.Geometry(grid, tp_fixed, mask=data.used)
    lo, hi = spec.bounds
    x0 = clip_into(x0, lo, hi)
    status = 0
    x, nfev, failed = _solve(spec, data, geom, x0, residuals, max_nfev)
    iterations = 0
    if weights == "model" and not data.sigma_known and not failed:
        settled, one_step, x_before, step_before = False, None, None, np.inf
        for iterations in range(1, IRLS_MAX_ITER + 1):
            # re-weight at x; x_new is the optimum under those weights
            wdata = model_weighted(spec, x, data, grid, tp_fixed)
            wlog = None
            if residuals == "log":
                wlog = F.predict_one(spec, x, geom) / wdata.sigma[wdata.used]
            x_new, n, failed = _solve(spec, wdata, geom, x, residuals, max_nfev, wlog)
            nfev += n
            if failed:
                break
            if one_step is None:
                one_step = (x_new, wdata)
            # settled: x is (to IRLS_TOL) the optimum under its own weights, the fixed point
            with np.errstate(over="ignore", under="ignore", invalid="ignore"):
                _, Jw = chi2_linear(spec, x_new, wdata, geom)
            err = np.sqrt(np.clip(np.diag(covariance_from_jacobian(np.nan_to_num(Jw))[0]), 0, None))
            step = float(np.max(np.abs(x_new - x) / np.where(err > 0, err, np.inf)))
            settled = step <= IRLS_TOL
            # a two-cycle: back (within a tenth of the jump) to where it was two re-weightings ago
            cycle = x_before is not None and bool(
                np.linalg.norm(x_new - x_before) < 0.1 * np.linalg.norm(x_new - x))
            # not a contraction: the re-weighting moved x (in errors) several times further than the
            # one before, so it is not approaching a fixed point (a converging one shrinks)
            growing = step >= IRLS_GROWTH * step_before
            x_before, x, step_before = x, x_new, step
            if settled or cycle or growing:
                break
        if settled or one_step is None:
            data = model_weighted(spec, x, data, grid, tp_fixed)
        else:
            # No fixed point reached: where no single lobe describes the light (near the beam),
            # the iteration can jump for ever between two far-apart optima, each optimal under
            # the other's weights. Keep the one-step estimate instead: the optimum under the
            # variances of the first fit's model, a proper weighted least squares whose weights
            # still do not depend on a bin's own fluctuation (MCMC samples the same weights).
            x, data = one_step
            failed = False
            status |= FL.ONE_STEP_WEIGHTS
    if failed:
        status |= FL.LSQ_FAILED
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        chi2, Jw = chi2_linear(spec, x, data, geom)
    if not (np.isfinite(chi2) and np.all(np.isfinite(Jw))):
        status |= FL.LSQ_FAILED
        chi2 = float(np.nan_to_num(chi2, nan=1e300, posinf=1e300))
        Jw = np.nan_to_num(Jw, nan=0.0, posinf=0.0, neginf=0.0)
    cov, degenerate = covariance_from_jacobian(Jw)
    if degenerate:
        status |= FL.DEGENERATE
    # at a bound: within 1e-5 of it, relative to the bound's size (at least 1). Not relative to
    # the range: kappa's [0, 1e5] would make every kappa < 1 (broad lobes) "at a bound".
    with np.errstate(invalid="ignore"):
        near_lo = np.isfinite(lo) & (x - lo < 1e-5 * np.maximum(1.0, np.abs(lo)))
        near_hi = np.isfinite(hi) & (hi - x < 1e-5 * np.maximum(1.0, np.abs(hi)))
    if np.any(near_lo | near_hi):
        status |= FL.AT_BOUND
    if spec.variant == "free":
        x = x.copy()
        x[-1] = float(wrap_angle(x[-1]))
        tp = float(x[-1])
    else:
        tp = float(theta_p)
    width = lobe_width(spec, x)
    if width < 0.5 * grid.min_dtheta / grid.n_sub:
        status |= FL.UNRESOLVED
    if spec.model == "de":
        if abs(x[2]) < 1e-6 or not np.all(np.isfinite(M.de_seed_from_internal(*x[:3]))):
            status |= FL.SEED_PARAMS_UNDEFINED
    chi2r, dof, chi2z = report_chi2(spec, x, data, grid, tp)
    return FitResult(spec, x, cov, chi2r, dof, status, nfev, tp, width, chi2_zero=chi2z, objective=chi2,
                     data=data, iterations=iterations)


def report_chi2(spec, x, data: LobeData, grid: AngularGrid, theta_p=None):
    """The reported goodness of fit of parameters x, on the unfolded grid.

    Returns (chi2, dof, chi2_zero): chi2 = sum over bins with counts of
    ((m - L)/sigma)^2, sigma the weights of the fit: the model-based sigma where ``data`` was
    re-weighted (Pearson's chi^2 of the quasi-likelihood), else the file's errors (a bin
    that caught one light count has a tiny error and can add thousands there);
    dof = (bins with counts) - (parameters);
    chi2_zero = sum over zero-count bins of (m/floor)^2 (0 when zero bins are excluded).
    Zero bins are left out of chi2 because their floor-sigma contributions are
    ~0 for a correct model and would drag chi2/dof below 1.
    """
    geom = F.Geometry(grid, theta_p if spec.variant == "fixed" else None)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        m = grid.unfold(F.predict_one(spec, x, geom))
        has = data.err > 0
        sig = data.err if data.model_sigma is None else data.model_sigma
        r = np.where(has, (m - data.L) / np.where(has, sig, 1.0), 0.0)
        fl = data.floor > 0
        rz = np.where(fl, m / np.where(fl, data.floor, 1.0), 0.0)
        chi2 = float(np.sum(r * r))
        chi2z = float(np.sum(rz * rz))
    chi2 = float(np.nan_to_num(chi2, nan=1e300, posinf=1e300))
    chi2z = float(np.nan_to_num(chi2z, nan=1e300, posinf=1e300))
    return chi2, int(np.count_nonzero(has)) - spec.n_params, chi2z
