"""Fit every spatial bin of a pencil simulation: starting estimates, LSQ, MCMC.

``read_simulation`` loads and checks the tracer's HDF5 file; ``fit_all`` runs
the per-bin work (:func:`fit_one_bin`, in worker processes when ``jobs > 1``), each
bin giving a :class:`BinResult`, and :func:`assemble` collects them into a
:class:`FitMaps` of (rho, z) arrays, which :func:`scatterlib.lobes.fitfile.write` names
and writes.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from scatterlib.errors import ScatterlibError
from scatterlib.workers import map_in_workers

from . import fitfile as FF
from . import flags as FL
from . import forward as F
from . import lsq
from . import mcmc as MC
from . import models as M
from .data import ZERO_POLICIES, AngularGrid, prepare
from .estimate import de_start, sg_start

# ----------------------------------------------------------------------------
# Input
# ----------------------------------------------------------------------------


@dataclass
class SimData:
    radiance: np.ndarray  # (rho, z, theta, phi)
    radiance_err: np.ndarray
    rho: np.ndarray
    z: np.ndarray
    rho_edges: np.ndarray
    z_edges: np.ndarray
    theta_edges: np.ndarray
    phi_edges: np.ndarray
    irradiance: np.ndarray | None = None  # (rho, z, 2): scattered (E_rho, E_z), or None
    attrs: dict = field(default_factory=dict)
    path: str = ""
    light: str = "total"  # a key of fitfile.LIGHTS: the light ``radiance`` holds

    def irradiance_at(self, i: int, j: int) -> tuple | None:
        """Scattered (E_rho, E_z) of bin (i, j), or None when the file has no irradiance."""
        return None if self.irradiance is None else tuple(self.irradiance[i, j])


class NoOrderTallies(ScatterlibError):
    """The simulation file lacks the order tallies the requested light needs."""


def read_simulation(path: str, light: str = "total") -> SimData:
    """Read a pencil simulation (via :func:`scatterlib.io.read_result`).

    Args:
        path: the simulation file.
        light: which light to fit, a key of :data:`scatterlib.lobes.fitfile.LIGHTS`: ``total``
            (``radiance``, all scattered light) or ``multiple`` (``radiance_multiple``, the
            once-scattered ridge left out), with the vector irradiance of the same light.

    Raises:
        ScatterlibError: (one line) the file is no pencil simulation with radiance, lacks the
            order tallies ``light`` needs, or its radiance or errors are non-finite, negative
            or all-zero errors.
    """
    from scatterlib.io import read_result

    if light not in FF.LIGHTS:
        raise ScatterlibError(f"unknown light {light!r} (choose from {', '.join(FF.LIGHTS)})")
    res = read_result(path)
    attrs = res.attrs
    if "radiance" not in res.tallies:
        raise ScatterlibError(
            f"{path} has no radiance (scene {attrs.get('scene', '?')!r}); "
            "fit needs a pencil simulation with radiance"
        )
    name = FF.LIGHTS[light]
    if name not in res.tallies:
        raise NoOrderTallies(
            f"{path} has no scattering-order tallies ({name}): simulate with orders on "
            "(the pencil default) or fit all scattered light (light 'total')"
        )
    t = res.tallies[name]
    L, err = np.asarray(t.values, float), np.asarray(t.errors, float)
    ax = res.axes
    irr = None
    e_rho, e_z = FF.LIGHT_IRRADIANCE[light]
    if e_rho in res.tallies and e_z in res.tallies:
        er = res.tallies[e_rho].values
        ez = res.tallies[e_z].values
        include_unc = bool(json.loads(attrs.get("config", "{}")).get("include_uncollided", False))
        if light == "total" and "fluence_uncollided" in res.tallies and not include_unc:
            ez = ez - res.tallies["fluence_uncollided"].values  # the beam runs along +z
        irr = np.stack([er, ez], axis=-1)
    sim = SimData(
        L, err, ax["rho"].centres, ax["z"].centres, ax["rho"].edges, ax["z"].edges,
        ax["theta"].edges, ax["phi"].edges, irr, attrs, os.path.abspath(path), light
    )
    bad = ~np.isfinite(L) | ~np.isfinite(err)
    if np.any(bad):
        raise ScatterlibError(f"{name} or {name}_err has {int(bad.sum())} non-finite values")
    if np.any(L < 0) or np.any(err < 0):
        raise ScatterlibError(f"{name} and {name}_err must be non-negative")
    if np.any(L > 0) and not np.any(err > 0):
        raise ScatterlibError(f"{name}_err is zero everywhere: the file has no uncertainties (batches >= 2 needed)")
    return sim


# ----------------------------------------------------------------------------
# Settings
# ----------------------------------------------------------------------------


class SettingsError(ScatterlibError):
    """A fit setting out of range.

    ``setting`` is the :class:`FitSettings` field (``mcmc_settings.n_tau`` for a field of
    the MCMC settings) and ``requirement`` what it must satisfy; a command line maps the
    field to its own option name.
    """

    def __init__(self, setting: str, requirement: str):
        self.setting = setting
        self.requirement = requirement
        super().__init__(f"fit setting {setting} {requirement}")


@dataclass
class FitSettings:
    models: tuple = ("sg", "de")
    variants: tuple = ("fixed", "free")
    n_sub: int = 3
    zero_bins: str = "floor"
    residuals: str = "linear"
    weights: str = "model"
    min_nonzero: int = 10
    min_snr: float = 5.0
    max_nfev: int = 200
    mcmc: str = "default"  # default | all | none | list
    mcmc_stride: tuple = (3, 4)
    mcmc_bins: tuple = ()  # extra (i_rho, i_z) bins
    mcmc_variants: tuple = ("fixed", "free")
    mcmc_settings: MC.McmcSettings = field(default_factory=MC.McmcSettings)
    seed: int = 0
    jobs: int = 1

    def validate(self):
        """Raises: SettingsError for the first setting out of range."""
        for m in self.models:
            if m not in F.MODELS:
                raise SettingsError("models", f"has unknown model {m!r} (choose from {', '.join(F.MODELS)})")
        for name in ("variants", "mcmc_variants"):
            for v in getattr(self, name):
                if v not in F.VARIANTS:
                    raise SettingsError(name, f"has unknown variant {v!r} (choose from {', '.join(F.VARIANTS)})")
        if self.zero_bins not in ZERO_POLICIES:
            raise SettingsError("zero_bins", f"must be one of {', '.join(ZERO_POLICIES)}")
        if self.residuals not in lsq.RESIDUAL_SPACES:
            raise SettingsError("residuals", f"must be one of {', '.join(lsq.RESIDUAL_SPACES)}")
        if self.weights not in lsq.WEIGHTS:
            raise SettingsError("weights", f"must be one of {', '.join(lsq.WEIGHTS)}")
        if not 1 <= self.n_sub <= 12:
            raise SettingsError("n_sub", "must be between 1 and 12")
        if self.mcmc not in ("default", "all", "none", "list"):
            raise SettingsError("mcmc", "must be default, all, none or list")
        for name in ("min_nonzero", "jobs"):
            if getattr(self, name) < 1:
                raise SettingsError(name, "must be >= 1")
        if any(s < 1 for s in self.mcmc_stride):
            raise SettingsError("mcmc_stride", "entries must be >= 1")
        ms = self.mcmc_settings
        if 0 < ms.n_walkers < 8:
            raise SettingsError("mcmc_settings.n_walkers", "must be >= 8 (0: the default)")
        if ms.n_tau <= 0:
            raise SettingsError("mcmc_settings.n_tau", "must be > 0")
        if ms.chunk < 10:
            raise SettingsError("mcmc_settings.chunk", "must be >= 10")
        if ms.prior not in MC.PRIORS:
            raise SettingsError("mcmc_settings.prior", f"must be one of {', '.join(MC.PRIORS)}")
        if ms.de_coords not in MC.DE_COORDS:
            raise SettingsError("mcmc_settings.de_coords", f"must be one of {', '.join(MC.DE_COORDS)}")
        if not 0 < ms.anchor_quantile <= 1:
            raise SettingsError("mcmc_settings.anchor_quantile", "must be in (0, 1]")
        if not (np.isfinite(ms.de_shape_scale) and ms.de_shape_scale >= 0):
            raise SettingsError("mcmc_settings.de_shape_scale", "must be >= 0 (0: no shape prior)")
        if not 0 <= ms.independence < 1:
            raise SettingsError("mcmc_settings.independence", "must be in [0, 1)")
        if ms.pilot < 0:
            raise SettingsError("mcmc_settings.pilot", "must be >= 0")
        if ms.max_steps < ms.chunk:
            raise SettingsError("mcmc_settings.max_steps", f"must be >= the chunk ({ms.chunk})")

    def to_attrs(self) -> dict:
        d = asdict(self)
        d["mcmc_settings"] = asdict(self.mcmc_settings)
        return d

    @classmethod
    def from_attrs(cls, d: dict) -> FitSettings:
        """The settings stored in a fit file's ``settings`` attribute (:meth:`to_attrs`).

        Raises:
            ScatterlibError: the dictionary does not describe fit settings.
        """
        d = dict(d)
        # files written before these settings existed were fitted with the file's errors as
        # weights and sampled with flat priors, DE in (log M, kappa, gamma)
        d.setdefault("weights", "data")
        ms_d = dict(d.pop("mcmc_settings", {}))
        ms_d.setdefault("prior", "flat")
        ms_d.setdefault("de_coords", "native")
        ms_d.setdefault("independence", 0.0)  # files from before the independence proposal
        ms_d.setdefault("de_shape_scale", 0.0)  # files from before the DE shape prior
        try:
            ms = MC.McmcSettings(**ms_d)
            for f in fields(cls):
                if f.name in d and isinstance(d[f.name], list):
                    d[f.name] = tuple(tuple(v) if isinstance(v, list) else v for v in d[f.name])
            return cls(**d, mcmc_settings=ms)
        except TypeError as exc:
            raise ScatterlibError(f"fit settings not understood: {exc}") from None


def specs(settings: FitSettings):
    return [F.ModelSpec(m, v) for m in settings.models for v in settings.variants]


def mcmc_mask(shape, settings: FitSettings, extra=()):
    mask = np.zeros(shape, bool)
    if settings.mcmc == "none":
        return mask
    if settings.mcmc == "all":
        mask[:] = True
        return mask
    if settings.mcmc == "default":
        sr, sz = settings.mcmc_stride
        mask[sr // 2 :: sr, sz // 2 :: sz] = True
        for i, j in extra:
            mask[i, j] = True
    for i, j in settings.mcmc_bins:
        if not (0 <= i < shape[0] and 0 <= j < shape[1]):
            raise SettingsError("mcmc_bins", f"entry ({i}, {j}) is outside the (rho, z) grid {shape}")
        mask[i, j] = True
    return mask


# ----------------------------------------------------------------------------
# Per-bin work
# ----------------------------------------------------------------------------


@dataclass
class StartEstimate:
    """The master's report's starting estimate of one model in one bin (scaled units)."""

    theta_p: float
    x: np.ndarray  # fixed-axis parameters
    chi2: float  # reported chi^2 of the estimate itself (lsq.report_chi2)
    dof: int


@dataclass
class ModelFit:
    """Least squares of one (model, variant) in one bin, and its MCMC where it ran."""

    lsq: lsq.FitResult
    mcmc: MC.McmcResult | None = None


@dataclass
class BinResult:
    """Everything fitted in one spatial bin (i, j). Parameters are in scaled units: add
    ``log_scale`` to the amplitude for the radiance's own units."""

    i: int
    j: int
    n_nonzero: int
    snr: float
    log_scale: float
    enough: bool  # enough signal for least squares (else nothing below was computed)
    starts: dict = field(default_factory=dict)  # model -> StartEstimate
    fits: dict = field(default_factory=dict)  # (model, variant) -> ModelFit


