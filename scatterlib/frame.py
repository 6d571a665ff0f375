"""Direction rotation that stays orthonormal near the poles (docs/physics.md, "Directions
and rotation").

Uses the branchless orthonormal basis of Duff et al., "Building an Orthonormal Basis,
Revisited" (JCGT 2017), which has no singularity at uz = +-1, and renormalises the result
so that |u| = 1 holds over thousands of scattering events. Both functions have OpenCL twins
of the same names in ``scatterlib/kernels/transport.cl`` (:mod:`scatterlib.mirror`).
"""

from __future__ import annotations

import math

from numba import njit

from scatterlib.rng import next_uniform


@njit(cache=True)
def random_azimuth(state, gamma):
    """(state, cos phi, sin phi) of a uniform azimuth, without trigonometric calls.

    A point uniform in the unit disk, (a, b), has a uniform polar angle phi/2, so
    cos phi = (a^2 - b^2)/q and sin phi = 2ab/q with q = a^2 + b^2 (von Neumann's method;
    acceptance pi/4).
    """
    while True:
        state, a = next_uniform(state, gamma)
        state, b = next_uniform(state, gamma)
        a = 2.0 * a - 1.0
        b = 2.0 * b - 1.0
        q = a * a + b * b
        if q < 1.0:
            return state, (a * a - b * b) / q, 2.0 * a * b / q


@njit(cache=True)
def rotate(ux, uy, uz, cos_t, sin_t, cos_p, sin_p):
    """Turn unit vector u by polar angle (cos_t, sin_t) and azimuth (cos_p, sin_p) about itself."""
    sign = math.copysign(1.0, uz)
    a = -1.0 / (sign + uz)
    b = ux * uy * a
    t1x, t1y, t1z = 1.0 + sign * ux * ux * a, sign * b, -sign * ux
    t2x, t2y, t2z = b, sign + uy * uy * a, -uy
    cp = cos_p * sin_t
    sp = sin_p * sin_t
    vx = cp * t1x + sp * t2x + cos_t * ux
    vy = cp * t1y + sp * t2y + cos_t * uy
    vz = cp * t1z + sp * t2z + cos_t * uz
    inv = 1.0 / math.sqrt(vx * vx + vy * vy + vz * vz)
    return vx * inv, vy * inv, vz * inv
