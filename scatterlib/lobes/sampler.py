"""emcee's ensemble sampler and differential-evolution moves with less overhead per step.

The Markov chains are emcee's own, draw for draw (tested against stock emcee with the same
seed): only work whose result is not needed is cut.

* :class:`EnsembleSampler` does not copy the Mersenne-Twister state into every step's
  ``State`` (``random_state``, about 50 us a step): chains here continue in one process from
  the ``State`` returned by ``run_mcmc``, so the copy, meant for resuming elsewhere, is unused.
  It also takes the log densities of a vectorised, blob-free ``log_prob`` as one array
  (emcee probes each result for blobs and converts it walker by walker).
* :class:`DEMove`, :class:`DESnookerMove`: the Metropolis accept/reject of a sub-ensemble in
  one array operation instead of a Python loop over walkers. ``RandomState.rand(n)`` gives the
  same numbers as n calls of ``rand()``, so the same walkers are accepted.
"""

from __future__ import annotations

import emcee
import numpy as np
from emcee.state import State

__all__ = ["EnsembleSampler", "DEMove", "DESnookerMove"]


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


class _VectorAccept:
    """RedBlueMove.propose with the accept/reject of each sub-ensemble vectorised."""

    def propose(self, model, state):
        nwalkers, ndim = state.coords.shape
        if nwalkers < 2 * ndim and not self.live_dangerously:
            raise RuntimeError("It is unadvisable to use a red-blue move with fewer walkers than twice the number "
                               "of dimensions.")
        self.setup(state.coords)
        accepted = np.zeros(nwalkers, dtype=bool)
        inds = np.arange(nwalkers) % self.nsplits
        if self.randomize_split:
            model.random.shuffle(inds)
        for split in range(self.nsplits):
            S1 = inds == split
            sets = [state.coords[inds == j] for j in range(self.nsplits)]
            s = sets[split]
            c = sets[:split] + sets[split + 1:]
            q, factors = self.get_proposal(s, c, model.random)
            new_log_probs, new_blobs = model.compute_log_prob_fn(q)
            lnpdiff = factors + new_log_probs - state.log_prob[S1]
            accepted[S1] = lnpdiff > np.log(model.random.rand(s.shape[0]))
            state = self.update(state, State(q, log_prob=new_log_probs, blobs=new_blobs), accepted, S1)
        return state, accepted


class DEMove(_VectorAccept, emcee.moves.DEMove):
    """emcee.moves.DEMove (differential evolution), vectorised accept/reject."""


class DESnookerMove(_VectorAccept, emcee.moves.DESnookerMove):
    """emcee.moves.DESnookerMove (snooker update), vectorised accept/reject."""
