"""Numba photon tracer: the transport loop and its tallies, one kernel for both scenes.

Follow one photon: :func:`trace_photon` starts it (pencil: at the origin along +z; point:
isotropic), samples free paths (sigma_t = 1), scores the collision estimator at every
collision (:func:`score_collision`; or the track-length estimator of fluence for each flight,
:func:`score_track`), applies implicit capture with Russian roulette or analog absorption,
and scatters with the Henyey-Greenstein sampler of :mod:`scatterlib.phase` and the rotation
of :mod:`scatterlib.frame`. Photons crossing the cut-off sphere are recorded as escaped.
The photon counts its scatterings; :func:`order_rows` routes each contribution also to the
rows of its scattering order (uncollided, once, twice or more; the fluence by order), and
each absorption adds absorbed weight x scatterings to the photon's ``mean_scatterings``.
Conventions and estimators: docs/physics.md, "Estimators and normalisation".

``scatterlib/kernels/transport.cl`` mirrors this module function for function, under the
same names and in the same order (table: docs/opencl.md, "Function table"; the list of
mirrored names: :mod:`scatterlib.mirror`). A numba function returns the advanced random
state first, ``state, x = f(state, gamma, ...)``; its OpenCL twin takes ``ulong *state``.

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
    I_ANALOG, I_N1, I_N2, I_NPH, I_NTH, I_ORDERS, I_SCENE, I_SPLIT, I_TRACK, I_UNC,
    NSC, P_ALB, P_CUT2, P_D1, P_D2, P_DPH, P_DTH, P_G, P_MAX1, P_PHI0, P_RSURV, P_RTHR,
    P_ZMIN, PATH_DIRECTION, PATH_LEN, PATH_SPACE, PATH_UX, PATH_UY, PATH_UZ, PATH_W, PATH_X,
    PATH_Y, PATH_Z, R_MULTIPLE, R_SINGLE, SC_ABS, SC_ESC, SC_NSCAT, SC_OUT, SC_R2, SC_RHO2,
    SC_Z, SC_Z2, SCENE_PENCIL, T_FLUENCE, T_IRR1, T_IRR2, T_MULTIPLE, T_ORDER, T_SINGLE,
    T_UNCOLLIDED,
)
from scatterlib.phase import hg_cos_sin
from scatterlib.rng import next_uniform, photon_stream

TWO_PI = 2.0 * math.pi
SLICE = 1 << 14  # photons per batch and numba call (bounds the latency of an interrupt)


# ======================= mirrored in kernels/transport.cl =======================


@njit(cache=True, inline='always')
def space_bin(x, y, z, par, ipar):
    """(space_index, radius) of a position: flat spatial bin (-1 outside the grid) and rho
    (pencil; 0 outside the grid) or r (point)."""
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
    """Flat (theta, phi) bin of a direction; phi measured from the local radial direction,
    counted from the first phi edge P_PHI0 (0 legacy, -dphi/2 centred; x - 0.0 is x)."""
    it = int(math.acos(min(1.0, max(-1.0, uz))) / par[P_DTH])
    if it >= ipar[I_NTH]:
        it = ipar[I_NTH] - 1
    if rho > 0.0:
        phi = math.atan2((uy * x - ux * y) / rho, (ux * x + uy * y) / rho) - par[P_PHI0]
        if phi < 0.0:
            phi += TWO_PI
    else:
        phi = 0.0 - par[P_PHI0]
    ip = int(phi / par[P_DPH])
    if ip >= ipar[I_NPH]:
        ip = ipar[I_NPH] - 1
    return it * ipar[I_NPH] + ip


@njit(cache=True, inline='always')
def order_rows(scatterings, ipar):
    """(order_row, split_row) of light that has scattered ``scatterings`` times: the first of
    the spatial rows of its order (T_SINGLE or T_MULTIPLE; -1 when uncollided or with the
    order tallies off) and its row of the fluence by order (T_ORDER + min(n, K) - 1 for
    order_split K; -1 when uncollided or off)."""
    order_row = -1
    if ipar[I_ORDERS] != 0 and scatterings > 0:
        order_row = T_SINGLE if scatterings == 1 else T_MULTIPLE
    split_row = -1
    if ipar[I_SPLIT] > 0 and scatterings > 0:
        split_row = T_ORDER + min(scatterings, ipar[I_SPLIT]) - 1
    return order_row, split_row


@njit(cache=True)
def score_collision(x, y, z, ux, uy, uz, weight, scatterings, space_index, rho, par, ipar,
                    spatial_tally, radiance_tally):
    """Collision estimator (sigma_t = 1): add the weight arriving at a collision to fluence,
    weight u.n to irradiance and weight to the radiance bin of the incoming direction; the
    same to the rows of the light's scattering order (``scatterings`` before this collision:
    0 uncollided, 1 once scattered, ...)."""
    pencil = ipar[I_SCENE] == SCENE_PENCIL
    order_row, split_row = order_rows(scatterings, ipar)
    if ipar[I_TRACK] == 0:
        spatial_tally[T_FLUENCE, space_index] += weight
        if scatterings == 0:
            spatial_tally[T_UNCOLLIDED, space_index] += weight
        if order_row >= 0:
            spatial_tally[order_row + T_FLUENCE, space_index] += weight
        if split_row >= 0:
            spatial_tally[split_row, space_index] += weight
    if pencil:
        if rho > 0.0:
            e_rho = weight * (ux * x + uy * y) / rho
            spatial_tally[T_IRR1, space_index] += e_rho
            if order_row >= 0:
                spatial_tally[order_row + T_IRR1, space_index] += e_rho
        spatial_tally[T_IRR2, space_index] += weight * uz
        if order_row >= 0:
            spatial_tally[order_row + T_IRR2, space_index] += weight * uz
        if scatterings > 0 or ipar[I_UNC] != 0:
            direction_index = direction_bin(x, y, rho, ux, uy, uz, par, ipar)
            bin_index = space_index * (ipar[I_NTH] * ipar[I_NPH]) + direction_index
            radiance_tally[bin_index] += weight
            if order_row >= 0:
                block = R_SINGLE if scatterings == 1 else R_MULTIPLE
                n_rad = ipar[I_N1] * ipar[I_N2] * (ipar[I_NTH] * ipar[I_NPH])
                radiance_tally[block * n_rad + bin_index] += weight
    else:
        e_r = weight * (ux * x + uy * y + uz * z) / rho
        spatial_tally[T_IRR1, space_index] += e_r
        if order_row >= 0:
            spatial_tally[order_row + T_IRR1, space_index] += e_r


@njit(cache=True)
def add_roots(a, b, c, tmax, crossings, n_crossings):
    """Append the roots of a t^2 + b t + c = 0 lying in (0, tmax) to crossings[n_crossings:];
    returns the new count."""
    disc = b * b - 4.0 * a * c
    if disc <= 0.0:
        return n_crossings
    q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
    if q == 0.0:
        return n_crossings
    t1 = q / a
    t2 = c / q
    if 0.0 < t1 < tmax:
        crossings[n_crossings] = t1
        n_crossings += 1
    if 0.0 < t2 < tmax:
        crossings[n_crossings] = t2
        n_crossings += 1
    return n_crossings


@njit(cache=True)
def score_track(x, y, z, ux, uy, uz, free_path, weight, scatterings, par, ipar, spatial_tally,
                crossings):
    """Track-length estimator of fluence: add weight x (length of the flight inside each bin),
    also to the rows of the flight's scattering order (``scatterings`` before it).

    ``crossings`` is scratch space for the distances along the flight at which it crosses a
    bin boundary (kernel_params.crossings_buffer_len entries)."""
    pencil = ipar[I_SCENE] == SCENE_PENCIL
    rmax = par[P_MAX1]
    # The flight's quadratic |x_perp + t u_perp|^2 = a t^2 + b t + c0 (axis or origin)
    if pencil:
        z1 = z + free_path * uz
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
    # Closest approach to the axis (pencil) or the origin (point) along the flight
    tmin = 0.0
    if a > 0.0:
        tmin = min(max(-b / (2.0 * a), 0.0), free_path)
    q_lo = a * tmin * tmin + b * tmin + c0
    if q_lo >= rmax * rmax:
        return
    q_hi = max(c0, a * free_path * free_path + b * free_path + c0)
    # Crossings: the flight's two ends and every bin boundary in between
    n = 0
    crossings[n] = 0.0
    n += 1
    if a > 0.0:  # only the edges between the flight's smallest and largest radius
        k0 = max(1, int(math.sqrt(max(q_lo, 0.0)) / par[P_D1]))
        k1 = min(ipar[I_N1], int(math.sqrt(q_hi) / par[P_D1]) + 1)
        for k in range(k0, k1 + 1):
            re = k * par[P_D1]
            n = add_roots(a, b, c0 - re * re, free_path, crossings, n)
    if pencil and uz != 0.0:  # only the planes between the flight's two ends
        zlo = min(z, z1) - par[P_ZMIN]
        zhi = max(z, z1) - par[P_ZMIN]
        k0 = max(0, int(zlo / par[P_D2]))
        k1 = min(ipar[I_N2], int(zhi / par[P_D2]) + 1)
        for k in range(k0, k1 + 1):
            t = (par[P_ZMIN] + k * par[P_D2] - z) / uz
            if 0.0 < t < free_path:
                crossings[n] = t
                n += 1
    crossings[n] = free_path
    n += 1
    # Sort the crossings (insertion sort; n is at most a few hundred)
    for i in range(1, n):
        v = crossings[i]
        j = i - 1
        while j >= 0 and crossings[j] > v:
            crossings[j + 1] = crossings[j]
            j -= 1
        crossings[j + 1] = v
    # Score each piece's length in the bin of its midpoint
    for i in range(n - 1):
        length = crossings[i + 1] - crossings[i]
        if length <= 0.0:
            continue
        tm = 0.5 * (crossings[i] + crossings[i + 1])
        space_index, _ = space_bin(x + tm * ux, y + tm * uy, z + tm * uz, par, ipar)
        if space_index >= 0:
            spatial_tally[T_FLUENCE, space_index] += weight * length
            if scatterings == 0:
                spatial_tally[T_UNCOLLIDED, space_index] += weight * length
            order_row, split_row = order_rows(scatterings, ipar)
            if order_row >= 0:
                spatial_tally[order_row + T_FLUENCE, space_index] += weight * length
            if split_row >= 0:
                spatial_tally[split_row, space_index] += weight * length


# absorbed_weight and scatter are inlined by numba (inline='always'): as separate calls they
# cost about 7 % of the collision rate (benchmarks/bench_tracer.py, docs/opencl.md "Speed")
@njit(cache=True, inline='always')
def absorbed_weight(state, gamma, weight, analog, albedo):
    """(state, absorbed) at a collision: analog absorption takes all the weight with
    probability 1 - albedo (one draw); implicit capture takes (1 - albedo) x weight."""
    if analog:
        state, xi = next_uniform(state, gamma)
        return state, (weight if xi >= albedo else 0.0)
    return state, (1.0 - albedo) * weight


@njit(cache=True)
def russian_roulette(state, gamma, weight, par):
    """(state, weight): below the threshold a photon survives with probability p_surv and
    weight w / p_surv, else its weight becomes 0 (unbiased). Weight 0 (albedo 0) stays 0."""
    if weight < par[P_RTHR] and weight > 0.0:
        state, xi = next_uniform(state, gamma)
        weight = weight / par[P_RSURV] if xi < par[P_RSURV] else 0.0
    return state, weight


@njit(cache=True)
def source_direction(state, gamma, pencil):
    """(state, ux, uy, uz) of a new photon: +z for the pencil beam, isotropic for the point."""
    if pencil:
        return state, 0.0, 0.0, 1.0
    state, xi = next_uniform(state, gamma)
    uz = 2.0 * xi - 1.0
    state, cos_p, sin_p = random_azimuth(state, gamma)
    s = math.sqrt((1.0 - uz) * (1.0 + uz))
    return state, s * cos_p, s * sin_p, uz


@njit(cache=True, inline='always')
def scatter(state, gamma, ux, uy, uz, g):
    """(state, ux, uy, uz) after a scattering: HG polar angle, uniform azimuth, rotation."""
    state, xi = next_uniform(state, gamma)
    cos_t, sin_t = hg_cos_sin(xi, g)
    state, cos_p, sin_p = random_azimuth(state, gamma)
    ux, uy, uz = rotate(ux, uy, uz, cos_t, sin_t, cos_p, sin_p)
    return state, ux, uy, uz


@njit(cache=True)
def record_collision(path, events, x, y, z, ux, uy, uz, weight, space_index, rho, par, ipar):
    """Write collision number ``events`` (from 1) into row events - 1 of ``path`` (rows
    beyond its length are dropped): position, incoming direction and weight, spatial bin,
    direction bin (pencil inside the grid; else -1)."""
    if events > path.shape[0]:
        return
    row = path[events - 1]
    row[PATH_X] = x
    row[PATH_Y] = y
    row[PATH_Z] = z
    row[PATH_UX] = ux
    row[PATH_UY] = uy
    row[PATH_UZ] = uz
    row[PATH_W] = weight
    row[PATH_SPACE] = space_index
    direction_index = -1
    if ipar[I_SCENE] == SCENE_PENCIL and space_index >= 0:
        direction_index = direction_bin(x, y, rho, ux, uy, uz, par, ipar)
    row[PATH_DIRECTION] = direction_index


@njit(cache=True)
def trace_photon(key, photon, par, ipar, spatial_tally, radiance_tally, crossings,
                 photon_scalars, path):
    """Follow one photon to absorption, roulette or escape, scoring into the tallies.

    Writes the photon's scalars (absorbed, escaped, ..., indices SC_*) into
    ``photon_scalars`` and returns its number of collisions. ``path``: None, or an array
    (max_events, PATH_LEN) that receives the first collisions (:func:`record_collision`);
    with None numba compiles the recording away."""
    # Start the photon: its own random stream, at the origin, source direction
    state, gamma = photon_stream(key, photon)
    g = par[P_G]
    albedo = par[P_ALB]
    analog = ipar[I_ANALOG] != 0
    track = ipar[I_TRACK] != 0
    x = 0.0
    y = 0.0
    z = 0.0
    state, ux, uy, uz = source_direction(state, gamma, ipar[I_SCENE] == SCENE_PENCIL)
    weight = 1.0
    scatterings = 0
    a_abs = 0.0
    a_esc = 0.0
    a_out = 0.0
    a_z = 0.0
    a_z2 = 0.0
    a_rho2 = 0.0
    a_r2 = 0.0
    a_nscat = 0.0
    events = 0
    while True:
        # Sample the free path: d = -ln(xi), exponential in mean free paths (sigma_t = 1)
        state, xi = next_uniform(state, gamma)
        free_path = -math.log(xi)
        # Track-length estimator: score the whole flight before moving
        if track:
            score_track(x, y, z, ux, uy, uz, free_path, weight, scatterings, par, ipar,
                        spatial_tally, crossings)
        # Move to the next collision; escape test at the cut-off sphere
        x += free_path * ux
        y += free_path * uy
        z += free_path * uz
        r2 = x * x + y * y + z * z
        if r2 >= par[P_CUT2]:
            a_esc += weight
            break
        events += 1
        # Collision: find its spatial bin; record it (tests only: path is None otherwise)
        space_index, rho = space_bin(x, y, z, par, ipar)
        if path is not None:
            record_collision(path, events, x, y, z, ux, uy, uz, weight, space_index, rho,
                             par, ipar)
        # Collision estimator: score the weight arriving at the collision
        if space_index >= 0:
            score_collision(x, y, z, ux, uy, uz, weight, scatterings, space_index, rho, par,
                            ipar, spatial_tally, radiance_tally)
        # Absorption: analog (all or nothing) or implicit capture; score its moments
        state, absorbed = absorbed_weight(state, gamma, weight, analog, albedo)
        if absorbed > 0.0:
            a_abs += absorbed
            if space_index < 0:
                a_out += absorbed
            a_z += absorbed * z
            a_z2 += absorbed * z * z
            a_rho2 += absorbed * (x * x + y * y)
            a_r2 += absorbed * r2
            a_nscat += absorbed * scatterings
            if analog:
                break
            weight -= absorbed
        # Russian roulette below the weight threshold (ends the photon at weight 0)
        state, weight = russian_roulette(state, gamma, weight, par)
        if weight <= 0.0:
            break
        # Scatter: sample the HG deflection and a uniform azimuth, rotate the direction
        state, ux, uy, uz = scatter(state, gamma, ux, uy, uz, g)
        scatterings += 1
    # The photon's scalars
    photon_scalars[SC_ABS] = a_abs
    photon_scalars[SC_ESC] = a_esc
    photon_scalars[SC_OUT] = a_out
    photon_scalars[SC_Z] = a_z
    photon_scalars[SC_Z2] = a_z2
    photon_scalars[SC_RHO2] = a_rho2
    photon_scalars[SC_R2] = a_r2
    photon_scalars[SC_NSCAT] = a_nscat
    return events


# ======================= numba only: batch drivers and the backend =======================


@njit(parallel=True, cache=True)
def trace_batches(key, starts, counts, par, ipar, spatial_tally, radiance_tally, scalar_sums,
                  events, crossings_len, reset):
    """Trace several batches in parallel, batch p into spatial_tally[p], radiance_tally[p],
    scalar_sums[p] (sums of the photons' scalars and of their squares) and events[p]
    (cleared first when ``reset``, else continued: a batch may be traced in slices)."""
    for p in prange(len(starts)):
        if reset:
            spatial_tally[p, :, :] = 0.0
            radiance_tally[p, :] = 0.0
            scalar_sums[p, :, :] = 0.0
            events[p] = 0
        crossings = np.empty(crossings_len)
        photon_scalars = np.empty(NSC)
        batch_events = 0
        for i in range(starts[p], starts[p] + counts[p]):
            batch_events += trace_photon(key, i, par, ipar, spatial_tally[p],
                                         radiance_tally[p], crossings, photon_scalars, None)
            for q in range(NSC):
                scalar_sums[p, 0, q] += photon_scalars[q]
                scalar_sums[p, 1, q] += photon_scalars[q] * photon_scalars[q]
        events[p] += batch_events


@njit(cache=True)
def trace_paths(key, first, par, ipar, spatial_tally, radiance_tally, crossings, paths,
                photon_scalars, events):
    """Trace photons first, first + 1, ... (one per row of ``paths``), recording each one's
    first collisions into paths[i] and its scalars and collisions into photon_scalars[i],
    events[i]; the tallies are scratch."""
    for i in range(paths.shape[0]):
        events[i] = trace_photon(key, first + i, par, ipar, spatial_tally, radiance_tally,
                                 crossings, photon_scalars[i], paths[i])


class NumbaBackend:
    """Runs batches on CPU threads, as many at once as there are threads.

    ``record_path`` > 0 (tests): :meth:`trace_paths` records that many collisions per photon,
    as the OpenCL backend's ``record_path`` does; batches are traced without recording.
    """

    name = "numba"

    def __init__(self, par: np.ndarray, ipar: np.ndarray, threads: int = 0,
                 record_path: int = 0):
        import numba

        from scatterlib.kernel_params import (
            crossings_buffer_len, n_radiance, n_radiance_blocks, n_space, n_spatial_rows,
        )

        numba.set_num_threads(threads or numba.config.NUMBA_NUM_THREADS)
        self.width = numba.get_num_threads()
        self.par, self.ipar = par, ipar
        self.record_path = int(record_path)
        self.crossings_len = crossings_buffer_len(ipar)
        self.spatial_tally = np.zeros((self.width, n_spatial_rows(ipar), n_space(ipar)))
        self.radiance_tally = np.zeros((self.width, n_radiance_blocks(ipar) * n_radiance(ipar)))
        self.scalar_sums = np.zeros((self.width, 2, NSC))
        self.events = np.zeros(self.width, dtype=np.int64)
        # compile (or load from the cache) now, so trace_seconds times tracing alone
        empty = np.zeros(1, dtype=np.int64)
        trace_batches(np.uint64(0), empty, empty, par, ipar, self.spatial_tally[:1],
                      self.radiance_tally[:1], self.scalar_sums[:1], self.events[:1],
                      self.crossings_len, True)

    def attrs(self) -> dict:
        return {"device": f"CPU, {self.width} numba threads"}

    def run(self, key, starts: np.ndarray, counts: np.ndarray):
        """Yield (spatial_tally, radiance_tally, scalar_sums, events) of each batch, in
        order, ``width`` batches at a time (views, valid until the next)."""
        for w0 in range(0, len(starts), self.width):
            s = starts[w0:w0 + self.width]
            c = counts[w0:w0 + self.width]
            k = len(s)
            # slices of at most SLICE photons per batch, photons in the same order, so that
            # Ctrl-C/SIGTERM (handled between numba calls) answers within about a second
            for off in range(0, int(c.max()), SLICE):
                trace_batches(key, s + off, np.clip(c - off, 0, SLICE), self.par, self.ipar,
                              self.spatial_tally[:k], self.radiance_tally[:k],
                              self.scalar_sums[:k], self.events[:k], self.crossings_len,
                              off == 0)
            for p in range(k):
                yield (self.spatial_tally[p], self.radiance_tally[p], self.scalar_sums[p],
                       int(self.events[p]))

    def trace_paths(self, key, first: int, n: int):
        """(paths, photon_scalars, events) of photons first .. first + n - 1 (tests).

        paths: (n, record_path, PATH_LEN), the first collisions (kernel_params.PATH_*
        columns), NaN rows after a photon's last collision; photon_scalars: (n, NSC);
        events: (n,) collisions. Needs ``record_path > 0``.
        """
        assert self.record_path > 0
        paths = np.full((n, self.record_path, PATH_LEN), np.nan)
        photon_scalars = np.zeros((n, NSC))
        events = np.zeros(n, dtype=np.int64)
        trace_paths(np.uint64(key), np.int64(first), self.par, self.ipar,
                    np.zeros_like(self.spatial_tally[0]), np.zeros_like(self.radiance_tally[0]),
                    np.empty(self.crossings_len), paths, photon_scalars, events)
        return paths, photon_scalars, events
