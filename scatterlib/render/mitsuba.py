"""Mitsuba 3 from scene files: a converter to Mitsuba scene dicts, and renders with errors.

:func:`scene_dict` turns a validated :class:`~scatterlib.render.scene.Scene` into the dict
``mitsuba.load_dict`` takes, with the conventions of docs/render.md matched term by term:

* camera: ``perspective`` with ``fov`` across x (``fov_axis: x``) or ``orthographic`` scaled
  by width / 2 (Mitsuba's orthographic camera spans [-1, 1] in x and [-1/aspect, 1/aspect]
  in y before ``to_world``); ``to_world`` a look-at transform (Mitsuba's camera x axis is
  up x forward, i.e. the image's left, so columns grow along forward x up as here);
  ``hdrfilm`` with a ``box`` reconstruction filter (a pixel is the mean over its square);
* media: ``homogeneous`` with ``sigma_t`` = sigma_s + sigma_a normalised into [0, 1] (Mitsuba's
  RGB textures are bounded) and its maximum in ``scale``, ``albedo`` = sigma_s / sigma_t, an
  ``hg`` phase function (one g for all channels);
* containers: an index-matched boundary (ior 1) is the ``null`` BSDF (a ``dielectric`` with
  equal indices would be a delta interface that shadow rays cannot cross), any other a
  ``dielectric`` with ``int_ior`` n and ``ext_ior`` 1; the medium is the shape's ``interior``;
  half-spaces and slabs become boxes of lateral size ``extent`` (Mitsuba has no unbounded
  shapes), meshes are written to a PLY file with face normals (no smooth-shading normals);
* opaque surfaces: ``diffuse``, wrapped in ``twosided`` (here a diffuse surface reflects on
  both sides; Mitsuba's is black from behind);
* lights: ``sphere`` and ``rectangle`` area lights are the shape with an ``area`` emitter and
  a black BSDF (here emitters absorb what hits them), ``environment`` a ``constant`` emitter,
  ``spot`` a ``spot`` of intensity power / (2 pi (1 - cos angle)) with ``beam_width`` =
  ``cutoff_angle`` (uniform inside the cone);
* integrator: ``volpath`` for grey media, ``volpathmis`` (spectral MIS) where a medium's
  sigma_t differs between channels, ``max_depth`` -1 (no cap); Russian roulette from the
  scene's ``rr_depth`` with volpath, but effectively off with volpathmis
  (:data:`VOLPATHMIS_RR_DEPTH`): Mitsuba 3.9.1's volpathmis with its Russian roulette
  (``rr_depth`` 5) is biased in chromatic media. On a chromatic index-matched half-space under
  a constant environment (sigma_t 0.772, 1.05, 1.49; albedo 0.959, 0.838, 0.678; exact
  R = 0.56745, 0.32515, 0.19546 from Chandrasekhar's H-function) it gave 0.5594 +- 0.0010,
  0.3218 +- 0.0004, 0.1947 +- 0.0003 (-8, -8, -2 standard errors); with ``rr_depth`` 100000
  0.5678 +- 0.0007, 0.3253 +- 0.0004, 0.1955 +- 0.0003 (within 0.5 standard errors).

Refused (:class:`~scatterlib.errors.ScatterlibError`, one line): a medium whose g differs
between channels (Mitsuba's ``hg`` takes one g), a ``beam`` light (Mitsuba has no
collimated emitter: use a narrow ``spot``), an integrator ``max_scatter`` cap.

:func:`render_mitsuba` renders the converted scene as ``runs`` independent renders with
different seeds and returns an :class:`~scatterlib.render.film.Image` whose ``image_err``
is the standard error of their mean, so Mitsuba's images compare with this renderer's
region by region. Mitsuba is an optional dependency (``pip install scatterlib[mitsuba]``).
"""

from __future__ import annotations

import math
import tempfile
import time as _time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from scatterlib.errors import ScatterlibError
from scatterlib.render.scene import Scene

if TYPE_CHECKING:
    from scatterlib.render.film import Image

DEFAULT_VARIANT = "scalar_rgb"
# Russian roulette depth given to volpathmis (see the module docstring: its roulette is biased
# in chromatic media); paths still end by escaping or at black surfaces.
VOLPATHMIS_RR_DEPTH = 1 << 20
INSTALL_HINT = "pip install 'mitsuba>=3.5' (or scatterlib[mitsuba])"


