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
from scatterlib.grid import phi_edges

# float parameters (P_PHI0: the first phi edge, 0 on the legacy grid, -dphi/2 centred)
P_G, P_ALB, P_CUT2, P_RTHR, P_RSURV, P_MAX1, P_ZMIN, P_D1, P_D2, P_DTH, P_DPH, P_PHI0 = range(12)
NPAR = 12
# integer parameters (I_ORDERS: order-resolved tallies on; I_SPLIT: K of the fluence by
# order 1, ..., K - 1, >= K, 0 = off)
I_SCENE, I_N1, I_N2, I_NTH, I_NPH, I_ANALOG, I_TRACK, I_UNC, I_ORDERS, I_SPLIT = range(10)
NIPAR = 10
SCENE_PENCIL, SCENE_POINT = 0, 1
# rows of the spatial tally buffer: fluence, irradiance (rho or r), irradiance z, uncollided;
# then the same three quantities of the once-scattered light (rows T_SINGLE + T_FLUENCE,
# + T_IRR1, + T_IRR2) and of the light scattered twice or more (T_MULTIPLE + ...); then
# I_SPLIT rows of the fluence by scattering order from T_ORDER on
T_FLUENCE, T_IRR1, T_IRR2, T_UNCOLLIDED = range(4)
T_SINGLE, T_MULTIPLE = 4, 7
NTAL = 10
T_ORDER = NTAL
# blocks of the radiance buffer: all scattered light, once scattered, scattered twice or more
R_SINGLE, R_MULTIPLE = 1, 2
# per-photon scalars: absorbed, escaped, absorbed outside the grid, moments of absorption,
# absorbed weight x scatterings before the absorption
SC_ABS, SC_ESC, SC_OUT, SC_Z, SC_Z2, SC_RHO2, SC_R2, SC_NSCAT = range(8)
NSC = 8
SCALAR_NAMES = ("absorbed", "escaped", "absorbed_outside_grid",
                "mean_z", "mean_z2", "mean_rho2", "mean_r2", "mean_scatterings")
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
    ipar[I_ORDERS] = bool(cfg.orders)
    ipar[I_SPLIT] = cfg.order_split
    if cfg.scene == "pencil":
        ipar[I_SCENE] = SCENE_PENCIL
        par[P_MAX1] = grid["rho_max"]
        par[P_ZMIN] = grid["z_min"]
        par[P_D1] = grid["rho_max"] / grid["n_rho"]
        par[P_D2] = (grid["z_max"] - grid["z_min"]) / grid["n_z"]
        par[P_DTH] = math.pi / grid["n_theta"]
        par[P_DPH] = 2 * math.pi / grid["n_phi"]
        par[P_PHI0] = phi_edges(grid)[0]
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
    """Radiance bins of one block; 0 for the point scene, which has no radiance tally."""
    if ipar[I_SCENE] != SCENE_PENCIL:
        return 0
    return int(ipar[I_N1] * ipar[I_N2] * ipar[I_NTH] * ipar[I_NPH])


def n_spatial_rows(ipar: np.ndarray) -> int:
    """Rows of the spatial tally buffer: the NTAL fixed rows, then the fluence by order."""
    return int(NTAL + ipar[I_SPLIT])


def n_radiance_blocks(ipar: np.ndarray) -> int:
    """Blocks of n_radiance bins in the radiance buffer: all scattered light, then (orders
    on) the once-scattered and the multiply scattered light."""
    return 3 if ipar[I_ORDERS] != 0 else 1



def opencl_defines() -> str:
    """The index constants of this module as OpenCL ``#define`` lines.

    Prepended to ``scatterlib/kernels/transport.cl`` so that the OpenCL kernel and the numba
    kernel read ``par``, ``ipar`` and the tally rows with the same indices, defined once here.
    """
    prefixes = ("P_", "I_", "T_", "R_", "SC_", "SCENE_", "PATH_")
    counts = ("NPAR", "NIPAR", "NTAL", "NSC")
    names = sorted(n for n, v in globals().items()
                   if type(v) is int and (n.startswith(prefixes) or n in counts))
    return "".join(f"#define {n} {globals()[n]}\n" for n in names)
