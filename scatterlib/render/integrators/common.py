"""Numba pieces shared by the path and light tracers.

Spectral MIS (hero-channel sampling, as pbrt-v4's VolPathIntegrator and Mitsuba's
volpathmis): each path picks a hero channel h uniformly and samples free paths and phase
directions with that channel's sigma_t and g. It carries, per channel c,

* ``beta[c]`` = f_c(path) / P and ``r[k]`` = p_k(path) / P,

where f_c is the path's contribution function in channel c, p_k the pdf with which channel
k as hero would have sampled the same path, and P a common normaliser (rescaled after every
event so that max r = 1: nothing overflows or underflows over thousands of events). The
estimate of channel c is beta[c] / mean_k r[k], the one-sample MIS balance weight over the
three channels: every channel's weight is at most 3 times its own-channel estimator, which
in a homogeneous medium is albedo_c^n, so chromatic media add no colour noise.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from scatterlib.render.intersect import intersect
from scatterlib.render.layout import KIND_MATCHED, M_ST, SI_KIND, SI_MED
from scatterlib.rng import next_uniform

INF = math.inf
JIT = dict(cache=True, error_model="numpy")


@njit(**JIT)
def unliteral_flags():
    """(False, True, 0, -1) as run-time values, to pass to other kernels.

    numba compiles a jitted function once per distinct argument types, and a constant
    argument (``True``, ``0``, ``-1``, or a variable that still holds its constant initial
    value, such as ``cur = -1`` before the first boundary) is typed as a literal: every such
    call site compiled the callee, and everything it calls, again (next_event and
    splat_vertex four times each, vertex_value three times, flight_update, transmittance,
    intersect, face_plane and on_face twice: 57 compiled signatures, 17 of them literal
    variants). Values that come from here are plain boolean and int64, so each callee is
    compiled once (45 signatures)."""
    return bool(0), bool(1), np.int64(0), np.int64(-1)


@njit(**JIT)
def renorm(beta, r, rv):
    """Rescale so that max r = 1 (beta, r and the vertex copy rv share one normaliser)."""
    m = max(r[0], max(r[1], r[2]))
    if m > 0.0 and m != 1.0:
        inv = 1.0 / m
        for c in range(3):
            beta[c] *= inv
            r[c] *= inv
            rv[c] *= inv


@njit(**JIT)
def mean3(a):
    return (a[0] + a[1] + a[2]) * (1.0 / 3.0)


@njit(**JIT)
def flight_update(beta, r, rv, med, m, h, t, scattered):
    """Apply a flight of length t in medium m with hero h: scattering at its end
    (f_c = sigma_s,c e^{-sigma_t,c t}, p_k = sigma_t,k e^{-sigma_t,k t}) or passing through
    (f_c = p_c = e^{-sigma_t,c t}). beta and r are multiplied by f_c and p_k and everything,
    the light-sampling record rv included, is divided by the hero's pdf p_h (the common
    normaliser); then :func:`renorm`."""
    sth = med[m, M_ST + h]
    for c in range(3):
        stc = med[m, M_ST + c]
        e = math.exp(-(stc - sth) * t)
        if scattered:
            beta[c] *= med[m, c] / sth * e      # med[m, 0:3] = sigma_s
            r[c] *= stc / sth * e
        else:
            beta[c] *= e
            r[c] *= e
    inv_ph = math.exp(sth * t) / sth if scattered else math.exp(sth * t)
    for c in range(3):
        rv[c] *= inv_ph
    renorm(beta, r, rv)


@njit(**JIT)
def sample_flight(st, gm, med, m, h):
    """Free path with the hero channel's sigma_t (inf where it is 0)."""
    sth = med[m, M_ST + h]
    if sth <= 0.0:
        return st, INF
    st, u = next_uniform(st, gm)
    return st, -math.log(u) / sth


@njit(**JIT)
def throughput(beta, r):
    """The largest channel estimate beta[c] / mean(r) (Russian roulette's measure)."""
    mr = mean3(r)
    return max(beta[0], max(beta[1], beta[2])) / mr


@njit(**JIT)
def roulette(st, gm, beta, r):
    """Unbiased Russian roulette: survive with q = min(1, throughput), then beta /= q.

    Returns (st, alive). A path whose estimate is >= 1 always survives; nothing is cut off
    at a fixed depth.
    """
    q = throughput(beta, r)
    if q >= 1.0:
        return st, True
    if not q > 0.0:
        return st, False
    st, u = next_uniform(st, gm)
    if u >= q:
        return st, False
    inv = 1.0 / q
    for c in range(3):
        beta[c] *= inv
    return st, True


@njit(**JIT)
def transmittance(ox, oy, oz, dx, dy, dz, tmax, cur, tmin, eps, T, shp_i, shp_f, med, tri,
                  bvh_f, bvh_i):
    """Per-channel transmittance T along a shadow ray of length tmax starting in container
    ``cur``; index-matched boundaries are crossed, anything else blocks. Returns False if
    blocked (T is then meaningless)."""
    T[0] = 1.0
    T[1] = 1.0
    T[2] = 1.0
    remaining = tmax
    for _ in range(10000):
        t, k, nx, ny, nz = intersect(ox, oy, oz, dx, dy, dz, tmin, remaining, cur, shp_i,
                                     shp_f, tri, bvh_f, bvh_i)
        seg = t if k >= 0 else remaining
        if cur >= 0:
            m = shp_i[cur, SI_MED]
            for c in range(3):
                stc = med[m, M_ST + c]
                if stc > 0.0:
                    T[c] *= math.exp(-stc * seg)
        if k < 0:
            return True
        if shp_i[k, SI_KIND] != KIND_MATCHED:
            return False
        cur = k if cur != k else -1
        ox += t * dx
        oy += t * dy
        oz += t * dz
        remaining -= t
        tmin = eps
    return False
