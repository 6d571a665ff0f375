"""scatterlib: Monte-Carlo light transport in infinite homogeneous media.

Lengths are in mean free paths (sigma_t = 1); see ``docs/physics.md``
(Units and conventions; Estimators and normalisation) and the README.
"""

__version__ = "0.1.0"
