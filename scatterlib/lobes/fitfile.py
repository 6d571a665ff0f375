"""The fit output file: its layout, its writer and its reader.

One place owns the names. Every variable of a fit file is named here, by
:func:`fit_var` (a parameter's value, error or MCMC statistic), :func:`quantity_var`
(one number per bin and fit: chi^2, status, chain length, ...), :func:`cov_var`,
:func:`start_var` (the starting estimates) and :func:`bin_var` (per-bin facts such as
``fitted``), together with its dimensions, units and long name. :func:`write` writes
:class:`scatterlib.lobes.pipeline.FitMaps` through these functions, and every reader asks
:class:`FitFile` for values (``FitFile.open(path).param("de", "free", "kappa", "err")``)
rather than building names, in the way emcee's ``Backend`` owns its storage while samplers
ask it for chains.

The file is HDF5 with dimension scales, openable by xarray (h5netcdf), written atomically
(a temporary file in the destination folder, renamed over the target only once complete).
Where nothing was computed a data set holds :data:`FILL_VALUE`, declared as its
``_FillValue``; :class:`FitFile` returns NaN there, as xarray does.

Extending the layout: a new fitted parameter comes from
:attr:`scatterlib.lobes.forward.ModelSpec.param_names` and is named and written by the same
functions; a new per-fit number is one more entry of :data:`QUANTITIES`; the light that was
fitted (a key of :data:`LIGHTS`: ``total``, all scattered light, or ``multiple``, the light
scattered twice or more) is :attr:`FitFile.light`.
"""

from __future__ import annotations

import json

import numpy as np

from scatterlib import __version__
from scatterlib.errors import ScatterlibError
from scatterlib.io import atomic_h5

from . import flags as FL
from .forward import MODELS, VARIANTS, ModelSpec

__all__ = [
    "MODELS", "VARIANTS", "STATS", "MCMC_QUANTILES", "QUANTITIES", "BIN_VARIABLES", "FILL_VALUE",
    "LIGHTS", "LIGHT_IRRADIANCE", "STATUS_FLAGS", "fit_key", "fitted_params", "shape_params", "derived_params", "params", "start_names",
    "fit_var", "quantity_var", "cov_var", "start_var", "bin_var", "variables", "write", "FitFile",
    "missing_values",
]

# written where nothing was computed (declared as _FillValue, so xarray decodes it to NaN)
FILL_VALUE = -9999.0

#: statistics stored per parameter: least-squares value and 1-sigma error, MCMC quantiles and
#: integrated autocorrelation time
STATS = ("value", "err", "mcmc_median", "mcmc_p16", "mcmc_p84", "mcmc_tau")
MCMC_QUANTILES = ("mcmc_median", "mcmc_p16", "mcmc_p84")

#: per (model, variant): one number per bin, with (units, long name)
QUANTITIES = {
    "chi2": ("1", "chi^2 over angular bins with counts (file errors)"),
    "dof": ("1", "degrees of freedom (bins with counts - parameters)"),
    "chi2_red": ("1", "reduced chi^2"),
    "chi2_zero": ("1", "sum over zero-count bins of (model / noise floor)^2"),
    "width": ("rad", "angle from the axis where log L drops by 1"),
    "nfev": ("1", "least-squares function evaluations"),
    "status": ("1", "status bits"),
    "mcmc_acceptance": ("1", "mean MCMC acceptance fraction"),
    "mcmc_steps": ("steps", "MCMC steps run (those before a restart included)"),
    "mcmc_converged": ("1", "1: chain >= n_tau tau, 0: not converged, -1: not run"),
}
_LSQ_QUANTITIES = ("chi2", "dof", "chi2_red", "chi2_zero", "width", "nfev", "status")
_MCMC_QUANTITIES = ("mcmc_acceptance", "mcmc_steps", "mcmc_converged")

