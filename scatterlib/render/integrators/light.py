"""Light tracer: paths start at the lights and every vertex is connected to the camera.

This is the estimator for delta lights that no camera path can reach (the beam: a single ray;
spots), and it renders area lights as well. Every scattering vertex in a medium and every
diffuse surface vertex is joined to the camera:

* straight through vacuum and index-matched boundaries (transmittance per channel);
* out of a container with a flat dielectric face (halfspace, slab, box) through the point
  of that face where the refracted ray reaches the camera (orthographic: Snell's law fixes the
  inside direction; perspective: the refraction point solves a monotone 1-D equation, by
  safeguarded Newton), with Fresnel transmittance, the 1/n^2 radiance factor and the
  Jacobian of refraction at a plane (docs/render.md derives it).

A vertex with weight beta (flux) adds beta * f * T * W to the pixel it is seen in, f the
phase function or BRDF value towards the camera and W the camera's measurement factor
(:func:`scatterlib.render.camera.camera_project`). Curved dielectric boundaries cannot be
connected through; the scene loader refuses the light tracer for them.

With ``max_scatter`` N (layout ``IP_MAXSCATTER``) a photon ends after its N-th scattering
event (medium or diffuse surface) has been joined to the camera: the image is the light
scattered at most N times (N = 1: exactly the once-scattered light of a beam).

Photon ``i`` uses ``photon_stream(key, i)``; photons are split into a fixed number of chunks
with their own image buffers, summed in chunk order, so the image does not depend on the
number of threads.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from scatterlib.frame import random_azimuth, rotate
from scatterlib.phase import hg_cos_sin, hg_pdf
from scatterlib.render.camera import camera_project
from scatterlib.render.integrators.common import (
    INF, JIT, flight_update, mean3, renorm, roulette, sample_flight, transmittance,
    unliteral_flags,
)
from scatterlib.render.intersect import fresnel, intersect
from scatterlib.render.layout import (
    C_APIX, C_FWD, C_POS, C_TYPE, CAM_ORTHO, IP_MAXEVENTS, IP_MAXSCATTER, IP_RRDEPTH,
    K_NONFINITE, K_SCATTER, K_SEGMENTS, K_TRUNCATED, KIND_DIELECTRIC, KIND_DIFFUSE,
    KIND_EMITTER, KIND_MATCHED, LF_SEL, LF_W, LI_CUR, LI_PATH, M_G, M_ST, P_EPS, SF_H, SF_IOR, SF_N, SF_P, SF_R,
    SF_RHO, SF_S, SHAPE_BOX, SHAPE_HALFSPACE, SHAPE_SLAB, SI_KIND, SI_MED, SI_TYPE,
)
from scatterlib.render.lights import sample_emission
from scatterlib.rng import next_uniform, photon_stream

INV_PI = 1.0 / math.pi


@njit(**JIT)
def vertex_value(surface, wx, wy, wz, dx, dy, dz, nx, ny, nz, m, k, med, shp_f):
    """f per channel for leaving the vertex along w: HG phase value (medium m, incoming d)
    or Lambertian BRDF times cosine (shape k, normal n on the lit side)."""
    if surface:
        cosn = wx * nx + wy * ny + wz * nz
        if cosn <= 0.0:
            return 0.0, 0.0, 0.0
        a = cosn * INV_PI
        return shp_f[k, SF_RHO] * a, shp_f[k, SF_RHO + 1] * a, shp_f[k, SF_RHO + 2] * a
    mu = dx * wx + dy * wy + dz * wz
    return hg_pdf(mu, med[m, M_G]), hg_pdf(mu, med[m, M_G + 1]), hg_pdf(mu, med[m, M_G + 2])


@njit(**JIT)
def face_plane(k, f, shp_i, shp_f):
    """Face ``f`` of flat-faced container k: (exists, point, outward unit normal)."""
    typ = shp_i[k, SI_TYPE]
    sf = shp_f[k]
    if typ == SHAPE_HALFSPACE or typ == SHAPE_SLAB:
        nx, ny, nz = sf[SF_N], sf[SF_N + 1], sf[SF_N + 2]
        if f == 0:
            return True, sf[SF_P], sf[SF_P + 1], sf[SF_P + 2], nx, ny, nz
        if f == 1 and typ == SHAPE_SLAB:
            h = sf[SF_S]
            return True, sf[SF_P] - h * nx, sf[SF_P + 1] - h * ny, sf[SF_P + 2] - h * nz, \
                -nx, -ny, -nz
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if typ == SHAPE_BOX and f < 6:
        a = f // 2
        s = 1.0 if f % 2 == 0 else -1.0
        nx, ny, nz = s * sf[SF_R + a], s * sf[SF_R + 3 + a], s * sf[SF_R + 6 + a]
        h = sf[SF_H + a]
        return True, sf[SF_P] + h * nx, sf[SF_P + 1] + h * ny, sf[SF_P + 2] + h * nz, nx, ny, nz
    return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@njit(**JIT)
def on_face(k, f, y0, y1, y2, shp_i, shp_f):
    """Does point y of face f's plane lie on the face (boxes: within its rectangle)?"""
    if shp_i[k, SI_TYPE] != SHAPE_BOX:
        return True
    sf = shp_f[k]
    a = f // 2
    qx, qy, qz = y0 - sf[SF_P], y1 - sf[SF_P + 1], y2 - sf[SF_P + 2]
    for b in range(3):
        if b == a:
            continue
        lb = qx * sf[SF_R + b] + qy * sf[SF_R + 3 + b] + qz * sf[SF_R + 6 + b]
        if abs(lb) > sf[SF_H + b]:
            return False
    return True


