"""scatterlib: Monte-Carlo light transport in infinite homogeneous media.

Lengths are in mean free paths (sigma_t = 1); see ``../shared/physics.md``
and the README for conventions and normalisation.
"""

__version__ = "0.1.0"
