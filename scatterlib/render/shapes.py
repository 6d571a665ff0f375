"""Shapes: medium containers (closed shapes holding a medium) and opaque diffuse surfaces.

Every shape is either a *container* (``interior`` names a medium; ``boundary: {ior: n}``,
n = 1 index-matched, otherwise a smooth dielectric with exact Fresnel reflection and
refraction; ``ior: medium`` takes the preset's index) or an *opaque surface* with a diffuse
(Lambertian) ``bsdf: {diffuse: [r, g, b]}``. Outside every container is vacuum (ior 1).
Containers must not overlap: a path inside one ignores the boundaries of the others.

Geometry, in scene units:

* ``halfspace``: ``point``, outward ``normal``; the medium fills (x - point).normal < 0.
* ``slab``: ``point``, outward ``normal`` of its top face, ``thickness``: the medium fills
  -thickness < (x - point).normal < 0.
* ``sphere``: ``center``, ``radius``.
* ``box``: ``center``, ``size`` [sx, sy, sz], ``rotation`` [rx, ry, rz] in degrees (about the
  world x, then y, then z axis: R = Rz Ry Rx).
* ``rectangle`` (opaque only): ``center``, front ``normal``, ``size`` [w, h] (w along u,
  h along v), optional ``up`` (v is ``up`` made perpendicular to the normal; u = v x normal).
* ``mesh``: ``file`` (PLY or OBJ, relative to the scene file), optional ``scale`` (number or
  3), ``rotation`` (as the box) and ``translate``: x_world = translate + R (scale * x_file).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scatterlib.render.schema import (
    SceneError, check_keys, check_number, loc, mapping, number, rgb, vector,
)

SHAPE_TYPES = ("halfspace", "slab", "sphere", "box", "rectangle", "mesh")
_GEOMETRY_KEYS = {
    "halfspace": {"point", "normal"},
    "slab": {"point", "normal", "thickness"},
    "sphere": {"center", "radius"},
    "box": {"center", "size", "rotation"},
    "rectangle": {"center", "normal", "size", "up"},
    "mesh": {"file", "scale", "rotation", "translate"},
}
_COMMON_KEYS = {"type", "interior", "boundary", "bsdf", "name"}


def rotation_matrix(deg) -> np.ndarray:
    """R = Rz(rz) Ry(ry) Rx(rx) for angles in degrees (rotation about world x, then y, then z)."""
    rx, ry, rz = (math.radians(float(a)) for a in deg)
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), \
        math.cos(rz), math.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def frame_from_normal(n: np.ndarray, up: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) with u, v, n right-handed orthonormal; v along ``up`` made perpendicular to n
    (default: the world axis least aligned with n)."""
    if up is None:
        up = np.eye(3)[int(np.argmin(np.abs(n)))]
    v = up - np.dot(up, n) * n
    nv = np.linalg.norm(v)
    if nv < 1e-9:
        return None, None
    v = v / nv
    u = np.cross(v, n)
    return u, v


