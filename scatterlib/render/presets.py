"""Measured scattering coefficients of real media (per millimetre, per RGB channel).

Two published tables:

* Narasimhan, Gupta, Donner, Ramamoorthi, Nayar and Jensen 2006, "Acquiring Scattering
  Properties of Participating Media by Dilution" (SIGGRAPH 2006), Table 1: scattering
  coefficient sigma_s, absorption coefficient sigma_a and Henyey-Greenstein g per channel,
  scaled back to the undiluted medium. These are *full* (not reduced) coefficients.
* Jensen, Marschner, Levoy and Hanrahan 2001, "A Practical Model for Subsurface Light
  Transport" (SIGGRAPH 2001), Figure 5: *reduced* scattering coefficient
  sigma_s' = sigma_s (1 - g) and sigma_a per channel. The paper gives no g; a Jensen preset
  is used as sigma_s = sigma_s', g = 0 (the similarity relation), which keeps the diffusive
  transport but not the single-scattering lobe.

The refractive indices are those that the tabulation of Mitsuba 0.6 (``materials.h``)
attaches to the entries: 1.33 for the Narasimhan media (water-based liquids), 1.3 for the
Jensen materials and 1.5 for marble. docs/render.md lists every number with its source and
says which were cross-checked against which tabulation.
"""

from __future__ import annotations

from dataclasses import dataclass

NARASIMHAN_2006 = "Narasimhan et al. 2006"
JENSEN_2001 = "Jensen et al. 2001"


@dataclass(frozen=True)
class Preset:
    """One measured medium: coefficients per mm, per RGB channel."""
    name: str
    source: str
    sigma_s: tuple[float, float, float]   # full sigma_s (Narasimhan) or sigma_s' (Jensen)
    sigma_a: tuple[float, float, float]
    g: tuple[float, float, float]
    ior: float
    reduced: bool                          # True: sigma_s is the reduced sigma_s', g = 0


# name: (sigma_s [1/mm], sigma_a [1/mm], g)
_NARASIMHAN = {
    "Lowfat Milk": ((13.1157, 15.4445, 17.9572), (0.00287, 0.00575, 0.01150), (0.932, 0.902, 0.859)),
    "Reduced Milk": ((13.7335, 15.6003, 17.8007), (0.00256, 0.00511, 0.01278), (0.819, 0.797, 0.746)),
    "Regular Milk": ((18.2052, 20.3826, 22.3698), (0.00153, 0.00460, 0.01993), (0.750, 0.714, 0.681)),
    "Espresso": ((7.78262, 8.13050, 8.53875), (4.79838, 6.57512, 8.84925), (0.907, 0.896, 0.880)),
    "Mint Mocha Coffee": ((3.51133, 4.14383, 5.59667), (3.77200, 5.82283, 7.82000), (0.910, 0.907, 0.914)),
    "Lowfat Soy Milk": ((2.03838, 2.32875, 3.90281), (0.00144, 0.00719, 0.03594), (0.850, 0.853, 0.842)),
    "Regular Soy Milk": ((4.66325, 5.20183, 8.74575), (0.00192, 0.00958, 0.06517), (0.873, 0.858, 0.832)),
    "Lowfat Chocolate Milk": ((9.83710, 11.4954, 13.1629), (0.01150, 0.03680, 0.15640), (0.934, 0.927, 0.916)),
    "Regular Chocolate Milk": ((10.5685, 13.1416, 15.2202), (0.01006, 0.04313, 0.14375), (0.862, 0.838, 0.806)),
    "Coke": ((0.00254, 0.00299, 0.0), (0.10014, 0.16503, 0.24680), (0.965, 0.972, 0.0)),
    "Pepsi": ((0.00083, 0.00203, 0.0), (0.09164, 0.14158, 0.20729), (0.926, 0.979, 0.0)),
    "Sprite": ((0.00011, 0.00014, 0.00014), (0.00189, 0.00183, 0.00200), (0.943, 0.953, 0.952)),
    "Gatorade": ((0.03668, 0.04488, 0.05742), (0.02479, 0.01929, 0.00888), (0.933, 0.933, 0.935)),
    "Chardonnay": ((0.00021, 0.00033, 0.00048), (0.01078, 0.01186, 0.02400), (0.914, 0.958, 0.975)),
    "White Zinfandel": ((0.00022, 0.00033, 0.00046), (0.01207, 0.01618, 0.01984), (0.919, 0.943, 0.972)),
    "Merlot": ((0.00081, 0.0, 0.0), (0.11632, 0.25191, 0.29434), (0.974, 0.0, 0.0)),
    "Budweiser Beer": ((0.00029, 0.00055, 0.00059), (0.01149, 0.02491, 0.05779), (0.917, 0.956, 0.982)),
    "Coors Light Beer": ((0.00062, 0.00127, 0.0), (0.00616, 0.01398, 0.03498), (0.918, 0.966, 0.0)),
    "Clorox": ((0.02731, 0.03302, 0.03695), (0.00335, 0.01489, 0.02630), (0.912, 0.905, 0.892)),
    "Apple Juice": ((0.00257, 0.00311, 0.00413), (0.01296, 0.02374, 0.05218), (0.947, 0.949, 0.945)),
    "Cranberry Juice": ((0.00196, 0.00238, 0.00301), (0.03944, 0.09422, 0.12426), (0.947, 0.951, 0.974)),
    "Grape Juice": ((0.00138, 0.0, 0.0), (0.10404, 0.23958, 0.29325), (0.961, 0.0, 0.0)),
    "Ruby Grapefruit Juice": ((0.15496, 0.15391, 0.15995), (0.08587, 0.18314, 0.25262), (0.929, 0.929, 0.931)),
    "White Grapefruit Juice": ((0.50499, 0.52742, 0.75282), (0.01380, 0.01883, 0.05678), (0.548, 0.545, 0.565)),
    "Shampoo": ((0.00797, 0.00874, 0.01127), (0.01411, 0.04569, 0.06172), (0.910, 0.905, 0.920)),
    "Strawberry Shampoo": ((0.00215, 0.00245, 0.00253), (0.01449, 0.05796, 0.07582), (0.927, 0.935, 0.994)),
    "Head & Shoulders Shampoo": ((0.26747, 0.27696, 0.29574), (0.08462, 0.15688, 0.20365), (0.911, 0.896, 0.884)),
    "Lemon Tea Powder": ((0.74489, 0.83823, 1.00158), (2.42881, 4.57573, 7.21270), (0.946, 0.946, 0.949)),
    "Orange Juice Powder": ((0.00193, 0.00213, 0.00226), (0.00145, 0.00344, 0.00786), (0.919, 0.918, 0.922)),
    "Pink Lemonade Powder": ((0.00123, 0.00133, 0.00131), (0.00116, 0.00237, 0.00320), (0.902, 0.902, 0.904)),
    "Cappuccino Powder": ((12.2094, 16.4659, 29.2727), (35.8441, 49.5470, 61.0844), (0.849, 0.843, 0.926)),
    "Salt Powder": ((0.13805, 0.15677, 0.17865), (0.28415, 0.32570, 0.34148), (0.802, 0.793, 0.821)),
    "Sugar Powder": ((0.00282, 0.00315, 0.00393), (0.01264, 0.03105, 0.05012), (0.921, 0.919, 0.931)),
    "Suisse Mocha Powder": ((30.0848, 33.4452, 38.7191), (17.5020, 27.0044, 35.4334), (0.907, 0.894, 0.888)),
    "Pacific Ocean Surface Water": ((0.00180, 0.00183, 0.00228), (0.03184, 0.03132, 0.03015), (0.902, 0.825, 0.914)),
}