_WORKER = {}


def _init_worker(theta_edges, phi_edges, settings):
    from . import kernels

    _WORKER["grid"] = AngularGrid(theta_edges, phi_edges, settings.n_sub)
    _WORKER["settings"] = settings
    kernels.warm_up()


def start_estimates(data, grid: AngularGrid, models, irradiance=None) -> dict:
    """model -> :class:`StartEstimate` for each model in ``models``."""
    starts = {}
    if "sg" in models:
        tp, x = sg_start(data, grid, irradiance)
        c2, dof, _ = lsq.report_chi2(F.ModelSpec("sg", "fixed"), x, data, grid, tp)
        starts["sg"] = StartEstimate(tp, x, c2, dof)
    if "de" in models:
        tp, x, _ = de_start(data, grid)
        c2, dof, _ = lsq.report_chi2(F.ModelSpec("de", "fixed"), x, data, grid, tp)
        starts["de"] = StartEstimate(tp, x, c2, dof)
    return starts


def mcmc_seed(settings: FitSettings, i: int, j: int, spec: F.ModelSpec) -> np.random.SeedSequence:
    """The seed of one chain: a function of (seed, bin, model, variant) only, not of ``jobs``."""
    return np.random.SeedSequence([settings.seed, i, j, F.MODELS.index(spec.model), F.VARIANTS.index(spec.variant)])