@dataclass
class Shape:
    """A parsed shape, in world coordinates (scene units)."""
    index: int
    type: str
    params: dict                      # geometry, numpy arrays / floats (see module docstring)
    interior: str | None = None       # medium name (containers)
    ior: float = 1.0                  # boundary index (containers); 1 = index-matched
    diffuse: np.ndarray | None = None  # reflectance (opaque surfaces)
    vertices: np.ndarray | None = None  # mesh, world coordinates (n, 3)
    faces: np.ndarray | None = None     # mesh, (m, 3) vertex indices
    name: str | None = None
    source: dict = field(default_factory=dict)

    @property
    def is_container(self) -> bool:
        return self.interior is not None

    @property
    def matched(self) -> bool:
        return self.ior == 1.0

    @property
    def flat_faced(self) -> bool:
        """Every face planar (the light tracer can connect through its dielectric boundary)."""
        return self.type in ("halfspace", "slab", "box")

    @property
    def label(self) -> str:
        return f"shapes[{self.index}] ({self.type})"

    def to_world(self) -> np.ndarray:
        """4x4 matrix mapping the unit shape (sphere: unit sphere at 0; box: cube [-1, 1]^3;
        rectangle: square [-1, 1]^2 in z = 0 with normal +z) onto this shape. Mesh: identity
        (its vertices are already in world coordinates)."""
        M = np.eye(4)
        p = self.params
        if self.type == "sphere":
            M[:3, :3] *= p["radius"]
            M[:3, 3] = p["center"]
        elif self.type == "box":
            M[:3, :3] = p["rotation_matrix"] * (0.5 * p["size"])[None, :]
            M[:3, 3] = p["center"]
        elif self.type == "rectangle":
            M[:3, 0] = p["u"] * 0.5 * p["size"][0]
            M[:3, 1] = p["v"] * 0.5 * p["size"][1]
            M[:3, 2] = p["normal"]
            M[:3, 3] = p["center"]
        return M

    def contains(self, x) -> bool:
        """Is point ``x`` strictly inside this container?"""
        x = np.asarray(x, dtype=float)
        p = self.params
        if self.type == "halfspace":
            return float(np.dot(x - p["point"], p["normal"])) < 0.0
        if self.type == "slab":
            h = float(np.dot(x - p["point"], p["normal"]))
            return -p["thickness"] < h < 0.0
        if self.type == "sphere":
            return float(np.linalg.norm(x - p["center"])) < p["radius"]
        if self.type == "box":
            local = p["rotation_matrix"].T @ (x - p["center"])
            return bool(np.all(np.abs(local) < 0.5 * p["size"]))
        if self.type == "mesh":
            return _mesh_contains(self.vertices, self.faces, x)
        return False

    def to_dict(self) -> dict:
        d = {"type": self.type}
        for k, v in self.params.items():
            if k == "rotation_matrix":
                continue
            d[k] = v.tolist() if isinstance(v, np.ndarray) else v
        if self.interior is not None:
            d["interior"] = self.interior
            d["boundary"] = {"ior": self.ior}
        if self.diffuse is not None:
            d["bsdf"] = {"diffuse": self.diffuse.tolist()}
        if self.name:
            d["name"] = self.name
        return d


def _mesh_contains(V: np.ndarray, F: np.ndarray, x: np.ndarray) -> bool:
    """Parity of ray crossings along an irrational direction (closed meshes)."""
    d = np.array([0.5773502691896258, 0.5773502691896258, 0.5773502691896258]) + \
        np.array([1e-3, 2.3e-3, -1.7e-3])
    d /= np.linalg.norm(d)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    e1, e2 = b - a, c - a
    pv = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, pv)
    ok = np.abs(det) > 1e-300
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tv = x - a
    u = np.einsum("ij,ij->i", tv, pv) * inv
    qv = np.cross(tv, e1)
    v = (qv @ d) * inv
    t = np.einsum("ij,ij->i", e2, qv) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return bool(np.count_nonzero(hit) % 2)


