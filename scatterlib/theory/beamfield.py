"""Radiance fields of a pencil beam in an infinite homogeneous medium, for rendering.

A *beam field* gives the radiance L(x, omega) of the scattered light of a pencil beam of unit
power entering along +z at the origin of an infinite medium (sigma_t = 1: lengths in mean
free paths, L in mfp^-2 sr^-1), at positions x = (x, y, z) and directions omega = (wx, wy,
wz) (unit vectors, the direction the light travels) in the beam's frame. Arguments are numpy
arrays that broadcast against each other. The renderer's model integrator
(:mod:`scatterlib.render.integrators.model`) scales lengths by each channel's sigma_t and
gathers the field along camera rays; anything that has these methods can be plugged in. The
lobe model of the whole medium is a field too (``sg``, ``de``:
:mod:`scatterlib.lobes.field`), registered here by name and imported when first made (it
builds on :class:`BeamField`; this module does not import it).

Each field says which scattering orders it holds (``orders``):

* ``"1+"``: all scattered light (once and more), e.g. diffusion theory, whose source of
  strength albedo carries all light that the beam scatters;
* ``"2+"``: the multiply scattered light only (the light scattered once is rendered exactly,
  in closed form, by the integrator);
* ``"none"``: no field (the integrator renders the once-scattered light alone).

and whose light its in-scattering integral (``inscatter``, used to gather along camera rays)
covers (``inscatter_orders``): ``"1+"`` (all scattered light: gathered along a ray, every order
from the second on) or ``"none"``. Diffusion has both ``1+``; the lobe fields hold orders 2+
but their in-scattering adds that of the once-scattered light, so it is ``1+`` too.

Why here and not in the renderer: a field is transport theory in mfp (no scene units, no
colour channels), like :mod:`scatterlib.theory.pencil`, whose fluence and vector irradiance
the diffusion field reuses.

Grosjean's approximation (``grosjean``) is offered for the pencil as the theory module defines
it (:func:`scatterlib.theory.pencil.fluence_irradiance_pencil_grosjean`): the exact uncollided
beam and the first collisions on the beam's line, each a diffusion point source of Grosjean's
D_G, isotropic (the first collisions' forward-peaked emission enters only through D_G).
"""

from __future__ import annotations

import math

import numpy as np

from scatterlib.theory._params import TheoryParameterError, check_albedo_g
from scatterlib.theory.pencil import (
    fluence_irradiance_pencil_grosjean,
    fluence_pencil_diffusion,
    irradiance_pencil_diffusion,
)

__all__ = ["BeamField", "P1Field", "DiffusionField", "GrosjeanField", "NoField", "FIELDS",
           "field_class", "make_field"]

FOUR_PI = 4.0 * math.pi


class BeamField:
    """Interface of a beam field (subclasses implement :meth:`radiance` and :meth:`inscatter`).

    Attributes:
        name: the field's name in scene files.
        orders: ``"1+"``, ``"2+"`` or ``"none"`` (module docstring).
        inscatter_orders: ``"1+"`` or ``"none"``: the light whose in-scattering
            :meth:`inscatter` gives (module docstring).
        albedo, g: the medium (single-scattering albedo, Henyey-Greenstein anisotropy).
        uses_model: the field is read from a model file (its constructor takes ``model``).
        needs_absorption: the field needs albedo < 1 (a diffusion length).
    """

    name = ""
    orders = "none"
    inscatter_orders = "none"
    uses_model = False
    needs_absorption = False

    def __init__(self, albedo: float, g: float):
        self.albedo, self.g = check_albedo_g(albedo, g)

    def radiance(self, x, y, z, wx, wy, wz):
        """L(x, omega) [mfp^-2 sr^-1] per unit beam power.

        Args:
            x, y, z: position in the beam frame (mfp), broadcasting arrays.
            wx, wy, wz: unit direction of travel in the beam frame, broadcasting arrays.

        Returns:
            ndarray of the broadcast shape.
        """
        raise NotImplementedError

    def inscatter(self, x, y, z, wx, wy, wz):
        """(p * L)(x, omega) = int p_HG(omega . omega') L(x, omega') d omega' [mfp^-2 sr^-1]:
        the phase-weighted radiance that scattering at x sends into omega (times sigma_s it is
        the in-scattering source). Arguments and return as :meth:`radiance`."""
        raise NotImplementedError


class NoField(BeamField):
    """No field: the integrator renders the once-scattered light alone (``field: single``)."""

    name = "single"
    orders = "none"

    def radiance(self, x, y, z, wx, wy, wz):
        return np.zeros(np.broadcast(x, y, z, wx, wy, wz).shape)

    inscatter = radiance


