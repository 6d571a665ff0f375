"""emcee posteriors of the lobe parameters, one spatial bin at a time.

Likelihood: the same Gaussian (linear-space, sigma-weighted) likelihood as the
least squares, on the mirror-folded data (exactly equivalent, see ``data``).
Priors (``prior``): Jeffreys' sqrt(det F) (default) or flat in the fitted parameters (log mu,
log lambda | log M, kappa, gamma), zero outside the bounds of :mod:`scatterlib.lobes.forward`,
flat on the circle for a free theta_p; for DE times the shape prior, a Gaussian of sd
``de_shape_scale`` in the lobe's bend eta = :func:`models.de_shape` (docs/lobes.md, "DE shape
prior"). The log-probability is vectorised over walkers (``vectorize=True``).

Sampled coordinates (:mod:`scatterlib.lobes.reparam`): SG in its fitted parameters; DE by
default in anchor coordinates u = (log L(0), log L(h), log L(2h) [, theta_p]), whose posterior
is much closer to Gaussian than that of (kappa, gamma) (``de_coords = "native"`` samples
(log M, kappa, gamma) directly). The log density in u adds log |det dx/du|, so the posterior
and both priors are those in the fitted parameters; the autocorrelation times, convergence
and thinning refer to the sampled coordinates, the quantiles to the fitted parameters.

Moves: an independence proposal (:class:`sampler.IndependenceMove`, share ``independence``),
the rest differential evolution (emcee's DEMove; not its snooker move, see ``McmcSettings.moves``).
Walkers start from N(u(x_lsq), J C_lsq J^T), J = du/dx (C_lsq with each direction capped at
a tenth of the allowed range), which is already close to the posterior; the independence
proposal, a Student t centred there, is refitted to the walkers after a pilot of ``pilot`` steps
and the pilot discarded (again, discarding the chain so far, where a chunk accepts fewer than
MIN_INDEPENDENCE_ACCEPTANCE of its proposals or the walkers spread wider than the t,
SPREAD_REFIT; such a refit makes it a defensive mixture of t's on a Gaussian mixture fitted to
the chain; after MAX_ADAPTATIONS refits the DE moves go on alone), so the chain kept is one
fixed Metropolis-Hastings kernel. Chains then grow in chunks
(MIN_CHUNK..``chunk`` steps, each to the length the last tau asks for) until they are at least
``n_tau`` integrated autocorrelation times long
and the estimate of tau has settled (relative change < ``tau_rtol``), or the
step budget runs out (flag MCMC_NOT_CONVERGED; a chain that cannot make it, see GIVE_UP_LENGTH,
stops early). Where the walkers find a much better
optimum than the least squares' (a local optimum, e.g. of a free DE axis), the chain restarts
there (``MAX_RESTARTS``, ``RESTART_GAIN``). The first 2 tau_max steps are discarded; quantiles (16, 50, 84 %) come from the rest, thinned by tau_min/2.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import emcee
import numpy as np

from . import flags as FL
from . import kernels
from . import forward as F
from . import models as M
from . import reparam as R
from . import sampler as SM
from .data import AngularGrid, LobeData
from .estimate import wrap_angle
from .lsq import FitResult

QUANTILES = (16.0, 50.0, 84.0)
PRIORS = ("jeffreys", "flat")
DE_COORDS = ("anchor", "native")  # DE sampled in anchor coordinates or in (log M, kappa, gamma)
# A chain restarts (at most MAX_RESTARTS times, in the first half of the step budget) around the
# best point its walkers found when that beats the log density at the least-squares optimum by
# more than RESTART_GAIN: the least squares ended in a local optimum. Inside one near-Gaussian
# mode no sample exceeds the mode's log density, and the mode of the sampled density lies within
# O(1) of the least-squares optimum's (prior and Jacobian vary by O(1) across the posterior), so
# 10 (a chi^2 better by 20) fires on distinct optima only; a needless restart costs one chunk.
MAX_RESTARTS = 3
RESTART_GAIN = 10.0
MIN_CHUNK = 20  # the shortest chunk between two estimates of tau
# A chunk whose independence proposals were accepted less often than this refits the proposal
# to that chunk and discards the chain so far, MAX_ADAPTATIONS times at most (the pilot's
# refit included); after that the DE moves go on alone
MIN_INDEPENDENCE_ACCEPTANCE = 0.1
MAX_ADAPTATIONS = 4
# ... and so does a chain whose walkers, since the proposal was fitted, spread wider than its t:
# the largest eigenvalue of C_t^-1 C_chain above SPREAD_REFIT (more than twice the t's sd in
# some direction). Such a chain found posterior mass the t misses (a curved ridge, a second
# mode) and can accept enough proposals not to trip the rule above while the DE moves explore
# that mass, slowly (tau growing chunk after chunk, seen in free-axis DE chains of narrow lobes)
SPREAD_REFIT = 4.0
# A refit after the pilot's makes the proposal a defensive mixture (IndependenceMove.set_mixture):
# t's on the components of a Gaussian mixture of up to MIXTURE_COMPONENTS fitted to the chain
# since the last fit (_mixture_fit), and DEFENSIVE_SHARE of a t fitted to the chain's mean and
# covariance. It follows a curved ridge or two modes where one t cannot
MIXTURE_COMPONENTS = 4
MIXTURE_POINTS = 1000  # the points the mixture is fitted to, at most (drawn from the chain)
DEFENSIVE_SHARE = 0.2
# A chain stops early, not converged, once it is GIVE_UP_LENGTH steps long and its tau asks for
# more than twice the length the rest of the step budget can give (estimates of tau from a
# chain of a few tau tend to be low, not high, so this stops only chains that cannot make it)
GIVE_UP_LENGTH = 1000


@dataclass
class McmcSettings:
    n_walkers: int = 0  # 0: 2 x n_params + 4, at least 8
    n_tau: float = 50.0
    tau_rtol: float = 0.2
    chunk: int = 100  # steps between two checks of tau (mean overshoot of the 50 tau: half a chunk)
    max_steps: int = 5000
    prior: str = "jeffreys"  # or "flat" (flat in the fitted parameters inside the bounds)
    de_shape_scale: float = 3.0  # sd of the DE shape prior's Gaussian in models.de_shape; 0 = none
    de_coords: str = "anchor"  # DE_COORDS
    anchor_quantile: float = R.ANCHOR_SPAN_QUANTILE  # 2h = this Fisher-weighted quantile of s
    independence: float = 0.7  # share of independence proposals (the rest: DE moves); 0 = none
    pilot: int = 30  # steps before the independence proposal is refitted to the walkers (0: never)

    def walkers(self, n_params: int) -> int:
        return self.n_walkers if self.n_walkers > 0 else max(8, 2 * n_params + 4)

    def moves(self, proposal=None):
        """emcee's moves: the independence proposal ``proposal`` (a
        :class:`sampler.IndependenceMove`) with weight ``independence``, the rest
        differential-evolution moves (tau ~ 3-4x shorter than the stretch move on near-Gaussian
        posteriors in 2-4 dimensions). Not emcee's DESnookerMove: in emcee 3.1.6 it does not
        leave its target invariant (its direction is not a unit vector and its Metropolis
        factor is halved; fixed upstream after that release, dfm/emcee pull request 531): on a
        skewed target it gave 16-84 % half-widths 6.5 % too narrow (docs/lobes.md)."""
        share = self.independence if proposal is not None else 0.0
        return ([(proposal, share)] if share > 0 else []) + [(emcee.moves.DEMove(), 1.0 - share)]


@dataclass
class McmcResult:
    """Posterior summary of one (model, variant) in one spatial bin (scaled units)."""

    median: np.ndarray
    p16: np.ndarray
    p84: np.ndarray
    tau: np.ndarray
    acceptance: float
    steps: int  # steps run in all (those before a restart included)
    converged: bool
    status: int
    derived: dict = field(default_factory=dict)  # derived parameter name -> (p16, median, p84)
    samples: np.ndarray | None = None  # thinned flat chain (kept only on request)
    error: str = ""  # why the chain failed (status MCMC_FAILED), else empty
    seconds: float = 0.0  # CPU time of the chain (this process)
    restarts: int = 0  # restarts at a better optimum than the least squares' (see MAX_RESTARTS)


def log_probability_factory(spec: F.ModelSpec, data: LobeData, geom: F.Geometry, prior: str = "jeffreys",
                            de_shape_scale: float = 0.0):
    """Vectorised log posterior: X (W, P) -> (W,): -chi^2/2 plus the log prior (``PRIORS``;
    for DE times the shape prior N(eta; 0, ``de_shape_scale``^2), eta = models.de_shape, where
    the scale is > 0), -inf outside the bounds."""
    if prior not in PRIORS:
        raise ValueError(f"prior must be one of {PRIORS}")
    if not de_shape_scale >= 0:
        raise ValueError("the DE shape prior's scale must be >= 0")
    d = np.ascontiguousarray(data.d[data.used])
    isig = np.ascontiguousarray(1.0 / data.sigma[data.used])
    lo, hi = spec.bounds
    is_de, free = spec.model == "de", spec.variant == "free"
    jeffreys = prior == "jeffreys"
    omega, w, tfix, sfix = geom.kernel_args(spec)

    def log_prob(X):
        X = np.atleast_2d(X)
        inside = np.all((X >= lo) & (X <= hi) & np.isfinite(X), axis=1)
        out = np.full(X.shape[0], -np.inf)
        if np.any(inside):
            Xi = np.ascontiguousarray(X[inside], dtype=float)
            n = Xi.shape[0]
            chi2, logprior = np.empty(n), np.empty(n)
            kernels.log_posterior_walkers(is_de, free, jeffreys, Xi, omega, w, tfix, sfix, d, isig, chi2, logprior)
            lp = -0.5 * chi2 + logprior
            if is_de and de_shape_scale > 0:
                lp -= 0.5 * (M.de_shape(Xi[:, 1], Xi[:, 2]) / de_shape_scale) ** 2
            out[inside] = np.where(np.isfinite(lp), lp, -np.inf)
        return out

    return log_prob


def sampling_coordinates(spec: F.ModelSpec, fit: FitResult, data: LobeData, grid: AngularGrid,
                         settings: McmcSettings):
    """The coordinates emcee walks in for this chain (:mod:`scatterlib.lobes.reparam`)."""
    if spec.model != "de" or settings.de_coords == "native":
        return R.Identity()
    geom = F.Geometry(grid, fit.theta_p, mask=data.used)  # the axis of the fit, also when free
    h = R.anchor_step(fit.x, geom, data.sigma[data.used], settings.anchor_quantile)
    return R.Anchors(h, spec.variant == "free")


def sampled_log_probability(log_prob_x, coords):
    """Log density in the sampled coordinates: log p(x(u)) + log |det dx/du|, U (W, P) -> (W,)."""
    if isinstance(coords, R.Identity):
        return log_prob_x

    def log_prob(U):
        X, logdet = coords.from_sampled(U)
        lp = log_prob_x(X) + logdet
        return np.where(np.isfinite(lp), lp, -np.inf)

    return log_prob


def _allowed_width(spec):
    """Width of each parameter's allowed range (2 pi for an unbounded angle)."""
    lo, hi = spec.bounds
    return np.where(np.isfinite(hi - lo), hi - lo, 2 * np.pi)