def fit_model(model, start: StartEstimate, data, grid, settings: FitSettings, mcmc_at=None,
              keep_samples=False) -> dict:
    """variant -> :class:`ModelFit` of one model in one bin.

    The fixed variant keeps the starting axis; the free variant starts from the fixed fit
    (or the starting estimate, where that failed or was not asked for). ``mcmc_at`` is the
    bin (i, j) when MCMC runs there (for the variants in ``settings.mcmc_variants``).
    """
    out, fixed = {}, None
    for variant in ("fixed", "free"):
        if variant not in settings.variants:
            continue
        spec = F.ModelSpec(model, variant)
        if variant == "fixed":
            r = lsq.fit(spec, data, grid, start.x, theta_p=start.theta_p, residuals=settings.residuals,
                        max_nfev=settings.max_nfev, weights=settings.weights)
            fixed = r
        else:
            xs = fixed.x if fixed is not None and not fixed.status & FL.LSQ_FAILED else start.x
            r = lsq.fit(spec, data, grid, np.append(xs, start.theta_p), residuals=settings.residuals,
                        max_nfev=settings.max_nfev, weights=settings.weights)
        mc = None
        if mcmc_at is not None and variant in settings.mcmc_variants:
            seed = mcmc_seed(settings, *mcmc_at, spec)
            mc = MC.run(spec, data, grid, r, seed, settings.mcmc_settings, keep_samples=keep_samples)
        out[variant] = ModelFit(r, mc)
    return out