def load_mitsuba(variant: str = DEFAULT_VARIANT):
    """Import Mitsuba 3 and set ``variant``; returns the ``mitsuba`` module.

    Raises:
        ScatterlibError: Mitsuba is not installed or the variant is unavailable.
    """
    try:
        import mitsuba as mi
    except ImportError:
        raise ScatterlibError(f"Mitsuba 3 is not installed: {INSTALL_HINT}") from None
    if variant not in mi.variants():
        raise ScatterlibError(f"Mitsuba variant {variant!r} is not available; this build has "
                              f"{', '.join(mi.variants())}")
    try:
        mi.set_variant(variant)
    except Exception as exc:  # noqa: BLE001 - e.g. the llvm variants without a usable LLVM
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ScatterlibError(f"Mitsuba variant {variant!r} cannot start: {first} (the llvm "
                              f"variants need libLLVM >= 11: set DRJIT_LIBLLVM_PATH)") from None
    return mi


def check_convertible(scene: Scene) -> None:
    """Refuse what Mitsuba 3 cannot express (without needing Mitsuba).

    Raises:
        ScatterlibError: a medium whose g differs between channels, a beam light, or a
            ``max_scatter`` cap.
    """
    for name, med in scene.media.items():
        g = np.asarray(med.g, dtype=float)
        if not np.all(g == g[0]):
            raise ScatterlibError(
                f"media.{name}: g differs between channels ({', '.join(f'{x:g}' for x in g)});"
                f" Mitsuba's hg phase function takes one g (use one g, or 'reduced: true' for"
                f" a preset)")
    for lt in scene.lights:
        if lt.type == "beam":
            raise ScatterlibError(
                f"lights[{lt.index}]: Mitsuba has no collimated beam emitter; give it as a "
                f"narrow 'spot' (cone_angle) to compare")
    if scene.integrator.max_scatter is not None:
        raise ScatterlibError(
            "integrator.max_scatter: not converted (Mitsuba's max_depth counts dielectric "
            "surface interactions as well as scattering events)")


def _rgb(value) -> dict:
    return {"type": "rgb", "value": [float(v) for v in np.broadcast_to(value, 3)]}


def _transform(mi, matrix: np.ndarray):
    return mi.ScalarTransform4f(np.asarray(matrix, dtype=float).tolist())


def _medium(mi, med) -> dict:
    """Mitsuba ``homogeneous`` medium of a :class:`~scatterlib.render.media.Medium`."""
    g = np.asarray(med.g, dtype=float)      # one g (check_convertible)
    st = np.asarray(med.sigma_t, dtype=float)
    smax = float(st.max())
    if smax <= 0.0:
        # a vacuum-like medium: nothing scatters or absorbs
        return {"type": "homogeneous", "sigma_t": _rgb(0.0), "albedo": _rgb(0.0), "scale": 1.0,
                "phase": {"type": "isotropic"}}
    albedo = np.divide(med.sigma_s, st, out=np.zeros(3), where=st > 0)
    return {"type": "homogeneous", "sigma_t": _rgb(st / smax), "scale": smax,
            "albedo": _rgb(albedo), "phase": {"type": "hg", "g": float(g[0])}}


def _box_matrix(center, axes, half) -> np.ndarray:
    """to_world of Mitsuba's cube [-1, 1]^3: column i = axes[:, i] * half[i]."""
    M = np.eye(4)
    M[:3, :3] = np.asarray(axes) * np.asarray(half)[None, :]
    M[:3, 3] = center
    return M


def _unbounded_box(shape, extent: float) -> np.ndarray:
    """A half-space or slab as a box: its top face on the boundary, ``extent`` wide and
    (half-space) ``extent`` deep, centred below the boundary's point."""
    from scatterlib.render.shapes import frame_from_normal

    p = shape.params
    n = p["normal"] / np.linalg.norm(p["normal"])
    u, v = frame_from_normal(n)
    depth = p["thickness"] if shape.type == "slab" else extent
    center = p["point"] - 0.5 * depth * n
    return _box_matrix(center, np.stack([u, v, n], axis=1), [0.5 * extent, 0.5 * extent,
                                                             0.5 * depth])


def _mesh_file(shape, folder: Path) -> str:
    """Write a mesh (world coordinates) to a binary PLY file Mitsuba can read."""
    import trimesh

    path = folder / f"mesh{shape.index}.ply"
    trimesh.Trimesh(shape.vertices, shape.faces, process=False).export(str(path))
    return str(path)


