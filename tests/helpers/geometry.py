"""Bin geometry rebuilt from a file's own edges, independently of scatterlib.grid (test oracles).

Tests that check normalisation must not reuse the solid angles and volumes the library
normalised with; these follow from the definitions and the stored ``*_edges``.
"""

from __future__ import annotations

import numpy as np


def solid_angles_from_edges(theta_edges, phi_edges):
    """dOmega = int sin(theta) dtheta dphi = (cos a - cos b)(phi_b - phi_a) per direction bin."""
    t, p = np.asarray(theta_edges), np.asarray(phi_edges)
    return (np.cos(t[:-1]) - np.cos(t[1:]))[:, None] * np.diff(p)[None, :]


def ring_slab_volumes(rho_edges, z_edges):
    """pi (rho_b^2 - rho_a^2)(z_b - z_a) per (rho, z) bin."""
    return np.pi * np.diff(np.asarray(rho_edges) ** 2)[:, None] * np.diff(z_edges)[None, :]


def shell_volumes_from_edges(r_edges):
    """4/3 pi (b^3 - a^3) per shell."""
    return 4.0 / 3.0 * np.pi * np.diff(np.asarray(r_edges) ** 3)


def score_unit(res, name: str) -> np.ndarray:
    """What one collision of weight 1 adds to each bin of tally ``name``: 1 / (N V [dOmega]).

    Every score of the collision estimator is at most this (weights never exceed 1, |u.n| <= 1;
    sigma_t = 1); a flight of the track-length estimator only scores where a collision could.
    """
    ax, n = res.axes, float(res.attrs["photons"])
    if "r" in ax:
        return 1.0 / (n * shell_volumes_from_edges(ax["r"].edges))
    vol = ring_slab_volumes(ax["rho"].edges, ax["z"].edges)
    if "theta" in res.tallies[name].dims:  # radiance and its order parts
        dom = solid_angles_from_edges(ax["theta"].edges, ax["phi"].edges)
        return 1.0 / (n * vol[:, :, None, None] * dom[None, None, :, :])
    return 1.0 / (n * vol)