#: per spatial bin, independent of the model, with (units, long name)
BIN_VARIABLES = {
    "n_nonzero": ("1", "angular bins with counts"),
    "snr": ("1", "sqrt(sum over bins with counts of (L/sigma)^2)"),
    "log_peak": ("log(mfp^-2 sr^-1)", "log of the largest bin radiance"),
    "fitted": ("1", "1 if the bin had enough signal for least squares"),
    "mcmc_selected": ("1", "1 if MCMC was run in this bin"),
}

#: the light a file's lobes were fitted to -> the simulation file's radiance data set and its
#: vector irradiance (rho, z components); files without the attribute ``light`` hold fits of
#: ``radiance`` (all scattered light). ``multiple`` leaves out the once-scattered ridge at phi = 0.
LIGHTS = {"multiple": "radiance_multiple", "total": "radiance"}
LIGHT_IRRADIANCE = {
    "multiple": ("irradiance_rho_multiple", "irradiance_z_multiple"),
    "total": ("irradiance_rho", "irradiance_z"),
}

#: status bit -> name, as stored in the ``status_flags`` attribute
STATUS_FLAGS = FL.NAMES

UNITS = {
    "log_mu": "log(mfp^-2 sr^-1)", "log_m": "log(mfp^-2 sr^-1)", "log_a": "log(mfp^-2 sr^-1)",
    "log_lambda": "log(1)", "lambda": "1", "kappa": "1", "gamma": "1", "beta": "1",
    "theta_p": "rad", "chi2_red": "1",
}

RZ = ("rho", "z")

PARAMETERS_TEXT = (
    "sg: log G = log_mu - lambda (1 - p.w), lambda = exp(log_lambda); "
    "de: log L = log_m - kappa s exprel(gamma s), s = sqrt(1 - p.w) "
    "= seed log_a + beta exp(gamma s) with beta = -kappa/gamma, log_a = log_m - beta; "
    "p = (sin theta_p, 0, cos theta_p) in (rho-hat, phi-hat, z-hat); logs are natural"
)
SOURCE_ATTRS = ("scene", "g", "albedo", "photons", "seed", "batches", "estimator", "weighting")


# ----------------------------------------------------------------------------
# Layout: names
# ----------------------------------------------------------------------------


def _spec(model: str, variant: str) -> ModelSpec:
    try:
        return ModelSpec(model, variant)
    except ValueError:
        raise ValueError(f"no fit ({model!r}, {variant!r}): models are {MODELS}, variants {VARIANTS}") from None


def fit_key(model: str, variant: str) -> str:
    """The prefix of every variable of one fit, e.g. ``de_free``."""
    _spec(model, variant)
    return f"{model}_{variant}"


def fitted_params(model: str, variant: str) -> tuple[str, ...]:
    """Parameters the fit varies (free: theta_p last), in the order of ``<key>_param``."""
    return _spec(model, variant).param_names


def shape_params(model: str) -> tuple[str, ...]:
    """Amplitude and shape parameters of a model (those of the fixed-axis fit, no theta_p)."""
    return fitted_params(model, "fixed")


def derived_params(model: str) -> tuple[str, ...]:
    """Parameters computed from the fitted ones (SG lambda; DE log_a, beta)."""
    return _spec(model, "fixed").derived_names


def params(model: str, variant: str, stat: str = "value") -> tuple[str, ...]:
    """Parameters stored with statistic ``stat`` for one fit.

    value, err: fitted, the axis theta_p (its error 0 when fixed) and derived parameters;
    MCMC quantiles: fitted and derived; MCMC tau: fitted only.
    """
    fitted = fitted_params(model, variant)
    if stat in ("value", "err"):
        names = fitted + ("theta_p",) + derived_params(model)
    elif stat in MCMC_QUANTILES:
        names = fitted + derived_params(model)
    elif stat == "mcmc_tau":
        names = fitted
    else:
        raise ValueError(f"unknown statistic {stat!r} (choose from {', '.join(STATS)})")
    return tuple(dict.fromkeys(names))


def start_names(model: str) -> tuple[str, ...]:
    """Starting-estimate variables of a model: its fixed-axis parameters, theta_p, chi2_red."""
    return shape_params(model) + ("theta_p", "chi2_red")


