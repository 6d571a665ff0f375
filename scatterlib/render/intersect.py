"""Ray-shape intersection and smooth-dielectric optics (numba kernels).

:func:`intersect` finds the nearest hit in (tmin, tmax) over all shapes of the packed scene
(:mod:`scatterlib.render.layout`), skipping the boundaries of other containers while the
ray is inside container ``cur`` (containers do not overlap). Normals are unit geometric
normals; their orientation is not relied upon (callers flip them against the ray).
All arithmetic is float64.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from scatterlib.render.layout import (
    KIND_DIELECTRIC, SF_H, SF_N, SF_P, SF_R, SF_S, SHAPE_BOX, SHAPE_HALFSPACE, SHAPE_MESH,
    SHAPE_RECT, SHAPE_SLAB, SHAPE_SPHERE, SI_KIND, SI_NODE0, SI_TYPE,
)

INF = math.inf
_JIT = dict(cache=True, error_model="numpy")


@njit(**_JIT)
def _plane(ox, oy, oz, dx, dy, dz, px, py, pz, nx, ny, nz, tmin, tmax):
    den = dx * nx + dy * ny + dz * nz
    if den == 0.0:
        return INF
    t = ((px - ox) * nx + (py - oy) * ny + (pz - oz) * nz) / den
    if t > tmin and t < tmax:
        return t
    return INF


@njit(**_JIT)
def _sphere(ox, oy, oz, dx, dy, dz, cx, cy, cz, r, tmin, tmax):
    # Hearn-Baker form of the discriminant (stable for distant origins), unit d.
    fx, fy, fz = ox - cx, oy - cy, oz - cz
    b = fx * dx + fy * dy + fz * dz
    lx, ly, lz = fx - b * dx, fy - b * dy, fz - b * dz
    disc = r * r - (lx * lx + ly * ly + lz * lz)
    if disc < 0.0:
        return INF, 0.0, 0.0, 0.0
    c = fx * fx + fy * fy + fz * fz - r * r
    q = -b - math.copysign(math.sqrt(disc), b)
    t0 = c / q if q != 0.0 else 0.0
    t1 = q
    if t0 > t1:
        t0, t1 = t1, t0
    t = INF
    if t0 > tmin and t0 < tmax:
        t = t0
    elif t1 > tmin and t1 < tmax:
        t = t1
    if t == INF:
        return INF, 0.0, 0.0, 0.0
    inv = 1.0 / r
    return t, (ox + t * dx - cx) * inv, (oy + t * dy - cy) * inv, (oz + t * dz - cz) * inv


@njit(**_JIT)
def _box(ox, oy, oz, dx, dy, dz, f, tmin, tmax):
    cx, cy, cz = f[SF_P], f[SF_P + 1], f[SF_P + 2]
    R = f[SF_R:SF_R + 9]
    rx, ry, rz = ox - cx, oy - cy, oz - cz
    # local = R^T (o - c): row i of R^T is column i of R
    lo = (R[0] * rx + R[3] * ry + R[6] * rz, R[1] * rx + R[4] * ry + R[7] * rz,
          R[2] * rx + R[5] * ry + R[8] * rz)
    ld = (R[0] * dx + R[3] * dy + R[6] * dz, R[1] * dx + R[4] * dy + R[7] * dz,
          R[2] * dx + R[5] * dy + R[8] * dz)
    tn, tf = -INF, INF
    an, af = -1, -1
    sn, sf = 0.0, 0.0
    for i in range(3):
        h = f[SF_H + i]
        if ld[i] == 0.0:
            if lo[i] < -h or lo[i] > h:
                return INF, 0.0, 0.0, 0.0
            continue
        inv = 1.0 / ld[i]
        t1 = (-h - lo[i]) * inv
        t2 = (h - lo[i]) * inv
        s1 = -1.0
        if t1 > t2:
            t1, t2 = t2, t1
            s1 = 1.0
        if t1 > tn:
            tn, an, sn = t1, i, s1
        if t2 < tf:
            tf, af, sf = t2, i, -s1
    if tn > tf:
        return INF, 0.0, 0.0, 0.0
    if tn > tmin and tn < tmax:
        t, a, s = tn, an, sn
    elif tf > tmin and tf < tmax:
        t, a, s = tf, af, sf
    else:
        return INF, 0.0, 0.0, 0.0
    # world normal = s * column a of R
    return t, s * R[a], s * R[3 + a], s * R[6 + a]


@njit(**_JIT)
def _rect(ox, oy, oz, dx, dy, dz, f, tmin, tmax):
    nx, ny, nz = f[SF_N], f[SF_N + 1], f[SF_N + 2]
    t = _plane(ox, oy, oz, dx, dy, dz, f[SF_P], f[SF_P + 1], f[SF_P + 2], nx, ny, nz, tmin, tmax)
    if t == INF:
        return INF
    px = ox + t * dx - f[SF_P]
    py = oy + t * dy - f[SF_P + 1]
    pz = oz + t * dz - f[SF_P + 2]
    R = f[SF_R:SF_R + 9]
    u = px * R[0] + py * R[3] + pz * R[6]
    v = px * R[1] + py * R[4] + pz * R[7]
    if abs(u) <= f[SF_H] and abs(v) <= f[SF_H + 1]:
        return t
    return INF


@njit(**_JIT)
def _tri(ox, oy, oz, dx, dy, dz, T, j, tmin, tmax):
    ax, ay, az = T[j, 0], T[j, 1], T[j, 2]
    e1x, e1y, e1z = T[j, 3] - ax, T[j, 4] - ay, T[j, 5] - az
    e2x, e2y, e2z = T[j, 6] - ax, T[j, 7] - ay, T[j, 8] - az
    px = dy * e2z - dz * e2y
    py = dz * e2x - dx * e2z
    pz = dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if det == 0.0:
        return INF
    inv = 1.0 / det
    tx, ty, tz = ox - ax, oy - ay, oz - az
    u = (tx * px + ty * py + tz * pz) * inv
    if u < 0.0 or u > 1.0:
        return INF
    qx = ty * e1z - tz * e1y
    qy = tz * e1x - tx * e1z
    qz = tx * e1y - ty * e1x
    v = (dx * qx + dy * qy + dz * qz) * inv
    if v < 0.0 or u + v > 1.0:
        return INF
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    if t > tmin and t < tmax:
        return t
    return INF


@njit(**_JIT)
def _aabb(ox, oy, oz, ix, iy, iz, B, node, tmin, tmax):
    t1 = (B[node, 0] - ox) * ix
    t2 = (B[node, 3] - ox) * ix
    lo = min(t1, t2)
    hi = max(t1, t2)
    t1 = (B[node, 1] - oy) * iy
    t2 = (B[node, 4] - oy) * iy
    lo = max(lo, min(t1, t2))
    hi = min(hi, max(t1, t2))
    t1 = (B[node, 2] - oz) * iz
    t2 = (B[node, 5] - oz) * iz
    lo = max(lo, min(t1, t2))
    hi = min(hi, max(t1, t2))
    # NaN from 0 * inf (origin on a slab plane, parallel ray) counts as overlap
    return not (hi < lo or hi <= tmin or lo >= tmax)


@njit(**_JIT)
def _mesh(ox, oy, oz, dx, dy, dz, root, T, B, I, tmin, tmax):
    ix = 1.0 / dx if dx != 0.0 else INF
    iy = 1.0 / dy if dy != 0.0 else INF
    iz = 1.0 / dz if dz != 0.0 else INF
    stack = np.empty(64, dtype=np.int64)
    sp = 0
    stack[sp] = root
    sp += 1
    best = tmax
    bj = -1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        if not _aabb(ox, oy, oz, ix, iy, iz, B, node, tmin, best):
            continue
        cnt = I[node, 1]
        if cnt > 0:
            first = I[node, 0]
            for j in range(first, first + cnt):
                t = _tri(ox, oy, oz, dx, dy, dz, T, j, tmin, best)
                if t < best:
                    best = t
                    bj = j
        else:
            stack[sp] = root + I[node, 0]
            sp += 1
            stack[sp] = root + I[node, 2]
            sp += 1
    if bj < 0:
        return INF, 0.0, 0.0, 0.0
    e1x, e1y, e1z = T[bj, 3] - T[bj, 0], T[bj, 4] - T[bj, 1], T[bj, 5] - T[bj, 2]
    e2x, e2y, e2z = T[bj, 6] - T[bj, 0], T[bj, 7] - T[bj, 1], T[bj, 8] - T[bj, 2]
    nx = e1y * e2z - e1z * e2y
    ny = e1z * e2x - e1x * e2z
    nz = e1x * e2y - e1y * e2x
    inv = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz)
    return best, nx * inv, ny * inv, nz * inv


@njit(**_JIT)
def intersect_shape(k, ox, oy, oz, dx, dy, dz, tmin, tmax, shp_i, shp_f, tri, bvh_f, bvh_i):
    """(t, nx, ny, nz) of the nearest hit of shape ``k`` in (tmin, tmax); t = inf if none."""
    typ = shp_i[k, SI_TYPE]
    f = shp_f[k]
    if typ == SHAPE_SPHERE:
        return _sphere(ox, oy, oz, dx, dy, dz, f[SF_P], f[SF_P + 1], f[SF_P + 2], f[SF_S],
                       tmin, tmax)
    if typ == SHAPE_HALFSPACE or typ == SHAPE_SLAB:
        nx, ny, nz = f[SF_N], f[SF_N + 1], f[SF_N + 2]
        t = _plane(ox, oy, oz, dx, dy, dz, f[SF_P], f[SF_P + 1], f[SF_P + 2], nx, ny, nz,
                   tmin, tmax)
        if typ == SHAPE_SLAB:
            h = f[SF_S]
            t2 = _plane(ox, oy, oz, dx, dy, dz, f[SF_P] - h * nx, f[SF_P + 1] - h * ny,
                        f[SF_P + 2] - h * nz, nx, ny, nz, tmin, min(tmax, t))
            if t2 < t:
                return t2, -nx, -ny, -nz
        return t, nx, ny, nz
    if typ == SHAPE_BOX:
        return _box(ox, oy, oz, dx, dy, dz, f, tmin, tmax)
    if typ == SHAPE_RECT:
        return _rect(ox, oy, oz, dx, dy, dz, f, tmin, tmax), f[SF_N], f[SF_N + 1], f[SF_N + 2]
    if typ == SHAPE_MESH:
        return _mesh(ox, oy, oz, dx, dy, dz, shp_i[k, SI_NODE0], tri, bvh_f, bvh_i, tmin, tmax)
    return INF, 0.0, 0.0, 0.0


@njit(**_JIT)
def intersect(ox, oy, oz, dx, dy, dz, tmin, tmax, cur, shp_i, shp_f, tri, bvh_f, bvh_i):
    """Nearest hit over the scene: (t, shape, nx, ny, nz); shape = -1 and t = tmax if none.

    Inside container ``cur`` (>= 0) the boundaries of the other containers are skipped.
    """
    best = tmax
    bk = -1
    bnx, bny, bnz = 0.0, 0.0, 0.0
    for k in range(shp_i.shape[0]):
        if cur >= 0 and k != cur and shp_i[k, SI_KIND] <= KIND_DIELECTRIC:
            continue
        t, nx, ny, nz = intersect_shape(k, ox, oy, oz, dx, dy, dz, tmin, best, shp_i, shp_f,
                                        tri, bvh_f, bvh_i)
        if t < best:
            best, bk, bnx, bny, bnz = t, k, nx, ny, nz
    return best, bk, bnx, bny, bnz


@njit(**_JIT)
def fresnel(cos_i, eta):
    """Unpolarised Fresnel reflectance of a smooth interface and the refracted cosine.

    ``cos_i`` > 0 is the incident cosine, ``eta`` = n_incident / n_transmitted. Returns
    (F, cos_t); F = 1 and cos_t = 0 under total internal reflection.
    """
    sin2_t = eta * eta * (1.0 - cos_i * cos_i)
    if sin2_t >= 1.0:
        return 1.0, 0.0
    cos_t = math.sqrt(1.0 - sin2_t)
    rs = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    rp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    return 0.5 * (rs * rs + rp * rp), cos_t