def scene_dict(scene: Scene, spp: int | None = None, seed: int | None = None,
               integrator: str | None = None, rr_depth: int | None = None,
               extent: float | None = None, mesh_dir: str | Path | None = None,
               variant: str = DEFAULT_VARIANT) -> dict:
    """The Mitsuba 3 scene dict of ``scene`` (conventions: the module docstring).

    Args:
        scene: a validated scene.
        spp, seed: the sampler's sample count and seed (default: the camera's).
        integrator: ``volpath`` or ``volpathmis`` (default: volpathmis where a medium is
            chromatic, volpath otherwise).
        rr_depth: Russian roulette depth (default: the scene's ``rr_depth`` for volpath,
            :data:`VOLPATHMIS_RR_DEPTH` for volpathmis).
        extent: size of the boxes standing in for half-spaces and slabs (default: 1000 x
            the scene's size).
        mesh_dir: folder for the PLY files of meshes (default: a new temporary folder).
        variant: the Mitsuba variant to set (needed for the transforms).

    Returns:
        dict for ``mitsuba.load_dict``.

    Raises:
        ScatterlibError: what Mitsuba cannot express (per-channel g, beams), or no Mitsuba.
    """
    from scatterlib.render.scene import scene_scale

    check_convertible(scene)
    mi = load_mitsuba(variant)
    cam = scene.camera
    spp = cam.spp if spp is None else int(spp)
    seed = cam.seed if seed is None else int(seed)
    extent = 1000.0 * scene_scale(scene) if extent is None else float(extent)
    W, H = cam.resolution
    T = mi.ScalarTransform4f
    look = T().look_at(origin=cam.position.tolist(), target=cam.look_at.tolist(),
                       up=cam.true_up.tolist())
    film = {"type": "hdrfilm", "width": W, "height": H, "rfilter": {"type": "box"},
            "pixel_format": "rgb", "component_format": "float32"}
    sampler = {"type": "independent", "sample_count": spp, "seed": seed}
    if cam.type == "perspective":
        sensor = {"type": "perspective", "fov": float(cam.fov), "fov_axis": "x",
                  "near_clip": 1e-4 * scene_scale(scene), "far_clip": 1e3 * extent,
                  "to_world": look}
    else:
        hw = 0.5 * cam.width
        sensor = {"type": "orthographic", "near_clip": 1e-6 * scene_scale(scene),
                  "far_clip": 1e3 * extent, "to_world": look @ T().scale([hw, hw, 1.0])}
    sensor.update(film=film, sampler=sampler)
    chromatic = any(not np.all(m.sigma_t == m.sigma_t[0]) for m in scene.media.values())
    if integrator is None:
        integrator = "volpathmis" if chromatic else "volpath"
    if integrator not in ("volpath", "volpathmis"):
        raise ScatterlibError(f"Mitsuba integrator must be volpath or volpathmis, got "
                              f"{integrator!r}")
    if rr_depth is not None:
        rr = int(rr_depth)
    else:
        rr = VOLPATHMIS_RR_DEPTH if integrator == "volpathmis" else scene.integrator.rr_depth
    out: dict = {"type": "scene",
                 "integrator": {"type": integrator, "max_depth": -1, "rr_depth": rr},
                 "sensor": sensor}
    media = {name: _medium(mi, m) for name, m in scene.media.items()}
    folder = None
    black = {"type": "diffuse", "reflectance": _rgb(0.0)}
    for s in scene.shapes:
        key = f"shape{s.index}"
        if s.type in ("halfspace", "slab"):
            d = {"type": "cube", "to_world": _transform(mi, _unbounded_box(s, extent))}
        elif s.type == "sphere":
            d = {"type": "sphere", "to_world": _transform(mi, s.to_world())}
        elif s.type == "box":
            d = {"type": "cube", "to_world": _transform(mi, s.to_world())}
        elif s.type == "rectangle":
            d = {"type": "rectangle", "to_world": _transform(mi, s.to_world())}
        else:
            if folder is None:
                folder = Path(mesh_dir) if mesh_dir else Path(tempfile.mkdtemp(
                    prefix="scatterlib-mitsuba-"))
            d = {"type": "ply", "filename": _mesh_file(s, folder), "face_normals": True}
        if s.is_container:
            d["interior"] = media[s.interior]
            d["bsdf"] = ({"type": "null"} if s.matched else
                         {"type": "dielectric", "int_ior": float(s.ior), "ext_ior": 1.0})
        else:
            d["bsdf"] = {"type": "twosided",
                         "bsdf": {"type": "diffuse", "reflectance": _rgb(s.diffuse)}}
        out[key] = d
    for lt in scene.lights:
        p = lt.params
        key = f"light{lt.index}"
        if lt.type == "environment":
            out[key] = {"type": "constant", "radiance": _rgb(p["radiance"])}
        elif lt.type == "sphere":
            out[key] = {"type": "sphere", "center": p["center"].tolist(),
                        "radius": float(p["radius"]), "bsdf": black,
                        "emitter": {"type": "area", "radiance": _rgb(p["radiance"])}}
        elif lt.type == "rectangle":
            from scatterlib.render.shapes import Shape

            rect = Shape(-1, "rectangle", {"center": p["center"], "normal": p["normal"],
                                           "size": p["size"], "u": p["u"], "v": p["v"]})
            out[key] = {"type": "rectangle", "to_world": _transform(mi, rect.to_world()),
                        "bsdf": black,
                        "emitter": {"type": "area", "radiance": _rgb(p["radiance"])}}
        elif lt.type == "spot":
            angle = float(p["cone_angle"])
            k = 1.0 / (2.0 * math.pi * (1.0 - math.cos(math.radians(angle))))
            d = p["direction"] / np.linalg.norm(p["direction"])
            up = np.eye(3)[int(np.argmin(np.abs(d)))]
            out[key] = {"type": "spot", "intensity": _rgb(p["power"] * k),
                        "cutoff_angle": angle, "beam_width": angle,
                        "to_world": T().look_at(origin=p["position"].tolist(),
                                                target=(p["position"] + d).tolist(),
                                                up=up.tolist())}
    return out


