"""The fit output file: HDF5 with dimension scales, openable by xarray (h5netcdf).

Written atomically: a temporary file in the destination folder is renamed over
the target only once complete, so a failure leaves no (partial) output.
"""

from __future__ import annotations

import json

import numpy as np

from scatterlib import __version__
from scatterlib.errors import ScatterlibError

from scatterlib.io import atomic_h5

from . import flags as FL

# written where nothing was computed (declared as _FillValue, so xarray decodes it to NaN)
FILL_VALUE = -9999.0


def _scale(f, name, values, units, long_name):
    ds = f.create_dataset(name, data=values)
    ds.attrs["units"] = units
    ds.attrs["long_name"] = long_name
    ds.make_scale(name)
    return ds


def _attr_value(v):
    if isinstance(v, (str, bytes, int, float, np.integer, np.floating, np.bool_, bool)):
        return v
    try:
        return json.dumps(v)
    except TypeError:
        return str(v)


def write(maps, path: str, extra_attrs: dict | None = None) -> None:
    """Write :class:`scatterlib.lobes.pipeline.FitMaps` to ``path`` atomically."""
    import h5py

    from .pipeline import specs

    sim, st = maps.sim, maps.settings
    with atomic_h5(path) as f:
        scales = {
            "rho": _scale(f, "rho", sim.rho, "mfp", "cylindrical radius of the bin centre"),
            "z": _scale(f, "z", sim.z, "mfp", "depth of the bin centre along the beam"),
            "rho_edges": _scale(f, "rho_edges", sim.rho_edges, "mfp", "rho bin edges"),
            "z_edges": _scale(f, "z_edges", sim.z_edges, "mfp", "z bin edges"),
        }
        for spec in specs(st):
            names = np.array(spec.param_names, dtype=h5py.string_dtype())
            for suffix in ("param", "param_b"):
                nm = f"{spec.key}_{suffix}"
                ds = f.create_dataset(nm, data=names)
                ds.attrs["long_name"] = f"{spec.key} fitted parameter names"
                ds.make_scale(nm)
                scales[nm] = ds
        mask = maps.mcmc_selected.astype(np.uint8)
        items = dict(maps.data)
        items["mcmc_selected"] = (("rho", "z"), mask, {"units": "1", "long_name": "1 if MCMC was run in this bin"})
        for name, (dims, arr, attrs) in items.items():
            arr = np.asarray(arr)
            missing = arr.dtype.kind == "f" and bool(np.any(np.isnan(arr)))
            if arr.dtype.kind == "f" and np.any(np.isinf(arr)):
                raise ScatterlibError(f"fit output {name} has infinite values; nothing written")
            if missing:  # "not computed": a declared fill value, never NaN in the file
                arr = np.where(np.isnan(arr), FILL_VALUE, arr)
            ds = f.create_dataset(name, data=arr, compression="gzip", compression_opts=4, shuffle=True)
            for k, v in attrs.items():
                ds.attrs[k] = v
            if missing:
                ds.attrs["_FillValue"] = np.asarray(FILL_VALUE, dtype=arr.dtype)
            for axis, dim in enumerate(dims):
                ds.dims[axis].attach_scale(scales[dim])
        a = f.attrs
        a["title"] = "scatterlib lobe fits (spherical Gaussian and double exponential)"
        a["software_version"] = __version__
        a["source_file"] = sim.path
        for k in ("scene", "g", "albedo", "photons", "seed", "batches", "estimator", "weighting"):
            if k in sim.attrs:
                a[f"source_{k}"] = _attr_value(sim.attrs[k])
        a["settings"] = json.dumps(st.to_attrs())
        for k, v in st.to_attrs().items():
            a[f"setting_{k}"] = _attr_value(v)
        a["status_flags"] = FL.as_attr()
        a["parameters"] = (
            "sg: log G = log_mu - lambda (1 - p.w), lambda = exp(log_lambda); "
            "de: log L = log_m - kappa s exprel(gamma s), s = sqrt(1 - p.w) "
            "= seed log_a + beta exp(gamma s) with beta = -kappa/gamma, log_a = log_m - beta; "
            "p = (sin theta_p, 0, cos theta_p) in (rho-hat, phi-hat, z-hat); logs are natural"
        )
        a["missing_values"] = (f"{FILL_VALUE:g} (declared as _FillValue; xarray shows NaN) where a bin "
                               "was not fitted (status bit no_signal) or MCMC was not run")
        for k, v in maps.seconds.items():
            a[k] = float(v)
        for k, v in (extra_attrs or {}).items():
            a[k] = _attr_value(v)