def fit_var(model: str, variant: str, param: str, stat: str = "value") -> str:
    """Name of one parameter statistic, e.g. ``fit_var("de", "free", "kappa", "mcmc_p16")``."""
    if param not in params(model, variant, stat):
        raise ValueError(f"{fit_key(model, variant)} stores no {stat} of {param!r} "
                         f"(it has {', '.join(params(model, variant, stat))})")
    suffix = "" if stat == "value" else f"_{stat}"
    return f"{fit_key(model, variant)}_{param}{suffix}"


def quantity_var(model: str, variant: str, quantity: str) -> str:
    """Name of a per-fit number, e.g. ``quantity_var("sg", "fixed", "chi2_red")``."""
    if quantity not in QUANTITIES:
        raise ValueError(f"unknown fit quantity {quantity!r} (choose from {', '.join(QUANTITIES)})")
    return f"{fit_key(model, variant)}_{quantity}"


def cov_var(model: str, variant: str) -> str:
    """Name of the least-squares covariance (rho, z, param, param_b)."""
    return f"{fit_key(model, variant)}_cov"


def cov_dims(model: str, variant: str) -> tuple[str, str, str, str]:
    key = fit_key(model, variant)
    return RZ + (f"{key}_param", f"{key}_param_b")


def start_var(model: str, name: str) -> str:
    """Name of a starting estimate, e.g. ``start_var("sg", "log_lambda")``."""
    if name not in start_names(model):
        raise ValueError(f"no starting estimate {name!r} of {model} (it has {', '.join(start_names(model))})")
    return f"{model}_start_{name}"


def bin_var(name: str) -> str:
    """Name of a per-bin variable (``n_nonzero``, ``snr``, ``log_peak``, ``fitted``, ``mcmc_selected``)."""
    if name not in BIN_VARIABLES:
        raise ValueError(f"unknown bin variable {name!r} (choose from {', '.join(BIN_VARIABLES)})")
    return name


def _what(model, variant):
    return f"{model.upper()} ({variant} axis)"


def _param_attrs(model, variant, param, stat):
    what = _what(model, variant)
    if stat == "value":
        text = f"{what} least-squares {param}"
    elif stat == "err":
        text = f"{what} least-squares 1-sigma error of {param} (from the Jacobian, not scaled by chi2)"
    elif stat == "mcmc_tau":
        return {"units": "steps", "long_name": f"{what} integrated autocorrelation time of {param}"}
    else:
        text = f"{what} MCMC {stat[len('mcmc_'):]} of {param}"
    return {"units": UNITS.get(param, "1"), "long_name": text}


def _quantity_attrs(model, variant, quantity):
    units, text = QUANTITIES[quantity]
    attrs = {"units": units, "long_name": f"{_what(model, variant)} {text}"}
    if quantity == "status":
        attrs["flags"] = FL.as_attr()
    return attrs


def variables(maps):
    """Every variable of the fit file of ``maps``, as (name, dims, array, attrs), in file order."""
    b = maps.bins
    for name in ("n_nonzero", "snr", "log_peak", "fitted"):
        units, text = BIN_VARIABLES[name]
        yield bin_var(name), RZ, getattr(b, name), {"units": units, "long_name": text}
    for model, start in maps.starts.items():
        for name in start_names(model):
            yield (start_var(model, name), RZ, start.values[name],
                   {"units": UNITS.get(name, "1"),
                    "long_name": f"{model.upper()} starting estimate (the master's report): {name}"})
    for (model, variant), m in maps.fits.items():
        for p in params(model, variant, "value"):
            for stat in ("value", "err"):
                yield fit_var(model, variant, p, stat), RZ, m.param(p, stat), _param_attrs(model, variant, p, stat)
        names = ", ".join(fitted_params(model, variant))
        yield (cov_var(model, variant), cov_dims(model, variant), m.cov,
               {"units": "", "long_name": f"{_what(model, variant)} LSQ covariance of ({names})"})
        for q in _LSQ_QUANTITIES:
            yield quantity_var(model, variant, q), RZ, m.quantity(q), _quantity_attrs(model, variant, q)
        for stat in MCMC_QUANTILES + ("mcmc_tau",):
            for p in params(model, variant, stat):
                yield fit_var(model, variant, p, stat), RZ, m.param(p, stat), _param_attrs(model, variant, p, stat)
        for q in _MCMC_QUANTITIES:
            yield quantity_var(model, variant, q), RZ, m.quantity(q), _quantity_attrs(model, variant, q)
    units, text = BIN_VARIABLES["mcmc_selected"]
    yield bin_var("mcmc_selected"), RZ, maps.mcmc_selected.astype(np.uint8), {"units": units, "long_name": text}