@njit(**JIT)
def refraction_point(h_o, z, dl, n):
    """Distance r from the camera's foot point, along the line to the vertex's foot point,
    of the point where light from a vertex at depth z (index n inside) refracts towards a
    camera at height h_o; dl > 0 is the distance between the foot points.

    With s = sin(theta_o) (Snell: sin(theta_i) = s / n) the condition is
    phi(s) = h_o s / sqrt(1 - s^2) + z s / sqrt(n^2 - s^2) - dl = 0, phi increasing and
    convex on [0, min(1, n)); Newton started right of the root (where either term alone
    reaches dl) converges monotonically. Returns r = h_o tan(theta_o).
    """
    sa = dl / math.sqrt(dl * dl + h_o * h_o)
    sb = n * dl / math.sqrt(dl * dl + z * z)
    s = min(sa, sb)
    for _ in range(60):
        q1 = 1.0 - s * s
        q2 = n * n - s * s
        r1 = math.sqrt(q1)
        r2 = math.sqrt(q2)
        phi = h_o * s / r1 + z * s / r2 - dl
        dphi = h_o / (q1 * r1) + z * n * n / (q2 * r2)
        step = phi / dphi
        s -= step
        if s <= 0.0:
            s = 0.0
            break
        if step <= 1e-15 * s:
            break
    return h_o * s / math.sqrt(1.0 - s * s)


