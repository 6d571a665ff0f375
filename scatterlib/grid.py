"""Tally grids: bin edges, centres, volumes and solid angles of each scene.

All bins are uniform in their coordinate. Pencil: (rho, z) cylinders x (theta, phi)
directions; point: spherical shells in r. See docs/file-format.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Axis:
    name: str
    edges: np.ndarray
    units: str
    long_name: str

    @property
    def centres(self) -> np.ndarray:
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    @property
    def size(self) -> int:
        return len(self.edges) - 1


def pencil_axes(grid: dict) -> dict[str, Axis]:
    return {
        "rho": Axis("rho", np.linspace(0.0, grid["rho_max"], grid["n_rho"] + 1), "mfp",
                    "cylindrical radius from the beam axis"),
        "z": Axis("z", np.linspace(grid["z_min"], grid["z_max"], grid["n_z"] + 1), "mfp",
                  "depth along the beam"),
        "theta": Axis("theta", np.linspace(0.0, math.pi, grid["n_theta"] + 1), "rad",
                      "polar angle of the propagation direction from +z"),
        "phi": Axis("phi", np.linspace(0.0, 2 * math.pi, grid["n_phi"] + 1), "rad",
                    "azimuth of the propagation direction from the local radial direction"),
    }


def point_axes(grid: dict) -> dict[str, Axis]:
    return {"r": Axis("r", np.linspace(0.0, grid["r_max"], grid["n_r"] + 1), "mfp",
                      "distance from the point source")}


def axes_for(scene: str, grid: dict) -> dict[str, Axis]:
    return pencil_axes(grid) if scene == "pencil" else point_axes(grid)


def cylinder_volumes(rho_edges: np.ndarray, z_edges: np.ndarray) -> np.ndarray:
    """Volumes (rho, z) of the annular cylinder bins."""
    ring = math.pi * np.diff(rho_edges ** 2)
    return ring[:, None] * np.diff(z_edges)[None, :]


def shell_volumes(r_edges: np.ndarray) -> np.ndarray:
    return 4.0 / 3.0 * math.pi * np.diff(r_edges ** 3)


def solid_angles(theta_edges: np.ndarray, phi_edges: np.ndarray) -> np.ndarray:
    """Solid angles (theta, phi) of the direction bins; they sum to 4 pi."""
    band = -np.diff(np.cos(theta_edges))
    return band[:, None] * np.diff(phi_edges)[None, :]
