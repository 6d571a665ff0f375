"""The lobe model of the whole medium as a beam field for the renderer (``field: sg | de``).

:class:`LobeField` is a :class:`scatterlib.theory.beamfield.BeamField` of orders ``2+``: its
radiance is the multiply scattered light of the lobe model (:mod:`scatterlib.lobes.lobemodel`,
:meth:`MediumLobes.log_radiance`); the model integrator adds the once-scattered light exactly.
The beam frame (x, y, z; the beam along +z from the origin) becomes the model's cylindrical
frame: rho = |(x, y)|, rho-hat = (x, y, 0)/rho, phi-hat = (-y, x, 0)/rho, so a direction
(wx, wy, wz) has wr = (x wx + y wy)/rho, wphi = (x wy - y wx)/rho. On the axis (rho = 0)
rho-hat is taken as x-hat (wr = wx, wphi = wy).

Its in-scattering (``inscatter``, for ``gather: ray``) is that of all the scattered light, so
that the integrator's gather along a camera ray gives every order from the second on: the lobe's
(p * L_lobe, orders 3+ at the camera; :mod:`scatterlib.lobes.inscatter`, tabulated exactly) plus
that of the once-scattered light (p * L_1, order 2;
:func:`scatterlib.theory.single.inscatter_single_pencil`).

Models are read once per file (cached by path, modification time and size) and share the
per-medium interpolation (:meth:`LobeModel.at`'s cache).
"""

from __future__ import annotations

import functools
import os

import numpy as np

from scatterlib.lobes.inscatter import lobe_inscatter
from scatterlib.lobes.lobemodel import LobeModel, LobeModelError
from scatterlib.theory.beamfield import BeamField
from scatterlib.theory.single import inscatter_single_pencil

__all__ = ["LobeField", "SGField", "DEField", "load_model", "local_frame"]

CHUNK = 8192  # points per block of model evaluations (bounds the memory of large images)


@functools.lru_cache(maxsize=4)
def _load(path: str, _mtime_ns: int, _size: int) -> LobeModel:
    return LobeModel.load(path)


@functools.lru_cache(maxsize=1)
def _packaged() -> LobeModel:
    return LobeModel.load()


def load_model(path: str | None = None) -> LobeModel:
    """The lobe model in ``path`` (None: the one shipped with scatterlib), read once per file
    version.

    Raises:
        LobeModelError: the file cannot be read, is not a lobe model, or (None) there is no
            packaged model.
    """
    if path is None:
        return _packaged()
    path = os.path.abspath(str(path))
    try:
        st = os.stat(path)
    except OSError as exc:
        raise LobeModelError(f"cannot read lobe model {path}: {exc.strerror or exc}") from None
    return _load(path, st.st_mtime_ns, st.st_size)


def local_frame(x, y, wx, wy):
    """(rho, wr, wphi): the radius and the direction's components along rho-hat and phi-hat
    (module docstring; rho-hat = x-hat on the axis). Arrays broadcast."""
    rho = np.hypot(x, y)
    on_axis = rho == 0.0
    safe = np.where(on_axis, 1.0, rho)
    cx = np.where(on_axis, 1.0, x / safe)     # rho-hat = (cx, cy, 0), phi-hat = (-cy, cx, 0)
    cy = np.where(on_axis, 0.0, y / safe)
    return rho, cx * wx + cy * wy, cx * wy - cy * wx


class LobeField(BeamField):
    """The lobe model's multiply scattered light of one medium (orders 2+).

    Args:
        albedo, g: the medium.
        model: a :class:`LobeModel`, a model file's path, or None (the packaged model).

    Raises:
        LobeModelError: the model cannot be read or does not cover (g, albedo).
        TheoryParameterError: albedo or g out of range.
    """

    orders = "2+"
    inscatter_orders = "1+"
    uses_model = True
    lobe = ""

    def __init__(self, albedo: float, g: float, model=None):
        super().__init__(albedo, g)
        self.model = model if isinstance(model, LobeModel) else load_model(model)
        self.medium = self.model.at(self.g, self.albedo, self.lobe)

    def _blocks(self, fn, x, y, z, wx, wy, wz):
        """fn(rho, z, wr, wphi, wz) on the flattened local-frame arguments, in blocks of CHUNK
        points (bounds the temporary arrays of a large image's evaluation)."""
        x, y, z, wx, wy, wz = np.broadcast_arrays(*(np.asarray(a, dtype=float)
                                                    for a in (x, y, z, wx, wy, wz)))
        rho, wr, wphi = local_frame(x, y, wx, wy)
        args = [a.ravel() for a in (rho, z, wr, wphi, wz)]
        out = np.empty(rho.size)
        for a in range(0, rho.size, CHUNK):
            out[a:a + CHUNK] = fn(*(v[a:a + CHUNK] for v in args))
        return out.reshape(rho.shape)

    def radiance(self, x, y, z, wx, wy, wz):
        return np.exp(self._blocks(self.medium.log_radiance, x, y, z, wx, wy, wz))

    def _inscatter_local(self, rho, z, wr, wphi, wz):
        p = self.medium.parameters(rho, z)
        sp, cp = np.sin(p["theta_p"]), np.cos(p["theta_p"])
        # angle between omega and the lobe axis, from |p - omega| (no cancellation near it)
        half = 0.5 * np.sqrt((wr - sp) ** 2 + wphi ** 2 + (wz - cp) ** 2)
        theta = 2.0 * np.arcsin(np.minimum(half, 1.0))
        lobe = np.exp(lobe_inscatter(self.lobe, self.g).log_inscatter(p, theta))
        return lobe + inscatter_single_pencil(rho, z, wr, wz, self.albedo, self.g)

    def inscatter(self, x, y, z, wx, wy, wz):
        """p * (L_1 + L_lobe): the in-scattering of all the scattered light (module
        docstring)."""
        return self._blocks(self._inscatter_local, x, y, z, wx, wy, wz)


class SGField(LobeField):
    """The spherical Gaussian lobe model (``field: sg``)."""

    name = "sg"
    lobe = "sg"


class DEField(LobeField):
    """The double exponential lobe model (``field: de``)."""

    name = "de"
    lobe = "de"