def _start_ball(spec, coords, x0, cov):
    """Location and covariance in the sampled coordinates of the Gaussian around the optimum
    x0 with covariance ``cov`` (the fitted parameters; each direction capped at a tenth of the
    allowed range, so a poorly determined parameter does not scatter the walkers across the
    bounds): (u0, J C J^T), J = du/dx."""
    lo, hi = spec.bounds
    width = _allowed_width(spec)
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    cap = 0.1 * width
    scale = np.where(np.isfinite(sd) & (sd > 0), np.minimum(sd, cap) / np.where(sd > 0, sd, 1), 1.0)
    C = cov * np.outer(scale, scale)
    C = np.where(np.isfinite(C), C, 0.0) + np.diag((1e-6 * width) ** 2)
    x0 = np.clip(x0, np.where(np.isfinite(lo), lo + 1e-9 * width, -np.inf), np.where(np.isfinite(hi), hi - 1e-9 * width, np.inf))
    Ju = coords.jacobian(x0)
    Cu = Ju @ C @ Ju.T
    # correlations capped at 1 - 1e-6: a (nearly) rank-deficient covariance would start the
    # walkers in a subspace, which emcee refuses (its linear-independence check)
    return coords.to_sampled(x0), Cu + 1e-6 * np.diag(np.diag(Cu))


