"""Flat parameter arrays handed to the kernels (numba and OpenCL share this layout).

``par`` (float64) and ``ipar`` (int64) carry the physics and the grid; index names are
module constants so the numba kernel compiles them as literals and the OpenCL source gets
them as ``#define``s (:func:`opencl_defines`). Axis 1 is rho (pencil) or r (point), axis 2
is z (pencil only).
"""

from __future__ import annotations

import math

import numpy as np

from scatterlib.config import SimConfig

# float parameters
P_G, P_ALB, P_CUT2, P_RTHR, P_RSURV, P_MAX1, P_ZMIN, P_D1, P_D2, P_DTH, P_DPH = range(11)
NPAR = 11
# integer parameters
I_SCENE, I_N1, I_N2, I_NTH, I_NPH, I_ANALOG, I_TRACK, I_UNC = range(8)
NIPAR = 8
SCENE_PENCIL, SCENE_POINT = 0, 1
# rows of the spatial tally buffer: fluence, irradiance (rho or r), irradiance z, uncollided
T_FLUENCE, T_IRR1, T_IRR2, T_UNCOLLIDED = range(4)
NTAL = 4
# per-photon scalars: absorbed, escaped, absorbed outside the grid, moments of absorption
SC_ABS, SC_ESC, SC_OUT, SC_Z, SC_Z2, SC_RHO2, SC_R2 = range(7)
NSC = 7
SCALAR_NAMES = ("absorbed", "escaped", "absorbed_outside_grid",
                "mean_z", "mean_z2", "mean_rho2", "mean_r2")
# columns of a recorded path (one row per collision, both backends' record_path): position,
# incoming direction, weight arriving at the collision, spatial bin, direction bin (or -1)
PATH_X, PATH_Y, PATH_Z, PATH_UX, PATH_UY, PATH_UZ, PATH_W, PATH_SPACE, PATH_DIRECTION = range(9)
PATH_LEN = 9


def build_params(cfg: SimConfig) -> tuple[np.ndarray, np.ndarray]:
    grid = cfg.grid
    par = np.zeros(NPAR)
    ipar = np.zeros(NIPAR, dtype=np.int64)
    par[P_G] = cfg.g
    par[P_ALB] = cfg.albedo
    par[P_CUT2] = cfg.cutoff_radius ** 2
    par[P_RTHR] = cfg.roulette_threshold
    par[P_RSURV] = cfg.roulette_survival
    ipar[I_ANALOG] = cfg.weighting == "analog"
    ipar[I_TRACK] = cfg.estimator == "track-length"
    ipar[I_UNC] = bool(cfg.include_uncollided)
    if cfg.scene == "pencil":
        ipar[I_SCENE] = SCENE_PENCIL
        par[P_MAX1] = grid["rho_max"]
        par[P_ZMIN] = grid["z_min"]
        par[P_D1] = grid["rho_max"] / grid["n_rho"]
        par[P_D2] = (grid["z_max"] - grid["z_min"]) / grid["n_z"]
        par[P_DTH] = math.pi / grid["n_theta"]
        par[P_DPH] = 2 * math.pi / grid["n_phi"]
        ipar[I_N1], ipar[I_N2] = grid["n_rho"], grid["n_z"]
        ipar[I_NTH], ipar[I_NPH] = grid["n_theta"], grid["n_phi"]
    else:
        ipar[I_SCENE] = SCENE_POINT
        par[P_MAX1] = grid["r_max"]
        par[P_D1] = grid["r_max"] / grid["n_r"]
        par[P_D2] = 1.0
        ipar[I_N1], ipar[I_N2] = grid["n_r"], 1
        ipar[I_NTH], ipar[I_NPH] = 1, 1
    return par, ipar


def n_space(ipar: np.ndarray) -> int:
    """Spatial bins: rho x z (pencil) or r shells (point)."""
    return int(ipar[I_N1] * ipar[I_N2])


def n_radiance(ipar: np.ndarray) -> int:
    """Radiance bins; 0 for the point scene, which has no radiance tally."""
    if ipar[I_SCENE] != SCENE_PENCIL:
        return 0
    return int(ipar[I_N1] * ipar[I_N2] * ipar[I_NTH] * ipar[I_NPH])


def opencl_defines() -> str:
    """The index constants of this module as OpenCL ``#define`` lines.

    Prepended to ``scatterlib/kernels/transport.cl`` so that the OpenCL kernel and the numba
    kernel read ``par``, ``ipar`` and the tally rows with the same indices, defined once here.
    """
    prefixes = ("P_", "I_", "T_", "SC_", "SCENE_", "PATH_")
    counts = ("NPAR", "NIPAR", "NTAL", "NSC")
    names = sorted(n for n, v in globals().items()
                   if type(v) is int and (n.startswith(prefixes) or n in counts))
    return "".join(f"#define {n} {globals()[n]}\n" for n in names)