def fit_one_bin(i, j, L, err, irradiance, do_mcmc, grid: AngularGrid, settings: FitSettings,
                keep_samples=False) -> BinResult:
    """All models and variants of bin (i, j): radiance ``L`` and errors ``err`` (theta, phi)."""
    data = prepare(L, err, grid, settings.zero_bins)
    enough = data.n_nonzero >= settings.min_nonzero and data.snr >= settings.min_snr
    res = BinResult(i, j, data.n_nonzero, data.snr, float(np.log(data.scale)), enough)
    if not enough:
        return res
    res.starts = start_estimates(data, grid, settings.models, irradiance)
    for model in settings.models:
        fits = fit_model(model, res.starts[model], data, grid, settings, (i, j) if do_mcmc else None,
                         keep_samples)
        for variant, fit in fits.items():
            res.fits[model, variant] = fit
    return res


def fit_bin(task) -> BinResult:
    """Worker entry: ``task`` = (i, j, L, err, E or None, do_mcmc), grid and settings from
    :func:`_init_worker`."""
    i, j, L, err, E, do_mcmc = task
    return fit_one_bin(i, j, L, err, E, do_mcmc, _WORKER["grid"], _WORKER["settings"])


def refit_bin(sim: SimData, settings: FitSettings, i: int, j: int, keep_samples: bool = True) -> BinResult:
    """Fit bin (i, j) again exactly as :func:`fit_all` did (same settings, same chain seeds),
    with MCMC; with ``keep_samples`` the thinned chains are kept (for corner plots)."""
    grid = AngularGrid(sim.theta_edges, sim.phi_edges, settings.n_sub)
    return fit_one_bin(i, j, sim.radiance[i, j], sim.radiance_err[i, j], sim.irradiance_at(i, j), True, grid,
                       settings, keep_samples)


