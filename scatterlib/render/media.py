"""Homogeneous media: sigma_s, sigma_a and Henyey-Greenstein g per RGB channel.

A medium is given either by its coefficients (per scene length unit; scalars are broadcast
to the three channels) or by a preset of :mod:`scatterlib.render.presets` (per mm, converted
to the scene unit, times ``scale``). ``reduced: true`` replaces a Narasimhan preset by its
similarity equivalent sigma_s' = sigma_s (1 - g), g = 0 (as pbrt-v4's table stores it);
Jensen presets are always used that way, their published sigma_s being the reduced one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scatterlib.render.presets import PRESETS, find_preset
from scatterlib.render.schema import SceneError, check_keys, loc, mapping, number, rgb

# millimetres per scene unit, for presets (which are per mm)
MM_PER_UNIT = {"mm": 1.0, "cm": 10.0, "m": 1000.0}
UNITS = ("mfp", "mm", "cm", "m")


@dataclass
class Medium:
    """Coefficients per scene unit, arrays of 3 (r, g, b)."""
    name: str
    sigma_s: np.ndarray
    sigma_a: np.ndarray
    g: np.ndarray
    preset: str | None = None
    ior: float | None = None          # the preset's refractive index, if any
    source: str | None = None         # literature source of a preset
    scale: float = 1.0
    reduced: bool = False
    extra: dict = field(default_factory=dict)

    @property
    def sigma_t(self) -> np.ndarray:
        return self.sigma_s + self.sigma_a

    @property
    def albedo(self) -> np.ndarray:
        st = self.sigma_t
        return np.divide(self.sigma_s, st, out=np.zeros(3), where=st > 0)

    def to_dict(self) -> dict:
        d = {"sigma_s": self.sigma_s.tolist(), "sigma_a": self.sigma_a.tolist(),
             "g": self.g.tolist()}
        if self.preset:
            d.update(preset=self.preset, scale=self.scale, reduced=self.reduced,
                     ior=self.ior, source=self.source)
        return d


def parse_medium(name: str, data, unit: str, where: str) -> Medium:
    d = mapping(data, where)
    if "preset" in d:
        check_keys(d, {"preset", "scale", "reduced"}, where)
        pname = d["preset"]
        if not isinstance(pname, str):
            raise SceneError(f"{loc(where, 'preset')}: must be a preset name, got {pname!r}")
        p = find_preset(pname)
        if p is None:
            raise SceneError(f"{loc(where, 'preset')}: unknown preset {pname!r}; known: "
                             f"{', '.join(sorted(PRESETS))}")
        if unit == "mfp":
            raise SceneError(f"{loc(where, 'preset')}: presets are per mm and need a length "
                             f"unit: set 'unit' to mm, cm or m (the scene uses mfp)")
        scale = number(d, "scale", where, 1.0, minimum=0.0, open_min=True)
        reduced = d.get("reduced", False)
        if not isinstance(reduced, bool):
            raise SceneError(f"{loc(where, 'reduced')}: must be true or false, got {reduced!r}")
        k = MM_PER_UNIT[unit] * scale
        ss = np.array(p.sigma_s, dtype=float)
        g = np.array(p.g, dtype=float)
        if reduced and not p.reduced:
            ss = ss * (1.0 - g)
            g = np.zeros(3)
        return Medium(name, ss * k, np.array(p.sigma_a, dtype=float) * k, g, preset=p.name,
                      ior=p.ior, source=p.source, scale=scale, reduced=reduced or p.reduced)
    check_keys(d, {"sigma_s", "sigma_a", "g"}, where)
    ss = rgb(d, "sigma_s", where)
    sa = rgb(d, "sigma_a", where)
    g = rgb(d, "g", where, 0.0, minimum=None)
    for c in range(3):
        if not -1.0 < g[c] < 1.0:
            raise SceneError(f"{loc(where, 'g')}: must lie in (-1, 1), got {g[c]}")
    return Medium(name, ss, sa, g)