class P1Field(BeamField):
    """A field of diffusion theory as radiance: L = phi / (4 pi) + 3 E . omega / (4 pi) from the
    fluence phi and vector irradiance E = (E_rho, E_z) of :meth:`moments`; phase-weighted
    (Henyey-Greenstein, whose first Legendre moment is g): p * L = phi / (4 pi) +
    3 g E . omega / (4 pi). The P1 radiance is negative where 3 |E| > phi (near the source); it
    is used as it is. Orders 1+ (the diffusion source carries all light the beam scatters)."""

    orders = "1+"
    inscatter_orders = "1+"
    needs_absorption = True

    def moments(self, rho, z):
        """(phi, E_rho, E_z) at (rho, z) in the beam frame, mfp (the uncollided beam excluded)."""
        raise NotImplementedError

    def _parts(self, x, y, z, wx, wy, wz):
        x, y, z, wx, wy, wz = np.broadcast_arrays(*(np.asarray(a, dtype=float)
                                                    for a in (x, y, z, wx, wy, wz)))
        rho = np.hypot(x, y)
        phi, e_rho, e_z = self.moments(rho, z)
        with np.errstate(invalid="ignore", divide="ignore"):
            w_rho = np.where(rho > 0, (x * wx + y * wy) / np.where(rho > 0, rho, 1.0), 0.0)
        return phi, e_rho * w_rho + e_z * wz

    def radiance(self, x, y, z, wx, wy, wz):
        phi, e_w = self._parts(x, y, z, wx, wy, wz)
        return (phi + 3.0 * e_w) / FOUR_PI

    def inscatter(self, x, y, z, wx, wy, wz):
        phi, e_w = self._parts(x, y, z, wx, wy, wz)
        return (phi + 3.0 * self.g * e_w) / FOUR_PI


class DiffusionField(P1Field):
    """Classical diffusion of the pencil beam (:mod:`scatterlib.theory.pencil`): phi and E of
    the diffusion source of strength albedo at depth 1/sigma_t'. At the source point itself
    (rho = 0, z = 1/sigma_t') the field is singular (TheoryParameterError)."""

    name = "diffusion"

    def moments(self, rho, z):
        phi = fluence_pencil_diffusion(rho, z, self.albedo, self.g)
        return (phi, *irradiance_pencil_diffusion(rho, z, self.albedo, self.g))


class GrosjeanField(P1Field):
    """Grosjean's approximation of the pencil beam (:func:`scatterlib.theory.pencil.
    fluence_irradiance_pencil_grosjean`): the first collisions on the beam's line, each a
    diffusion point source of Grosjean's D_G. Needs albedo < 1."""

    name = "grosjean"

    def moments(self, rho, z):
        return fluence_irradiance_pencil_grosjean(rho, z, self.albedo, self.g)


# name -> class, or "module:attribute" of a field defined elsewhere (imported on first use:
# the lobe fields import this module, so this module must not import them)
FIELDS = {"diffusion": DiffusionField, "grosjean": GrosjeanField, "single": NoField,
          "sg": "scatterlib.lobes.field:SGField", "de": "scatterlib.lobes.field:DEField"}


def field_class(name: str) -> type[BeamField]:
    """The class of the field ``name`` (a key of :data:`FIELDS`).

    Raises:
        TheoryParameterError: unknown name.
    """
    try:
        cls = FIELDS[name]
    except KeyError:
        raise TheoryParameterError(f"unknown beam field {name!r}; known: "
                                   f"{', '.join(sorted(FIELDS))}") from None
    if isinstance(cls, str):
        import importlib

        module, attr = cls.split(":")
        cls = getattr(importlib.import_module(module), attr)
    return cls


def make_field(name: str, albedo: float, g: float, model=None) -> BeamField:
    """The field ``name`` (a key of :data:`FIELDS`) for one medium.

    Args:
        name: the field's name in scene files.
        albedo, g: the medium.
        model: for fields read from a model (``uses_model``: the lobe fields): a model file's
            path, a loaded model, or None for the model shipped with scatterlib; must be None
            for the other fields.

    Raises:
        TheoryParameterError: unknown name, albedo / g out of range, a model given to a field
            that reads none.
        ScatterlibError: (lobe fields) the model cannot be read or does not cover the medium.
    """
    cls = field_class(name)
    if cls.uses_model:
        return cls(albedo, g, model=model)
    if model is not None:
        raise TheoryParameterError(f"the {name} field reads no model (got model {model!r})")
    return cls(albedo, g)
