"""Cameras: orthographic and perspective, with the image conventions of docs/render.md.

``resolution`` is [width, height]; the image is (height, width, 3) with row 0 at the top
(towards ``up``) and column index growing along right = (look_at - position) x up. A pixel
is the box-filtered mean over its square of the image plane:

* orthographic: the plane through ``position`` perpendicular to the view direction, ``width``
  across x (height = width * H / W); rays are parallel to the view direction;
* perspective: the plane at distance 1, ``fov`` the full angle (degrees) across x, from the
  left edge of the first column to the right edge of the last; rays start at ``position``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from scatterlib.render.layout import (
    C_APIX, C_FWD, C_H, C_HALFH, C_HALFW, C_POS, C_RIGHT, C_TYPE, C_UP, C_W, CAM_ORTHO,
    CAM_PERSP, N_CAM,
)
from scatterlib.render.schema import (
    SceneError, check_keys, choice, integer, loc, mapping, number, vector,
)

CAMERA_TYPES = ("orthographic", "perspective")
_KEYS = {"type", "position", "look_at", "up", "width", "fov", "resolution", "spp", "seed"}


@dataclass
class Camera:
    type: str
    position: np.ndarray
    look_at: np.ndarray
    up: np.ndarray            # as given (normalised)
    resolution: tuple[int, int]   # (width, height)
    width: float | None = None    # orthographic
    fov: float | None = None      # perspective, degrees across x
    spp: int = 64
    seed: int = 1

    @property
    def forward(self) -> np.ndarray:
        f = self.look_at - self.position
        return f / np.linalg.norm(f)

    @property
    def right(self) -> np.ndarray:
        r = np.cross(self.forward, self.up)
        return r / np.linalg.norm(r)

    @property
    def true_up(self) -> np.ndarray:
        return np.cross(self.right, self.forward)

    def pack(self) -> np.ndarray:
        c = np.zeros(N_CAM)
        W, H = self.resolution
        c[C_TYPE] = CAM_ORTHO if self.type == "orthographic" else CAM_PERSP
        c[C_POS:C_POS + 3] = self.position
        c[C_FWD:C_FWD + 3] = self.forward
        c[C_RIGHT:C_RIGHT + 3] = self.right
        c[C_UP:C_UP + 3] = self.true_up
        if self.type == "orthographic":
            hw = 0.5 * self.width
        else:
            hw = math.tan(math.radians(self.fov) / 2)
        c[C_HALFW] = hw
        c[C_HALFH] = hw * H / W
        c[C_W], c[C_H] = W, H
        c[C_APIX] = (2 * hw / W) ** 2
        return c

    def to_dict(self) -> dict:
        d = {"type": self.type, "position": self.position.tolist(),
             "look_at": self.look_at.tolist(), "up": self.up.tolist(),
             "resolution": list(self.resolution), "spp": self.spp, "seed": self.seed}
        if self.width is not None:
            d["width"] = self.width
        if self.fov is not None:
            d["fov"] = self.fov
        return d


def parse_camera(data, where: str = "camera") -> Camera:
    d = mapping(data, where)
    typ = choice(d, "type", where, CAMERA_TYPES, what="camera")
    check_keys(d, _KEYS, where)
    pos = vector(d, "position", where)
    at = vector(d, "look_at", where)
    if np.linalg.norm(at - pos) == 0.0:
        raise SceneError(f"{loc(where, 'look_at')}: equals position; the camera points at nothing")
    up = vector(d, "up", where, [0, 0, 1], nonzero=True)
    f = (at - pos) / np.linalg.norm(at - pos)
    if np.linalg.norm(np.cross(f, up)) < 1e-9:
        raise SceneError(f"{loc(where, 'up')}: parallel to the view direction")
    res = d.get("resolution")
    if (not isinstance(res, (list, tuple)) or len(res) != 2
            or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in res)):
        raise SceneError(f"{loc(where, 'resolution')}: must be [width, height], two positive "
                         f"integers, got {res!r}")
    cam = Camera(typ, pos, at, up, (int(res[0]), int(res[1])),
                 spp=integer(d, "spp", where, 64, minimum=1),
                 seed=integer(d, "seed", where, 1, minimum=0))
    if typ == "orthographic":
        if "fov" in d:
            raise SceneError(f"{loc(where, 'fov')}: an orthographic camera has a width, not a fov")
        cam.width = number(d, "width", where, minimum=0.0, open_min=True)
    else:
        if "width" in d:
            raise SceneError(f"{loc(where, 'width')}: a perspective camera has a fov, not a width")
        cam.fov = number(d, "fov", where, minimum=0.0, maximum=180.0, open_min=True,
                         open_max=True)
    return cam


@njit(cache=True, error_model="numpy")
def camera_ray(cam, fx, fy):
    """Ray through image position (fx, fy) in pixel units (column, row from the top-left)."""
    sx = (2.0 * fx / cam[C_W] - 1.0) * cam[C_HALFW]
    sy = (1.0 - 2.0 * fy / cam[C_H]) * cam[C_HALFH]
    rx = sx * cam[C_RIGHT] + sy * cam[C_UP]
    ry = sx * cam[C_RIGHT + 1] + sy * cam[C_UP + 1]
    rz = sx * cam[C_RIGHT + 2] + sy * cam[C_UP + 2]
    if cam[C_TYPE] == CAM_ORTHO:
        return (cam[C_POS] + rx, cam[C_POS + 1] + ry, cam[C_POS + 2] + rz,
                cam[C_FWD], cam[C_FWD + 1], cam[C_FWD + 2])
    dx, dy, dz = cam[C_FWD] + rx, cam[C_FWD + 1] + ry, cam[C_FWD + 2] + rz
    inv = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
    return cam[C_POS], cam[C_POS + 1], cam[C_POS + 2], dx * inv, dy * inv, dz * inv


@njit(cache=True, error_model="numpy")
def camera_project(cam, x, y, z):
    """Where the camera sees point (x, y, z).

    Returns (pixel, wx, wy, wz, dist, importance): the flat pixel index (-1 if outside the
    image or behind the camera), the unit direction from the point towards the camera, the
    distance to travel (to the image plane for orthographic), and the measurement factor
    that turns radiance-times-area (orthographic: 1 / A_pix) or radiance-times-area over
    distance squared (perspective: 1 / (A_pix s^2 cos^3 theta)) into a pixel value.
    """
    px, py, pz = x - cam[C_POS], y - cam[C_POS + 1], z - cam[C_POS + 2]
    depth = px * cam[C_FWD] + py * cam[C_FWD + 1] + pz * cam[C_FWD + 2]
    if depth <= 0.0:
        return -1, 0.0, 0.0, 0.0, 0.0, 0.0
    sx = px * cam[C_RIGHT] + py * cam[C_RIGHT + 1] + pz * cam[C_RIGHT + 2]
    sy = px * cam[C_UP] + py * cam[C_UP + 1] + pz * cam[C_UP + 2]
    if cam[C_TYPE] == CAM_PERSP:
        sx /= depth
        sy /= depth
    fx = (sx / cam[C_HALFW] + 1.0) * 0.5 * cam[C_W]
    fy = (1.0 - sy / cam[C_HALFH]) * 0.5 * cam[C_H]
    if not (fx >= 0.0 and fx < cam[C_W] and fy >= 0.0 and fy < cam[C_H]):
        return -1, 0.0, 0.0, 0.0, 0.0, 0.0
    ix = min(int(fx), int(cam[C_W]) - 1)
    iy = min(int(fy), int(cam[C_H]) - 1)
    pix = iy * int(cam[C_W]) + ix
    if cam[C_TYPE] == CAM_ORTHO:
        return pix, -cam[C_FWD], -cam[C_FWD + 1], -cam[C_FWD + 2], depth, 1.0 / cam[C_APIX]
    s = math.sqrt(px * px + py * py + pz * pz)
    cos_t = depth / s
    return (pix, -px / s, -py / s, -pz / s, s,
            1.0 / (cam[C_APIX] * s * s * cos_t * cos_t * cos_t))
