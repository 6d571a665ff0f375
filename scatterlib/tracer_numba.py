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


@njit(cache=True, _nrt=False)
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


@njit(cache=True, _nrt=False)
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


@njit(cache=True, inline='always')
def radial_bin(radius, par, ipar):
    """Radial bin of a distance from the axis (pencil) or the origin (point), as space_bin
    bins it; n1 = ipar[I_N1] outside the grid."""
    if radius >= par[P_MAX1]:
        return ipar[I_N1]
    return min(int(radius / par[P_D1]), ipar[I_N1] - 1)


@njit(cache=True, inline='always')
def z_bin(z, par, ipar):
    """z slab of a height (pencil), as space_bin bins it; -1 below the grid, n2 = ipar[I_N2]
    above it."""
    zz = (z - par[P_ZMIN]) / par[P_D2]
    if zz < 0.0:
        return -1
    if zz >= ipar[I_N2]:
        return ipar[I_N2]
    return int(zz)


@njit(cache=True, inline='always')
def score_segment(space_index, length, weight, scatterings, order_row, split_row,
                  spatial_tally):
    """Track-length estimator, one piece of a flight inside one bin: add weight x length to
    the fluence, to the uncollided fluence before the first scattering and to the rows of
    the flight's scattering order (order_row, split_row from :func:`order_rows`; -1: none)."""
    spatial_tally[T_FLUENCE, space_index] += weight * length
    if scatterings == 0:
        spatial_tally[T_UNCOLLIDED, space_index] += weight * length
    if order_row >= 0:
        spatial_tally[order_row + T_FLUENCE, space_index] += weight * length
    if split_row >= 0:
        spatial_tally[split_row, space_index] += weight * length


@njit(cache=True, inline='always', _nrt=False)
def score_radial(t0, t1, ir0, ir1, iz, tc, h2, inv_a, weight, scatterings, order_row,
                 split_row, par, ipar, spatial_tally):
    """Track-length estimator of the piece [t0, t1] of a flight that stays in z slab ``iz``
    (the point scene: its one slab), its ends in radial bins ir0 and ir1 (n1: outside).

    The piece's squared distance from the axis or origin is (t - tc)^2 / inv_a + h2. Its
    length inside the surface of radius k d1 is L_k = |[tc - s_k, tc + s_k] & [t0, t1]|,
    s_k = sqrt((k^2 d1^2 - h2) inv_a), and radial bin b holds L_{b+1} - L_b. The bins are
    walked from the outside in: from the outer end's bin (where L_{b+1} = t1 - t0) down to
    the innermost bin the piece reaches, the surfaces below the inner end's bin being
    reached only where the closest approach tc lies on the piece with h2 < k^2 d1^2. Each
    L_k is one square root, no surface is crossed twice, nothing is sorted; L_k is clamped
    to [0, L_{k+1}], so every length is >= 0 and the lengths add up to t1 - t0."""
    n1 = ipar[I_N1]
    n2 = ipar[I_N2]
    d1 = par[P_D1]
    inner = min(ir0, ir1)
    outer = max(ir0, ir1)
    passes = t0 < tc < t1  # the closest approach lies on the piece
    # Start: the outer end's bin (or the grid's outer surface)
    b = outer
    l_hi = t1 - t0  # L_{b+1}: the whole piece lies inside surface b + 1
    if outer >= n1:
        r_k = n1 * d1
        if not (inner < n1 or (passes and r_k * r_k > h2)):
            return
        s = math.sqrt(max((r_k * r_k - h2) * inv_a, 0.0))
        l_hi = max(min(tc + s, t1) - max(tc - s, t0), 0.0)
        b = n1 - 1
    # Inward: bin b holds L_{b+1} - L_b while the piece reaches inside surface b
    while b > 0:
        r_k = b * d1
        if not (b > inner or (passes and r_k * r_k > h2)):
            break
        s = math.sqrt(max((r_k * r_k - h2) * inv_a, 0.0))
        l_lo = min(max(min(tc + s, t1) - max(tc - s, t0), 0.0), l_hi)
        score_segment(b * n2 + iz, l_hi - l_lo, weight, scatterings, order_row, split_row,
                      spatial_tally)
        l_hi = l_lo
        b -= 1
    # The innermost bin reached holds the rest
    score_segment(b * n2 + iz, l_hi, weight, scatterings, order_row, split_row,
                  spatial_tally)


