"""Numba photon tracer: the transport loop and its tallies, one kernel for both scenes.

Follow one photon: :func:`trace_photon` starts it (pencil: at the origin along +z; point:
isotropic), samples free paths (sigma_t = 1), scores the collision estimator at every
collision (:func:`score_collision`; or the track-length estimator of fluence for each flight,
:func:`score_track`), applies implicit capture with Russian roulette or analog absorption,
and scatters with the Henyey-Greenstein sampler of :mod:`scatterlib.phase` and the rotation
of :mod:`scatterlib.frame`. Photons crossing the cut-off sphere are recorded as escaped.

Photons are processed in batches (the unit behind batch-means errors); each batch fills its
own float64 buffers in a fixed photon order, so a batch's tallies are bitwise identical
whatever the number of threads. :mod:`scatterlib.tally` reduces the batches in batch order.

Parameter layout (shared with the OpenCL backend through :mod:`scatterlib.kernel_params`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from scatterlib.frame import random_azimuth, rotate
from scatterlib.kernel_params import (
    I_ANALOG, I_N1, I_N2, I_NPH, I_NTH, I_SCENE, I_TRACK, I_UNC,
    NSC, P_ALB, P_CUT2, P_D1, P_D2, P_DPH, P_DTH, P_G, P_MAX1, P_RSURV, P_RTHR, P_ZMIN,
    SC_ABS, SC_ESC, SC_OUT, SC_R2, SC_RHO2, SC_Z, SC_Z2, SCENE_PENCIL,
    T_FLUENCE, T_IRR1, T_IRR2, T_UNCOLLIDED,
)
from scatterlib.phase import hg_cos_sin
from scatterlib.rng import next_uniform, photon_stream

TWO_PI = 2.0 * math.pi
SLICE = 1 << 14  # photons per batch and numba call (bounds the latency of an interrupt)


@njit(cache=True, inline='always')
def space_bin(x, y, z, par, ipar):
    """Flat spatial bin index of a position and its radius rho or r (-1 and 0 outside the grid)."""
    if ipar[I_SCENE] == SCENE_PENCIL:
        zz = z - par[P_ZMIN]
        rho2 = x * x + y * y
        if zz < 0.0 or rho2 >= par[P_MAX1] * par[P_MAX1]:
            return -1, 0.0
        iz = int(zz / par[P_D2])
        if iz >= ipar[I_N2]:
            return -1, 0.0
        rho = math.sqrt(rho2)
        ir = int(rho / par[P_D1])
        if ir >= ipar[I_N1]:
            ir = ipar[I_N1] - 1
        return ir * ipar[I_N2] + iz, rho
    r = math.sqrt(x * x + y * y + z * z)
    if r >= par[P_MAX1]:
        return -1, r
    ir = int(r / par[P_D1])
    if ir >= ipar[I_N1]:
        ir = ipar[I_N1] - 1
    return ir, r


@njit(cache=True)
def direction_bin(x, y, rho, ux, uy, uz, par, ipar):
    """Flat (theta, phi) bin of a direction; phi measured from the local radial direction."""
    it = int(math.acos(min(1.0, max(-1.0, uz))) / par[P_DTH])
    if it >= ipar[I_NTH]:
        it = ipar[I_NTH] - 1
    if rho > 0.0:
        phi = math.atan2((uy * x - ux * y) / rho, (ux * x + uy * y) / rho)
        if phi < 0.0:
            phi += TWO_PI
    else:
        phi = 0.0
    ip = int(phi / par[P_DPH])
    if ip >= ipar[I_NPH]:
        ip = ipar[I_NPH] - 1
    return it * ipar[I_NPH] + ip


@njit(cache=True)
def score_collision(x, y, z, ux, uy, uz, w, first, isp, rho, par, ipar, tal, rad):
    """Collision estimator (sigma_t = 1): add w to fluence, w u.n to irradiance, w to radiance."""
    pencil = ipar[I_SCENE] == SCENE_PENCIL
    if ipar[I_TRACK] == 0:
        tal[T_FLUENCE, isp] += w
        if first and pencil:
            tal[T_UNCOLLIDED, isp] += w
    if pencil:
        if rho > 0.0:
            tal[T_IRR1, isp] += w * (ux * x + uy * y) / rho
        tal[T_IRR2, isp] += w * uz
        if (not first) or ipar[I_UNC] != 0:
            idir = direction_bin(x, y, rho, ux, uy, uz, par, ipar)
            rad[isp * (ipar[I_NTH] * ipar[I_NPH]) + idir] += w
    else:
        tal[T_IRR1, isp] += w * (ux * x + uy * y + uz * z) / rho


@njit(cache=True)
def _add_roots(a, b, c, tmax, seg, n):
    """Append the roots of a t^2 + b t + c = 0 lying in (0, tmax) to seg[n:]."""
    disc = b * b - 4.0 * a * c
    if disc <= 0.0:
        return n
    q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
    if q == 0.0:
        return n
    t1 = q / a
    t2 = c / q
    if 0.0 < t1 < tmax:
        seg[n] = t1
        n += 1
    if 0.0 < t2 < tmax:
        seg[n] = t2
        n += 1
    return n


@njit(cache=True)
def score_track(x, y, z, ux, uy, uz, d, w, first, par, ipar, tal, seg):
    """Track-length estimator of fluence: add w x (length of the flight inside each bin)."""
    pencil = ipar[I_SCENE] == SCENE_PENCIL
    rmax = par[P_MAX1]
    if pencil:
        z1 = z + d * uz
        zmin = par[P_ZMIN]
        zmax = zmin + ipar[I_N2] * par[P_D2]
        if (z < zmin and z1 < zmin) or (z >= zmax and z1 >= zmax):
            return
        a = ux * ux + uy * uy
        b = 2.0 * (x * ux + y * uy)
        c0 = x * x + y * y
    else:
        a = 1.0
        b = 2.0 * (x * ux + y * uy + z * uz)
        c0 = x * x + y * y + z * z
    # closest approach to the axis (pencil) or the origin (point) along the flight
    tmin = 0.0
    if a > 0.0:
        tmin = min(max(-b / (2.0 * a), 0.0), d)
    q_lo = a * tmin * tmin + b * tmin + c0
    if q_lo >= rmax * rmax:
        return
    q_hi = max(c0, a * d * d + b * d + c0)
    n = 0
    seg[n] = 0.0
    n += 1
    if a > 0.0:  # only the edges between the flight's smallest and largest radius
        k0 = max(1, int(math.sqrt(max(q_lo, 0.0)) / par[P_D1]))
        k1 = min(ipar[I_N1], int(math.sqrt(q_hi) / par[P_D1]) + 1)
        for k in range(k0, k1 + 1):
            re = k * par[P_D1]
            n = _add_roots(a, b, c0 - re * re, d, seg, n)
    if pencil and uz != 0.0:  # only the planes between the flight's two ends
        zlo = min(z, z1) - par[P_ZMIN]
        zhi = max(z, z1) - par[P_ZMIN]
        k0 = max(0, int(zlo / par[P_D2]))
        k1 = min(ipar[I_N2], int(zhi / par[P_D2]) + 1)
        for k in range(k0, k1 + 1):
            t = (par[P_ZMIN] + k * par[P_D2] - z) / uz
            if 0.0 < t < d:
                seg[n] = t
                n += 1
    seg[n] = d
    n += 1
    for i in range(1, n):  # insertion sort; n is at most a few hundred
        v = seg[i]
        j = i - 1
        while j >= 0 and seg[j] > v:
            seg[j + 1] = seg[j]
            j -= 1
        seg[j + 1] = v
    for i in range(n - 1):
        length = seg[i + 1] - seg[i]
        if length <= 0.0:
            continue
        tm = 0.5 * (seg[i] + seg[i + 1])
        isp, _ = space_bin(x + tm * ux, y + tm * uy, z + tm * uz, par, ipar)
        if isp >= 0:
            tal[T_FLUENCE, isp] += w * length
            if first and pencil:
                tal[T_UNCOLLIDED, isp] += w * length


@njit(cache=True)
def russian_roulette(st, gm, w, par):
    """(state, weight): below the threshold a photon survives with probability p_surv and
    weight w / p_surv, else its weight becomes 0 (unbiased). Weight 0 (albedo 0) stays 0."""
    if w < par[P_RTHR] and w > 0.0:
        st, xi = next_uniform(st, gm)
        w = w / par[P_RSURV] if xi < par[P_RSURV] else 0.0
    return st, w


@njit(cache=True)
def source_direction(st, gm, pencil):
    """(state, u) of a new photon: +z for the pencil beam, isotropic for the point source."""
    if pencil:
        return st, 0.0, 0.0, 1.0
    st, xi = next_uniform(st, gm)
    uz = 2.0 * xi - 1.0
    st, cp, sp = random_azimuth(st, gm)
    s = math.sqrt((1.0 - uz) * (1.0 + uz))
    return st, s * cp, s * sp, uz


@njit(cache=True)
def trace_photon(key, photon, par, ipar, tal, rad, sc, seg, acc):
    """Follow one photon to absorption, roulette or escape; returns its number of collisions."""
    st, gm = photon_stream(key, photon)
    g = par[P_G]
    alb = par[P_ALB]
    analog = ipar[I_ANALOG] != 0
    track = ipar[I_TRACK] != 0
    x = 0.0
    y = 0.0
    z = 0.0
    st, ux, uy, uz = source_direction(st, gm, ipar[I_SCENE] == SCENE_PENCIL)
    w = 1.0
    first = True
    a_abs = 0.0
    a_esc = 0.0
    a_out = 0.0
    a_z = 0.0
    a_z2 = 0.0
    a_rho2 = 0.0
    a_r2 = 0.0
    events = 0
    while True:
        st, xi = next_uniform(st, gm)
        d = -math.log(xi)
        if track:
            score_track(x, y, z, ux, uy, uz, d, w, first, par, ipar, tal, seg)
        x += d * ux
        y += d * uy
        z += d * uz
        r2 = x * x + y * y + z * z
        if r2 >= par[P_CUT2]:
            a_esc += w
            break
        events += 1
        isp, rho = space_bin(x, y, z, par, ipar)
        if isp >= 0:
            score_collision(x, y, z, ux, uy, uz, w, first, isp, rho, par, ipar, tal, rad)
        # absorption: analog (all or nothing) or implicit capture (weight times albedo)
        if analog:
            st, xi = next_uniform(st, gm)
            absorbed = w if xi >= alb else 0.0
        else:
            absorbed = (1.0 - alb) * w
        if absorbed > 0.0:
            a_abs += absorbed
            if isp < 0:
                a_out += absorbed
            a_z += absorbed * z
            a_z2 += absorbed * z * z
            a_rho2 += absorbed * (x * x + y * y)
            a_r2 += absorbed * r2
            if analog:
                break
            w -= absorbed
        st, w = russian_roulette(st, gm, w, par)
        if w <= 0.0:
            break
        st, xi = next_uniform(st, gm)
        cos_t, sin_t = hg_cos_sin(xi, g)
        st, cp, sp = random_azimuth(st, gm)
        ux, uy, uz = rotate(ux, uy, uz, cos_t, sin_t, cp, sp)
        first = False
    acc[SC_ABS] = a_abs
    acc[SC_ESC] = a_esc
    acc[SC_OUT] = a_out
    acc[SC_Z] = a_z
    acc[SC_Z2] = a_z2
    acc[SC_RHO2] = a_rho2
    acc[SC_R2] = a_r2
    for q in range(NSC):
        sc[0, q] += acc[q]
        sc[1, q] += acc[q] * acc[q]
    return events


@njit(parallel=True, cache=True)
def trace_batches(key, starts, counts, par, ipar, tal, rad, sc, events, seg_len, reset):
    """Trace several batches in parallel, batch p into buffers tal[p], rad[p], sc[p]
    (cleared first when ``reset``, else continued: a batch may be traced in slices)."""
    for p in prange(len(starts)):
        if reset:
            tal[p, :, :] = 0.0
            rad[p, :] = 0.0
            sc[p, :, :] = 0.0
            events[p] = 0
        seg = np.empty(seg_len)
        acc = np.empty(NSC)
        ev = 0
        for i in range(starts[p], starts[p] + counts[p]):
            ev += trace_photon(key, i, par, ipar, tal[p], rad[p], sc[p], seg, acc)
        events[p] += ev


class NumbaBackend:
    """Runs batches on CPU threads, as many at once as there are threads."""

    name = "numba"

    def __init__(self, par: np.ndarray, ipar: np.ndarray, threads: int = 0):
        import numba

        from scatterlib.kernel_params import NTAL, n_radiance, n_space, segment_buffer_len

        numba.set_num_threads(threads or numba.config.NUMBA_NUM_THREADS)
        self.width = numba.get_num_threads()
        self.par, self.ipar = par, ipar
        self.seg_len = segment_buffer_len(ipar)
        self.tal = np.zeros((self.width, NTAL, n_space(ipar)))
        self.rad = np.zeros((self.width, n_radiance(ipar)))
        self.sc = np.zeros((self.width, 2, NSC))
        self.events = np.zeros(self.width, dtype=np.int64)
        # compile (or load from the cache) now, so trace_seconds times tracing alone
        empty = np.zeros(1, dtype=np.int64)
        trace_batches(np.uint64(0), empty, empty, par, ipar, self.tal[:1], self.rad[:1],
                      self.sc[:1], self.events[:1], self.seg_len, True)

    def attrs(self) -> dict:
        return {"device": f"CPU, {self.width} numba threads"}

    def run(self, key, starts: np.ndarray, counts: np.ndarray):
        """Yield (tal, rad, sc, events) of each batch, in order, ``width`` batches at a time."""
        for w0 in range(0, len(starts), self.width):
            s = starts[w0:w0 + self.width]
            c = counts[w0:w0 + self.width]
            k = len(s)
            # slices of at most SLICE photons per batch, photons in the same order, so that
            # Ctrl-C/SIGTERM (handled between numba calls) answers within about a second
            for off in range(0, int(c.max()), SLICE):
                trace_batches(key, s + off, np.clip(c - off, 0, SLICE), self.par, self.ipar,
                              self.tal[:k], self.rad[:k], self.sc[:k], self.events[:k],
                              self.seg_len, off == 0)
            for p in range(k):
                yield self.tal[p], self.rad[p], self.sc[p], int(self.events[p])
