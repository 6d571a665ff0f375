"""Validation of simulations against theory: figures and tables (``scatterlib validate``).

point.py  -- point-scene fluence against diffusion, Grosjean, d'Eon and the exact solution
pencil.py -- pencil-scene vector irradiance and fluence against the diffusion approximation
shares.py -- the fluence by scattering order: shares per bin and region, where single dominates
table.py  -- the relative-error / chi^2 table (CSV and HDF5)
"""

from scatterlib.validate.point import (
    MODELS,
    PointComparison,
    chi2_against_exact,
    compare_point,
    plot_point_group,
)
from scatterlib.validate.pencil import (
    plot_pencil_fluence_ratio,
    plot_pencil_irradiance,
    plot_pencil_order_shares,
)
from scatterlib.validate.shares import (
    order_parts,
    order_shares,
    region_share_rows,
    single_dominance_rows,
)
from scatterlib.validate.table import write_table

__all__ = [
    "MODELS", "PointComparison", "chi2_against_exact", "compare_point", "plot_point_group",
    "plot_pencil_irradiance", "plot_pencil_fluence_ratio", "plot_pencil_order_shares", "order_shares",
    "order_parts", "region_share_rows", "single_dominance_rows", "write_table",
]
