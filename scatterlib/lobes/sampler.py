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
        """Move q to location ``mean`` and scale ``cov`` (same shapes as in the constructor)."""
        self.chol = np.linalg.cholesky(np.asarray(cov, dtype=float))
        self.mean = np.array(mean, dtype=float)
        self.reset_counts()

    def log_density(self, X):
        """log q(X) up to a constant, X (W, P) -> (W,)."""
        delta = np.atleast_2d(X) - self.mean
        if self.periodic is not None:
            delta[:, self.periodic] = (delta[:, self.periodic] + np.pi) % (2 * np.pi) - np.pi
        z = np.linalg.solve(self.chol, delta.T)  # triangular: L z = delta
        return -0.5 * (self.df + self.mean.size) * np.log1p(np.sum(z * z, axis=0) / self.df)

    def _proposal(self, coords, random):
        n, p = coords.shape
        z = random.randn(n, p) @ self.chol.T
        x = self.mean + z * np.sqrt(self.df / random.chisquare(self.df, n))[:, None]
        return x, self.log_density(coords) - self.log_density(x)