# name: (sigma_s' [1/mm], sigma_a [1/mm], ior)
_JENSEN = {
    "Apple": ((2.29, 2.39, 1.97), (0.0030, 0.0034, 0.046), 1.3),
    "Cream": ((7.38, 5.47, 3.15), (0.0002, 0.0028, 0.0163), 1.3),
    "Ketchup": ((0.18, 0.07, 0.03), (0.061, 0.97, 1.45), 1.3),
    "Marble": ((2.19, 2.62, 3.00), (0.0021, 0.0041, 0.0071), 1.5),
    "Potato": ((0.68, 0.70, 0.55), (0.0024, 0.0090, 0.12), 1.3),
    "Skimmilk": ((0.70, 1.22, 1.90), (0.0014, 0.0025, 0.0142), 1.3),
    "Skin1": ((0.74, 0.88, 1.01), (0.032, 0.17, 0.48), 1.3),
    "Skin2": ((1.09, 1.59, 1.79), (0.013, 0.070, 0.145), 1.3),
    "Spectralon": ((11.6, 20.4, 14.9), (0.0, 0.0, 0.0), 1.3),
    "Wholemilk": ((2.55, 3.21, 3.77), (0.0011, 0.0024, 0.014), 1.3),
}

PRESETS: dict[str, Preset] = {}
for _name, (_s, _a, _g) in _NARASIMHAN.items():
    PRESETS[_name] = Preset(_name, NARASIMHAN_2006, _s, _a, _g, 1.33, False)
for _name, (_s, _a, _eta) in _JENSEN.items():
    PRESETS[_name] = Preset(_name, JENSEN_2001, _s, _a, (0.0, 0.0, 0.0), _eta, True)

# Other spellings in use (pbrt-v4 and the master's report name some media differently).
ALIASES = {
    "orange powder": "Orange Juice Powder",
    "milk (regular)": "Regular Milk",
    "whole milk": "Wholemilk",
    "skim milk": "Skimmilk",
}


def find_preset(name: str) -> Preset | None:
    """The preset called ``name`` (case-insensitive, aliases allowed), or None."""
    key = name.strip().lower()
    for p in PRESETS.values():
        if p.name.lower() == key:
            return p
    alias = ALIASES.get(key)
    return PRESETS[alias] if alias else None
