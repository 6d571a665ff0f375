"""Volumetric path tracer from the camera: next-event estimation with MIS, spectral MIS.

Each camera sample follows one path: free paths and Henyey-Greenstein directions from the
hero channel (:mod:`~scatterlib.render.integrators.common`), at each scattering vertex in an
index-matched medium and at each diffuse surface vertex one next-event estimate towards a
light chosen uniformly among the path tracer's lights (area lights, environment, spots),
combined with the unidirectional hit of the same light by the balance heuristic; smooth
dielectric boundaries reflect or refract with exact Fresnel probabilities. No depth cap:
Russian roulette only, from ``rr_depth`` scattering events on. With ``max_scatter`` N
(layout ``IP_MAXSCATTER``) a path ends where it would scatter an (N+1)-th time (medium or
diffuse surface); its next-event estimate at the N-th vertex and its unscattered flight on
from there (to an emitter or the environment) are kept, so the image is the light scattered
at most N times, the same subset of paths as the light tracer's.

Sample ``s`` of pixel ``p`` uses the random stream ``photon_stream(key, s * npix + p)``;
pixels are independent, so an image does not depend on the number of threads.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from scatterlib.frame import random_azimuth, rotate
from scatterlib.phase import hg_cos_sin, hg_pdf
from scatterlib.render.camera import camera_ray
from scatterlib.render.integrators.common import (
    INF, JIT, flight_update, mean3, renorm, roulette, sample_flight, transmittance,
    unliteral_flags,
)
from scatterlib.render.intersect import fresnel, intersect
from scatterlib.render.layout import (
    C_H, C_W,
    IP_ENV, IP_MAXEVENTS, IP_MAXSCATTER, IP_NPATHLIGHT, IP_RRDEPTH, K_NONFINITE, K_SCATTER,
    K_SEGMENTS, K_TRUNCATED, KIND_DIFFUSE, KIND_EMITTER, KIND_MATCHED, LF_SEL, LF_W,
    LI_PATH, LI_TYPE, LIGHT_RECT, M_G, P_EPS, SF_IOR, SF_LE, SF_RHO, SI_KIND, SI_LIGHT,
    SI_MED,
)
from scatterlib.render.lights import light_pdf, sample_light
from scatterlib.rng import next_uniform, photon_stream

INV_PI = 1.0 / math.pi


@njit(**JIT)
def pick_light(st, gm, lgt_i, n_mine):
    """Uniform choice among the lights flagged LI_PATH (the kernel's own lights)."""
    st, u = next_uniform(st, gm)
    want = min(int(u * n_mine), n_mine - 1)
    seen = 0
    for j in range(lgt_i.shape[0]):
        if lgt_i[j, LI_PATH] == 1:
            if seen == want:
                return st, j
            seen += 1
    return st, -1


@njit(**JIT)
def next_event(st, gm, x, y, z, surface, dx, dy, dz, nx, ny, nz, m, k, cur, beta, r, L, T,
               shp_i, shp_f, med, lgt_i, lgt_f, tri, bvh_f, bvh_i, par, ipar):
    """One light sample from a medium vertex (surface False: phase function of medium m,
    incoming direction d) or a diffuse surface vertex (normal n facing the path, shape k),
    MIS-weighted against the unidirectional hit; adds to L."""
    st, j = pick_light(st, gm, lgt_i, ipar[IP_NPATHLIGHT])
    if j < 0:
        return st
    st, wx, wy, wz, dist, pdf, l0, l1, l2, delta = sample_light(j, x, y, z, st, gm, lgt_i,
                                                                lgt_f, shp_f)
    if pdf <= 0.0:
        return st
    f0 = f1 = f2 = 0.0
    if surface:
        cosn = wx * nx + wy * ny + wz * nz
        if cosn <= 0.0:
            return st
        pd = cosn * INV_PI
        f0 = shp_f[k, SF_RHO] * pd
        f1 = shp_f[k, SF_RHO + 1] * pd
        f2 = shp_f[k, SF_RHO + 2] * pd
        p0 = p1 = p2 = pd
        tmin = 0.0
    else:
        mu = dx * wx + dy * wy + dz * wz
        f0 = hg_pdf(mu, med[m, M_G])
        f1 = hg_pdf(mu, med[m, M_G + 1])
        f2 = hg_pdf(mu, med[m, M_G + 2])
        p0, p1, p2 = f0, f1, f2
        tmin = 0.0
    tmax = dist * (1.0 - 1e-9) if dist < INF else INF
    if not transmittance(x, y, z, wx, wy, wz, tmax, cur, tmin, par[P_EPS], T, shp_i, shp_f,
                         med, tri, bvh_f, bvh_i):
        return st
    sel = lgt_f[j, LF_SEL]
    pl = sel * pdf
    if delta:
        den = pl * mean3(r)
    else:
        den = (r[0] * (pl + p0 * T[0]) + r[1] * (pl + p1 * T[1]) + r[2] * (pl + p2 * T[2])) / 3.0
    if not den > 0.0:
        return st
    a0 = beta[0] * f0 * T[0] * l0 / den
    a1 = beta[1] * f1 * T[1] * l1 / den
    a2 = beta[2] * f2 * T[2] * l2 / den
    if math.isfinite(a0 + a1 + a2):
        L[0] += a0
        L[1] += a1
        L[2] += a2
    return st


@njit(**JIT)
def trace_path(st, gm, fx, fy, L, cnt, cam, shp_i, shp_f, med, lgt_i, lgt_f, tri, bvh_f,
               bvh_i, par, ipar):
    """One camera path through image position (fx, fy); its radiance estimate goes to L."""
    NO, YES, ZERO, NO_SHAPE = unliteral_flags()     # plain values: see unliteral_flags
    ox, oy, oz, dx, dy, dz = camera_ray(cam, fx, fy)
    st, u = next_uniform(st, gm)
    h = min(int(3.0 * u), 2)
    beta = np.ones(3)
    r = np.ones(3)
    rv = np.zeros(3)
    T = np.empty(3)
    vx = vy = vz = 0.0
    specular = True           # the camera, and any dielectric event since the last vertex
    cur = NO_SHAPE
    tmin = 0.0
    depth = 0
    eps = par[P_EPS]
    npl = ipar[IP_NPATHLIGHT]
    env = ipar[IP_ENV]
    maxs = ipar[IP_MAXSCATTER]      # scattering events (medium or diffuse surface) allowed
    for _ in range(ipar[IP_MAXEVENTS]):
        t, k, nx, ny, nz = intersect(ox, oy, oz, dx, dy, dz, tmin, INF, cur, shp_i, shp_f, tri,
                                     bvh_f, bvh_i)
        cnt[K_SEGMENTS] += 1
        if cur >= 0:
            m = shp_i[cur, SI_MED]
            st, ts = sample_flight(st, gm, med, m, h)
            if ts < t:
                if depth >= maxs:
                    return st     # one event over max_scatter: the path carries nothing
                x, y, z = ox + ts * dx, oy + ts * dy, oz + ts * dz
                flight_update(beta, r, rv, med, m, h, ts, YES)
                depth += 1
                cnt[K_SCATTER] += 1
                if npl > 0 and shp_i[cur, SI_KIND] == KIND_MATCHED:
                    st = next_event(st, gm, x, y, z, NO, dx, dy, dz, 0.0, 0.0, 0.0, m, cur,
                                    cur, beta, r, L, T, shp_i, shp_f, med, lgt_i, lgt_f, tri,
                                    bvh_f, bvh_i, par, ipar)
                gh = med[m, M_G + h]
                st, u = next_uniform(st, gm)
                mu, s = hg_cos_sin(u, gh)
                st, cp, sp = random_azimuth(st, gm)
                ndx, ndy, ndz = rotate(dx, dy, dz, mu, s, cp, sp)
                ph = hg_pdf(mu, gh)
                for c in range(3):
                    rv[c] = r[c] / ph        # light-sampling record, normalised like r
                    q = hg_pdf(mu, med[m, M_G + c]) / ph
                    beta[c] *= q
                    r[c] *= q
                renorm(beta, r, rv)
                specular = False
                vx, vy, vz = x, y, z
                if not math.isfinite(beta[0] + beta[1] + beta[2]):
                    cnt[K_NONFINITE] += 1
                    return st
                if depth >= ipar[IP_RRDEPTH]:
                    st, alive = roulette(st, gm, beta, r)
                    if not alive:
                        return st
                ox, oy, oz, dx, dy, dz = x, y, z, ndx, ndy, ndz
                tmin = 0.0
                continue
            if t == INF:
                return st     # lost in an unbounded medium
            flight_update(beta, r, rv, med, m, h, t, NO)
        if k < 0:
            if env >= 0:
                pl = 0.0 if specular else lgt_f[env, LF_SEL] / (4.0 * math.pi)
                den = (r[0] + rv[0] * pl + r[1] + rv[1] * pl + r[2] + rv[2] * pl) / 3.0
                for c in range(3):
                    L[c] += beta[c] * lgt_f[env, LF_W + c] / den
            return st
        px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
        kind = shp_i[k, SI_KIND]
        cosd = dx * nx + dy * ny + dz * nz
        if kind == KIND_EMITTER:
            j = shp_i[k, SI_LIGHT]
            front = cosd < 0.0 or lgt_i[j, LI_TYPE] != LIGHT_RECT
            if lgt_i[j, LI_PATH] == 1 and front:
                pl = 0.0
                if not specular:
                    ddx, ddy, ddz = px - vx, py - vy, pz - vz
                    dist = math.sqrt(ddx * ddx + ddy * ddy + ddz * ddz)
                    pl = lgt_f[j, LF_SEL] * light_pdf(j, vx, vy, vz, dx, dy, dz, dist, lgt_i,
                                                      lgt_f, shp_f)
                den = (r[0] + rv[0] * pl + r[1] + rv[1] * pl + r[2] + rv[2] * pl) / 3.0
                for c in range(3):
                    L[c] += beta[c] * shp_f[k, SF_LE + c] / den
            return st
        if cosd > 0.0:
            nx, ny, nz = -nx, -ny, -nz     # normal facing the incoming path
            cosd = -cosd
        if kind == KIND_DIFFUSE:
            if depth >= maxs:
                return st
            x, y, z = px + eps * nx, py + eps * ny, pz + eps * nz
            depth += 1
            if npl > 0:
                st = next_event(st, gm, x, y, z, YES, dx, dy, dz, nx, ny, nz, ZERO, k,
                                cur, beta, r, L, T, shp_i, shp_f, med, lgt_i, lgt_f, tri, bvh_f,
                                bvh_i, par, ipar)
            st, u = next_uniform(st, gm)
            st, cp, sp = random_azimuth(st, gm)
            cos_t = math.sqrt(1.0 - u)
            dx, dy, dz = rotate(nx, ny, nz, cos_t, math.sqrt(u), cp, sp)
            for c in range(3):
                rv[c] = r[c] / (cos_t * INV_PI)
                beta[c] *= shp_f[k, SF_RHO + c]
            specular = False
            vx, vy, vz = x, y, z
            if depth >= ipar[IP_RRDEPTH]:
                st, alive = roulette(st, gm, beta, r)
                if not alive:
                    return st
            ox, oy, oz = x, y, z
            tmin = 0.0
            continue
        entering = cur != k
        if kind == KIND_MATCHED:
            cur = k if entering else -1
            ox, oy, oz = px, py, pz
            tmin = eps
            continue
        # smooth dielectric: reflect with probability F, else refract (weights unchanged)
        ior = shp_f[k, SF_IOR]
        eta = 1.0 / ior if entering else ior
        cos_i = -cosd
        F, cos_t = fresnel(cos_i, eta)
        st, u = next_uniform(st, gm)
        if u < F:
            dx, dy, dz = dx + 2.0 * cos_i * nx, dy + 2.0 * cos_i * ny, dz + 2.0 * cos_i * nz
        else:
            a = eta * cos_i - cos_t
            dx, dy, dz = eta * dx + a * nx, eta * dy + a * ny, eta * dz + a * nz
            cur = k if entering else -1
        inv = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
        dx, dy, dz = dx * inv, dy * inv, dz * inv
        specular = True
        rv[0] = rv[1] = rv[2] = 0.0
        ox, oy, oz = px, py, pz
        tmin = eps
    cnt[K_TRUNCATED] += 1
    return st


@njit(parallel=True, nogil=True, **JIT)
def render_pixels(key, s0, m, p0, p1, out, cnt, cam, shp_i, shp_f, med, lgt_i, lgt_f, tri,
                  bvh_f, bvh_i, par, ipar):
    """Samples s0 .. s0+m-1 of pixels p0 .. p1-1: out[p] += sum of their estimates."""
    W = int(cam[C_W])
    npix = W * int(cam[C_H])
    for p in prange(p0, p1):
        ix = p % W
        iy = p // W
        L = np.zeros(3)
        acc0 = acc1 = acc2 = 0.0
        for s in range(s0, s0 + m):
            st, gm = photon_stream(key, np.uint64(s) * np.uint64(npix) + np.uint64(p))
            st, u1 = next_uniform(st, gm)
            st, u2 = next_uniform(st, gm)
            L[0] = L[1] = L[2] = 0.0
            trace_path(st, gm, ix + u1, iy + u2, L, cnt[p], cam, shp_i, shp_f, med, lgt_i,
                       lgt_f, tri, bvh_f, bvh_i, par, ipar)
            acc0 += L[0]
            acc1 += L[1]
            acc2 += L[2]
        out[p, 0] += acc0
        out[p, 1] += acc1
        out[p, 2] += acc2
