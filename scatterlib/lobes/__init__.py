"""Directional lobes of radiance: spherical Gaussian and double exponential models.

Submodules
----------
models     formulas in log space (one small function each) and sphere integrals
data       angular grid, bin-averaging sub-samples, mirror folding, noise floor
forward    bin-averaged models with analytic Jacobians, vectorised over walkers
estimate   the master's report's starting estimates
lsq        weighted least squares (scipy.optimize.least_squares) per bin
mcmc       emcee posteriors per bin (kernels: the fused numba likelihood)
pipeline   read a pencil simulation, fit every bin (a BinResult each), assemble (rho, z) maps
fitfile    the fit file's layout (every variable name), its atomic writer and its reader FitFile
figures    the master's report's figures 4.5-4.10 and diagnostics
synthetic  synthetic lobes with simulation-like noise (tests, benchmarks)

See docs/lobes.md.
"""

from .data import AngularGrid, prepare
from .forward import ModelSpec
from .models import (
    de_log,
    de_log_integral,
    de_log_seed,
    de_seed_from_internal,
    sg_log,
    sg_log_integral,
)

__all__ = [
    "AngularGrid",
    "ModelSpec",
    "prepare",
    "sg_log",
    "sg_log_integral",
    "de_log",
    "de_log_seed",
    "de_seed_from_internal",
    "de_log_integral",
]
