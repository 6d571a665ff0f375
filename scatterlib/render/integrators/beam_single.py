"""Light scattered once out of a beam, integrated exactly over every pixel (no sampling).

The uncollided beam is a line of radiance; once scattered, it is a line source of emission
sigma_s p(e . w) P e^{-sigma_t s} per unit length (s along the beam from where it enters the
medium, e its direction, w the direction to the camera). A camera ray meets the line with
probability zero, but a pixel (a box filter over the image plane) sees a segment of it.
Integrating the ray-beam contribution sigma_s p e^{-sigma_t (s + t)} / sin(theta) (Sun et
al. 2010; Jarosz et al. 2011) over the pixel's footprint turns into a 1-D integral along the
segment of the beam that the pixel sees (docs/render.md, "Single scattering of a beam"):

    pixel = int_{s in pixel} P sigma_s p(e . w(s)) e^{-sigma_t s} T(s) W(s) ds,

T(s) the transmittance from the beam point to the camera and W the camera's measurement
factor of :func:`scatterlib.render.camera.camera_project` (1 / A_pix orthographic,
1 / (A_pix d^2 cos^3) perspective) -- the light tracer's splat of a first scattering,
integrated deterministically. The beam is cut where its image crosses a pixel edge (the image
of a line is a line), each piece is split to at most ``max_piece`` and integrated by
Gauss-Legendre.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from scatterlib.phase import hg_pdf
from scatterlib.render.camera import camera_project
from scatterlib.render.integrators.common import JIT, transmittance
from scatterlib.render.layout import (
    C_FWD, C_H, C_HALFH, C_HALFW, C_POS, C_RIGHT, C_TYPE, C_UP, C_W, CAM_PERSP, M_G, M_SS,
    M_ST,
)


@njit(**JIT)
def _crossings(cam, ax, ay, az, ex, ey, ez, s_len):
    """Sorted beam parameters in (0, s_len) where the beam's image crosses a column or row
    edge (and, perspective, the camera's plane), with 0 and s_len."""
    W = int(cam[C_W])
    H = int(cam[C_H])
    out = np.empty(W + H + 5)
    n = 0
    out[n] = 0.0
    n += 1
    out[n] = s_len
    n += 1
    qx, qy, qz = ax - cam[C_POS], ay - cam[C_POS + 1], az - cam[C_POS + 2]
    a0 = qx * cam[C_RIGHT] + qy * cam[C_RIGHT + 1] + qz * cam[C_RIGHT + 2]
    a1 = ex * cam[C_RIGHT] + ey * cam[C_RIGHT + 1] + ez * cam[C_RIGHT + 2]
    b0 = qx * cam[C_UP] + qy * cam[C_UP + 1] + qz * cam[C_UP + 2]
    b1 = ex * cam[C_UP] + ey * cam[C_UP + 1] + ez * cam[C_UP + 2]
    persp = cam[C_TYPE] == CAM_PERSP
    if persp:
        d0 = qx * cam[C_FWD] + qy * cam[C_FWD + 1] + qz * cam[C_FWD + 2]
        d1 = ex * cam[C_FWD] + ey * cam[C_FWD + 1] + ez * cam[C_FWD + 2]
        if d1 != 0.0:
            s = -d0 / d1
            if 0.0 < s < s_len:
                out[n] = s
                n += 1
    else:
        d0, d1 = 1.0, 0.0
    n = _edge_crossings(out, n, W, cam[C_HALFW], 1.0, a0, a1, d0, d1, s_len)
    n = _edge_crossings(out, n, H, cam[C_HALFH], -1.0, b0, b1, d0, d1, s_len)
    return np.sort(out[:n])


@njit(**JIT)
def _edge_crossings(out, n, count, half, sign, p0, p1, d0, d1, s_len):
    """Append to ``out[n:]`` the beam parameters s in (0, s_len) where the image coordinate
    (p0 + s p1)/(d0 + s d1) meets one of the ``count + 1`` pixel edges
    c_k = half * sign * (2k/count - 1) (columns: sign 1; rows, counted from the top: -1);
    returns the new n."""
    for k in range(count + 1):
        c = half * (sign * (2.0 * k / count - 1.0))
        den = p1 - c * d1
        if den != 0.0:
            s = (c * d0 - p0) / den
            if 0.0 < s < s_len:
                out[n] = s
                n += 1
    return n


@njit(**JIT)
def beam_single(img, cam, ax, ay, az, ex, ey, ez, s_len, power, m, cur, max_piece, gl_x,
                gl_w, shp_i, shp_f, med, tri, bvh_f, bvh_i, eps):
    """Add the once-scattered light of one beam segment to ``img`` (npix, 3).

    Args:
        img: (npix, 3) image to add into (flat pixel index).
        cam: packed camera.
        ax, ay, az: where the beam enters the medium (or starts inside it).
        ex, ey, ez: unit beam direction.
        s_len: length of the beam inside the medium (scene units).
        power: (3,) beam power per channel.
        m: medium row of ``med``; cur: the container shape (for the transmittance).
        max_piece: longest piece of beam integrated by one Gauss-Legendre rule.
        gl_x, gl_w: Gauss-Legendre nodes and weights on [-1, 1].
        shp_i, shp_f, med, tri, bvh_f, bvh_i: packed scene; eps: ray offset.
    """
    T = np.empty(3)
    br = _crossings(cam, ax, ay, az, ex, ey, ez, s_len)
    for i in range(br.shape[0] - 1):
        s0, s1 = br[i], br[i + 1]
        if s1 <= s0:
            continue
        sm = 0.5 * (s0 + s1)
        pix, _wx, _wy, _wz, _d, _imp = camera_project(cam, ax + sm * ex, ay + sm * ey,
                                                      az + sm * ez)
        if pix < 0:
            continue
        npc = max(1, int(math.ceil((s1 - s0) / max_piece)))
        h = (s1 - s0) / npc
        for q in range(npc):
            c0 = s0 + q * h
            for j in range(gl_x.shape[0]):
                s = c0 + 0.5 * h * (gl_x[j] + 1.0)
                x, y, z = ax + s * ex, ay + s * ey, az + s * ez
                p2, wx, wy, wz, dist, imp = camera_project(cam, x, y, z)
                if p2 < 0:
                    continue
                if not transmittance(x, y, z, wx, wy, wz, dist, cur, 0.0, eps, T, shp_i,
                                     shp_f, med, tri, bvh_f, bvh_i):
                    continue
                mu = ex * wx + ey * wy + ez * wz
                a = 0.5 * h * gl_w[j] * imp
                for c in range(3):
                    img[pix, c] += (a * power[c] * med[m, M_SS + c] * hg_pdf(mu, med[m, M_G + c])
                                    * math.exp(-med[m, M_ST + c] * s) * T[c])