def render_mitsuba(scene: Scene, spp: int | None = None, runs: int = 8, seed: int = 0,
                   variant: str = DEFAULT_VARIANT, threads: int = 0, **convert) -> Image:
    """Render ``scene`` with Mitsuba 3 as ``runs`` independent renders (seeds seed + i,
    ``spp // runs`` samples each) and return their mean with its standard error.

    Args:
        scene: a validated scene.
        spp: total samples per pixel over all runs (default: the camera's).
        runs: independent renders behind ``image_err`` (>= 2).
        seed: first seed.
        variant: Mitsuba variant (``scalar_rgb``, ``llvm_ad_rgb``, ...).
        threads: worker threads (0 = Mitsuba's default, all cores).
        **convert: further arguments of :func:`scene_dict` (integrator, rr_depth, extent).

    Returns:
        :class:`~scatterlib.render.film.Image`; ``attrs`` has ``spp``, ``seconds`` (render
        time, without loading), ``paths_per_second``, ``mitsuba_variant``, ``runs``.
    """
    from scatterlib.render.film import Image

    if runs < 2:
        raise ScatterlibError(f"runs must be >= 2 (errors come from independent renders), "
                              f"got {runs}")
    spp = scene.camera.spp if spp is None else int(spp)
    per = max(1, spp // runs)
    mi = load_mitsuba(variant)
    if threads:
        import drjit as dr

        dr.set_thread_count(int(threads))
    with tempfile.TemporaryDirectory(prefix="scatterlib-mitsuba-") as tmp:
        ms = mi.load_dict(scene_dict(scene, spp=per, seed=seed, mesh_dir=tmp, variant=variant,
                                     **convert))
    imgs = []
    seconds = 0.0
    for i in range(runs):
        t0 = _time.perf_counter()
        img = np.array(mi.render(ms, seed=seed + i, spp=per), dtype=float)
        seconds += _time.perf_counter() - t0
        imgs.append(img[..., :3])
    stack = np.stack(imgs)
    mean = stack.mean(axis=0)
    err = stack.std(axis=0, ddof=1) / math.sqrt(runs)
    W, H = scene.camera.resolution
    attrs = {"spp": per * runs, "runs": runs, "batches": runs, "seconds": seconds,
             "paths_per_second": per * runs * W * H / seconds, "mitsuba_variant": variant,
             "mitsuba_version": mi.__version__}
    return Image(mean, err, attrs)
