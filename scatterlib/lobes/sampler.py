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
