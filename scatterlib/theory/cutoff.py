"""Bias of the tracer's cut-off sphere, estimated by diffusion theory.

The tracer records a photon that crosses the sphere r = R as escaped: the medium then acts as
if it ended in a vacuum boundary at R. In diffusion theory the point-source fluence inside
a sphere with a vacuum boundary, extrapolated to R_e = R + z_b (Milne extrapolation length
z_b = 0.7104 / sigma_t' = 2.1312 D), is

    phi_R(r) = sinh((R_e - r)/l) / (4 pi D r sinh(R_e/l)),   l = sqrt(D / sigma_a),

so the bias against the infinite medium, phi_R - phi_inf, is

    -exp(-R_e/l) sinh(r/l) / (4 pi D r sinh(R_e/l))  ->  -1 / (4 pi D R_e)  as sigma_a -> 0.

At albedo 1 the bias is a uniform offset of the fluence, relative size about r/R_e close to
the source; for albedo < 1 it is of order exp(-2 R/l) and negligible for R >> l. Diffusion is
a fair model of light that has crossed hundreds of mfp; this is an estimate, which the
extreme-case study compares with runs at two cut-off radii. It applies to both scenes (far
from the source the pencil beam looks like a point source of the same power).
"""

from __future__ import annotations

import numpy as np

from scatterlib.theory._params import as_positive
from scatterlib.theory.diffusion import diffusion_coefficient_classical

MILNE_EXTRAPOLATION = 0.7104  # in units of the transport mean free path 1/sigma_t'


def cutoff_fluence_bias(r, albedo: float, g: float, cutoff_radius: float):
    """Diffusion estimate of phi_R(r) - phi_inf(r) (mfp^-2) for a cut-off sphere of radius R."""
    r = as_positive(r)
    D = diffusion_coefficient_classical(albedo, g, allow_albedo_one=True)
    re = float(cutoff_radius) + MILNE_EXTRAPOLATION * 3.0 * D
    sigma_a = 1.0 - float(albedo)
    if sigma_a == 0.0:
        return np.full_like(r, -1.0 / (4.0 * np.pi * D * re))
    ell = np.sqrt(D / sigma_a)
    if re / ell > 300:  # exp(-2 R_e/l) underflows: the bias is below 1e-260 relative
        return np.zeros_like(r)
    return -np.exp(-re / ell) * np.sinh(r / ell) / (4.0 * np.pi * D * r * np.sinh(re / ell))
