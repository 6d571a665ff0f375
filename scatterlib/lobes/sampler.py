"""emcee's ensemble sampler with less overhead per step.

The Markov chains are emcee's own, draw for draw (tested against stock emcee with the same
seed): only work whose result is not needed is cut.

* :class:`EnsembleSampler` does not copy the Mersenne-Twister state into every step's
  ``State`` (``random_state``, about 50 us a step): chains here continue in one process from
  the ``State`` returned by ``run_mcmc``, so the copy, meant for resuming elsewhere, is unused.
  It also takes the log densities of a vectorised, blob-free ``log_prob`` as one array
  (emcee probes each result for blobs and converts it walker by walker).
"""

from __future__ import annotations

import emcee
import numpy as np

from .estimate import wrap_angle

__all__ = ["EnsembleSampler"]


class EnsembleSampler(emcee.EnsembleSampler):
    """emcee.EnsembleSampler without the per-step copy of the random state (see the module text)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if not self.vectorize or self.params_are_named:
            raise ValueError("this sampler needs vectorize=True and unnamed parameters")

    def compute_log_prob(self, coords):
        """log_prob of walkers ``coords`` (W, P) -> ((W,), None); emcee's checks on the input and
        the NaN check on the output, no blobs."""
        if not np.all(np.isfinite(coords)):
            raise ValueError("At least one parameter value was infinite or NaN")
        log_prob = np.asarray(self.log_prob_fn(coords), dtype=np.float64).reshape(len(coords))
        if np.any(np.isnan(log_prob)):
            raise ValueError("Probability function returned NaN")
        return log_prob, None

    @property
    def random_state(self):
        return None

    @random_state.setter
    def random_state(self, state):
        # emcee restores the generator from the State it is given; ours never carries a copy
        # and the generator already is where the last step left it
        pass


class IndependenceMove(emcee.moves.MHMove):
    """Metropolis-Hastings independence proposal: every walker proposes a fresh draw from one
    multivariate Student-t q (location ``mean``, scale matrix ``cov``, ``df`` degrees of
    freedom), accepted with probability min(1, p(x') q(x) / (p(x) q(x'))) (Tierney 1994,
    Ann. Statist. 22, 1701, section 2.3.3).

    Where q is close to the target the chain forgets its state in a step or two (tau ~ 1 /
    acceptance); the t's tails, heavier than a Gaussian posterior's, bound p/q in the tails,
    which makes the chain uniformly ergodic (Mengersen & Tweedie 1996, Ann. Statist. 24, 101).
    ``periodic``: index of a coordinate on the circle (period 2 pi), whose offset from the
    location is wrapped into (-pi, pi] before q is evaluated, so that q is a density on the
    circle and the move the same for every copy of an angle.

    :meth:`set_mixture` makes q a defensive mixture of t's instead, fitted to a target that one
    t fits badly (a curved ridge, several modes).

    Args:
        mean: (P,) location of q.
        cov: (P, P) positive-definite scale matrix of q (the covariance of the t is
            cov df / (df - 2)).
        df: degrees of freedom (> 2).
        periodic: None or the index of the periodic coordinate.

    Raises:
        numpy.linalg.LinAlgError: where ``cov`` is not positive definite.
    """

    def __init__(self, mean, cov, df: float = 5.0, periodic: int | None = None):
        self.df = float(df)
        self.periodic = periodic
        self.set_proposal(mean, cov)
        super().__init__(self._proposal)

    @property
    def acceptance(self) -> float:
        """Share of this move's proposals accepted since the last :meth:`reset_counts` or
        :meth:`set_proposal` (NaN if none)."""
        return self.accepted / self.proposed if self.proposed else float("nan")

    def reset_counts(self):
        """Start counting proposals and acceptances afresh."""
        self.proposed = self.accepted = 0  # walker proposals made and accepted

    def propose(self, model, state):
        state, accepted = super().propose(model, state)
        self.proposed += accepted.size
        self.accepted += int(np.count_nonzero(accepted))
        return state, accepted

    def set_proposal(self, mean, cov):
        """Make q the one t of location ``mean`` and scale ``cov`` (shapes as in the constructor)."""
        self.chol = np.linalg.cholesky(np.asarray(cov, dtype=float))
        self.mean = np.array(mean, dtype=float)
        self.mixture = None
        self.reset_counts()

    def set_mixture(self, locs, scales, weights, mean, cov, defensive: float = 0.2):
        """Make q a defensive mixture (Hesterberg 1995, Technometrics 37, 185): with weight
        ``defensive`` the t of :meth:`set_proposal` (``mean``, ``cov``), the rest shared by t's
        of locations ``locs`` (K, P) and scales ``scales`` (K, P, P) in the proportions
        ``weights`` (K,), e.g. a Gaussian mixture fitted to the target. The defensive part
        bounds p/q wherever the single t would (q >= ``defensive`` times that t), so the chain
        stays uniformly ergodic.

        Raises:
            numpy.linalg.LinAlgError: a scale is not positive definite.
            ValueError: ``defensive`` is not in (0, 1), or the weights are not positive.
        """
        if not 0 < defensive < 1:
            raise ValueError("the defensive share must be in (0, 1)")
        locs = np.atleast_2d(np.asarray(locs, dtype=float))
        k, p = locs.shape
        weights = np.broadcast_to(np.asarray(weights, dtype=float), (k,))
        if not np.all(weights > 0):
            raise ValueError("the mixture's weights must be positive")
        chols = np.linalg.cholesky(np.concatenate([np.asarray(cov, dtype=float)[None],
                                                   np.asarray(scales, dtype=float).reshape(k, p, p)]))
        self.chol, self.mean = chols[0], np.array(mean, dtype=float)
        locs = np.vstack([self.mean[None], locs])
        weights = np.concatenate([[defensive], (1.0 - defensive) * weights / np.sum(weights)])
        inv = np.linalg.inv(chols)
        # log of weight / |chol|: the t's normalisations, up to the constant they share
        log_c = np.log(weights) - np.sum(np.log(np.diagonal(chols, axis1=1, axis2=2)), axis=1)
        self.mixture = (locs, chols, inv, weights, log_c)
        self.reset_counts()

    def spread(self, samples) -> float:
        """How much wider than q's (single or defensive) t the points ``samples`` (N, P) spread:
        the largest eigenvalue of C_t^-1 C_samples, C_t = cov df / (df - 2) the t's covariance
        (1 where they match; the angle taken as given, unwrap it first)."""
        c = np.atleast_2d(np.cov(np.asarray(samples, dtype=float), rowvar=False)) * (self.df - 2) / self.df
        a = np.linalg.solve(self.chol, np.linalg.solve(self.chol, c).T)  # L^-1 C L^-T
        return float(np.max(np.linalg.eigvalsh(0.5 * (a + a.T))))

    def _wrapped(self, delta):
        if self.periodic is not None:
            delta[..., self.periodic] = wrap_angle(delta[..., self.periodic])
        return delta

    def log_density(self, X):
        """log q(X) up to a constant, X (W, P) -> (W,)."""
        X = np.atleast_2d(X)
        p = X.shape[1]
        if self.mixture is None:
            z = np.linalg.solve(self.chol, self._wrapped(X - self.mean).T)  # triangular: L z = delta
            return -0.5 * (self.df + p) * np.log1p(np.sum(z * z, axis=0) / self.df)
        locs, _, inv, _, log_c = self.mixture
        delta = self._wrapped(X[:, None, :] - locs[None])  # (W, K + 1, P)
        z = np.einsum("kij,wkj->wki", inv, delta)
        terms = log_c - 0.5 * (self.df + p) * np.log1p(np.sum(z * z, axis=2) / self.df)
        top = np.max(terms, axis=1)
        return top + np.log(np.sum(np.exp(terms - top[:, None]), axis=1))

    def _proposal(self, coords, random):
        n, p = coords.shape
        if self.mixture is None:
            loc, z = self.mean, random.randn(n, p) @ self.chol.T
        else:
            locs, chols, _, weights, _ = self.mixture
            comp = random.choice(weights.size, size=n, p=weights)
            loc, z = locs[comp], np.einsum("nij,nj->ni", chols[comp], random.randn(n, p))
        x = loc + z * np.sqrt(self.df / random.chisquare(self.df, n))[:, None]
        return x, self.log_density(coords) - self.log_density(x)
