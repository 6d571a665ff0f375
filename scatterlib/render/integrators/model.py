"""Model integrator: beams in one homogeneous medium rendered from a radiance field, without
random walks (``integrator: {type: model, field: diffusion | grosjean | single | sg | de, ...}``).

For every beam the medium is taken as infinite (the field of
:mod:`scatterlib.theory.beamfield`, a pencil entering at the beam's entry point along its
direction, lengths scaled by each channel's sigma_t); only the camera rays and the beam are
cut by the container. A pixel is (docs/render.md, "The model integrator"):

* the light scattered once out of the beam, exactly integrated over the pixel
  (:mod:`scatterlib.render.integrators.beam_single`);
* ``gather: ray`` (default): plus int_{t_in}^{t_out} e^{-sigma_t (t - t_in)} sigma_s
  (p * L_field)(x(t), -d) dt along each camera ray (x(t) = o + t d inside the medium): the
  field's in-scattering of all scattered light (``inscatter_orders`` ``1+``: diffusion,
  Grosjean, and the lobe fields, whose in-scattering adds that of the once-scattered light) is
  the source of the second and later scatterings. The integral is a fixed Gauss-Legendre rule
  on each side of the ray's closest approach c to the beam, in v with t = c +- w sinh(v) (w the distance of closest
  approach, at least ``W_MIN`` mfp), which resolves the field's peak near the beam;
* ``gather: point``: instead the field's radiance L_field(x_cam, -d) at the ray's origin
  (camera inside the medium only), plus the once-scattered light for fields of the multiply
  scattered light only (orders ``2+``).

The uncollided beam is never seen (a beam is invisible to the camera, as in the tracers).
Sub-pixel rays: a regular ``samples`` x ``samples`` grid per pixel; BAND_FACTOR times finer in
the band round the beam's image for fields of orders 2+ gathered along rays. Deterministic: the
same scene gives the same image; ``image_err`` is zero (the quadrature error is not estimated;
tests check it against adaptive quadrature).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from scatterlib.errors import ScatterlibError
from scatterlib.render.camera import camera_ray
from scatterlib.render.integrators.beam_single import beam_single
from scatterlib.render.integrators.common import JIT
from scatterlib.render.intersect import intersect_shape
from scatterlib.render.layout import (
    C_H, C_W, SF_H, SF_N, SF_P, SF_R, SF_S, SHAPE_BOX, SHAPE_HALFSPACE, SHAPE_SLAB, SHAPE_SPHERE,
    SI_TYPE,
)
from scatterlib.theory.beamfield import make_field

W_MIN = 0.02          # mfp: narrowest closest-approach width of the ray quadrature
TAIL = 40.0           # mfp: rays and beams are cut after this many mfp (e^-40 ~ 4e-18)
CHUNK = 8192          # rays per numpy block of field evaluations
GATHERS = ("ray", "point")
# The pixels the beam's image crosses and their neighbours (BAND_WIDTH pixels round them) get
# BAND_FACTOR^2 times the sub-pixel rays when a field of orders 2+ is gathered along rays: its
# in-scattering holds that of the once-scattered light, p * L_1 ~ 1/rho near the beam, whose
# gathered image has a ridge along the beam's image that regular sub-pixel rays resolve only
# slowly (docs/render.md, "The lobe fields gathered along rays").
BAND_FACTOR = 4
BAND_WIDTH = 1


@njit(**JIT)
def inside(k, x, y, z, shp_i, shp_f):
    """Is (x, y, z) strictly inside convex container k (halfspace, slab, sphere, box)?"""
    typ = shp_i[k, SI_TYPE]
    f = shp_f[k]
    qx, qy, qz = x - f[SF_P], y - f[SF_P + 1], z - f[SF_P + 2]
    if typ == SHAPE_HALFSPACE or typ == SHAPE_SLAB:
        h = qx * f[SF_N] + qy * f[SF_N + 1] + qz * f[SF_N + 2]
        return h < 0.0 and (typ == SHAPE_HALFSPACE or h > -f[SF_S])
    if typ == SHAPE_SPHERE:
        return qx * qx + qy * qy + qz * qz < f[SF_S] * f[SF_S]
    if typ == SHAPE_BOX:
        for b in range(3):
            lb = qx * f[SF_R + b] + qy * f[SF_R + 3 + b] + qz * f[SF_R + 6 + b]
            if abs(lb) >= f[SF_H + b]:
                return False
        return True
    return False


@njit(**JIT)
def segment_in(k, ox, oy, oz, dx, dy, dz, eps, shp_i, shp_f, tri, bvh_f, bvh_i):
    """(t_in, t_out, starts_inside) of the ray's part inside convex container k; t_in = inf
    if it never enters; t_out = inf if it never leaves."""
    if inside(k, ox, oy, oz, shp_i, shp_f):
        t, _a, _b, _c = intersect_shape(k, ox, oy, oz, dx, dy, dz, 0.0, math.inf, shp_i,
                                        shp_f, tri, bvh_f, bvh_i)
        return 0.0, t, True
    t0, _a, _b, _c = intersect_shape(k, ox, oy, oz, dx, dy, dz, 0.0, math.inf, shp_i, shp_f,
                                     tri, bvh_f, bvh_i)
    if t0 == math.inf:
        return math.inf, math.inf, False
    t1, _a, _b, _c = intersect_shape(k, ox, oy, oz, dx, dy, dz, t0 + eps, math.inf, shp_i,
                                     shp_f, tri, bvh_f, bvh_i)
    return t0, t1, False


@njit(parallel=True, **JIT)
def camera_rays(cam, n_sub, pixels, k, eps, shp_i, shp_f, tri, bvh_f, bvh_i):
    """The n_sub x n_sub rays (regular sub-pixel grid) of each pixel in ``pixels`` (indices
    iy * W + ix): (len(pixels) * n_sub^2, 9) rows o(3), d(3), t_in, t_out, starts_inside
    (1.0 / 0.0) for container k; ray i * n_sub^2 + j belongs to pixels[i]."""
    W = int(cam[C_W])
    ns2 = n_sub * n_sub
    out = np.empty((pixels.size * ns2, 9))
    for i in prange(pixels.size):
        p = pixels[i]
        ix = p % W
        iy = p // W
        for j in range(ns2):
            fx = ix + ((j % n_sub) + 0.5) / n_sub
            fy = iy + ((j // n_sub) + 0.5) / n_sub
            ox, oy, oz, dx, dy, dz = camera_ray(cam, fx, fy)
            t0, t1, ins = segment_in(k, ox, oy, oz, dx, dy, dz, eps, shp_i, shp_f, tri,
                                     bvh_f, bvh_i)
            r = out[i * ns2 + j]
            r[0], r[1], r[2], r[3], r[4], r[5] = ox, oy, oz, dx, dy, dz
            r[6], r[7], r[8] = t0, t1, 1.0 if ins else 0.0
    return out


def beam_frame(e: np.ndarray) -> np.ndarray:
    """Rows e_x, e_y, e_z of a right-handed frame with e_z = e (world -> beam frame)."""
    e = np.asarray(e, dtype=float)
    a = np.eye(3)[int(np.argmin(np.abs(e)))]
    ex = np.cross(a, e)
    ex /= np.linalg.norm(ex)
    return np.stack([ex, np.cross(e, ex), e])


def closest_approach(o, d, b, e, s_len, t_lo, t_hi):
    """Ray parameter t in [t_lo, t_hi] nearest to the beam segment b + s e, s in [0, s_len],
    and the distance there (vectorised over rays: o, d (n, 3); t_lo, t_hi (n,))."""
    w0 = o - b
    de = d @ e
    dw = np.einsum("ij,ij->i", d, w0)
    ew = w0 @ e
    den = 1.0 - de * de
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(den > 1e-12, (ew - de * dw) / den, ew)
    s = np.clip(s, 0.0, s_len)
    t = np.clip(np.einsum("ij,ij->i", b + s[:, None] * e - o, d), t_lo, t_hi)
    p = o + t[:, None] * d
    # nearest segment point to p (recomputed after the clamp of t)
    s2 = np.clip((p - b) @ e, 0.0, s_len)
    h = np.linalg.norm(p - (b + s2[:, None] * e), axis=1)
    return t, h


def _gauss(n: int):
    x, w = np.polynomial.legendre.leggauss(n)
    return x, w


def gather_ray(field, rays, frame, b, e, s_len, st, nodes):
    """Multiply scattered radiance per ray (mfp units converted back: times sigma_t^2):
    int e^{-st (t - t_in)} st * albedo * (p * L)(st R (x(t) - b), -d) st^2 dt (scene units).

    Args:
        field: a beam field of this channel's albedo and g whose in-scattering covers all
            scattered light (``inscatter_orders`` ``1+``).
        rays: (n, 9) rows of :func:`camera_rays`.
        frame: world -> beam-frame rotation (3, 3); b: the field's origin (world); e: beam
            direction; s_len: beam length in the medium; st: the channel's sigma_t.
        nodes: Gauss-Legendre nodes per side of the closest approach.

    Returns:
        (n,) radiance per unit beam power, scene units.
    """
    xg, wg = _gauss(nodes)
    out = np.zeros(len(rays))
    for a in range(0, len(rays), CHUNK):
        r = rays[a:a + CHUNK]
        t_in = r[:, 6]
        ok = np.isfinite(t_in)
        if not ok.any():
            continue
        r = r[ok]
        o, d, t_in, t_out = r[:, 0:3], r[:, 3:6], r[:, 6], r[:, 7]
        t_out = np.minimum(t_out, t_in + TAIL / st)
        tc, h = closest_approach(o, d, b, e, s_len, t_in, t_out)
        w = np.maximum(h, W_MIN / st)
        acc = np.zeros(len(r))
        for side, t_end in ((-1.0, t_in), (1.0, t_out)):
            vmax = np.arcsinh(np.abs(t_end - tc) / w)                # (n,)
            v = 0.5 * vmax[:, None] * (xg[None, :] + 1.0)             # (n, nodes)
            t = tc[:, None] + side * w[:, None] * np.sinh(v)
            jac = 0.5 * vmax[:, None] * wg[None, :] * w[:, None] * np.cosh(v)
            x = o[:, None, :] + t[..., None] * d[:, None, :]          # (n, nodes, 3)
            q = st * ((x - b) @ frame.T)
            wd = -(d @ frame.T)                                       # light travels along -d
            f = field.inscatter(q[..., 0], q[..., 1], q[..., 2],
                                wd[:, None, 0], wd[:, None, 1], wd[:, None, 2])
            acc += np.sum(jac * np.exp(-st * (t - t_in[:, None])) * f, axis=1)
        out[a + np.flatnonzero(ok)] = acc * field.albedo * st ** 3
    return out


def point_radiance(field, rays, frame, b, st):
    """The field's radiance L(x_o, -d) at each ray's origin (scene units: times st^2)."""
    q = st * ((rays[:, 0:3] - b) @ frame.T)
    wd = -(rays[:, 3:6] @ frame.T)
    return field.radiance(q[:, 0], q[:, 1], q[:, 2], wd[:, 0], wd[:, 1], wd[:, 2]) * st * st


def band_pixels(single, W, H):
    """Indices of the pixels where the once-scattered light ``single`` (npix, 3) is nonzero (the
    beam's image) and of those within BAND_WIDTH pixels of them (8-neighbourhood)."""
    from scipy import ndimage

    mask = (single > 0).any(axis=1).reshape(H, W)
    mask = ndimage.binary_dilation(mask, structure=np.ones((3, 3), bool), iterations=BAND_WIDTH)
    return np.flatnonzero(mask).astype(np.int64)


def channels(medium):
    """Groups of identical channels: list of (channel indices, sigma_t, albedo, g)."""
    out = []
    for c in range(3):
        key = (float(medium.sigma_t[c]), float(medium.albedo[c]), float(medium.g[c]))
        for grp in out:
            if grp[1:] == key:
                grp[0].append(c)
                break
        else:
            out.append(([c], *key))
    return out


def warm(pk) -> None:
    """Compile (first use) or load the numba kernels on a 1 x 1 dummy call."""
    xg, wg = _gauss(2)
    camera_rays(pk.cam[:].copy(), 1, np.zeros(1, np.int64), 0, 1e-7, pk.shp_i, pk.shp_f, pk.tri,
                pk.bvh_f, pk.bvh_i)
    beam_single(np.zeros((int(pk.cam[C_W] * pk.cam[C_H]), 3)), pk.cam, 0.0, 0.0, 0.0, 0.0,
                0.0, 1.0, 0.0, np.zeros(3), 0, 0, 1.0, xg, wg, pk.shp_i, pk.shp_f, pk.med,
                pk.tri, pk.bvh_f, pk.bvh_i, 1e-7)
    segment_in(0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1e-7, pk.shp_i, pk.shp_f, pk.tri, pk.bvh_f,
               pk.bvh_i)


def render_model(scene, pk, progress=None):
    """The model integrator's image (H * W, 3) of a checked scene (see
    :func:`scatterlib.render.model_checks.check_model_scene`).

    Args:
        scene: the scene; pk: its packed arrays (:func:`scatterlib.render.scene.pack`).
        progress: callable taking a message, or None.

    Returns:
        (npix, 3) float64 pixel values.

    Raises:
        ScatterlibError: ``gather: point`` with the camera outside the medium.
    """
    integ = scene.integrator
    k = next(s.index for s in scene.shapes if s.is_container)
    medium = scene.media[scene.shapes[k].interior]
    m = list(scene.media).index(scene.shapes[k].interior)
    cam = pk.cam
    W, H = scene.camera.resolution
    npix = W * H
    eps = float(pk.par[0])
    img = np.zeros((npix, 3))
    n_sub = integ.samples
    rays = camera_rays(cam, n_sub, np.arange(npix, dtype=np.int64), k, eps, pk.shp_i, pk.shp_f,
                       pk.tri, pk.bvh_f, pk.bvh_i)
    if integ.gather == "point" and not np.all(rays[:, 8] == 1.0):
        raise ScatterlibError("integrator.gather: 'point' reads the field at the camera, "
                              "which must be inside the medium; use gather 'ray'")
    xg, wg = _gauss(8)
    st_min = float(np.min(medium.sigma_t))
    for lt in scene.lights:
        b0 = lt.params["origin"]
        e = lt.params["direction"]
        t0, t1, ins = segment_in(k, *b0, *e, eps, pk.shp_i, pk.shp_f, pk.tri, pk.bvh_f,
                                 pk.bvh_i)
        if not np.isfinite(t0):
            continue                                   # the beam misses the medium
        b = b0 + t0 * e
        s_len = min(t1 - t0, TAIL / st_min)
        power = np.asarray(lt.params["power"], dtype=float)
        frame = beam_frame(e)
        field_single = integ.field == "single"
        add_single = integ.gather == "ray" or field_single
        fields = {}
        for chans, st, alb, g in channels(medium):
            fields[tuple(chans)] = (make_field(integ.field, alb, g, model=integ.model), st)
        if any(f.orders == "2+" for f, _ in fields.values()):
            add_single = True
        single = np.zeros((npix, 3))
        if add_single:
            beam_single(single, cam, b[0], b[1], b[2], e[0], e[1], e[2], s_len, power, m, k,
                        0.25 / float(np.max(medium.sigma_t)), xg, wg, pk.shp_i, pk.shp_f,
                        pk.med, pk.tri, pk.bvh_f, pk.bvh_i, eps)
            img += single
        if field_single:
            continue
        band = np.zeros(0, np.int64)
        if integ.gather == "ray" and any(f.orders == "2+" for f, _ in fields.values()):
            band = band_pixels(single, W, H)
            n_band = n_sub * BAND_FACTOR
            band_rays = camera_rays(cam, n_band, band, k, eps, pk.shp_i, pk.shp_f, pk.tri,
                                    pk.bvh_f, pk.bvh_i)
        for chans, (fld, st) in fields.items():
            if progress:
                progress(f"model: {fld.name} field, channels {list(chans)}")
            if integ.gather == "ray":
                v = gather_ray(fld, rays, frame, b, e, s_len, st, integ.nodes)
            else:
                v = point_radiance(fld, rays, frame, b, st)
            v = v.reshape(npix, n_sub * n_sub).mean(axis=1)
            if band.size:
                v[band] = gather_ray(fld, band_rays, frame, b, e, s_len, st, integ.nodes
                                     ).reshape(band.size, n_band * n_band).mean(axis=1)
            for c in chans:
                img[:, c] += power[c] * v
    return img