def parse_shape(i: int, data, media: dict, scene_dir: Path, where: str) -> Shape:
    d = mapping(data, where)
    typ = d.get("type")
    if typ is None:
        raise SceneError(f"{loc(where, 'type')}: missing (required); known: {', '.join(sorted(SHAPE_TYPES))}")
    if not isinstance(typ, str) or typ not in SHAPE_TYPES:
        raise SceneError(f"{loc(where, 'type')}: unknown shape {typ!r}; known: "
                         f"{', '.join(sorted(SHAPE_TYPES))}")
    check_keys(d, _COMMON_KEYS | _GEOMETRY_KEYS[typ], where)
    p: dict = {}
    verts = faces = None
    if typ in ("halfspace", "slab"):
        p["point"] = vector(d, "point", where)
        p["normal"] = vector(d, "normal", where, nonzero=True)
        if typ == "slab":
            p["thickness"] = number(d, "thickness", where, minimum=0.0, open_min=True)
    elif typ == "sphere":
        p["center"] = vector(d, "center", where)
        p["radius"] = number(d, "radius", where, minimum=0.0, open_min=True)
    elif typ == "box":
        p["center"] = vector(d, "center", where)
        size = vector(d, "size", where)
        if np.any(size <= 0):
            raise SceneError(f"{loc(where, 'size')}: every size must be > 0, got {size.tolist()}")
        p["size"] = size
        p["rotation"] = vector(d, "rotation", where, [0, 0, 0])
        p["rotation_matrix"] = rotation_matrix(p["rotation"])
    elif typ == "rectangle":
        p.update(rectangle_params(d, where))
    elif typ == "mesh":
        from scatterlib.render.mesh import read_mesh

        f = d.get("file")
        if not isinstance(f, str):
            raise SceneError(f"{loc(where, 'file')}: missing (required): a PLY or OBJ file")
        path = (scene_dir / f) if not Path(f).is_absolute() else Path(f)
        p["file"] = str(path)
        sc = d.get("scale", 1.0)
        if isinstance(sc, (list, tuple)):
            scale = vector(d, "scale", where)
        else:
            scale = np.full(3, check_number(sc, loc(where, "scale")))
        if np.any(scale <= 0):
            raise SceneError(f"{loc(where, 'scale')}: must be > 0")
        p["scale"] = scale
        p["rotation"] = vector(d, "rotation", where, [0, 0, 0])
        p["translate"] = vector(d, "translate", where, [0, 0, 0])
        verts, faces = read_mesh(path, loc(where, "file"))
        R = rotation_matrix(p["rotation"])
        verts = p["translate"][None, :] + (verts * scale[None, :]) @ R.T

    interior = d.get("interior")
    bsdf = d.get("bsdf")
    shape = Shape(i, typ, p, name=d.get("name"), source=dict(d), vertices=verts, faces=faces)
    if interior is not None and bsdf is not None:
        raise SceneError(f"{where}: give either 'interior' (a medium container) or 'bsdf' "
                         f"(an opaque surface), not both")
    if interior is None and bsdf is None:
        raise SceneError(f"{where}: needs 'interior' (a medium container) or 'bsdf' "
                         f"(an opaque surface)")
    if interior is not None:
        if typ == "rectangle":
            raise SceneError(f"{loc(where, 'interior')}: a rectangle encloses no volume; "
                             f"give it a bsdf")
        if not isinstance(interior, str) or interior not in media:
            known = ", ".join(sorted(media)) or "none defined"
            raise SceneError(f"{loc(where, 'interior')}: unknown medium {interior!r}; known: {known}")
        shape.interior = interior
        b = d.get("boundary", {"ior": 1.0})
        b = mapping(b, loc(where, "boundary"))
        check_keys(b, {"ior"}, loc(where, "boundary"))
        ior = b.get("ior", 1.0)
        if ior == "medium":
            ior = media[interior].ior
            if ior is None:
                raise SceneError(f"{loc(where, 'boundary.ior')}: 'medium' needs a preset "
                                 f"medium; {interior!r} has no refractive index")
        shape.ior = number({"ior": ior}, "ior", loc(where, "boundary"), minimum=0.0,
                           open_min=True)
        if typ == "mesh":
            from scatterlib.render.mesh import is_closed

            if not is_closed(faces):
                raise SceneError(f"{loc(where, 'file')}: mesh is not closed; a medium "
                                 f"container must be a closed surface")
    else:
        bd = mapping(bsdf, loc(where, "bsdf"))
        check_keys(bd, {"diffuse"}, loc(where, "bsdf"))
        shape.diffuse = rgb(bd, "diffuse", loc(where, "bsdf"), maximum=1.0)
        if "boundary" in d:
            raise SceneError(f"{loc(where, 'boundary')}: only medium containers have a boundary")
    return shape


def rectangle_params(d: dict, where: str) -> dict:
    """center, normal, size [w, h] and the in-plane frame (u, v) of a rectangle entry of a
    scene file (a shape or an area light), validated; one-line SceneError otherwise."""
    p = {}
    p["center"] = vector(d, "center", where)
    p["normal"] = vector(d, "normal", where, nonzero=True)
    size = vector(d, "size", where, n=2)
    if np.any(size <= 0):
        raise SceneError(f"{loc(where, 'size')}: both sizes must be > 0, got {size.tolist()}")
    p["size"] = size
    up = vector(d, "up", where, nonzero=True) if "up" in d else None
    u, v = frame_from_normal(p["normal"], up)
    if u is None:
        raise SceneError(f"{loc(where, 'up')}: must not be parallel to the normal")
    p["u"], p["v"] = u, v
    return p
