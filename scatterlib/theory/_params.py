"""Parameter checks and reduced (similarity) quantities shared by the theory curves.

Conventions (docs/physics.md, Units and conventions): sigma_t = 1, sigma_s = albedo,
sigma_a = 1 - albedo, sigma_s' = albedo (1 - g), sigma_t' = 1 - albedo g,
albedo' = sigma_s'/sigma_t'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scatterlib.errors import ScatterlibError


class TheoryParameterError(ScatterlibError, ValueError):
    """albedo or g outside the range a theory curve is defined for."""


@dataclass(frozen=True)
class Reduced:
    sigma_a: float
    sigma_s: float
    sigma_s_reduced: float
    sigma_t_reduced: float
    albedo_reduced: float


def check_albedo_g(albedo: float, g: float, allow_albedo_one: bool = False) -> tuple[float, float]:
    """Validate (albedo, g); albedo 1 only where a formula stays finite and asks for it."""
    albedo = float(albedo)
    g = float(g)
    top_ok = albedo <= 1.0 if allow_albedo_one else albedo < 1.0
    if not math.isfinite(albedo) or not (0.0 <= albedo and top_ok):
        interval = "[0, 1]" if allow_albedo_one else "[0, 1)"
        raise TheoryParameterError(f"albedo must be in {interval}, got {albedo!r}")
    if not math.isfinite(g) or not (abs(g) < 1.0):
        raise TheoryParameterError(f"Henyey-Greenstein g must satisfy |g| < 1, got {g!r}")
    return albedo, g


def reduced(albedo: float, g: float, allow_albedo_one: bool = False) -> Reduced:
    albedo, g = check_albedo_g(albedo, g, allow_albedo_one)
    ss_r = albedo * (1.0 - g)
    st_r = 1.0 - albedo * g
    return Reduced(1.0 - albedo, albedo, ss_r, st_r, ss_r / st_r)


def as_positive(x, name: str = "r") -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if np.any(~np.isfinite(x)) or np.any(x <= 0):
        raise TheoryParameterError(f"{name} must be finite and > 0")
    return x