@njit(**JIT)
def splat_vertex(img, x, y, z, surface, dx, dy, dz, nx, ny, nz, m, k, cur, beta, r, T, cam,
                 shp_i, shp_f, med, tri, bvh_f, bvh_i, par):
    """Join a vertex to the camera and add its contribution to img (flat pixel index)."""
    NO_SHAPE = unliteral_flags()[3]
    eps = par[P_EPS]
    mr = mean3(r)
    if cur >= 0 and shp_i[cur, SI_KIND] == KIND_DIELECTRIC:
        ior = shp_f[cur, SF_IOR]
        mc = shp_i[cur, SI_MED]
        ortho = cam[C_TYPE] == CAM_ORTHO
        cx, cy, cz = cam[C_POS], cam[C_POS + 1], cam[C_POS + 2]
        for f in range(6):
            ok, p0x, p0y, p0z, Nx, Ny, Nz = face_plane(cur, f, shp_i, shp_f)
            if not ok:
                break
            zd = (p0x - x) * Nx + (p0y - y) * Ny + (p0z - z) * Nz    # depth below the face
            if zd <= 0.0:
                continue
            if ortho:
                wox, woy, woz = -cam[C_FWD], -cam[C_FWD + 1], -cam[C_FWD + 2]
                cos_o = wox * Nx + woy * Ny + woz * Nz
                if cos_o <= 0.0:
                    continue
                tx, ty, tz = wox - cos_o * Nx, woy - cos_o * Ny, woz - cos_o * Nz
                si2 = (tx * tx + ty * ty + tz * tz) / (ior * ior)
                if si2 >= 1.0:
                    continue
                cos_i = math.sqrt(1.0 - si2)
                wix, wiy, wiz = tx / ior + cos_i * Nx, ty / ior + cos_i * Ny, tz / ior + cos_i * Nz
                s_in = zd / cos_i
                y0, y1, y2 = x + s_in * wix, y + s_in * wiy, z + s_in * wiz
                geo = cos_o / (cos_i * cam[C_APIX])
            else:
                h_o = (cx - p0x) * Nx + (cy - p0y) * Ny + (cz - p0z) * Nz
                if h_o <= 0.0:
                    continue
                fcx, fcy, fcz = cx - h_o * Nx, cy - h_o * Ny, cz - h_o * Nz
                ex, ey, ez = x + zd * Nx - fcx, y + zd * Ny - fcy, z + zd * Nz - fcz
                dl = math.sqrt(ex * ex + ey * ey + ez * ez)
                if dl > 0.0:
                    rr = refraction_point(h_o, zd, dl, ior)
                    y0, y1, y2 = fcx + rr * ex / dl, fcy + rr * ey / dl, fcz + rr * ez / dl
                else:
                    y0, y1, y2 = fcx, fcy, fcz
                wix, wiy, wiz = y0 - x, y1 - y, y2 - z
                s_in = math.sqrt(wix * wix + wiy * wiy + wiz * wiz)
                wix, wiy, wiz = wix / s_in, wiy / s_in, wiz / s_in
                cos_i = wix * Nx + wiy * Ny + wiz * Nz
                wox, woy, woz = cx - y0, cy - y1, cz - y2
                so = math.sqrt(wox * wox + woy * woy + woz * woz)
                wox, woy, woz = wox / so, woy / so, woz / so
                cos_o = wox * Nx + woy * Ny + woz * Nz
                if cos_i <= 0.0 or cos_o <= 0.0:
                    continue
                cos_c = -(wox * cam[C_FWD] + woy * cam[C_FWD + 1] + woz * cam[C_FWD + 2])
                if cos_c <= 0.0:
                    continue
                a = zd * cos_o / (ior * cos_i)
                geo = cos_o / (cos_c ** 3 * cos_i * (h_o + a) *
                               (h_o / (cos_o * cos_o) + a / (cos_i * cos_i)) * cam[C_APIX])
            if not on_face(cur, f, y0, y1, y2, shp_i, shp_f):
                continue
            pix, _wx, _wy, _wz, dist, _imp = camera_project(cam, y0, y1, y2)
            if pix < 0:
                continue
            F, _ct = fresnel(cos_i, ior)
            if F >= 1.0:
                continue
            f0, f1, f2 = vertex_value(surface, wix, wiy, wiz, dx, dy, dz, nx, ny, nz, m, k,
                                      med, shp_f)
            if f0 + f1 + f2 <= 0.0:
                continue
            if not transmittance(y0 + eps * Nx, y1 + eps * Ny, y2 + eps * Nz, wox, woy, woz,
                                 dist, NO_SHAPE, 0.0, eps, T, shp_i, shp_f, med, tri, bvh_f,
                                 bvh_i):
                continue
            w = (1.0 - F) / (ior * ior) * geo / mr
            img[pix, 0] += beta[0] * f0 * T[0] * math.exp(-med[mc, M_ST] * s_in) * w
            img[pix, 1] += beta[1] * f1 * T[1] * math.exp(-med[mc, M_ST + 1] * s_in) * w
            img[pix, 2] += beta[2] * f2 * T[2] * math.exp(-med[mc, M_ST + 2] * s_in) * w
        return
    pix, wx, wy, wz, dist, imp = camera_project(cam, x, y, z)
    if pix < 0:
        return
    f0, f1, f2 = vertex_value(surface, wx, wy, wz, dx, dy, dz, nx, ny, nz, m, k, med, shp_f)
    if f0 + f1 + f2 <= 0.0:
        return
    if not transmittance(x, y, z, wx, wy, wz, dist, cur, 0.0, eps, T, shp_i, shp_f, med, tri,
                         bvh_f, bvh_i):
        return
    w = imp / mr
    img[pix, 0] += beta[0] * f0 * T[0] * w
    img[pix, 1] += beta[1] * f1 * T[1] * w
    img[pix, 2] += beta[2] * f2 * T[2] * w


@njit(**JIT)
def pick_emitter(st, gm, lgt_i, lgt_f):
    """A light flagged LI_PATH, chosen with probability LF_SEL."""
    st, u = next_uniform(st, gm)
    acc = 0.0
    last = -1
    for j in range(lgt_i.shape[0]):
        if lgt_i[j, LI_PATH] == 1:
            last = j
            acc += lgt_f[j, LF_SEL]
            if u < acc:
                return st, j
    return st, last