# ----------------------------------------------------------------------------
# Writer
# ----------------------------------------------------------------------------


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


def _write_scales(f, maps) -> dict:
    import h5py

    sim = maps.sim
    scales = {
        "rho": _scale(f, "rho", sim.rho, "mfp", "cylindrical radius of the bin centre"),
        "z": _scale(f, "z", sim.z, "mfp", "depth of the bin centre along the beam"),
        "rho_edges": _scale(f, "rho_edges", sim.rho_edges, "mfp", "rho bin edges"),
        "z_edges": _scale(f, "z_edges", sim.z_edges, "mfp", "z bin edges"),
    }
    for model, variant in maps.fits:
        names = np.array(fitted_params(model, variant), dtype=h5py.string_dtype())
        for dim in cov_dims(model, variant)[2:]:
            ds = f.create_dataset(dim, data=names)
            ds.attrs["long_name"] = f"{fit_key(model, variant)} fitted parameter names"
            ds.make_scale(dim)
            scales[dim] = ds
    return scales


def _write_variable(f, scales, name, dims, arr, attrs):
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


def _write_root_attrs(a, maps, extra_attrs):
    sim, st = maps.sim, maps.settings
    a["title"] = "scatterlib lobe fits (spherical Gaussian and double exponential)"
    a["software_version"] = __version__
    a["source_file"] = sim.path
    a["light"] = sim.light
    a["light_dataset"] = LIGHTS[sim.light]
    for k in SOURCE_ATTRS:
        if k in sim.attrs:
            a[f"source_{k}"] = _attr_value(sim.attrs[k])
    a["settings"] = json.dumps(st.to_attrs())
    for k, v in st.to_attrs().items():
        a[f"setting_{k}"] = _attr_value(v)
    a["status_flags"] = FL.as_attr()
    a["parameters"] = PARAMETERS_TEXT
    a["missing_values"] = (f"{FILL_VALUE:g} (declared as _FillValue; xarray shows NaN) where a bin "
                           "was not fitted (status bit no_signal) or MCMC was not run")
    for k, v in maps.seconds.items():
        a[k] = float(v)
    for k, v in (extra_attrs or {}).items():
        a[k] = _attr_value(v)


def write(maps, path: str, extra_attrs: dict | None = None) -> None:
    """Write :class:`scatterlib.lobes.pipeline.FitMaps` to ``path`` atomically.

    Raises:
        ScatterlibError: a map holds an infinite value (nothing is written).
    """
    with atomic_h5(path) as f:
        scales = _write_scales(f, maps)
        for name, dims, arr, attrs in variables(maps):
            _write_variable(f, scales, name, dims, arr, attrs)
        _write_root_attrs(f.attrs, maps, extra_attrs)


# ----------------------------------------------------------------------------
# Reader
# ----------------------------------------------------------------------------


