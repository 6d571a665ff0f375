"""The validation table: each curve's relative error against the exact solution, and chi^2."""

from __future__ import annotations

import numpy as np

from scatterlib import csvfile

COLUMNS = ["g", "albedo", "model", "max_abs_rel_err_near", "rms_rel_err_near",
           "max_abs_rel_err_far", "rms_rel_err_far", "chi2", "dof", "chi2_per_dof",
           "p_value", "file"]
DESCRIPTION = (
    "Relative error (curve/exact - 1) of shell averages on the simulation's r grid; "
    "near: shell centre r < 1 mfp, far: r > 2 mfp. chi2 of the simulation against the "
    "exact shell averages with its batch-means standard errors, dof = number of shells "
    "(nothing fitted); p_value = P(chi2_dof > chi2) assuming independent Gaussian bins.")


def write_table(rows: list[dict], csv_path, h5_path) -> None:
    rows = sorted(rows, key=lambda r: (r["g"], r["albedo"], r["model"]))
    csvfile.write(csv_path, COLUMNS, rows, DESCRIPTION)
    import h5py

    with h5py.File(h5_path, "w") as f:
        f.attrs["description"] = DESCRIPTION
        for k in COLUMNS:
            vals = [r[k] for r in rows]
            if k in ("model", "file"):
                f.create_dataset(k, data=np.array([str(v) for v in vals], dtype=h5py.string_dtype()))
            elif k == "dof":
                f.create_dataset(k, data=np.array(vals, dtype=np.int64))
            else:
                f.create_dataset(k, data=np.array(vals, dtype=float))
