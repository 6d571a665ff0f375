"""What the model integrator can render (``integrator: {type: model}``), checked at load time.

The model integrator (:mod:`scatterlib.render.integrators.model`) renders beams in one
homogeneous medium from a radiance field of the pencil beam in an infinite medium. It needs:

* every light a ``beam`` (the field is that of a pencil beam);
* exactly one shape, a container of type halfspace, slab, sphere or box (convex: a camera ray
  crosses it in one segment) with an index-matched boundary (no refraction of the beam or
  the camera rays), and no opaque surfaces or area lights;
* one medium, albedo < 1 in every channel where the field is diffusion or Grosjean (their
  diffusion length is infinite at albedo 1);
* for a field read from a model (sg, de), a model file that can be read and covers the
  medium's (g, albedo) in every channel (the lobe model does not extrapolate).

The camera and the beams' origins may be inside the container. Each failure is one line
(``integrator: ...``).
"""

from __future__ import annotations

import numpy as np

from scatterlib.render.schema import SceneError

CONVEX = ("halfspace", "slab", "sphere", "box")


def check_model_scene(scene) -> None:
    """Raise :class:`SceneError` (one line) if the model integrator cannot render ``scene``.

    Args:
        scene: a parsed :class:`scatterlib.render.scene.Scene` with integrator type model.

    Raises:
        SceneError: non-beam lights, other shapes than one index-matched convex container,
            several media, albedo 1 with a field that needs absorption.
    """
    for lt in scene.lights:
        if lt.type != "beam":
            raise SceneError(f"lights[{lt.index}]: the model integrator renders beams only "
                             f"(got a {lt.type} light); use integrator 'auto'")
    containers = [s for s in scene.shapes if s.is_container]
    others = [s for s in scene.shapes if not s.is_container]
    if others:
        raise SceneError(f"{others[0].label}: the model integrator renders one homogeneous "
                         f"medium alone, no opaque surfaces")
    if len(containers) != 1:
        raise SceneError(f"shapes: the model integrator needs exactly one medium container, "
                         f"got {len(containers)}")
    s = containers[0]
    if s.type not in CONVEX:
        raise SceneError(f"{s.label}: the model integrator needs a convex container "
                         f"({', '.join(CONVEX)}), got {s.type}")
    if not s.matched:
        raise SceneError(f"shapes[{s.index}].boundary.ior: the model integrator needs an index-matched "
                         f"boundary (ior 1), got {s.ior}")
    used = {s.interior}
    if len(scene.media) > len(used):
        extra = sorted(set(scene.media) - used)[0]
        raise SceneError(f"media.{extra}: the model integrator renders one medium; remove the "
                         f"unused ones")
    med = scene.media[s.interior]
    from scatterlib.theory.beamfield import field_class

    if field_class(scene.integrator.field).needs_absorption and np.any(med.albedo >= 1.0):
        raise SceneError(f"media.{s.interior}: the {scene.integrator.field} field needs albedo < 1 "
                         f"in every channel (sigma_a > 0), got {med.albedo.tolist()}")
    _check_field(scene, s.interior, med)
    if scene.integrator.gather == "point" and not _camera_inside(scene.camera, s):
        raise SceneError("integrator.gather: 'point' reads the field at the camera, which must "
                         "be inside the medium (orthographic: its whole image plane); use "
                         "gather 'ray'")
    if np.any(med.sigma_t <= 0.0):
        raise SceneError(f"media.{s.interior}: the model integrator needs sigma_t > 0 in every "
                         f"channel")


def _check_field(scene, name: str, med) -> None:
    """The field's orders against the gather; a model-read field's model and range."""
    from scatterlib.errors import ScatterlibError
    from scatterlib.theory.beamfield import field_class

    integ = scene.integrator
    cls = field_class(integ.field)
    if integ.gather == "ray" and cls.orders != "none" and cls.inscatter_orders != "1+":
        raise SceneError(f"integrator.gather: the {integ.field} field has no in-scattering "
                         f"integral of all scattered light; use gather 'point' (camera inside "
                         f"the medium)")
    if not cls.uses_model:
        return
    from scatterlib.lobes.field import load_model

    try:
        model = load_model(integ.model)
    except ScatterlibError as exc:
        key = "model" if integ.model is not None else "field"
        raise SceneError(f"integrator.{key}: {exc}") from None
    for c in range(3):
        try:
            model.check_medium(float(med.g[c]), float(med.albedo[c]))
        except ScatterlibError as exc:
            raise SceneError(f"media.{name}: the {integ.field} field: {exc}") from None


def _camera_inside(cam, shape) -> bool:
    """The camera's position (orthographic: the corners of its image plane) inside ``shape``."""
    pts = [cam.position]
    if cam.type == "orthographic":
        W, H = cam.resolution
        hw = 0.5 * cam.width
        hh = hw * H / W
        pts = [cam.position + a * hw * cam.right + b * hh * cam.true_up
               for a in (-1, 1) for b in (-1, 1)]
    return all(shape.contains(p) for p in pts)