@njit(**JIT)
def trace_photon(st, gm, img, cnt, cam, shp_i, shp_f, med, lgt_i, lgt_f, tri, bvh_f, bvh_i,
                 par, ipar):
    """One light path: emission, transport, a camera connection at every vertex."""
    NO, YES, ZERO, NO_SHAPE = unliteral_flags()     # plain values: see unliteral_flags
    eps = par[P_EPS]
    st, j = pick_emitter(st, gm, lgt_i, lgt_f)
    if j < 0:
        return st
    sel = lgt_f[j, LF_SEL]
    st, ox, oy, oz, dx, dy, dz, nx, ny, nz, w0, w1, w2, area = sample_emission(
        j, st, gm, lgt_i, lgt_f, shp_f)
    T = np.empty(3)
    beta = np.empty(3)
    r = np.ones(3)
    rv = np.zeros(3)
    tmin = 0.0
    if area > 0.0:
        # the light itself as the camera sees it: radiance * cos * area / sel
        ox, oy, oz = ox + eps * nx, oy + eps * ny, oz + eps * nz
        pix, wx, wy, wz, dist, imp = camera_project(cam, ox, oy, oz)
        if pix >= 0:
            cos_o = wx * nx + wy * ny + wz * nz
            if cos_o > 0.0 and transmittance(ox, oy, oz, wx, wy, wz, dist, NO_SHAPE, 0.0, eps, T,
                                              shp_i, shp_f, med, tri, bvh_f, bvh_i):
                a = cos_o * area / sel * imp
                for c in range(3):
                    img[pix, c] += lgt_f[j, LF_W + c] * T[c] * a
    beta[0], beta[1], beta[2] = w0 / sel, w1 / sel, w2 / sel
    st, u = next_uniform(st, gm)
    h = min(int(3.0 * u), 2)
    cur = lgt_i[j, LI_CUR]          # the container the light is in (-1: outside all)
    depth = 0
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
                    return st       # one event over max_scatter: the path ends unscored
                x, y, z = ox + ts * dx, oy + ts * dy, oz + ts * dz
                flight_update(beta, r, rv, med, m, h, ts, YES)
                depth += 1
                cnt[K_SCATTER] += 1
                splat_vertex(img, x, y, z, NO, dx, dy, dz, 0.0, 0.0, 0.0, m, cur, cur, beta,
                             r, T, cam, shp_i, shp_f, med, tri, bvh_f, bvh_i, par)
                if depth >= maxs:
                    return st       # nothing after the last allowed vertex reaches the camera
                gh = med[m, M_G + h]
                st, u = next_uniform(st, gm)
                mu, s = hg_cos_sin(u, gh)
                st, cp, sp = random_azimuth(st, gm)
                dx, dy, dz = rotate(dx, dy, dz, mu, s, cp, sp)
                ph = hg_pdf(mu, gh)
                for c in range(3):
                    q = hg_pdf(mu, med[m, M_G + c]) / ph
                    beta[c] *= q
                    r[c] *= q
                renorm(beta, r, rv)
                if not math.isfinite(beta[0] + beta[1] + beta[2]):
                    cnt[K_NONFINITE] += 1
                    return st
                if depth >= ipar[IP_RRDEPTH]:
                    st, alive = roulette(st, gm, beta, r)
                    if not alive:
                        return st
                ox, oy, oz = x, y, z
                tmin = 0.0
                continue
            if t == INF:
                return st
            flight_update(beta, r, rv, med, m, h, t, NO)
        if k < 0:
            return st
        px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
        kind = shp_i[k, SI_KIND]
        if kind == KIND_EMITTER:
            return st
        cosd = dx * nx + dy * ny + dz * nz
        if cosd > 0.0:
            nx, ny, nz = -nx, -ny, -nz
            cosd = -cosd
        if kind == KIND_DIFFUSE:
            if depth >= maxs:
                return st
            x, y, z = px + eps * nx, py + eps * ny, pz + eps * nz
            depth += 1
            splat_vertex(img, x, y, z, YES, dx, dy, dz, nx, ny, nz, ZERO, k, cur, beta,
                         r, T, cam, shp_i, shp_f, med, tri, bvh_f, bvh_i, par)
            if depth >= maxs:
                return st
            st, u = next_uniform(st, gm)
            st, cp, sp = random_azimuth(st, gm)
            dx, dy, dz = rotate(nx, ny, nz, math.sqrt(1.0 - u), math.sqrt(u), cp, sp)
            for c in range(3):
                beta[c] *= shp_f[k, SF_RHO + c]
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
        ox, oy, oz = px, py, pz
        tmin = eps
    cnt[K_TRUNCATED] += 1
    return st


@njit(parallel=True, nogil=True, **JIT)
def render_photons(key, start, count, img, cnt, cam, shp_i, shp_f, med, lgt_i, lgt_f, tri,
                   bvh_f, bvh_i, par, ipar):
    """Photons start .. start+count-1, split into img.shape[0] contiguous chunks, chunk c
    adding into img[c] (its own buffer)."""
    nch = img.shape[0]
    for c in prange(nch):
        a = start + (count * c) // nch
        b = start + (count * (c + 1)) // nch
        for i in range(a, b):
            st, gm = photon_stream(key, np.uint64(i))
            trace_photon(st, gm, img[c], cnt[c], cam, shp_i, shp_f, med, lgt_i, lgt_f, tri,
                         bvh_f, bvh_i, par, ipar)