def _initial_walkers(spec, coords, u0, C, n_walkers, rng, log_prob):
    """Walkers drawn from N(u0, C) where the sampled log density ``log_prob`` is finite,
    (n_walkers, P); the ball shrinks towards u0 where too few draws are."""
    width = _allowed_width(spec)
    try:
        Lc = np.linalg.cholesky(C)
    except np.linalg.LinAlgError:
        Lc = np.diag(np.sqrt(np.clip(np.diag(C), 0, None)))
    out = np.empty((n_walkers, u0.size))
    filled = 0
    for _ in range(50):
        trial = u0 + rng.standard_normal((n_walkers, u0.size)) @ Lc.T
        ok = np.isfinite(log_prob(trial))
        take = trial[ok][: n_walkers - filled]
        out[filled : filled + take.shape[0]] = take
        filled += take.shape[0]
        if filled == n_walkers:
            return out
        Lc = Lc * 0.3  # shrink the ball towards the optimum
    # last resort: a tiny ball (drawn in the fitted parameters)
    x0, _ = coords.from_sampled(u0[None])
    for k in range(filled, n_walkers):
        out[k] = coords.to_sampled(x0[0] + 1e-8 * width * rng.standard_normal(u0.size))
    return out


def _independence_proposal(spec, u0, C):
    """The independence move around (u0, C), or None where C is not positive definite."""
    try:
        return SM.IndependenceMove(u0, C, periodic=spec.periodic_index)
    except np.linalg.LinAlgError:
        return None


