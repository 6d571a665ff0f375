"""Track-length estimator without sorting: the walk against the sorted crossings it replaced.

``score_track`` (both backends) walks the bins a flight crosses: the pencil's z planes in
order, and within each z slab the radial bins from the outside in, bin b holding
L_{b+1} - L_b (L_k: the flight's length inside the surface of radius k d1). The estimator it
replaced found every crossing of the flight with a bin boundary, sorted them and scored each
piece in the bin of its midpoint; that implementation is kept here, verbatim in substance,
as the reference (``sorted_crossings_reference``). Both must give the same tallies to
rounding, for both scenes, on random flights and on the degenerate ones: through the centre
or the axis, along the axis, tangent to a sphere or cylinder, starting or ending on a
boundary, starting outside the grid.

The bound (deterministic checks, fixed seeds; no statistics): both methods compute the same
crossing distances t by different formulas. With L = |start| + free_path + r_max (mfp) and s
the half-chord of a surface (t = tc +- s), a crossing is found with absolute error below
c eps L (1 + L / s): eps L from forming tc and t, eps L^2 / s from the square root near
s = 0 (d sqrt(x) = dx / (2 sqrt x), dx ~ eps L^2). A bin's value is a difference of at most
four such distances, so |walk - reference| <= 64 eps L (1 + L / s_min) per bin (c = 16; the
largest c seen is 0.12), s_min the smallest |half-chord| of the surfaces near the flight's
line (for a surface it misses, the distance to tangency in the same units). Where s_min is itself of the order of the rounding (tangent flights), whether the
chord exists at all is decided by rounding, differently by the two methods: the chord has
length 2 s <= 2 sqrt(eps') L with eps' ~ 16 eps, so the bound is capped at 8 sqrt(eps) L
there; the tangent cases below are built so that one of them is tangent exactly (the chord
does not exist in either method) and the others within rounding. A wrong bin, a missed or
doubled crossing or a wrong sign moves a whole piece, 1e-3 to 10 mfp, 1e4 times the largest
bound of a non-tangent flight.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scatterlib.config import make_config
from scatterlib.kernel_params import (
    I_N1, I_N2, I_SCENE, P_D1, P_D2, P_MAX1, P_ZMIN, SCENE_PENCIL, T_FLUENCE, T_MULTIPLE,
    T_ORDER, T_SINGLE, T_UNCOLLIDED, build_params, n_space, n_spatial_rows,
)
from scatterlib.tracer_numba import order_rows, score_track, space_bin
from tests.conftest import opencl_available

EPS = np.finfo(float).eps
pytestmark = pytest.mark.slow  # 3000 flights per grid through the jitted walk, ~10 s


# ------------------------- the reference: sorted crossings -------------------------


def _add_roots(a, b, c, tmax, crossings):
    """Roots of a t^2 + b t + c = 0 in (0, tmax), appended to ``crossings``."""
    disc = b * b - 4.0 * a * c
    if disc <= 0.0:
        return
    q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
    if q == 0.0:
        return
    for t in (q / a, c / q):
        if 0.0 < t < tmax:
            crossings.append(t)


def sorted_crossings_reference(x, y, z, ux, uy, uz, free_path, weight, scatterings, par,
                               ipar, spatial_tally):
    """The track-length estimator as it was: all crossings, sorted, midpoints binned."""
    pencil = ipar[I_SCENE] == SCENE_PENCIL
    rmax = par[P_MAX1]
    if pencil:
        z1 = z + free_path * uz
        zmin = par[P_ZMIN]
        zmax = zmin + ipar[I_N2] * par[P_D2]
        if (z < zmin and z1 < zmin) or (z >= zmax and z1 >= zmax):
            return
        a, b, c0 = ux * ux + uy * uy, 2.0 * (x * ux + y * uy), x * x + y * y
    else:
        a, b, c0 = 1.0, 2.0 * (x * ux + y * uy + z * uz), x * x + y * y + z * z
    tmin = min(max(-b / (2.0 * a), 0.0), free_path) if a > 0.0 else 0.0
    q_lo = a * tmin * tmin + b * tmin + c0
    if q_lo >= rmax * rmax:
        return
    q_hi = max(c0, a * free_path * free_path + b * free_path + c0)
    crossings = [0.0]
    if a > 0.0:
        k0 = max(1, int(math.sqrt(max(q_lo, 0.0)) / par[P_D1]))
        k1 = min(int(ipar[I_N1]), int(math.sqrt(q_hi) / par[P_D1]) + 1)
        for k in range(k0, k1 + 1):
            re = k * par[P_D1]
            _add_roots(a, b, c0 - re * re, free_path, crossings)
    if pencil and uz != 0.0:
        zlo, zhi = min(z, z1) - par[P_ZMIN], max(z, z1) - par[P_ZMIN]
        k0 = max(0, int(zlo / par[P_D2]))
        k1 = min(int(ipar[I_N2]), int(zhi / par[P_D2]) + 1)
        for k in range(k0, k1 + 1):
            t = (par[P_ZMIN] + k * par[P_D2] - z) / uz
            if 0.0 < t < free_path:
                crossings.append(t)
    crossings.append(free_path)
    crossings.sort()
    for t0, t1 in zip(crossings[:-1], crossings[1:]):
        length = t1 - t0
        if length <= 0.0:
            continue
        tm = 0.5 * (t0 + t1)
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


# ------------------------- flights -------------------------


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def random_flights(scene, rng, n):
    """Starts in a box a little larger than the grid, isotropic directions, lengths from
    exponential (mean 2 mfp) with some long ones."""
    out = []
    for i in range(n):
        if scene == "point":
            p = rng.uniform(-11.0, 11.0, 3)
        else:
            p = np.array([*rng.uniform(-1.8, 1.8, 2), rng.uniform(-1.5, 3.5)])
        u = _unit(rng.normal(size=3))
        fp = rng.exponential(2.0) if i % 10 else rng.uniform(5.0, 25.0)
        out.append((p, u, fp))
    return out


def special_flights(scene, par, rng):
    """The degenerate flights, as (start, direction, free_path, tangent) tuples."""
    d1 = par[P_D1]
    out = []
    if scene == "point":
        for k in (1, 3, 17, 49):
            r_k = k * d1
            # through the centre: exactly (along an axis) and up to rounding
            out.append((np.array([0.0, 0.0, -r_k - 0.3]), np.array([0.0, 0.0, 1.0]),
                        2 * r_k + 1.0, False))
            p = r_k * 1.3 * _unit(rng.normal(size=3))
            out.append((p, -_unit(p), 2.6 * r_k + 0.5, False))
            # tangent to sphere k: exactly (dyadic grids) or within rounding
            out.append((np.array([-3.0, r_k, 0.0]), np.array([1.0, 0.0, 0.0]), 6.0, True))
            v, w = _unit(rng.normal(size=3)), _unit(rng.normal(size=3))
            w = _unit(w - (w @ v) * v)
            out.append((r_k * v - 2.5 * w, w, 5.0, True))
            # starting on sphere k (inward, outward, tangentially), ending on it (along
            # the radius; tangentially)
            for u, tangent in ((-v, False), (v, False), (w, True),
                               (_unit(rng.normal(size=3)), False)):
                out.append((r_k * v, u, 1.7, tangent))
            out.append((r_k * v + 0.4 * v, -v, 0.4, False))
            out.append((r_k * v - 0.9 * w, w, 0.9, True))
        # from outside the grid, through it and out; outside all along; inside one shell
        out.append((np.array([-15.0, 1.0, 2.0]), np.array([1.0, 0.0, 0.0]), 30.0, False))
        out.append((np.array([-15.0, 12.0, 0.0]), np.array([1.0, 0.0, 0.0]), 30.0, False))
        out.append((np.array([0.05, 0.05, 0.05]), _unit([1, 2, 3]), 0.01, False))
    else:
        zmin, d2, n2 = par[P_ZMIN], par[P_D2], 40
        for k in (1, 4, 15):
            r_k = k * d1
            z0 = zmin + 7 * d2
            # through the axis (exactly: y = uy = 0), along the axis, parallel to it
            out.append((np.array([r_k + 0.2, 0.0, z0]), _unit([-1.0, 0.0, 0.5]),
                        2 * r_k + 1.0, False))
            out.append((np.array([0.0, 0.0, zmin - 0.5]), np.array([0.0, 0.0, 1.0]), 6.0,
                        False))
            out.append((np.array([r_k, 0.0, zmin + 3 * d2]), np.array([0.0, 0.0, -1.0]),
                        2.0, False))
            out.append((np.array([0.3 * r_k, 0.1, z0]), np.array([0.0, 0.0, 1.0]), 1.3, False))
            # tangent to cylinder k
            out.append((np.array([-2.0, r_k, z0]), np.array([0.6, 0.0, 0.8]), 5.0, True))
            out.append((np.array([-2.0, r_k, z0]), np.array([1.0, 0.0, 0.0]), 5.0, True))
            # starting on cylinder k and on a z plane; ending on a plane
            phi = rng.uniform(0, 2 * np.pi)
            on = np.array([r_k * np.cos(phi), r_k * np.sin(phi), zmin + 5 * d2])
            for u in (_unit(rng.normal(size=3)), _unit([-on[0], -on[1], 0.3]),
                      _unit([on[0], on[1], -0.2])):
                out.append((on, u, 1.9, False))
            out.append((np.array([0.2, 0.3, zmin + 2.5 * d2]), _unit([0.3, 0.1, 1.0]),
                        (zmin + 9 * d2 - (zmin + 2.5 * d2)) / _unit([0.3, 0.1, 1.0])[2],
                        False))
        # horizontal flights (uz = 0), one on a z plane
        out.append((np.array([-2.0, 0.4, zmin + 11 * d2]), np.array([1.0, 0.0, 0.0]), 4.0,
                    False))
        out.append((np.array([-2.0, 0.4, 0.37]), _unit([1.0, 0.2, 0.0]), 4.0, False))
        # from below the grid to above it; entirely outside in z
        out.append((np.array([0.1, -0.2, zmin - 1.0]), _unit([0.05, 0.02, 1.0]),
                    n2 * d2 + 2.5, False))
        out.append((np.array([0.1, -0.2, zmin - 1.0]), _unit([0.5, 0.2, -1.0]), 3.0, False))
    return out


def _bound(p, u, fp, par, ipar, tangent):
    """Largest allowed |walk - reference| in any bin (module docstring)."""
    pencil = ipar[I_SCENE] == SCENE_PENCIL
    L = float(np.linalg.norm(p)) + fp + par[P_MAX1]
    q, v = (p[:2], u[:2]) if pencil else (p, u)
    a = float(v @ v)
    if a == 0.0:
        return 64 * EPS * L
    h2 = max(float(q @ q) - float(q @ v) ** 2 / a, 0.0)
    s_min = min((abs(k * par[P_D1] ** 2 * k - h2) / a) ** 0.5
                for k in range(1, int(ipar[I_N1]) + 1))
    bound = 64 * EPS * L * (1.0 + L / max(s_min, 1e-300))
    if tangent or s_min < 1e-6 * L:
        bound = min(bound, 8 * math.sqrt(EPS) * L)
    return bound


SCENE_GRIDS = [
    ("point", {}),
    ("point", {"grid": {"r_max": 12.5, "n_r": 50}}),          # dyadic: exact tangency
    ("pencil", {}),
    ("pencil", {"grid": {"rho_max": 2.0, "n_rho": 16, "z_min": -1.0, "z_max": 4.0,
                         "n_z": 40}}),                       # dyadic boundaries
]


ORDER_SPLIT = 3  # fluence by order 1, 2, >= 3: every row a flight can score is exercised
SCATTERINGS = (0, 1, 2, 5)  # uncollided, once, twice (split row 2), >= K (last split row)


def _setup(scene, extra):
    cfg = make_config(scene=scene, photons=1000, estimator="track-length", orders=True,
                      order_split=ORDER_SPLIT, **extra)
    return build_params(cfg)


def _flights(scene, par, seed):
    rng = np.random.default_rng(seed)
    flights = [(p, u, fp, False) for p, u, fp in random_flights(scene, rng, 3000)]
    return flights + special_flights(scene, par, rng)


def _walk(p, u, fp, weight, scatterings, par, ipar, tally):
    i0, _ = space_bin(*p, par, ipar)
    i1, _ = space_bin(*(p + fp * u), par, ipar)
    score_track((*p, *u, fp, i0, i1, weight, scatterings), par, ipar, tally)


def _expected_rows(scatterings):
    """Rows a flight after ``scatterings`` scatterings scores besides T_FLUENCE."""
    if scatterings == 0:
        return {T_UNCOLLIDED}
    order = T_SINGLE if scatterings == 1 else T_MULTIPLE
    return {order + T_FLUENCE, T_ORDER + min(scatterings, ORDER_SPLIT) - 1}


@pytest.mark.parametrize("scene,extra", SCENE_GRIDS,
                         ids=["point", "point-dyadic", "pencil", "pencil-dyadic"])
def test_walk_equals_sorted_crossings(scene, extra):
    par, ipar = _setup(scene, extra)
    ns, nrows = n_space(ipar), n_spatial_rows(ipar)
    worst = 0.0
    for i, (p, u, fp, tangent) in enumerate(_flights(scene, par, seed=20240614)):
        scatterings = SCATTERINGS[i % len(SCATTERINGS)]
        walk, ref = np.zeros((nrows, ns)), np.zeros((nrows, ns))
        _walk(p, u, fp, 0.7, scatterings, par, ipar, walk)
        sorted_crossings_reference(*p, *u, fp, 0.7, scatterings, par, ipar, ref)
        bound = 0.7 * _bound(p, u, fp, par, ipar, tangent)
        diff = np.abs(walk - ref).max()
        assert diff <= bound, (p, u, fp, diff, bound, np.nonzero(walk - ref))
        # the flight's total length in the grid agrees to rounding, tangent or not
        assert abs(walk[T_FLUENCE].sum() - ref[T_FLUENCE].sum()) <= 64 * EPS * (fp + 1.0)
        # the rows of the flight's scattering order hold the fluence row, bit for bit
        # (the same weight x length is added to each); the other rows stay empty
        rows = _expected_rows(scatterings)
        for row in range(1, nrows):
            expect = walk[T_FLUENCE] if row in rows else 0.0
            np.testing.assert_array_equal(walk[row], expect)
        if not tangent:
            worst = max(worst, diff / bound)
    assert worst < 0.05  # the bound is loose (the largest ratio seen is 0.0073)


def test_exact_tangent_flight_scores_one_bin():
    """Exactly tangent to sphere 5 (dyadic grid): the whole flight inside the grid lies in
    bins >= 5, and both methods agree to the last bit on which bins."""
    par, ipar = _setup("point", SCENE_GRIDS[1][1])
    r5 = 5 * par[P_D1]
    p, u = np.array([-3.0, r5, 0.0]), np.array([1.0, 0.0, 0.0])
    nrows = n_spatial_rows(ipar)
    walk, ref = np.zeros((nrows, 50)), np.zeros((nrows, 50))
    _walk(p, u, 6.0, 1.0, 1, par, ipar, walk)
    sorted_crossings_reference(*p, *u, 6.0, 1.0, 1, par, ipar, ref)
    assert np.all(walk[T_FLUENCE, :5] == 0.0) and walk[T_FLUENCE, 5] > 0.0
    np.testing.assert_array_equal(walk != 0.0, ref != 0.0)
    np.testing.assert_allclose(walk, ref, rtol=0, atol=1e-13)
    assert walk[T_FLUENCE].sum() == pytest.approx(6.0, abs=1e-13)


@pytest.mark.opencl
@pytest.mark.skipif(not opencl_available(), reason="no OpenCL device")
@pytest.mark.parametrize("scene,extra", SCENE_GRIDS,
                         ids=["point", "point-dyadic", "pencil", "pencil-dyadic"])
def test_opencl_walk_equals_numba_walk(scene, extra):
    """The kernel's score_track on the same flights (kernel score_flights, then the
    backend's fold, which forms the totals with orders on): numba's values up to the
    fixed-point rounding, 2^-33 per piece and row (the kernel's arithmetic is numba's,
    operation for operation, without contractions)."""
    import pyopencl as cl

    from scatterlib.tracer_opencl import FIXED_SCALE, OpenCLBackend

    par, ipar = _setup(scene, extra)
    ns, nrows = n_space(ipar), n_spatial_rows(ipar)
    flights = _flights(scene, par, seed=7)
    rows, walk = [], np.zeros((nrows, ns))
    for i, (p, u, fp, _) in enumerate(flights):
        scatterings = SCATTERINGS[i % len(SCATTERINGS)]
        i0, _ = space_bin(*p, par, ipar)
        i1, _ = space_bin(*(p + fp * u), par, ipar)
        rows.append([*p, *u, fp, i0, i1, 0.7, float(scatterings)])
        score_track((*p, *u, fp, i0, i1, 0.7, scatterings), par, ipar, walk)
    be = OpenCLBackend(par, ipar, private_tally=False)
    ctx, queue = be.ctx, be.queue
    flights_buf = cl.Buffer(ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                            hostbuf=np.array(rows, dtype=np.float64))
    cl.Kernel(be.kernel.program, "score_flights")(queue, (1,), (1,), be.par_buf, be.ipar_buf,
                                                  flights_buf, np.int64(len(rows)),
                                                  be.fixed_tally_buf)
    tally, tally_buf = be.slots[0][0], be.slots[0][3]
    be._fold(tally_buf, True)
    cl.enqueue_copy(queue, tally, tally_buf)
    queue.finish()
    kernel = tally[:nrows * ns].reshape(nrows, ns)
    # pieces per bin and row: at most 2 per z piece and surface; 2 x flights is generous
    np.testing.assert_allclose(kernel, walk, rtol=0, atol=2 * len(rows) * 0.5 / FIXED_SCALE)
    assert np.all(kernel[walk == 0.0] == 0.0) and np.all(kernel[walk > 1e-6] != 0.0)
