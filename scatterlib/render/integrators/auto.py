"""Which integrator renders which light (``integrator: {type: auto}`` and its checks).

``auto`` gives each light to the estimator that can render it well: beams and spots (delta
lights that camera paths reach badly or never) to the light tracer, area lights and the
environment to the path tracer. The two images add (each light's contribution is
independent), and so do their variances.
"""

from __future__ import annotations

from scatterlib.render.lights import DELTA_LIGHTS
from scatterlib.render.schema import SceneError


def assign_lights(scene) -> dict[int, str]:
    """Which integrator renders each light: ``path`` or ``light`` (tracer).

    ``auto``: beams and spots go to the light tracer, area lights and the environment to the
    path tracer. A forced choice that cannot render a light is an error.
    """
    typ = scene.integrator.type
    out = {}
    curved = [s for s in scene.shapes if s.is_container and not s.matched and not s.flat_faced]
    for lt in scene.lights:
        w = f"lights[{lt.index}]"
        if typ == "path" and lt.type == "beam":
            raise SceneError(f"{w}: a beam is a delta light no camera path can reach; use "
                             f"integrator 'light' or 'auto'")
        if typ == "light" and lt.type == "environment":
            raise SceneError(f"{w}: the light tracer cannot start at an environment light; "
                             f"use integrator 'path' or 'auto'")
        method = typ if typ != "auto" else ("light" if lt.type in DELTA_LIGHTS else "path")
        if method == "light" and curved:
            s = curved[0]
            why = ("a beam" if lt.type == "beam" else f"a {lt.type} light") + \
                " rendered by the light tracer"
            raise SceneError(f"{w}: {why} cannot be seen through the curved dielectric "
                             f"boundary of {s.label}; make that boundary index-matched "
                             f"(ior 1), use a flat-faced shape, or use integrator 'path' "
                             f"with an area light")
        out[lt.index] = method
    return out