def _chain_points(chain, periodic, centre):
    """A chain (steps, W, P) as points (steps W, P), its angle unwrapped about ``centre``."""
    flat = chain.reshape(-1, chain.shape[-1]).copy()
    if periodic is not None:
        flat[:, periodic] = centre[periodic] + wrap_angle(flat[:, periodic] - centre[periodic])
    return flat


def _mixture_fit(points, rng, max_components=MIXTURE_COMPONENTS, max_points=MIXTURE_POINTS):
    """A Gaussian mixture fitted to ``points`` (N, P) for a mixture proposal: (means (K, P),
    covariances (K, P, P), weights (K,), mean, covariance of all points). scikit-learn's EM
    (``GaussianMixture``, full covariances, k-means++ starts) on at most ``max_points`` of the
    points drawn at random, with 1 .. ``max_components`` components, the number chosen by the
    Bayesian information criterion (Schwarz 1978); fitted in coordinates scaled to unit
    variance, so that its covariance floor ``reg_covar`` means the same in every one.

    Raises:
        numpy.linalg.LinAlgError: the points do not vary in some coordinate (no mixture to fit;
            the caller goes on without the independence proposal).
    """
    from sklearn.mixture import GaussianMixture

    mean, cov = points.mean(axis=0), np.atleast_2d(np.cov(points, rowvar=False))
    sd = np.sqrt(np.diag(cov))
    if not np.all(np.isfinite(sd) & (sd > 0)):
        raise np.linalg.LinAlgError("the chain does not vary in every coordinate")
    if points.shape[0] > max_points:
        points = points[rng.choice(points.shape[0], size=max_points, replace=False)]
    z = (points - mean) / sd
    best, best_bic = None, np.inf
    seed = int(rng.integers(2**31 - 1))
    for k in range(1, min(max_components, z.shape[0] // (4 * z.shape[1])) + 1):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # EM stopping at max_iter: still a usable proposal
            gm = GaussianMixture(k, covariance_type="full", reg_covar=1e-6, init_params="k-means++",
                                 random_state=seed).fit(z)
        bic = gm.bic(z)
        if bic < best_bic:
            best, best_bic = gm, bic
    if best is None:  # too few points for even one component's covariance: one t
        return mean[None], cov[None], np.ones(1), mean, cov
    return mean + best.means_ * sd, best.covariances_ * np.outer(sd, sd), best.weights_, mean, cov


def _periodic_quantiles(samples, centre):
    delta = wrap_angle(samples - centre)
    q = np.percentile(delta, QUANTILES) + centre
    med = float(wrap_angle(q[1]))
    return q[0] - q[1] + med, med, q[2] - q[1] + med


def run(
    spec: F.ModelSpec,
    data: LobeData,
    grid: AngularGrid,
    fit: FitResult,
    seed,
    settings: McmcSettings | None = None,
    keep_samples: bool = False,
) -> McmcResult:
    """Sample the posterior of one bin around the least-squares optimum ``fit``."""
    settings = settings or McmcSettings()
    t0 = time.process_time()
    data = fit.data if fit.data is not None else data  # the weights of the least squares
    P = spec.n_params
    nw = settings.walkers(P)
    rng = np.random.default_rng(seed)
    geom = F.Geometry(grid, fit.theta_p if spec.variant == "fixed" else None, mask=data.used)
    nan = np.full(P, np.nan)
    try:
        coords = sampling_coordinates(spec, fit, data, grid, settings)
        log_prob = sampled_log_probability(
            log_probability_factory(spec, data, geom, settings.prior, settings.de_shape_scale), coords)

        def begin(x0):
            """Walkers and a fresh independence proposal round x0 (the chain's start or restart):
            (u0, walkers, proposal, piloting)."""
            u0, C0 = _start_ball(spec, coords, x0, fit.cov)
            prop = _independence_proposal(spec, u0, C0) if settings.independence > 0 else None
            walkers = _initial_walkers(spec, coords, u0, C0, nw, rng, log_prob)
            return u0, walkers, prop, prop is not None and settings.pilot > 0

        def new_sampler(prop):
            s = SM.EnsembleSampler(nw, P, log_prob, vectorize=True, moves=settings.moves(prop))
            s._random = random  # one random stream through the pilot and the chain
            return s

        u0, state, proposal, piloting = begin(fit.x.copy())
        random = np.random.mtrand.RandomState(rng.integers(2**32 - 1))
        sampler = new_sampler(proposal)
        lp_ref = float(log_prob(u0[None])[0])
        steps, length, restarts = 0, 0, 0
        tau, tau_prev, converged = np.full(P, np.inf), None, False
        adaptations = 0
        while steps < settings.max_steps:
            if piloting:
                n = settings.pilot
            elif np.all(np.isfinite(tau)) and tau_prev is not None:
                # straight to the length the last tau asks for (chunks of MIN_CHUNK..chunk)
                n = int(np.clip(np.ceil(settings.n_tau * np.max(tau)) - length, MIN_CHUNK, settings.chunk))
            else:
                n = settings.chunk if proposal is None else MIN_CHUNK
            n = min(n, settings.max_steps - steps)
            if proposal is not None:
                proposal.reset_counts()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                # emcee's check that the walkers span every direction is for a chain's start:
                # a chain under way whose walkers bunched up goes on (the independence move
                # still proposes in every direction) instead of raising
                state = sampler.run_mcmc(state, n, progress=False, skip_initial_state_check=steps > 0)
            steps += n
            length += n
            lp = sampler.get_log_prob()
            best = np.unravel_index(np.argmax(lp), lp.shape)
            if (restarts < MAX_RESTARTS and steps <= settings.max_steps // 2
                    and lp[best] > (lp_ref if np.isfinite(lp_ref) else -np.inf) + RESTART_GAIN):
                # the walkers found a better optimum than the least squares': start again there
                x_best = coords.from_sampled(sampler.get_chain()[best][None])[0][0]
                lp_ref = float(lp[best])
                u0, state, proposal, piloting = begin(x_best)
                sampler = new_sampler(proposal)
                restarts += 1
                length, tau_prev, adaptations = 0, None, 0
                continue
            since = (None if proposal is None or piloting
                     else _chain_points(sampler.get_chain(), spec.periodic_index, u0))  # since the last fit
            if (proposal is not None and steps < settings.max_steps
                    and (piloting or not proposal.acceptance >= MIN_INDEPENDENCE_ACCEPTANCE
                         or (length >= 2 * MIN_CHUNK and proposal.spread(since) > SPREAD_REFIT))):
                # (re)fit the independence proposal, to the pilot's second half (one t) or to the
                # chain since the last fit (a mixture), and discard the chain so far: the chain
                # kept is one fixed Metropolis-Hastings kernel; after MAX_ADAPTATIONS refits, DE
                # moves only
                if adaptations < MAX_ADAPTATIONS:
                    try:
                        if piloting:
                            pilot = _chain_points(sampler.get_chain(discard=length - (n + 1) // 2),
                                                  spec.periodic_index, u0)
                            proposal.set_proposal(pilot.mean(axis=0), np.cov(pilot, rowvar=False))
                        else:
                            proposal.set_mixture(*_mixture_fit(since, rng), defensive=DEFENSIVE_SHARE)
                    except np.linalg.LinAlgError:
                        proposal = None
                    adaptations += 1
                else:
                    proposal = None
                sampler = new_sampler(proposal)
                length, tau_prev, piloting = 0, None, False
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                tau = np.asarray(sampler.get_autocorr_time(tol=0, quiet=True), float)
            if np.all(np.isfinite(tau)) and tau_prev is not None:
                settled = np.all(np.abs(tau - tau_prev) <= settings.tau_rtol * tau)
                if length >= settings.n_tau * np.max(tau) and settled:
                    converged = True
                    break
            if (np.all(np.isfinite(tau)) and length >= GIVE_UP_LENGTH
                    and settings.n_tau * np.max(tau) > 2 * (length + settings.max_steps - steps)):
                break  # even the whole budget left would give less than half the length needed
            tau_prev = tau
        tau_max = float(np.max(tau)) if np.all(np.isfinite(tau)) else length / 10
        tau_min = float(np.min(tau)) if np.all(np.isfinite(tau)) else 1.0
        discard = min(int(2 * tau_max), length // 2)
        thin = max(1, int(tau_min / 2))
        flat, _ = coords.from_sampled(sampler.get_chain(discard=discard, thin=thin, flat=True))
        med, p16, p84 = np.empty(P), np.empty(P), np.empty(P)
        for i in range(P):
            if i == spec.periodic_index:
                p16[i], med[i], p84[i] = _periodic_quantiles(flat[:, i], fit.x[i])
            else:
                p16[i], med[i], p84[i] = np.percentile(flat[:, i], QUANTILES)
        derived = {}
        if spec.model == "de":
            log_a, beta, _ = M.de_seed_from_internal(flat[:, 0], flat[:, 1], flat[:, 2])
            derived["log_a"] = tuple(np.percentile(log_a, QUANTILES))
            derived["beta"] = tuple(np.percentile(beta, QUANTILES))
        else:
            derived["lambda"] = tuple(np.percentile(np.exp(flat[:, 1]), QUANTILES))
        status = 0 if converged else FL.MCMC_NOT_CONVERGED
        values = np.concatenate([med, p16, p84, np.ravel(list(derived.values()))])
        if not np.all(np.isfinite(values)):
            status |= FL.MCMC_FAILED
        tau_out = np.where(np.isfinite(tau), tau, float(length))
        return McmcResult(
            med, p16, p84, tau_out, float(np.mean(sampler.acceptance_fraction)), steps,
            converged, status, derived, flat if keep_samples else None, seconds=time.process_time() - t0,
            restarts=restarts,
        )
    except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:  # pragma: no cover
        return McmcResult(nan, nan, nan, np.full(P, np.nan), np.nan, 0, False, FL.MCMC_FAILED, error=str(exc),
                          seconds=time.process_time() - t0)