# ----------------------------------------------------------------------------
# Maps
# ----------------------------------------------------------------------------


def _derived_lsq(spec, x, cov):
    """Derived parameters (lambda | log a, beta) and delta-method errors (unscaled x)."""
    if spec.model == "sg":
        lam = np.exp(x[1])
        return {"lambda": (lam, lam * np.sqrt(max(cov[1, 1], 0)))}
    log_m, kappa, gamma = x[:3]
    log_a, beta, _ = M.de_seed_from_internal(log_m, kappa, gamma)
    g = gamma if abs(gamma) >= M.GAMMA_TINY else np.copysign(M.GAMMA_TINY, gamma)
    jb = np.array([0.0, -1.0 / g, kappa / g**2])  # d beta / d(log_m, kappa, gamma)
    ja = np.array([1.0, 0.0, 0.0]) - jb
    C = cov[:3, :3]
    return {
        "log_a": (float(log_a), float(np.sqrt(max(ja @ C @ ja, 0)))),
        "beta": (float(beta), float(np.sqrt(max(jb @ C @ jb, 0)))),
    }


def _new(shape, fill=np.nan, dtype=float):
    return np.full(shape, fill, dtype=dtype)


@dataclass
class BinMaps:
    """Per-bin facts over the (rho, z) grid."""

    n_nonzero: np.ndarray
    snr: np.ndarray
    log_peak: np.ndarray
    fitted: np.ndarray


@dataclass
class StartMaps:
    """Starting estimates of one model: name (see :func:`fitfile.start_names`) -> (rho, z)."""

    model: str
    values: dict


@dataclass
class ModelMaps:
    """One (model, variant) over the (rho, z) grid (NaN where nothing was computed).

    ``stats[stat][param]`` for the statistics and parameters of :func:`fitfile.params`.
    """

    model: str
    variant: str
    stats: dict
    cov: np.ndarray
    chi2: np.ndarray
    dof: np.ndarray
    chi2_zero: np.ndarray
    width: np.ndarray
    nfev: np.ndarray
    status: np.ndarray
    mcmc_acceptance: np.ndarray
    mcmc_steps: np.ndarray
    mcmc_converged: np.ndarray

    @classmethod
    def empty(cls, spec: F.ModelSpec, shape) -> ModelMaps:
        stats = {s: {n: _new(shape) for n in FF.params(spec.model, spec.variant, s)} for s in FF.STATS}
        P = spec.n_params
        return cls(spec.model, spec.variant, stats, _new(shape + (P, P)), _new(shape), np.zeros(shape, np.int32),
                   _new(shape), _new(shape), np.zeros(shape, np.int32), np.full(shape, FL.NO_SIGNAL, np.uint16),
                   _new(shape), np.zeros(shape, np.int32), np.full(shape, -1, np.int8))

    @property
    def chi2_red(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.dof > 0, self.chi2 / np.maximum(self.dof, 1), np.nan)

    def param(self, name: str, stat: str = "value") -> np.ndarray:
        return self.stats[stat][name]

    def quantity(self, name: str) -> np.ndarray:
        if name not in FF.QUANTITIES:
            raise ValueError(f"unknown fit quantity {name!r}")
        return getattr(self, name)


@dataclass
class FitMaps:
    sim: SimData
    settings: FitSettings
    bins: BinMaps
    starts: dict  # model -> StartMaps
    fits: dict  # (model, variant) -> ModelMaps
    mcmc_selected: np.ndarray
    seconds: dict


