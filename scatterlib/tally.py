"""From raw batch sums to normalised tallies with standard errors (docs/physics.md,
Estimators and normalisation).

Backends hand each finished batch to :class:`BatchAccumulator` in batch order; it keeps,
per bin, the sum of batch totals and the sum of squared batch means (float64), and per
scalar the per-photon sums and sums of squares. :func:`finalize` turns them into bin
averages per unit source power (fluence: sum / (N V), radiance: sum / (N V dOmega)) and
1-sigma standard errors: batch means for the bins, per-photon variance for the scalars.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from scatterlib.config import SimConfig
from scatterlib.grid import axes_for, cylinder_volumes, order_axis, shell_volumes, solid_angles
from scatterlib.kernel_params import (
    NSC, SCALAR_NAMES, T_FLUENCE, T_IRR1, T_IRR2, T_MULTIPLE, T_ORDER, T_SINGLE, T_UNCOLLIDED,
)

# the two order classes of the order-resolved tallies: name suffix, first spatial row,
# radiance block, what the long names say
ORDER_CLASSES = (("single", T_SINGLE, 1, "once-scattered light"),
                 ("multiple", T_MULTIPLE, 2, "light scattered twice or more"))


@dataclass
class Tally:
    """One named data set with its standard error and metadata."""

    values: np.ndarray
    errors: np.ndarray
    dims: tuple[str, ...]
    units: str
    long_name: str


@dataclass
class Result:
    """What a simulation produces: tallies, axes and root attributes (see docs/file-format.md)."""

    tallies: dict[str, Tally]
    axes: dict  # name -> scatterlib.grid.Axis
    attrs: dict = field(default_factory=dict)


class BatchAccumulator:
    """Accumulate finished batches (in batch order, so results are bitwise reproducible)."""

    def __init__(self, n_rows: int, n_space: int, n_rad: int):
        """``n_rows`` spatial rows of ``n_space`` bins, ``n_rad`` radiance bins (all blocks)."""
        self.tal_sum = np.zeros((n_rows, n_space))
        self.tal_sq = np.zeros((n_rows, n_space))
        self.rad_sum = np.zeros(n_rad)
        self.rad_sq = np.zeros(n_rad)
        self.sc_sum = np.zeros(NSC)
        self.sc_sq = np.zeros(NSC)
        self.photons = 0
        self.batches = 0
        self.events = 0

    def add(self, n: int, tal: np.ndarray, rad: np.ndarray, sc: np.ndarray, events: int) -> None:
        """Add one batch of ``n`` photons: raw tally sums and per-photon scalar sums/squares."""
        add_batch(self.tal_sum.reshape(-1), self.tal_sq.reshape(-1),
                  np.ascontiguousarray(tal).reshape(-1), float(n))
        if rad.size:
            add_batch(self.rad_sum, self.rad_sq, np.ascontiguousarray(rad), float(n))
        self.sc_sum += sc[0]
        self.sc_sq += sc[1]
        self.photons += n
        self.batches += 1
        self.events += int(events)


@njit(cache=True)
def add_batch(total, sq_means, batch, n):
    """total += batch, sq_means += (batch / n)^2, element by element (flat arrays).

    One pass that skips empty bins: 2.5-4x faster than the numpy expression on the radiance
    blocks (which are mostly empty at small batches), with bitwise the same sums (adding
    +-0 to a sum that started at +0 changes nothing)."""
    for i in range(batch.size):
        v = batch[i]
        if v != 0.0:
            total[i] += v
            m = v / n
            sq_means[i] += m * m


def batch_mean_error(total: np.ndarray, sq_means: np.ndarray, photons: int, batches: int):
    """Per-photon mean and its standard error from batch totals (batch-means method)."""
    mean = total / photons
    var = (sq_means - batches * mean ** 2) / (batches * (batches - 1))
    return mean, np.sqrt(np.maximum(var, 0.0))


def photon_mean_error(total: np.ndarray, sq: np.ndarray, photons: int):
    """Mean over photons and its standard error from per-photon sums of squares."""
    mean = total / photons
    var = (sq / photons - mean ** 2) / max(photons - 1, 1)
    return mean, np.sqrt(np.maximum(var, 0.0))


def finalize(cfg: SimConfig, acc: BatchAccumulator) -> Result:
    """Normalise accumulated sums into the named tallies of ``cfg.scene`` (docs/file-format.md):
    the totals; with ``cfg.orders`` the once- and multiply scattered parts (and, point scene,
    the uncollided part); with ``cfg.order_split`` K the fluence by order 1, ..., >= K."""
    axes = axes_for(cfg.scene, cfg.grid)
    n, nb = acc.photons, acc.batches
    tal, tal_err = batch_mean_error(acc.tal_sum, acc.tal_sq, n, nb)
    tallies: dict[str, Tally] = {}
    if cfg.scene == "pencil":
        dims = ("rho", "z")
        shape = (axes["rho"].size, axes["z"].size)
        vol = cylinder_volumes(axes["rho"].edges, axes["z"].edges)

        def spatial(row, units, long_name):
            return Tally(tal[row].reshape(shape) / vol, tal_err[row].reshape(shape) / vol,
                         dims, units, long_name)

        unc = "" if cfg.include_uncollided else ", uncollided beam excluded"
        rad, rad_err = batch_mean_error(acc.rad_sum, acc.rad_sq, n, nb)
        dom = solid_angles(axes["theta"].edges, axes["phi"].edges)
        norm = vol[:, :, None, None] * dom[None, None, :, :]
        rshape = shape + dom.shape
        n_rad = int(np.prod(rshape))

        def radiance(block, long_name):
            k = slice(block * n_rad, (block + 1) * n_rad)
            return Tally(rad[k].reshape(rshape) / norm, rad_err[k].reshape(rshape) / norm,
                         ("rho", "z", "theta", "phi"), "mfp^-2 sr^-1", long_name)

        tallies["radiance"] = radiance(0, f"bin-averaged scattered radiance{unc}")
        tallies["fluence"] = spatial(T_FLUENCE, "mfp^-2", "bin-averaged fluence (all light)")
        tallies["fluence_uncollided"] = spatial(T_UNCOLLIDED, "mfp^-2",
                                                "uncollided-beam part of the fluence")
        tallies["irradiance_rho"] = spatial(T_IRR1, "mfp^-2", "vector irradiance, rho component")
        tallies["irradiance_z"] = spatial(T_IRR2, "mfp^-2", "vector irradiance, z component")
        if cfg.orders:
            for suffix, row, block, what in ORDER_CLASSES:
                tallies[f"radiance_{suffix}"] = radiance(block, f"bin-averaged radiance of the {what}")
                tallies[f"fluence_{suffix}"] = spatial(row + T_FLUENCE, "mfp^-2",
                                                       f"fluence of the {what}")
                tallies[f"irradiance_rho_{suffix}"] = spatial(
                    row + T_IRR1, "mfp^-2", f"vector irradiance of the {what}, rho component")
                tallies[f"irradiance_z_{suffix}"] = spatial(
                    row + T_IRR2, "mfp^-2", f"vector irradiance of the {what}, z component")
    else:
        dims = ("r",)
        vol = shell_volumes(axes["r"].edges)

        def spatial(row, units, long_name):
            return Tally(tal[row] / vol, tal_err[row] / vol, dims, units, long_name)

        tallies["fluence"] = spatial(T_FLUENCE, "mfp^-2", "shell-averaged fluence")
        tallies["irradiance_r"] = spatial(T_IRR1, "mfp^-2",
                                          "shell-averaged radial vector irradiance")
        if cfg.orders:
            tallies["fluence_uncollided"] = spatial(T_UNCOLLIDED, "mfp^-2",
                                                    "uncollided part of the fluence")
            for suffix, row, _, what in ORDER_CLASSES:
                tallies[f"fluence_{suffix}"] = spatial(row + T_FLUENCE, "mfp^-2",
                                                       f"fluence of the {what}")
                tallies[f"irradiance_r_{suffix}"] = spatial(
                    row + T_IRR1, "mfp^-2", f"radial vector irradiance of the {what}")
    if cfg.order_split:
        k = cfg.order_split
        axes["order"] = order_axis(k)
        rows = slice(T_ORDER, T_ORDER + k)
        nv = vol.reshape(1, *vol.shape)
        tallies["fluence_order"] = Tally(
            tal[rows].reshape(k, *vol.shape) / nv, tal_err[rows].reshape(k, *vol.shape) / nv,
            ("order",) + dims, "mfp^-2",
            f"fluence of the light scattered 1, 2, ..., {k - 1} and {k} or more times")
    sc, sc_err = photon_mean_error(acc.sc_sum, acc.sc_sq, n)
    attrs: dict = {"photons": n, "batches": nb, "events": acc.events}
    for name, v, e in zip(SCALAR_NAMES, sc, sc_err):
        attrs[name] = float(v)
        attrs[f"{name}_err"] = float(e)
    return Result(tallies=tallies, axes=axes, attrs=attrs)
