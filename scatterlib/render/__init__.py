"""A Monte-Carlo volumetric path and light tracer for scattering objects (docs/render.md).

    from scatterlib.render import load_scene, render
    img = render(load_scene("scene.yaml"), spp=256, threads=0)
    img.image, img.image_err, img.attrs      # (height, width, 3) linear RGB, errors, metadata

Modules: :mod:`.scene` (files, validation, packing), :mod:`.shapes`, :mod:`.mesh`,
:mod:`.media` and :mod:`.presets`, :mod:`.camera`, :mod:`.lights`, :mod:`.intersect`,
:mod:`.integrators` (path, light, auto), :mod:`.film` (errors and files), :mod:`.driver`.
"""

from scatterlib.render.driver import render
from scatterlib.render.film import Image, read_h5, write_exr, write_h5, write_png
from scatterlib.render.scene import Scene, load_scene, parse_scene

__all__ = ["render", "load_scene", "parse_scene", "Scene", "Image", "write_h5", "read_h5",
           "write_png", "write_exr"]