@njit(cache=True, inline='always', _nrt=False)
def score_track(flight, par, ipar, spatial_tally):
    """Track-length estimator of fluence: add weight x (length of the flight inside each bin).

    ``flight`` = (x, y, z, ux, uy, uz, free_path, space_index, space_index_end, weight,
    scatterings): it starts at (x, y, z) and ends free_path further along u, its ends in
    spatial bins space_index and space_index_end (:func:`space_bin`, -1 outside the grid;
    the point scene takes its radial bins from them, the pencil bins its ends itself). Its
    squared distance from the axis (pencil) or the origin (point) is a (t - tc)^2 + h2.
    The pencil's flight crosses the z planes in order; each piece between two of them
    (the point scene: the whole flight) is scored by :func:`score_radial`. No crossing is
    sorted; lengths are exact to rounding (docs/physics.md, "Estimators and
    normalisation")."""
    x, y, z, ux, uy, uz, free_path, space_index, space_index_end, weight, scatterings = flight
    order_row, split_row = order_rows(scatterings, ipar)
    pencil = ipar[I_SCENE] == SCENE_PENCIL
    n1 = ipar[I_N1]
    n2 = ipar[I_N2]
    # The flight's quadratic: closest approach tc to the axis or origin, h2 there
    if pencil:
        iz = z_bin(z, par, ipar)
        iz_end = z_bin(z + free_path * uz, par, ipar)
        if (iz < 0 and iz_end < 0) or (iz >= n2 and iz_end >= n2):
            return
        a = ux * ux + uy * uy
        bh = x * ux + y * uy
        c0 = x * x + y * y
    else:
        a = 1.0
        bh = x * ux + y * uy + z * uz
        c0 = x * x + y * y + z * z
    tc = 0.0
    h2 = c0
    inv_a = 1.0
    if a > 0.0:
        if pencil:
            inv_a = 1.0 / a
        tc = -bh * inv_a
        h2 = max(c0 + bh * tc, 0.0)
    if not pencil:  # one slab: the whole flight, radial bins from the spatial bins
        ir = space_index if space_index >= 0 else n1
        ir_end = space_index_end if space_index_end >= 0 else n1
        score_radial(0.0, free_path, ir, ir_end, 0, tc, h2, inv_a, weight, scatterings,
                     order_row, split_row, par, ipar, spatial_tally)
        return
    # Pencil: the pieces between the z planes the flight crosses, in order
    ir = radial_bin(math.sqrt(c0), par, ipar)
    step = 1 if iz_end > iz else -1
    t0 = 0.0
    for j in range(abs(iz_end - iz) + 1):
        if iz != iz_end:  # the piece ends on the next plane
            k = iz + 1 if step > 0 else iz
            t1 = min(max((par[P_ZMIN] + k * par[P_D2] - z) / uz, t0), free_path)
        else:  # the last piece ends with the flight
            t1 = free_path
        x1 = x + t1 * ux
        y1 = y + t1 * uy
        ir1 = radial_bin(math.sqrt(x1 * x1 + y1 * y1), par, ipar)
        if 0 <= iz < n2:
            score_radial(t0, t1, ir, ir1, iz, tc, h2, inv_a, weight, scatterings, order_row,
                         split_row, par, ipar, spatial_tally)
        t0 = t1
        ir = ir1
        iz += step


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


@njit(cache=True, _nrt=False)
def russian_roulette(state, gamma, weight, par):
    """(state, weight): below the threshold a photon survives with probability p_surv and
    weight w / p_surv, else its weight becomes 0 (unbiased). Weight 0 (albedo 0) stays 0."""
    if weight < par[P_RTHR] and weight > 0.0:
        state, xi = next_uniform(state, gamma)
        weight = weight / par[P_RSURV] if xi < par[P_RSURV] else 0.0
    return state, weight


@njit(cache=True, _nrt=False)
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


@njit(cache=True, _nrt=False)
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


