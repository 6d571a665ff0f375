"""Tally grids: bin edges, centres, volumes and solid angles of each scene.

All bins are uniform in their coordinate. Pencil: (rho, z) cylinders x (theta, phi)
directions; point: spherical shells in r. See docs/file-format.md.

The phi edges have two layouts (setting ``grid.phi_edges``): ``centred`` (default), edges
-dphi/2, dphi/2, ..., 2 pi - dphi/2, so that bin 0 is centred on phi = 0, where the
once-scattered light of the pencil beam lies (and bin n/2 on phi = pi); ``legacy``, edges
0, dphi, ..., 2 pi, where phi = 0 is an edge. The file's phi axis records which in its
attribute ``edges_layout``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


PHI_LAYOUTS = ("centred", "legacy")


@dataclass(frozen=True)
class Axis:
    name: str
    edges: np.ndarray
    units: str
    long_name: str
    attrs: dict = field(default_factory=dict, compare=False, hash=False)  # extra attributes

    @property
    def centres(self) -> np.ndarray:
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    @property
    def size(self) -> int:
        return len(self.edges) - 1


def phi_edges(grid: dict) -> np.ndarray:
    """The n_phi + 1 phi edges of a validated pencil grid in its layout ``grid["phi_edges"]``
    (a member of PHI_LAYOUTS; the default is config.DEFAULT_GRIDS')."""
    n = grid["n_phi"]
    legacy = np.linspace(0.0, 2 * math.pi, n + 1)
    if grid["phi_edges"] == "legacy":
        return legacy
    return legacy - math.pi / n


def phi_layout(edges: np.ndarray) -> str:
    """``centred`` or ``legacy``: the layout of phi edges (files without the attribute)."""
    edges = np.asarray(edges, float)
    half = 0.5 * (edges[1] - edges[0])
    return "centred" if np.isclose(edges[0], -half, rtol=0, atol=1e-12) else "legacy"


def pencil_axes(grid: dict) -> dict[str, Axis]:
    layout = grid["phi_edges"]
    return {
        "rho": Axis("rho", np.linspace(0.0, grid["rho_max"], grid["n_rho"] + 1), "mfp",
                    "cylindrical radius from the beam axis"),
        "z": Axis("z", np.linspace(grid["z_min"], grid["z_max"], grid["n_z"] + 1), "mfp",
                  "depth along the beam"),
        "theta": Axis("theta", np.linspace(0.0, math.pi, grid["n_theta"] + 1), "rad",
                      "polar angle of the propagation direction from +z"),
        "phi": Axis("phi", phi_edges(grid), "rad",
                    "azimuth of the propagation direction from the local radial direction",
                    {"edges_layout": layout}),
    }


def point_axes(grid: dict) -> dict[str, Axis]:
    return {"r": Axis("r", np.linspace(0.0, grid["r_max"], grid["n_r"] + 1), "mfp",
                      "distance from the point source")}


ORDER_AXIS = "order"


def order_axis(k: int) -> Axis:
    """The scattering-order axis of ``fluence_order``: orders 1, ..., k, the last meaning
    k or more. Written to files as an integer scale without edges (scatterlib.io); its
    nominal edges here are the half-integers around each order."""
    return Axis(ORDER_AXIS, np.arange(k + 1) + 0.5, "1",
                f"number of scatterings (the last entry, {k}, means {k} or more)",
                {"last_entry": f"{k} or more"})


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
