"""Splittable random numbers (SplitMix64, Steele, Lea & Flood, OOPSLA 2014).

Every photon owns its own stream, derived from ``(seed, chunk, photon index)`` alone, so
tallies do not depend on how photons are spread over threads or work items, and distinct
seeds or chunk indices give independent streams (a run can be split into jobs and merged).

A stream is a pair ``(state, gamma)``: each draw adds the odd ``gamma`` to ``state`` and
returns ``mix64(state)`` (docs/physics.md, "Random streams"). ``scatterlib/kernels/transport.cl``
has twins of :func:`mix64`, :func:`mix_gamma`, :func:`photon_stream` and :func:`next_uniform`
under the same names, with the same arithmetic (:mod:`scatterlib.mirror`); the host computes
:func:`run_key` and hands the key to the kernel.
"""

from __future__ import annotations

import numpy as np
from numba import njit, uint64

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_G1 = np.uint64(0xFF51AFD7ED558CCD)
_G2 = np.uint64(0xC4CEB9FE1A85EC53)
_S30, _S27, _S31, _S33 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(33)
_S11 = np.uint64(11)
_ONE = np.uint64(1)
_INV53 = 1.0 / 9007199254740992.0  # 2^-53


@njit(uint64(uint64), cache=True)
def mix64(z):
    """SplitMix64 output function (Stafford's variant 13), a bijection on 64 bits."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(uint64(uint64), cache=True)
def mix_gamma(z):
    """Derive an odd increment for a split stream (MurmurHash3 finaliser, as SplittableRandom)."""
    z = (z ^ (z >> _S33)) * _G1
    z = (z ^ (z >> _S33)) * _G2
    return (z ^ (z >> _S33)) | _ONE


@njit(cache=True)
def run_key(seed, chunk):
    """Key of a run: a function of (seed, chunk) only."""
    return mix64(mix64(np.uint64(seed) ^ np.uint64(0x5CA77E2)) + np.uint64(chunk) * GOLDEN)


@njit(cache=True)
def photon_stream(key, photon):
    """The (state, gamma) of photon number ``photon`` of the run with ``key``."""
    base = key + np.uint64(photon) * GOLDEN
    return mix64(base), mix_gamma(base + GOLDEN)


@njit(cache=True)
def next_uniform(state, gamma):
    """Advance a stream; returns (new state, uniform double in the open interval (0, 1))."""
    state = state + gamma
    x = mix64(state)
    return state, (np.float64(x >> _S11) + 0.5) * _INV53


@njit(cache=True)
def uniforms(seed, chunk, photon, n):
    """The first ``n`` uniforms of one photon's stream (for tests and the OpenCL cross-check)."""
    s, gm = photon_stream(run_key(seed, chunk), photon)
    out = np.empty(n)
    for i in range(n):
        s, out[i] = next_uniform(s, gm)
    return out