@njit(cache=True, _nrt=False)
def trace_photon(key, photon, par, ipar, spatial_tally, radiance_tally, photon_scalars,
                 path):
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
    space_index, radius = space_bin(x, y, z, par, ipar)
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
    # The track-length estimator scores each flight one step later, once its ends and bins
    # are long computed: its branches then resolve off the photon's chain of dependent
    # steps (scored at once, it cost 1.5x the time; docs/opencl.md, "Speed")
    flight = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, space_index, space_index, 0.0, scatterings)
    flight_pending = False
    while True:
        # Sample the free path: d = -ln(xi), exponential in mean free paths (sigma_t = 1)
        state, xi = next_uniform(state, gamma)
        free_path = -math.log(xi)
        # Track-length estimator: score the previous flight
        if flight_pending:
            score_track(flight, par, ipar, spatial_tally)
        # Move to the next collision, find its spatial bin; the flight made
        x0, y0, z0, space_index0 = x, y, z, space_index
        x += free_path * ux
        y += free_path * uy
        z += free_path * uz
        space_index, radius = space_bin(x, y, z, par, ipar)
        flight = (x0, y0, z0, ux, uy, uz, free_path, space_index0, space_index, weight,
                  scatterings)
        flight_pending = track
        # Escape test at the cut-off sphere
        r2 = x * x + y * y + z * z
        if r2 >= par[P_CUT2]:
            a_esc += weight
            break
        events += 1
        # Collision: record it (tests only: path is None otherwise)
        if path is not None:
            record_collision(path, events, x, y, z, ux, uy, uz, weight, space_index, radius,
                             par, ipar)
        # Collision estimator: score the weight arriving at the collision
        if space_index >= 0:
            score_collision(x, y, z, ux, uy, uz, weight, scatterings, space_index, radius, par,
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
    # Track-length estimator: score the last flight
    if flight_pending:
        score_track(flight, par, ipar, spatial_tally)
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
                  events, reset):
    """Trace several batches in parallel, batch p into spatial_tally[p], radiance_tally[p],
    scalar_sums[p] (sums of the photons' scalars and of their squares) and events[p]
    (cleared first when ``reset``, else continued: a batch may be traced in slices)."""
    for p in prange(len(starts)):
        if reset:
            spatial_tally[p, :, :] = 0.0
            radiance_tally[p, :] = 0.0
            scalar_sums[p, :, :] = 0.0
            events[p] = 0
        photon_scalars = np.empty(NSC)
        batch_events = 0
        for i in range(starts[p], starts[p] + counts[p]):
            batch_events += trace_photon(key, i, par, ipar, spatial_tally[p],
                                         radiance_tally[p], photon_scalars, None)
            for q in range(NSC):
                scalar_sums[p, 0, q] += photon_scalars[q]
                scalar_sums[p, 1, q] += photon_scalars[q] * photon_scalars[q]
        events[p] += batch_events


@njit(cache=True)
def trace_paths(key, first, par, ipar, spatial_tally, radiance_tally, paths, photon_scalars,
                events):
    """Trace photons first, first + 1, ... (one per row of ``paths``), recording each one's
    first collisions into paths[i] and its scalars and collisions into photon_scalars[i],
    events[i]; the tallies are scratch."""
    for i in range(paths.shape[0]):
        events[i] = trace_photon(key, first + i, par, ipar, spatial_tally, radiance_tally,
                                 photon_scalars[i], paths[i])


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
            n_radiance, n_radiance_blocks, n_space, n_spatial_rows,
        )

        numba.set_num_threads(threads or numba.config.NUMBA_NUM_THREADS)
        self.width = numba.get_num_threads()
        self.par, self.ipar = par, ipar
        self.record_path = int(record_path)
        self.spatial_tally = np.zeros((self.width, n_spatial_rows(ipar), n_space(ipar)))
        self.radiance_tally = np.zeros((self.width, n_radiance_blocks(ipar) * n_radiance(ipar)))
        self.scalar_sums = np.zeros((self.width, 2, NSC))
        self.events = np.zeros(self.width, dtype=np.int64)
        # compile (or load from the cache) now, so trace_seconds times tracing alone
        empty = np.zeros(1, dtype=np.int64)
        trace_batches(np.uint64(0), empty, empty, par, ipar, self.spatial_tally[:1],
                      self.radiance_tally[:1], self.scalar_sums[:1], self.events[:1], True)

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
                              self.scalar_sums[:k], self.events[:k], off == 0)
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
                    paths, photon_scalars, events)
        return paths, photon_scalars, events
