"""Lights: beam, spot, sphere and rectangle area lights, constant environment.

* ``beam``: a single ray (``origin``, ``direction``) carrying ``power`` [r, g, b] (W per
  channel): a delta in position and direction that only the light tracer can render.
* ``spot``: a point at ``position`` emitting ``power`` uniformly into the cone of half-angle
  ``cone_angle`` (degrees) about ``direction`` (intensity power / (2 pi (1 - cos angle))).
* ``sphere``: ``center``, ``radius``, uniform ``radiance`` leaving its surface outwards.
* ``rectangle``: ``center``, ``normal``, ``size``, ``up`` (as the rectangle shape): uniform
  ``radiance`` leaving its front (normal) side; the back is black.
* ``environment``: constant ``radiance`` arriving from every direction at infinity.

Area lights are black: they absorb whatever hits them. The numba functions sample a light
from a point (next-event estimation), give the matching solid-angle pdf (for multiple
importance sampling) and sample emitted rays (light tracer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from scatterlib.frame import random_azimuth, rotate
from scatterlib.render.layout import (
    LF_COS, LF_D, LF_P, LF_W, LI_SHAPE, LI_TYPE, LIGHT_BEAM, LIGHT_ENV, LIGHT_RECT,
    LIGHT_SPHERE, LIGHT_SPOT, SF_AREA, SF_H, SF_N, SF_P, SF_R, SF_S,
)
from scatterlib.render.schema import (
    check_keys, choice, mapping, number, rgb, vector,
)
from scatterlib.render.shapes import rectangle_params
from scatterlib.rng import next_uniform

LIGHT_TYPES = ("beam", "spot", "sphere", "rectangle", "environment")
LIGHT_CODES = {"beam": LIGHT_BEAM, "spot": LIGHT_SPOT, "sphere": LIGHT_SPHERE,
               "rectangle": LIGHT_RECT, "environment": LIGHT_ENV}
DELTA_LIGHTS = ("beam", "spot")
_KEYS = {
    "beam": {"origin", "direction", "power"},
    "spot": {"position", "direction", "power", "cone_angle"},
    "sphere": {"center", "radius", "radiance"},
    "rectangle": {"center", "normal", "size", "up", "radiance"},
    "environment": {"radiance"},
}
FOUR_PI = 4.0 * math.pi
TWO_PI = 2.0 * math.pi


@dataclass
class Light:
    index: int
    type: str
    params: dict
    source: dict = field(default_factory=dict)

    @property
    def delta(self) -> bool:
        return self.type in DELTA_LIGHTS

    @property
    def position(self) -> np.ndarray | None:
        p = self.params
        return p.get("origin", p.get("position", p.get("center")))

    def power(self) -> np.ndarray:
        """Emitted power per channel (environment: not finite, returns radiance)."""
        p = self.params
        if self.type in DELTA_LIGHTS:
            return p["power"]
        if self.type == "sphere":
            return p["radiance"] * math.pi * 4 * math.pi * p["radius"] ** 2
        if self.type == "rectangle":
            return p["radiance"] * math.pi * p["size"][0] * p["size"][1]
        return p["radiance"]

    def to_dict(self) -> dict:
        d = {"type": self.type}
        for k, v in self.params.items():
            if k in ("u", "v"):
                continue
            d[k] = v.tolist() if isinstance(v, np.ndarray) else v
        return d


def parse_light(i: int, data, where: str) -> Light:
    d = mapping(data, where)
    typ = choice(d, "type", where, LIGHT_TYPES, what="light")
    check_keys(d, _KEYS[typ] | {"type"}, where)
    p: dict = {}
    if typ == "beam":
        p["origin"] = vector(d, "origin", where)
        p["direction"] = vector(d, "direction", where, nonzero=True)
        p["power"] = rgb(d, "power", where)
    elif typ == "spot":
        p["position"] = vector(d, "position", where)
        p["direction"] = vector(d, "direction", where, nonzero=True)
        p["power"] = rgb(d, "power", where)
        p["cone_angle"] = number(d, "cone_angle", where, 1.0, minimum=0.0, maximum=90.0,
                                 open_min=True)
    elif typ == "sphere":
        p["center"] = vector(d, "center", where)
        p["radius"] = number(d, "radius", where, minimum=0.0, open_min=True)
        p["radiance"] = rgb(d, "radiance", where)
    elif typ == "rectangle":
        p.update(rectangle_params(d, where))
        p["radiance"] = rgb(d, "radiance", where)
    else:
        p["radiance"] = rgb(d, "radiance", where)
    return Light(i, typ, p, source=dict(d))


# ----------------------------------------------------------------------------- numba


@njit(cache=True, error_model="numpy")
def _sphere_cone(cx, cy, cz, r, x, y, z):
    """Axis (unit), distance to centre and 1 - cos(theta_max) of the cone a sphere subtends."""
    ax, ay, az = cx - x, cy - y, cz - z
    d2 = ax * ax + ay * ay + az * az
    d = math.sqrt(d2)
    s2 = r * r / d2
    if s2 >= 1.0:
        return ax, ay, az, d, -1.0
    cos_max = math.sqrt(1.0 - s2)
    return ax / d, ay / d, az / d, d, s2 / (1.0 + cos_max)


@njit(cache=True, error_model="numpy")
def sample_light(j, x, y, z, st, gm, lgt_i, lgt_f, shp_f):
    """Sample a direction from (x, y, z) towards light ``j`` (next-event estimation).

    Returns (st, wx, wy, wz, dist, pdf, Lr, Lg, Lb, delta): unit direction, distance to the
    light point (inf for the environment), solid-angle pdf (1 for a delta light), the
    radiance (delta light: intensity / dist^2) arriving along it, and whether the light is
    a delta. pdf = 0 means no contribution.
    """
    typ = lgt_i[j, LI_TYPE]
    f = lgt_f[j]
    if typ == LIGHT_ENV:
        st, u1 = next_uniform(st, gm)
        st, u2 = next_uniform(st, gm)
        wz = 1.0 - 2.0 * u1
        rr = math.sqrt(max(0.0, 1.0 - wz * wz))
        ph = TWO_PI * u2
        return (st, rr * math.cos(ph), rr * math.sin(ph), wz, math.inf, 1.0 / FOUR_PI,
                f[LF_W], f[LF_W + 1], f[LF_W + 2], False)
    if typ == LIGHT_SPHERE:
        s = lgt_i[j, LI_SHAPE]
        cx, cy, cz, r = shp_f[s, SF_P], shp_f[s, SF_P + 1], shp_f[s, SF_P + 2], shp_f[s, SF_S]
        ax, ay, az, d, omc = _sphere_cone(cx, cy, cz, r, x, y, z)
        if omc <= 0.0:
            return st, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, False
        st, u1 = next_uniform(st, gm)
        st, cp, sp = random_azimuth(st, gm)
        a = u1 * omc                      # 1 - cos(theta)
        cos_t = 1.0 - a
        sin_t = math.sqrt(max(0.0, a * (2.0 - a)))
        wx, wy, wz = rotate(ax, ay, az, cos_t, sin_t, cp, sp)
        # distance to the near intersection with the sphere (tangent point if grazing)
        b = d * cos_t
        disc = r * r - d * d * sin_t * sin_t
        dist = b - math.sqrt(max(0.0, disc))
        return (st, wx, wy, wz, dist, 1.0 / (TWO_PI * omc), f[LF_W], f[LF_W + 1], f[LF_W + 2],
                False)
    if typ == LIGHT_RECT:
        s = lgt_i[j, LI_SHAPE]
        sf = shp_f[s]
        st, u1 = next_uniform(st, gm)
        st, u2 = next_uniform(st, gm)
        a = (2.0 * u1 - 1.0) * sf[SF_H]
        b = (2.0 * u2 - 1.0) * sf[SF_H + 1]
        px = sf[SF_P] + a * sf[SF_R] + b * sf[SF_R + 1]
        py = sf[SF_P + 1] + a * sf[SF_R + 3] + b * sf[SF_R + 4]
        pz = sf[SF_P + 2] + a * sf[SF_R + 6] + b * sf[SF_R + 7]
        wx, wy, wz = px - x, py - y, pz - z
        d2 = wx * wx + wy * wy + wz * wz
        d = math.sqrt(d2)
        wx, wy, wz = wx / d, wy / d, wz / d
        cos_l = -(wx * sf[SF_N] + wy * sf[SF_N + 1] + wz * sf[SF_N + 2])
        if cos_l <= 0.0:
            return st, wx, wy, wz, d, 0.0, 0.0, 0.0, 0.0, False
        return (st, wx, wy, wz, d, d2 / (cos_l * sf[SF_AREA]), f[LF_W], f[LF_W + 1],
                f[LF_W + 2], False)
    if typ == LIGHT_SPOT:
        wx, wy, wz = f[LF_P] - x, f[LF_P + 1] - y, f[LF_P + 2] - z
        d2 = wx * wx + wy * wy + wz * wz
        d = math.sqrt(d2)
        wx, wy, wz = wx / d, wy / d, wz / d
        cos_a = -(wx * f[LF_D] + wy * f[LF_D + 1] + wz * f[LF_D + 2])
        if cos_a < f[LF_COS]:
            return st, wx, wy, wz, d, 0.0, 0.0, 0.0, 0.0, True
        k = 1.0 / (TWO_PI * (1.0 - f[LF_COS]) * d2)   # intensity per unit power / d^2
        return st, wx, wy, wz, d, 1.0, f[LF_W] * k, f[LF_W + 1] * k, f[LF_W + 2] * k, True
    return st, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, True


@njit(cache=True, error_model="numpy")
def light_pdf(j, x, y, z, wx, wy, wz, dist, lgt_i, lgt_f, shp_f):
    """Solid-angle pdf with which :func:`sample_light` picks direction w from (x, y, z)
    when it reaches light ``j`` at distance ``dist`` (the unidirectional hit of MIS)."""
    typ = lgt_i[j, LI_TYPE]
    if typ == LIGHT_ENV:
        return 1.0 / FOUR_PI
    s = lgt_i[j, LI_SHAPE]
    if typ == LIGHT_SPHERE:
        ax, ay, az, d, omc = _sphere_cone(shp_f[s, SF_P], shp_f[s, SF_P + 1],
                                          shp_f[s, SF_P + 2], shp_f[s, SF_S], x, y, z)
        if omc <= 0.0:
            return 0.0
        return 1.0 / (TWO_PI * omc)
    if typ == LIGHT_RECT:
        cos_l = abs(wx * shp_f[s, SF_N] + wy * shp_f[s, SF_N + 1] + wz * shp_f[s, SF_N + 2])
        if cos_l <= 0.0:
            return 0.0
        return dist * dist / (cos_l * shp_f[s, SF_AREA])
    return 0.0


@njit(cache=True, error_model="numpy")
def sample_emission(j, st, gm, lgt_i, lgt_f, shp_f):
    """Sample a ray leaving light ``j`` (light tracer).

    Returns (st, ox, oy, oz, dx, dy, dz, nx, ny, nz, wr, wg, wb, area): origin, direction,
    the surface normal at the origin (area lights; zero otherwise), the power weight
    (flux / pdf) of the ray, and the area of the light (0 for delta lights).
    """
    typ = lgt_i[j, LI_TYPE]
    f = lgt_f[j]
    if typ == LIGHT_BEAM:
        return (st, f[LF_P], f[LF_P + 1], f[LF_P + 2], f[LF_D], f[LF_D + 1], f[LF_D + 2],
                0.0, 0.0, 0.0, f[LF_W], f[LF_W + 1], f[LF_W + 2], 0.0)
    if typ == LIGHT_SPOT:
        st, u1 = next_uniform(st, gm)
        st, cp, sp = random_azimuth(st, gm)
        a = u1 * (1.0 - f[LF_COS])
        cos_t = 1.0 - a
        sin_t = math.sqrt(max(0.0, a * (2.0 - a)))
        dx, dy, dz = rotate(f[LF_D], f[LF_D + 1], f[LF_D + 2], cos_t, sin_t, cp, sp)
        return (st, f[LF_P], f[LF_P + 1], f[LF_P + 2], dx, dy, dz, 0.0, 0.0, 0.0,
                f[LF_W], f[LF_W + 1], f[LF_W + 2], 0.0)
    s = lgt_i[j, LI_SHAPE]
    sf = shp_f[s]
    if typ == LIGHT_SPHERE:
        st, u1 = next_uniform(st, gm)
        st, u2 = next_uniform(st, gm)
        nz = 1.0 - 2.0 * u1
        rr = math.sqrt(max(0.0, 1.0 - nz * nz))
        ph = TWO_PI * u2
        nx, ny = rr * math.cos(ph), rr * math.sin(ph)
        r = sf[SF_S]
        ox, oy, oz = sf[SF_P] + r * nx, sf[SF_P + 1] + r * ny, sf[SF_P + 2] + r * nz
    else:
        st, u1 = next_uniform(st, gm)
        st, u2 = next_uniform(st, gm)
        a = (2.0 * u1 - 1.0) * sf[SF_H]
        b = (2.0 * u2 - 1.0) * sf[SF_H + 1]
        ox = sf[SF_P] + a * sf[SF_R] + b * sf[SF_R + 1]
        oy = sf[SF_P + 1] + a * sf[SF_R + 3] + b * sf[SF_R + 4]
        oz = sf[SF_P + 2] + a * sf[SF_R + 6] + b * sf[SF_R + 7]
        nx, ny, nz = sf[SF_N], sf[SF_N + 1], sf[SF_N + 2]
    # cosine-weighted direction about the normal
    st, u = next_uniform(st, gm)
    st, cp, sp = random_azimuth(st, gm)
    dx, dy, dz = rotate(nx, ny, nz, math.sqrt(1.0 - u), math.sqrt(u), cp, sp)
    k = math.pi * sf[SF_AREA]
    return (st, ox, oy, oz, dx, dy, dz, nx, ny, nz, f[LF_W] * k, f[LF_W + 1] * k,
            f[LF_W + 2] * k, sf[SF_AREA])
