"""A lobe model in memory for tests: random deviations from the diffusion limit at every node."""

from __future__ import annotations

import numpy as np

from scatterlib.lobes import lobemodel as LM


def synthetic_model(g, albedo, rho_t, z_t, seed: int, amplitude: float = 0.3) -> LM.LobeModel:
    """A LobeModel on the nodes (g, albedo, rho_t, z_t) whose deviations are independent
    normal draws of standard deviation ``amplitude`` (fixed ``seed``), errors 0.01, all usable."""
    rng = np.random.default_rng(seed)
    g, albedo, rho_t, z_t = (np.asarray(a, float) for a in (g, albedo, rho_t, z_t))
    delta, err, usable = {}, {}, {}
    for m in LM.MODELS:
        shape = (g.size, albedo.size, rho_t.size, z_t.size, len(LM.COORDS[m]))
        delta[m] = amplitude * rng.standard_normal(shape)
        err[m] = np.full(shape, 0.01)
        usable[m] = np.ones(shape[:-1], bool)
    return LM.LobeModel(g, albedo, rho_t, z_t, delta, err, usable,
                        {"format": LM.FORMAT, "format_version": LM.FORMAT_VERSION})