class FitFile:
    """A fit file read into memory; values by (model, variant, parameter, statistic).

    Arrays are (rho, z) (the covariance (rho, z, P, P)); NaN where the file holds its fill
    value (bin not fitted, MCMC not run), as xarray would show them.
    """

    def __init__(self, path: str, data: dict, attrs: dict, nonfinite: int = 0):
        self.path = path
        self._data = data
        self.attrs = attrs
        self._nonfinite = nonfinite

    @classmethod
    def open(cls, path: str) -> FitFile:
        """Read the whole file (fit files are small).

        Raises:
            ScatterlibError: the file cannot be read or is not a scatterlib fit file.
        """
        import h5py

        data, nonfinite = {}, 0
        try:
            with h5py.File(path, "r") as f:
                attrs = dict(f.attrs)
                for name, ds in f.items():
                    if not isinstance(ds, h5py.Dataset):
                        continue
                    arr = ds[()]
                    if arr.dtype.kind == "f":
                        nonfinite += int(np.count_nonzero(~np.isfinite(arr)))
                        if "_FillValue" in ds.attrs:
                            arr = np.where(arr == ds.attrs["_FillValue"], np.nan, arr)
                    data[name] = arr
        except (OSError, ValueError) as exc:
            raise ScatterlibError(f"cannot read fit file {path}: {exc}") from None
        if "rho" not in data or "z" not in data or "status_flags" not in attrs:
            raise ScatterlibError(f"{path}: not a scatterlib fit file")
        return cls(str(path), data, attrs, nonfinite)

    # -- the file's contents -------------------------------------------------
    def _get(self, name):
        try:
            return self._data[name]
        except KeyError:
            raise ScatterlibError(f"{self.path}: fit file has no variable {name}") from None

    def has(self, model: str, variant: str) -> bool:
        """Whether the file holds the fit of ``model`` with the ``variant`` axis."""
        return quantity_var(model, variant, "status") in self._data

    def fits(self) -> list[tuple[str, str]]:
        """(model, variant) of every fit in the file."""
        return [(m, v) for m in MODELS for v in VARIANTS if self.has(m, v)]

    def has_param(self, model: str, variant: str, name: str, stat: str = "value") -> bool:
        return name in params(model, variant, stat) and fit_var(model, variant, name, stat) in self._data

    def param(self, model: str, variant: str, name: str, stat: str = "value") -> np.ndarray:
        """(rho, z) map of one parameter statistic (see :data:`STATS`)."""
        return self._get(fit_var(model, variant, name, stat))

    def quantity(self, model: str, variant: str, name: str) -> np.ndarray:
        """(rho, z) map of a per-fit number (see :data:`QUANTITIES`)."""
        return self._get(quantity_var(model, variant, name))

    def cov(self, model: str, variant: str) -> np.ndarray:
        return self._get(cov_var(model, variant))

    def start(self, model: str, name: str) -> np.ndarray:
        return self._get(start_var(model, name))

    def bin(self, name: str) -> np.ndarray:
        return self._get(bin_var(name))

    def fitted_vector(self, model: str, variant: str, i: int, j: int) -> tuple[np.ndarray, float]:
        """(fitted parameters in the order of the model, lobe axis theta_p) in bin (i, j)."""
        x = np.array([float(self.param(model, variant, n)[i, j]) for n in fitted_params(model, variant)])
        return x, float(self.param(model, variant, "theta_p")[i, j])

    def nonfinite_values(self) -> int:
        """NaN and inf stored in the file's float data sets (the writer allows none)."""
        return self._nonfinite

    # -- coordinates and attributes ---------------------------------------------
    @property
    def rho(self) -> np.ndarray:
        return self._data["rho"]

    @property
    def z(self) -> np.ndarray:
        return self._data["z"]

    def source(self, name: str):
        """An attribute of the simulation the fits came from (``g``, ``albedo``, ``photons``, ...)."""
        try:
            return self.attrs[f"source_{name}"]
        except KeyError:
            raise ScatterlibError(f"{self.path}: not a scatterlib fit file (no attribute 'source_{name}')") from None

    @property
    def source_file(self) -> str:
        return str(self.attrs.get("source_file", ""))

    @property
    def settings(self) -> dict:
        """The fit settings (:meth:`scatterlib.lobes.pipeline.FitSettings.to_attrs`)."""
        try:
            return json.loads(self.attrs["settings"])
        except (KeyError, ValueError):
            raise ScatterlibError(f"{self.path}: fit file has no readable settings") from None

    @property
    def light(self) -> str:
        """Which light the lobes were fitted to (a key of :data:`LIGHTS`)."""
        return str(self.attrs.get("light", "total"))


