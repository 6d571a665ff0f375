"""Scene files: YAML in, a validated :class:`Scene` out, packed into flat arrays for numba.

The whole file is checked before any work; every problem is one line naming the file and the
field (``scene.yaml: shapes[0].type: unknown shape 'cone'; known: ...``). A :class:`Scene` is
plain data (camera, media, shapes, lights, integrator settings) that other code can walk,
e.g. a converter to another renderer; :meth:`Scene.to_dict` is its normalised form (all
defaults filled in), stored in the output file as JSON.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scatterlib.errors import ScatterlibError
from scatterlib.render import layout as L
from scatterlib.render.camera import Camera, parse_camera
from scatterlib.render.lights import LIGHT_CODES, Light, parse_light
from scatterlib.render.media import UNITS, Medium, parse_medium
from scatterlib.render.schema import (
    SceneError, check_keys, choice, integer, loc, mapping,
)
from scatterlib.render.shapes import Shape, parse_shape

INTEGRATORS = ("path", "light", "auto", "model")
_TOP_KEYS = {"unit", "camera", "media", "shapes", "lights", "integrator"}
_INTEGRATOR_KEYS = {"type", "rr_depth", "batches", "max_scatter"}
_MODEL_KEYS = {"type", "field", "model", "gather", "samples", "nodes"}
SHAPE_CODES = {"halfspace": L.SHAPE_HALFSPACE, "slab": L.SHAPE_SLAB, "sphere": L.SHAPE_SPHERE,
               "box": L.SHAPE_BOX, "rectangle": L.SHAPE_RECT, "mesh": L.SHAPE_MESH}


@dataclass
class Integrator:
    type: str = "auto"
    rr_depth: int = 5         # Russian roulette from this many scattering events on
    batches: int = 16         # independent batches behind image_err (fixed spp)
    field: str = "diffusion"  # model: the beam field (scatterlib.theory.beamfield.FIELDS)
    gather: str = "ray"       # model: 'ray' (in-scattering along camera rays) or 'point'
    samples: int = 1          # model: samples x samples rays per pixel
    nodes: int = 24           # model: Gauss-Legendre nodes per side of the closest approach
    max_scatter: int | None = None  # path/light: at most N scattering events (None: no cap)
    model: str | None = None  # model, lobe fields: the model file (absolute; None: packaged)

    def to_dict(self) -> dict:
        if self.type == "model":
            from scatterlib.theory.beamfield import field_class

            d = {"type": self.type, "field": self.field, "gather": self.gather,
                 "samples": self.samples, "nodes": self.nodes}
            if field_class(self.field).uses_model:
                d["model"] = self.model
            return d
        return {"type": self.type, "rr_depth": self.rr_depth, "batches": self.batches,
                "max_scatter": self.max_scatter}


@dataclass
class Scene:
    unit: str
    camera: Camera
    media: dict[str, Medium]
    shapes: list[Shape]
    lights: list[Light]
    integrator: Integrator
    path: str = "<scene>"
    assignment: dict[int, str] = field(default_factory=dict)  # light index -> path | light

    def to_dict(self) -> dict:
        return {
            "unit": self.unit,
            "camera": self.camera.to_dict(),
            "media": {k: m.to_dict() for k, m in self.media.items()},
            "shapes": [s.to_dict() for s in self.shapes],
            "lights": [lt.to_dict() for lt in self.lights],
            "integrator": self.integrator.to_dict(),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def container_at(self, x) -> Shape | None:
        for s in self.shapes:
            if s.is_container and s.contains(x):
                return s
        return None

    def lights_for(self, method: str) -> list[Light]:
        return [lt for lt in self.lights if self.assignment.get(lt.index) == method]


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file (errors: one line naming the file and field)."""
    import yaml

    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ScatterlibError(f"cannot read scene file {p}: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScatterlibError(f"{p}: not valid YAML: {str(exc).splitlines()[0]}") from None
    return parse_scene(data, path=str(p), base=p.parent)


def parse_scene(data, path: str = "<scene>", base: Path | None = None) -> Scene:
    """Validate a scene given as a mapping (as read from YAML)."""
    try:
        return _parse(data, path, Path(base) if base is not None else Path("."))
    except SceneError as exc:
        raise ScatterlibError(f"{path}: {exc}") from None


def _parse(data, path: str, base: Path) -> Scene:
    if not isinstance(data, dict):
        raise SceneError("the scene must be a mapping with camera, shapes, lights, ...")
    check_keys(data, _TOP_KEYS, "")
    unit = choice(data, "unit", "", UNITS, "mfp", what="unit")
    cam = parse_camera(data.get("camera"), "camera") if "camera" in data else None
    if cam is None:
        raise SceneError("camera: missing (required)")
    media_d = data.get("media", {}) or {}
    media_d = mapping(media_d, "media")
    media = {}
    for name, md in media_d.items():
        media[str(name)] = parse_medium(str(name), md, unit, loc("media", str(name)))
    shapes_d = data.get("shapes", []) or []
    if not isinstance(shapes_d, list):
        raise SceneError("shapes: must be a list of shapes")
    shapes = [parse_shape(i, s, media, base, loc("shapes", i)) for i, s in enumerate(shapes_d)]
    lights_d = data.get("lights")
    if not isinstance(lights_d, list) or not lights_d:
        raise SceneError("lights: missing (required): a list of at least one light")
    lights = [parse_light(i, lt, loc("lights", i)) for i, lt in enumerate(lights_d)]
    if sum(lt.type == "environment" for lt in lights) > 1:
        raise SceneError("lights: at most one environment light")
    integ = _parse_integrator(data.get("integrator", {}) or {}, base)
    scene = Scene(unit, cam, media, shapes, lights, integ, path=path)
    from scatterlib.render.integrators.auto import assign_lights

    if integ.type == "model":
        from scatterlib.render.model_checks import check_model_scene

        check_model_scene(scene)
        scene.assignment = {lt.index: "model" for lt in lights}
        return scene
    scene.assignment = assign_lights(scene)
    _check_placement(scene)
    _check_visibility(scene)
    return scene


def _parse_integrator(data, base: Path) -> Integrator:
    idata = mapping(data, "integrator")
    typ = choice(idata, "type", "integrator", INTEGRATORS, "auto", what="integrator")
    if typ == "model":
        from scatterlib.render.integrators.model import GATHERS
        from scatterlib.theory.beamfield import FIELDS, field_class

        check_keys(idata, _MODEL_KEYS, "integrator")
        name = choice(idata, "field", "integrator", FIELDS, "diffusion", what="field")
        model = idata.get("model")
        if model is not None:
            if not field_class(name).uses_model:
                users = sorted(k for k in FIELDS if field_class(k).uses_model)
                raise SceneError(f"integrator.model: the {name} field reads no model (only "
                                 f"the fields {', '.join(users)} do)")
            if not isinstance(model, str) or not model:
                raise SceneError(f"integrator.model: must be a file path, got {model!r}")
            # relative to the scene file's folder, like every path in a scene file
            model = str(Path(model) if Path(model).is_absolute() else (base / model).resolve())
        return Integrator(typ, field=name, model=model,
                          gather=choice(idata, "gather", "integrator", GATHERS, "ray",
                                        what="gather"),
                          samples=integer(idata, "samples", "integrator", 1, minimum=1),
                          nodes=integer(idata, "nodes", "integrator", 24, minimum=2))
    check_keys(idata, _INTEGRATOR_KEYS, "integrator")
    cap = None                # max_scatter absent or null: unlimited
    if idata.get("max_scatter") is not None:
        cap = integer(idata, "max_scatter", "integrator", minimum=0)
    return Integrator(typ, integer(idata, "rr_depth", "integrator", 5, minimum=1),
                      integer(idata, "batches", "integrator", 16, minimum=2), max_scatter=cap)


def _check_placement(scene: Scene) -> None:
    """Camera and lights outside every medium, except inside an index-matched container
    when the light tracer renders every light (it starts photons in the light's container
    and joins vertices to the camera through index-matched boundaries)."""
    cam = scene.camera
    light_only = all(v == "light" for v in scene.assignment.values())
    why = ("the camera must be outside every medium (or inside an index-matched one when "
           "the light tracer renders every light)")
    s = scene.container_at(cam.position)
    if s is not None and not (light_only and s.matched):
        raise SceneError(f"camera.position: inside {s.label}; {why}")
    for lt in scene.lights:
        pos = lt.position
        if pos is None:
            continue
        s = scene.container_at(pos)
        if s is not None and not (light_only and s.matched and lt.delta):
            key = "origin" if lt.type == "beam" else ("position" if lt.type == "spot" else "center")
            raise SceneError(f"lights[{lt.index}].{key}: inside {s.label}; lights must be "
                             f"outside every medium (beams and spots may be inside an "
                             f"index-matched one when the light tracer renders every light)")


def _check_visibility(scene: Scene) -> None:
    """The camera must see some shape, unless an environment light fills the view."""
    if any(lt.type == "environment" for lt in scene.lights):
        return
    from scatterlib.render.camera import camera_ray
    from scatterlib.render.intersect import intersect

    pk = pack(scene)
    W, H = scene.camera.resolution
    nx, ny = min(W, 64), min(H, 64)
    for iy in range(ny):
        for ix in range(nx):
            ray = camera_ray(pk.cam, (ix + 0.5) * W / nx, (iy + 0.5) * H / ny)
            t, k, *_ = intersect(*ray, 0.0, math.inf, -1, pk.shp_i, pk.shp_f, pk.tri,
                                 pk.bvh_f, pk.bvh_i)
            if k >= 0:
                return
    raise SceneError("camera: sees nothing: no ray from the camera hits a shape or an area "
                     "light, and there is no environment light")


@dataclass
class Packed:
    """Flat arrays of a scene (layout in :mod:`scatterlib.render.layout`)."""
    cam: np.ndarray
    shp_i: np.ndarray
    shp_f: np.ndarray
    med: np.ndarray
    lgt_i: np.ndarray
    lgt_f: np.ndarray
    tri: np.ndarray
    bvh_f: np.ndarray
    bvh_i: np.ndarray
    par: np.ndarray
    ipar: np.ndarray


def scene_scale(scene: Scene) -> float:
    """A length of the scene's size (for ray offsets)."""
    pts = [scene.camera.position, scene.camera.look_at]
    for s in scene.shapes:
        for k in ("point", "center"):
            if k in s.params:
                pts.append(s.params[k])
        if s.vertices is not None:
            pts.extend([s.vertices.min(axis=0), s.vertices.max(axis=0)])
    for lt in scene.lights:
        if lt.position is not None:
            pts.append(lt.position)
    return max(1.0, float(np.max(np.abs(np.array(pts)))))


def pack(scene: Scene, method: str | None = None) -> Packed:
    """Pack the scene; ``method`` ('path' or 'light') marks the lights that integrator renders
    (selection probabilities in LF_SEL): next-event estimation picks path lights uniformly,
    the light tracer picks its lights in proportion to their mean power."""
    med_names = list(scene.media)
    med = np.zeros((max(1, len(med_names)), L.N_MED))
    for i, n in enumerate(med_names):
        m = scene.media[n]
        med[i, L.M_SS:L.M_SS + 3] = m.sigma_s
        med[i, L.M_SA:L.M_SA + 3] = m.sigma_a
        med[i, L.M_G:L.M_G + 3] = m.g
        med[i, L.M_ST:L.M_ST + 3] = m.sigma_t
    rows_i, rows_f = [], []
    tris, nodes_f, nodes_i = [], [], []
    ntri = 0
    nnode = 0
    from scatterlib.render.mesh import build_bvh

    def add_row(typ, kind, medium, light, params, ior=1.0, rho=None, le=None, area=0.0,
                tri_rows=None):
        nonlocal ntri, nnode
        ri = np.zeros(L.N_SI, dtype=np.int64)
        rf = np.zeros(L.N_SF)
        ri[L.SI_TYPE], ri[L.SI_KIND], ri[L.SI_MED], ri[L.SI_LIGHT] = typ, kind, medium, light
        p = params
        if "point" in p:
            rf[L.SF_P:L.SF_P + 3] = p["point"]
        if "center" in p:
            rf[L.SF_P:L.SF_P + 3] = p["center"]
        if "normal" in p:
            rf[L.SF_N:L.SF_N + 3] = p["normal"]
        if "thickness" in p:
            rf[L.SF_S] = p["thickness"]
        if "radius" in p:
            rf[L.SF_S] = p["radius"]
        if typ == L.SHAPE_BOX:
            rf[L.SF_H:L.SF_H + 3] = 0.5 * p["size"]
            rf[L.SF_R:L.SF_R + 9] = p["rotation_matrix"].ravel()
        if typ == L.SHAPE_RECT:
            rf[L.SF_H:L.SF_H + 2] = 0.5 * p["size"]
            R = np.stack([p["u"], p["v"], p["normal"]], axis=1)
            rf[L.SF_R:L.SF_R + 9] = R.ravel()
        rf[L.SF_IOR] = ior
        if rho is not None:
            rf[L.SF_RHO:L.SF_RHO + 3] = rho
        if le is not None:
            rf[L.SF_LE:L.SF_LE + 3] = le
        rf[L.SF_AREA] = area
        if tri_rows is not None:
            t, bf, bi = build_bvh(tri_rows)
            ri[L.SI_TRI0], ri[L.SI_NTRI], ri[L.SI_NODE0] = ntri, len(t), nnode
            bi = bi.copy()
            leaf = bi[:, 1] > 0
            bi[leaf, 0] += ntri           # leaves: global first-triangle index
            tris.append(t)
            nodes_f.append(bf)
            nodes_i.append(bi)            # inner nodes: children local to this mesh's root
            ntri += len(t)
            nnode += len(bf)
        rows_i.append(ri)
        rows_f.append(rf)
        return len(rows_i) - 1

    for s in scene.shapes:
        code = SHAPE_CODES[s.type]
        tri_rows = None
        if s.type == "mesh":
            tri_rows = s.vertices[s.faces].reshape(-1, 9)
        if s.is_container:
            kind = L.KIND_MATCHED if s.matched else L.KIND_DIELECTRIC
            add_row(code, kind, med_names.index(s.interior), -1, s.params, ior=s.ior,
                    tri_rows=tri_rows)
        else:
            add_row(code, L.KIND_DIFFUSE, -1, -1, s.params, rho=s.diffuse, tri_rows=tri_rows)

    lgt_i = np.zeros((len(scene.lights), L.N_LI), dtype=np.int64)
    lgt_f = np.zeros((len(scene.lights), L.N_LF))
    env = -1
    for lt in scene.lights:
        j = lt.index
        p = lt.params
        lgt_i[j, L.LI_TYPE] = LIGHT_CODES[lt.type]
        lgt_i[j, L.LI_SHAPE] = -1
        holder = scene.container_at(lt.position) if lt.position is not None else None
        lgt_i[j, L.LI_CUR] = holder.index if holder is not None else -1
        if lt.type == "beam":
            lgt_f[j, L.LF_P:L.LF_P + 3] = p["origin"]
            lgt_f[j, L.LF_D:L.LF_D + 3] = p["direction"]
            lgt_f[j, L.LF_W:L.LF_W + 3] = p["power"]
        elif lt.type == "spot":
            lgt_f[j, L.LF_P:L.LF_P + 3] = p["position"]
            lgt_f[j, L.LF_D:L.LF_D + 3] = p["direction"]
            lgt_f[j, L.LF_W:L.LF_W + 3] = p["power"]
            lgt_f[j, L.LF_COS] = math.cos(math.radians(p["cone_angle"]))
        elif lt.type == "sphere":
            area = 4 * math.pi * p["radius"] ** 2
            k = add_row(L.SHAPE_SPHERE, L.KIND_EMITTER, -1, j, p, le=p["radiance"], area=area)
            lgt_i[j, L.LI_SHAPE] = k
            lgt_f[j, L.LF_P:L.LF_P + 3] = p["center"]
            lgt_f[j, L.LF_W:L.LF_W + 3] = p["radiance"]
        elif lt.type == "rectangle":
            area = float(p["size"][0] * p["size"][1])
            k = add_row(L.SHAPE_RECT, L.KIND_EMITTER, -1, j, p, le=p["radiance"], area=area)
            lgt_i[j, L.LI_SHAPE] = k
            lgt_f[j, L.LF_P:L.LF_P + 3] = p["center"]
            lgt_f[j, L.LF_W:L.LF_W + 3] = p["radiance"]
        else:
            lgt_f[j, L.LF_W:L.LF_W + 3] = p["radiance"]
            env = j
    mine = [lt for lt in scene.lights if method is not None and scene.assignment.get(lt.index) == method]
    for lt in mine:
        lgt_i[lt.index, L.LI_PATH] = 1
    if method == "path" and mine:
        for lt in mine:
            lgt_f[lt.index, L.LF_SEL] = 1.0 / len(mine)
    elif method == "light" and mine:
        w = np.array([float(np.mean(lt.power())) for lt in mine])
        if w.sum() <= 0:
            w = np.ones(len(mine))
        for lt, wi in zip(mine, w / w.sum()):
            lgt_f[lt.index, L.LF_SEL] = wi
    if not rows_i:
        add_row(L.SHAPE_SPHERE, L.KIND_DIFFUSE, -1, -1, {"center": np.zeros(3), "radius": 0.0})
        rows_i[-1][L.SI_TYPE] = -1  # placeholder that never intersects
    shp_i = np.array(rows_i, dtype=np.int64)
    shp_f = np.array(rows_f, dtype=float)
    tri = np.concatenate(tris) if tris else np.zeros((1, 9))
    bvh_f = np.concatenate(nodes_f) if nodes_f else np.zeros((1, 6))
    bvh_i = np.concatenate(nodes_i) if nodes_i else np.zeros((1, 3), dtype=np.int64)
    par = np.zeros(L.N_PAR)
    par[L.P_EPS] = 1e-7 * scene_scale(scene)
    ipar = np.zeros(L.N_IPAR, dtype=np.int64)
    ipar[L.IP_NSHAPE] = len(shp_i)
    ipar[L.IP_NLIGHT] = len(scene.lights)
    ipar[L.IP_NPATHLIGHT] = len(mine)
    ipar[L.IP_ENV] = env if (env >= 0 and scene.assignment.get(env) == method) else -1
    ipar[L.IP_RRDEPTH] = scene.integrator.rr_depth
    ipar[L.IP_MAXEVENTS] = 1 << 22
    cap = scene.integrator.max_scatter
    ipar[L.IP_MAXSCATTER] = ipar[L.IP_MAXEVENTS] if cap is None else cap
    return Packed(scene.camera.pack(), shp_i, np.ascontiguousarray(shp_f), med, lgt_i, lgt_f,
                  np.ascontiguousarray(tri), np.ascontiguousarray(bvh_f),
                  np.ascontiguousarray(bvh_i), par, ipar)
