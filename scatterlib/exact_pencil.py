"""Exact bin averages of the pencil scene that need no transport theory.

At albedo 0 every photon is absorbed at its first collision, so the fluence is the
uncollided beam alone, exp(-z) delta^2(rho) for z > 0: its average over the bin
[0, rho_1] x [z_0, z_1] is (exp(-z_0) - exp(-z_1)) / (pi rho_1^2 (z_1 - z_0)), and zero in
every other bin. This checks normalisation and float64 accumulation at any photon count.
"""

from __future__ import annotations

import math

import numpy as np


def uncollided_bin_fluence(rho_edges: np.ndarray, z_edges: np.ndarray) -> np.ndarray:
    """Bin-averaged uncollided fluence (rho, z) of a unit pencil beam along +z from z = 0."""
    z0 = np.clip(z_edges[:-1], 0.0, None)
    z1 = np.clip(z_edges[1:], 0.0, None)
    line = (np.exp(-z0) - np.exp(-z1)) / np.diff(z_edges)
    out = np.zeros((len(rho_edges) - 1, len(z_edges) - 1))
    out[0] = line / (math.pi * rho_edges[1] ** 2)
    return out