# ----------------------------------------------------------------------------
# Check
# ----------------------------------------------------------------------------


def _lsq_names(model, variant):
    """Least-squares variables every fitted bin of a fit must hold."""
    names = [fit_var(model, variant, p, st) for st in ("value", "err") for p in params(model, variant, st)]
    return names + [quantity_var(model, variant, q) for q in _LSQ_QUANTITIES] + [cov_var(model, variant)]


def _mcmc_names(model, variant):
    """MCMC variables every bin where the chain ran (and did not fail) must hold."""
    names = [fit_var(model, variant, p, st) for st in MCMC_QUANTILES + ("mcmc_tau",)
             for p in params(model, variant, st)]
    return names + [quantity_var(model, variant, q) for q in _MCMC_QUANTITIES]


def _absent(arr, where):
    """How many of the bins ``where`` (rho, z) hold no value: NaN (the decoded fill value),
    inf, or -1 in the integer ``mcmc_converged`` ("not run")."""
    sel = arr[where]
    if sel.dtype.kind == "f":
        bad = ~np.isfinite(sel)
    else:
        bad = sel < 0
    if bad.size == 0:  # no bin selected (e.g. nothing fitted: no multiply scattered light)
        return 0
    return int(np.count_nonzero(bad.reshape(bad.shape[0], -1).any(axis=1)))


def missing_values(ff: FitFile) -> dict[str, int]:
    """Where a fit file lacks values it must hold: {variable or attribute: bins}; {} if none.

    The writer stores the fill value (NaN once read) where nothing was computed, so "no NaN
    in the file" holds for every file it writes and tells nothing. What must hold instead:

    * a *fitted* bin of a fit (status without ``no_signal``) has every least-squares
      variable of that fit: each parameter's value and error, the covariance and chi2, dof,
      chi2_red, chi2_zero, width, nfev, status;
    * a bin where MCMC was selected (``mcmc_selected``) and the chain did not fail (status
      without ``mcmc_failed``) has every MCMC statistic of the fits in ``mcmc_variants``;
    * a bin with ``fitted`` = 1 has the per-bin variables and both starting estimates;
    * no float data set stores NaN or inf (``"<stored non-finite values>"``), and every
      numeric root attribute is finite (``"attribute <name>"``).
    """
    out: dict[str, int] = {}

    def add(name, n):
        if n:
            out[name] = out.get(name, 0) + n

    add("<stored non-finite values>", ff.nonfinite_values())
    for k, v in ff.attrs.items():
        if isinstance(v, (float, np.floating)) and not np.isfinite(v):
            add(f"attribute {k}", 1)
    fitted = ff.bin("fitted") > 0
    for name in ("n_nonzero", "snr", "log_peak"):
        add(bin_var(name), _absent(ff.bin(name), fitted))
    for model in MODELS:
        if any(ff.has(model, v) for v in VARIANTS):
            for name in start_names(model):
                if start_var(model, name) in ff._data:
                    add(start_var(model, name), _absent(ff.start(model, name), fitted))
    try:
        mcmc_variants = tuple(ff.settings.get("mcmc_variants", VARIANTS))
    except ScatterlibError:
        mcmc_variants = VARIANTS
    selected = ff.bin("mcmc_selected") > 0
    for model, variant in ff.fits():
        status = ff.quantity(model, variant, "status").astype(np.int64)
        ok = (status & FL.NO_SIGNAL) == 0
        for name in _lsq_names(model, variant):
            add(name, _absent(ff._get(name), ok))
        if variant in mcmc_variants:
            ran = ok & selected & ((status & FL.MCMC_FAILED) == 0)
            for name in _mcmc_names(model, variant):
                add(name, _absent(ff._get(name), ran))
    return out