def bin_maps(results, shape) -> BinMaps:
    """Bins with counts, S/N, peak and whether least squares ran, over the grid."""
    n_nonzero = np.zeros(shape, np.int32)
    snr = np.zeros(shape)
    log_scale = _new(shape)
    fitted = np.zeros(shape, np.uint8)
    for r in results:
        n_nonzero[r.i, r.j] = r.n_nonzero
        snr[r.i, r.j] = r.snr
        log_scale[r.i, r.j] = r.log_scale
        fitted[r.i, r.j] = bool(r.enough)
    return BinMaps(n_nonzero, snr, np.where(fitted > 0, log_scale, np.nan), fitted)


def start_maps(results, shape, model) -> StartMaps:
    """The starting estimates of ``model`` (amplitude in the radiance's units) over the grid."""
    names = FF.start_names(model)
    values = {n: _new(shape) for n in names}
    for r in results:
        if not r.enough:
            continue
        s = r.starts[model]
        x = np.array(s.x, float)
        x[0] += r.log_scale
        for n, v in zip(names, x):
            values[n][r.i, r.j] = v
        values["theta_p"][r.i, r.j] = s.theta_p
        values["chi2_red"][r.i, r.j] = s.chi2 / s.dof if s.dof > 0 else np.nan
    return StartMaps(model, values)


def _put_lsq(m: ModelMaps, spec, r: BinResult, fit: lsq.FitResult):
    """Least-squares values and errors (amplitude unscaled), derived parameters, chi^2, ... of bin r."""
    i, j = r.i, r.j
    value, err = m.stats["value"], m.stats["err"]
    x = fit.x.copy()
    x[0] += r.log_scale
    for k, n in enumerate(spec.param_names):
        value[n][i, j] = x[k]
        err[n][i, j] = fit.err[k]
    if spec.variant == "fixed":
        value["theta_p"][i, j], err["theta_p"][i, j] = fit.theta_p, 0.0
    for n, (v, e) in _derived_lsq(spec, x, fit.cov).items():
        value[n][i, j], err[n][i, j] = v, e
    m.cov[i, j] = fit.cov
    m.chi2[i, j], m.dof[i, j] = fit.chi2, fit.dof
    m.chi2_zero[i, j] = fit.chi2_zero
    m.width[i, j], m.nfev[i, j] = fit.width, fit.nfev


def _put_mcmc(m: ModelMaps, spec, r: BinResult, mc: MC.McmcResult):
    """MCMC quantiles (amplitudes unscaled), autocorrelation times and chain facts of bin r."""
    i, j = r.i, r.j
    shift = np.zeros(spec.n_params)
    shift[0] = r.log_scale
    med, p16, p84 = (m.stats[s] for s in FF.MCMC_QUANTILES)
    for k, n in enumerate(spec.param_names):
        med[n][i, j] = mc.median[k] + shift[k]
        p16[n][i, j] = mc.p16[k] + shift[k]
        p84[n][i, j] = mc.p84[k] + shift[k]
        m.stats["mcmc_tau"][n][i, j] = mc.tau[k]
    for n in spec.derived_names:
        q = np.array(mc.derived.get(n, (np.nan,) * 3), float)
        if n == "log_a":
            q = q + r.log_scale
        p16[n][i, j], med[n][i, j], p84[n][i, j] = q
    m.mcmc_acceptance[i, j], m.mcmc_steps[i, j], m.mcmc_converged[i, j] = mc.acceptance, mc.steps, int(mc.converged)


def _clip_nonfinite_lsq(m: ModelMaps, i, j) -> int:
    """No NaN/inf survives in a fitted bin: non-finite LSQ values or errors are clipped and
    the bin flagged LSQ_FAILED (returned bit; 0 when all is finite)."""
    lsq_stats = (m.stats["value"], m.stats["err"])
    vals = [d[n][i, j] for d in lsq_stats for n in d] + [m.chi2[i, j]]
    if np.all(np.isfinite(vals)):
        return 0
    for d in lsq_stats:
        for n in d:
            d[n][i, j] = np.nan_to_num(d[n][i, j], nan=0.0, posinf=1e300, neginf=-1e300)
    return FL.LSQ_FAILED


