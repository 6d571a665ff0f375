"""Exact moments of the absorption position in an infinite medium (docs/physics.md, Exact moments).

For a pencil beam along +z (sigma_t = 1), with every photon eventually absorbed:
<z> = 1/(1 - a g), <r^2> = 2/((1 - a)(1 - a g)),
<z^2> = (2/3) [1/(1 - a) + 2/(1 - a g^2)] / (1 - a g), <rho^2> = <r^2> - <z^2>.
The isotropic point source has the same <r^2>, <z> = 0 and <z^2> = <r^2>/3 by symmetry.
They hold for any phase function with mean cosine g (only <mu> and <P_2(mu)> = g^2 enter;
for HG, <mu^2> = (1 + 2 g^2)/3). Undefined (infinite) at albedo 1: returns None there.
"""

from __future__ import annotations


def exact_moments(scene: str, albedo: float, g: float) -> dict[str, float] | None:
    """Exact mean_z, mean_z2, mean_rho2, mean_r2 per source photon; None when albedo == 1."""
    a = float(albedo)
    if a >= 1.0:
        return None
    r2 = 2.0 / ((1.0 - a) * (1.0 - a * g))
    if scene == "pencil":
        z = 1.0 / (1.0 - a * g)
        z2 = (2.0 / 3.0) * (1.0 / (1.0 - a) + 2.0 / (1.0 - a * g * g)) / (1.0 - a * g)
    else:
        z, z2 = 0.0, r2 / 3.0
    return {"mean_z": z, "mean_z2": z2, "mean_rho2": r2 - z2, "mean_r2": r2}
