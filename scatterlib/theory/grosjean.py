"""Grosjean's approximation: exact uncollided light + diffusion of the first-collision source.

phi_G(r) = e^{-r}/(4 pi r^2) + albedo * e^{-r/l}/(4 pi D r),  l = sqrt(D/sigma_a).

Prefactor: the uncollided light deposits int sigma_a e^{-r}/(4 pi r^2) dV = 1 - albedo
and scatters int sigma_s e^{-r}/(4 pi r^2) dV = albedo; a diffusion source of
strength W deposits W (int sigma_a kernel dV = 1 for any D), so energy balance
int sigma_a phi dV = 1 forces W = albedo for every g and every choice of D
(not albedo' = sigma_s'/sigma_t', which belongs with a reduced uncollided term
e^{-sigma_t' r}).  The g dependence enters only through D (docs/theory.md).
"""

from __future__ import annotations

from scatterlib.theory._params import TheoryParameterError, check_albedo_g
from scatterlib.theory.diffusion import (
    diffusion_coefficient_deon,
    diffusion_coefficient_moment,
    diffusion_kernel,
)
from scatterlib.theory.exact import fluence_uncollided

__all__ = ["GROSJEAN_VARIANTS", "grosjean_diffusion_coefficient", "fluence_grosjean"]

GROSJEAN_VARIANTS = {
    "moment": diffusion_coefficient_moment,
    "deon": diffusion_coefficient_deon,
}


def grosjean_diffusion_coefficient(albedo: float, g: float, variant: str = "moment") -> float:
    try:
        fn = GROSJEAN_VARIANTS[variant]
    except KeyError:
        raise TheoryParameterError(
            f"unknown Grosjean variant {variant!r}; choose one of {sorted(GROSJEAN_VARIANTS)}"
        ) from None
    return fn(albedo, g)


def fluence_grosjean(r, albedo: float, g: float = 0.0, variant: str = "moment"):
    """Grosjean fluence [mfp^-2]; variant "moment" (D_G moment-preserving) or "deon" (d'Eon & Irving D).

    Both coincide at g = 0 (D = (2 - albedo)/3).
    """
    albedo, g = check_albedo_g(albedo, g)
    D = grosjean_diffusion_coefficient(albedo, g, variant)
    return fluence_uncollided(r) + albedo * diffusion_kernel(r, D, 1.0 - albedo)