def model_maps(results, shape, spec: F.ModelSpec) -> ModelMaps:
    """One (model, variant) over the grid: least squares, MCMC where it ran, status bits."""
    m = ModelMaps.empty(spec, shape)
    for r in results:
        fit = r.fits.get((spec.model, spec.variant))
        if fit is None:
            continue
        _put_lsq(m, spec, r, fit.lsq)
        status = fit.lsq.status
        if fit.mcmc is not None:
            status |= fit.mcmc.status
            _put_mcmc(m, spec, r, fit.mcmc)
        status |= _clip_nonfinite_lsq(m, r.i, r.j)
        m.status[r.i, r.j] = status
    return m


def assemble(results, shape, settings: FitSettings):
    """Collect the bins' :class:`BinResult` into (BinMaps, model -> StartMaps, (model, variant) -> ModelMaps)."""
    return (bin_maps(results, shape),
            {model: start_maps(results, shape, model) for model in settings.models},
            {(s.model, s.variant): model_maps(results, shape, s) for s in specs(settings)})


def _bin_tasks(sim: SimData, sel):
    nr, nz = sel.shape
    tasks = [(i, j, sim.radiance[i, j], sim.radiance_err[i, j], sim.irradiance_at(i, j), bool(sel[i, j]))
             for i in range(nr) for j in range(nz)]
    # MCMC bins first so the slow tasks do not end up alone at the tail
    tasks.sort(key=lambda t: not t[5])
    return tasks


def _run_tasks(sim: SimData, settings: FitSettings, tasks, report) -> list:
    """:func:`fit_bin` of every task, serially or in ``settings.jobs`` worker processes.

    An interrupt (KeyboardInterrupt, or SIGTERM where the command turned it into one) or any
    error in the parent terminates the workers at once and propagates; the workers ignore
    Ctrl-C themselves, so they print nothing.

    Raises:
        ScatterlibError: a worker process died (killed from outside).
    """
    results = []
    step = max(1, len(tasks) // 10)
    if settings.jobs > 1:
        done = map_in_workers(fit_bin, tasks, settings.jobs, _init_worker,
                              (sim.theta_edges, sim.phi_edges, settings), what="fit worker")
    else:
        _init_worker(sim.theta_edges, sim.phi_edges, settings)
        done = map(fit_bin, tasks)
    try:
        for n, res in enumerate(done, 1):
            results.append(res)
            if n % step == 0:
                report(n)
    finally:  # an interrupt in report() stops the workers too
        if settings.jobs > 1:
            done.close()
    return results


def fit_all(sim: SimData, settings: FitSettings, extra_mcmc=(), progress=True) -> FitMaps:
    """Fit every bin of ``sim``; MCMC in the bins of :func:`mcmc_mask` (plus ``extra_mcmc``).

    Raises:
        SettingsError: a setting is out of range.
    """
    settings.validate()
    nr, nz = sim.radiance.shape[:2]
    sel = mcmc_mask((nr, nz), settings, extra_mcmc)
    tasks = _bin_tasks(sim, sel)
    t0 = time.perf_counter()

    def report(n):
        if progress:
            print(f"fit: {n}/{len(tasks)} bins ({int(sel.sum())} with MCMC), {time.perf_counter() - t0:.0f} s",
                  file=sys.stderr, flush=True)

    results = _run_tasks(sim, settings, tasks, report)
    elapsed = time.perf_counter() - t0
    mcmc_cpu = sum(f.mcmc.seconds for r in results for f in r.fits.values() if f.mcmc is not None)
    bins, starts, fits = assemble(results, (nr, nz), settings)
    return FitMaps(sim, settings, bins, starts, fits, sel, {"fit_seconds": elapsed, "mcmc_cpu_seconds": mcmc_cpu})
