"""Fit every spatial bin of a pencil simulation: starting estimates, LSQ, MCMC.

``read_simulation`` loads and checks the tracer's HDF5 file; ``fit_all`` runs
the per-bin work (in worker processes when ``jobs > 1``) and returns a
:class:`FitMaps` of (rho, z) arrays ready for :mod:`scatterlib.lobes.fitfile`.
"""

from __future__ import annotations

import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field

import multiprocessing as mp

import numpy as np

from scatterlib.errors import ScatterlibError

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


def read_simulation(path: str) -> SimData:
    """Read a pencil simulation (via :func:`scatterlib.io.read_result`); bad input raises a
    one-line ScatterlibError."""
    from scatterlib.io import read_result

    res = read_result(path)
    attrs = res.attrs
    if "radiance" not in res.tallies:
        raise ScatterlibError(
            f"{path} has no radiance (scene {attrs.get('scene', '?')!r}); "
            "fit needs a pencil simulation with radiance"
        )
    t = res.tallies["radiance"]
    L, err = np.asarray(t.values, float), np.asarray(t.errors, float)
    ax = res.axes
    irr = None
    if "irradiance_rho" in res.tallies and "irradiance_z" in res.tallies:
        er = res.tallies["irradiance_rho"].values
        ez = res.tallies["irradiance_z"].values
        include_unc = bool(json.loads(attrs.get("config", "{}")).get("include_uncollided", False))
        if "fluence_uncollided" in res.tallies and not include_unc:
            ez = ez - res.tallies["fluence_uncollided"].values  # the beam runs along +z
        irr = np.stack([er, ez], axis=-1)
    sim = SimData(
        L, err, ax["rho"].centres, ax["z"].centres, ax["rho"].edges, ax["z"].edges,
        ax["theta"].edges, ax["phi"].edges, irr, attrs, os.path.abspath(path)
    )
    bad = ~np.isfinite(L) | ~np.isfinite(err)
    if np.any(bad):
        raise ScatterlibError(f"radiance or radiance_err has {int(bad.sum())} non-finite values")
    if np.any(L < 0) or np.any(err < 0):
        raise ScatterlibError("radiance and radiance_err must be non-negative")
    if np.any(L > 0) and not np.any(err > 0):
        raise ScatterlibError("radiance_err is zero everywhere: the file has no uncertainties (batches >= 2 needed)")
    return sim


# ----------------------------------------------------------------------------
# Settings
# ----------------------------------------------------------------------------


@dataclass
class FitSettings:
    models: tuple = ("sg", "de")
    variants: tuple = ("fixed", "free")
    n_sub: int = 3
    zero_bins: str = "floor"
    residuals: str = "linear"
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
        for m in self.models:
            if m not in F.MODELS:
                raise ScatterlibError(f"unknown model {m!r} (choose from {', '.join(F.MODELS)})")
        for v in tuple(self.variants) + tuple(self.mcmc_variants):
            if v not in F.VARIANTS:
                raise ScatterlibError(f"unknown variant {v!r} (choose from {', '.join(F.VARIANTS)})")
        if self.zero_bins not in ZERO_POLICIES:
            raise ScatterlibError(f"--zero-bins must be one of {', '.join(ZERO_POLICIES)}")
        if self.residuals not in lsq.RESIDUAL_SPACES:
            raise ScatterlibError(f"--residuals must be one of {', '.join(lsq.RESIDUAL_SPACES)}")
        if not 1 <= self.n_sub <= 12:
            raise ScatterlibError("--subsamples must be between 1 and 12")
        if self.mcmc not in ("default", "all", "none", "list"):
            raise ScatterlibError("--mcmc must be default, all, none or list")
        if self.min_nonzero < 1 or self.jobs < 1:
            raise ScatterlibError("--min-nonzero and --jobs must be >= 1")
        if any(s < 1 for s in self.mcmc_stride):
            raise ScatterlibError("--mcmc-stride entries must be >= 1")
        ms = self.mcmc_settings
        if ms.n_tau <= 0 or ms.max_steps < ms.chunk or ms.chunk < 10:
            raise ScatterlibError("--mcmc-ntau must be > 0 and --mcmc-max-steps >= the chunk (200)")

    def to_attrs(self) -> dict:
        d = asdict(self)
        d["mcmc_settings"] = asdict(self.mcmc_settings)
        return d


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
            raise ScatterlibError(f"MCMC bin ({i}, {j}) is outside the (rho, z) grid {shape}")
        mask[i, j] = True
    return mask


# ----------------------------------------------------------------------------
# Per-bin work
# ----------------------------------------------------------------------------
_WORKER = {}


def _init_worker(theta_edges, phi_edges, settings):
    from . import kernels

    _WORKER["grid"] = AngularGrid(theta_edges, phi_edges, settings.n_sub)
    _WORKER["settings"] = settings
    kernels.warm_up()


def fit_bin(task):
    """All models and variants of one spatial bin. ``task`` = (i, j, L, err, E or None, do_mcmc)."""
    i, j, L, err, E, do_mcmc = task
    grid, st = _WORKER["grid"], _WORKER["settings"]
    data = prepare(L, err, grid, st.zero_bins)
    out = {"n_nonzero": data.n_nonzero, "snr": data.snr, "log_scale": float(np.log(data.scale)), "fits": {}}
    enough = data.n_nonzero >= st.min_nonzero and data.snr >= st.min_snr
    out["enough"] = enough
    if not enough:
        return i, j, out
    starts = {}
    if "sg" in st.models:
        tp, x = sg_start(data, grid, E)
        c2, dof, _ = lsq.report_chi2(F.ModelSpec("sg", "fixed"), x, data, grid, tp)
        starts["sg"] = (tp, x, c2, dof)
    if "de" in st.models:
        tp, x, _ = de_start(data, grid)
        c2, dof, _ = lsq.report_chi2(F.ModelSpec("de", "fixed"), x, data, grid, tp)
        starts["de"] = (tp, x, c2, dof)
    out["starts"] = starts
    for model in st.models:
        tp0, x0 = starts[model][0], starts[model][1]
        fixed = None
        for variant in ("fixed", "free"):
            if variant not in st.variants:
                continue
            spec = F.ModelSpec(model, variant)
            if variant == "fixed":
                r = lsq.fit(spec, data, grid, x0, theta_p=tp0, residuals=st.residuals, max_nfev=st.max_nfev)
                fixed = r
            else:
                xs = fixed.x if fixed is not None and not fixed.status & FL.LSQ_FAILED else x0
                r = lsq.fit(spec, data, grid, np.append(xs, tp0), residuals=st.residuals, max_nfev=st.max_nfev)
            mc = None
            if do_mcmc and variant in st.mcmc_variants:
                seed = np.random.SeedSequence([st.seed, i, j, F.MODELS.index(model), F.VARIANTS.index(variant)])
                mc = MC.run(spec, data, grid, r, seed, st.mcmc_settings)
            out["fits"][spec.key] = (r, mc)
    return i, j, out


# ----------------------------------------------------------------------------
# Maps
# ----------------------------------------------------------------------------


def derived_names(spec):
    return ("lambda",) if spec.model == "sg" else ("log_a", "beta")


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


@dataclass
class FitMaps:
    sim: SimData
    settings: FitSettings
    data: dict  # name -> (dims tuple, array, attrs dict)
    mcmc_selected: np.ndarray
    seconds: dict


def _new(shape, fill=np.nan, dtype=float):
    return np.full(shape, fill, dtype=dtype)


def fit_all(sim: SimData, settings: FitSettings, extra_mcmc=(), progress=True) -> FitMaps:
    settings.validate()
    nr, nz = sim.radiance.shape[:2]
    sel = mcmc_mask((nr, nz), settings, extra_mcmc)
    tasks = []
    for i in range(nr):
        for j in range(nz):
            E = None if sim.irradiance is None else tuple(sim.irradiance[i, j])
            tasks.append((i, j, sim.radiance[i, j], sim.radiance_err[i, j], E, bool(sel[i, j])))
    # MCMC bins first so the slow tasks do not end up alone at the tail
    tasks.sort(key=lambda t: not t[5])
    t0 = time.perf_counter()
    results = []

    def report(n, final=False):
        if progress:
            print(f"fit: {n}/{len(tasks)} bins ({int(sel.sum())} with MCMC), {time.perf_counter() - t0:.0f} s",
                  file=sys.stderr, flush=True)

    step = max(1, len(tasks) // 10)
    if settings.jobs > 1:
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(method)
        with ProcessPoolExecutor(settings.jobs, mp_context=ctx, initializer=_init_worker,
                                 initargs=(sim.theta_edges, sim.phi_edges, settings)) as ex:
            for n, res in enumerate(ex.map(fit_bin, tasks, chunksize=1), 1):
                results.append(res)
                if n % step == 0:
                    report(n)
    else:
        _init_worker(sim.theta_edges, sim.phi_edges, settings)
        for n, task in enumerate(tasks, 1):
            results.append(fit_bin(task))
            if n % step == 0:
                report(n)
    elapsed = time.perf_counter() - t0
    maps = assemble(results, (nr, nz), settings)
    return FitMaps(sim, settings, maps, sel, {"fit_seconds": elapsed})


def assemble(results, shape, settings: FitSettings) -> dict:
    """Collect per-bin results into named (rho, z) maps (NaN where nothing was computed)."""
    D = {}
    rz = ("rho", "z")

    def put(name, arr, units="", long_name="", dims=rz):
        D[name] = (dims, arr, {"units": units, "long_name": long_name})

    n_nonzero = np.zeros(shape, np.int32)
    snr = np.zeros(shape)
    log_scale = _new(shape)
    fitted = np.zeros(shape, np.uint8)
    for i, j, out in results:
        n_nonzero[i, j] = out["n_nonzero"]
        snr[i, j] = out["snr"]
        log_scale[i, j] = out["log_scale"]
        fitted[i, j] = bool(out["enough"])
    put("n_nonzero", n_nonzero, "1", "angular bins with counts")
    put("snr", snr, "1", "sqrt(sum over bins with counts of (L/sigma)^2)")
    put("log_peak", np.where(fitted > 0, log_scale, np.nan), "log(mfp^-2 sr^-1)", "log of the largest bin radiance")
    put("fitted", fitted, "1", "1 if the bin had enough signal for least squares")
    # starting estimates (the seed report's procedure)
    for model in settings.models:
        names = ("log_mu", "log_lambda") if model == "sg" else ("log_m", "kappa", "gamma")
        arrs = {n: _new(shape) for n in names + ("theta_p", "chi2_red")}
        for i, j, out in results:
            if not out["enough"]:
                continue
            tp, x, c2, dof = out["starts"][model]
            x = np.array(x, float)
            x[0] += out["log_scale"]
            for n, v in zip(names, x):
                arrs[n][i, j] = v
            arrs["theta_p"][i, j] = tp
            arrs["chi2_red"][i, j] = c2 / dof if dof > 0 else np.nan
        for n, a in arrs.items():
            put(f"{model}_start_{n}", a, _units(n), f"{model.upper()} starting estimate (seed report): {n}")
    for spec in specs(settings):
        key = spec.key
        P = spec.n_params
        names = spec.param_names
        dn = derived_names(spec)
        pv = {n: _new(shape) for n in names + ("theta_p",) + dn}
        pe = {n: _new(shape) for n in names + ("theta_p",) + dn}
        cov = _new(shape + (P, P))
        chi2 = _new(shape)
        dof = np.zeros(shape, np.int32)
        chi2z = _new(shape)
        width = _new(shape)
        nfev = np.zeros(shape, np.int32)
        status = np.full(shape, FL.NO_SIGNAL, np.uint16)
        mq = {q: {n: _new(shape) for n in names + dn} for q in ("median", "p16", "p84")}
        mtau = {n: _new(shape) for n in names}
        macc = _new(shape)
        msteps = np.zeros(shape, np.int32)
        mconv = np.full(shape, -1, np.int8)
        for i, j, out in results:
            if key not in out.get("fits", {}):
                continue
            r, mc = out["fits"][key]
            x = r.x.copy()
            x[0] += out["log_scale"]
            for k, n in enumerate(names):
                pv[n][i, j] = x[k]
                pe[n][i, j] = r.err[k]
            if spec.variant == "fixed":
                pv["theta_p"][i, j], pe["theta_p"][i, j] = r.theta_p, 0.0
            for n, (v, e) in _derived_lsq(spec, x, r.cov).items():
                pv[n][i, j], pe[n][i, j] = v, e
            cov[i, j] = r.cov
            chi2[i, j], dof[i, j] = r.chi2, r.dof
            chi2z[i, j] = r.extra.get("chi2_zero", np.nan)
            width[i, j], nfev[i, j] = r.width, r.nfev
            st = r.status
            if mc is not None:
                st |= mc.status
                shift = np.zeros(P)
                shift[0] = out["log_scale"]
                for k, n in enumerate(names):
                    mq["median"][n][i, j] = mc.median[k] + shift[k]
                    mq["p16"][n][i, j] = mc.p16[k] + shift[k]
                    mq["p84"][n][i, j] = mc.p84[k] + shift[k]
                    mtau[n][i, j] = mc.tau[k]
                for n in dn:
                    q = np.array(mc.derived.get(n, (np.nan,) * 3), float)
                    if n == "log_a":
                        q = q + out["log_scale"]
                    mq["p16"][n][i, j], mq["median"][n][i, j], mq["p84"][n][i, j] = q
                macc[i, j], msteps[i, j], mconv[i, j] = mc.acceptance, mc.steps, int(mc.converged)
            # no NaN/inf survives in a fitted bin: anything non-finite is flagged and clipped
            vals = [pv[n][i, j] for n in pv] + [pe[n][i, j] for n in pe] + [chi2[i, j]]
            if not np.all(np.isfinite(vals)):
                st |= FL.LSQ_FAILED
                for dct in (pv, pe):
                    for n in dct:
                        dct[n][i, j] = np.nan_to_num(dct[n][i, j], nan=0.0, posinf=1e300, neginf=-1e300)
            status[i, j] = st
        what = f"{spec.model.upper()} ({spec.variant} axis)"
        for n in pv:
            put(f"{key}_{n}", pv[n], _units(n), f"{what} least-squares {n}")
            put(f"{key}_{n}_err", pe[n], _units(n), f"{what} least-squares 1-sigma error of {n} (from the Jacobian, not scaled by chi2)")
        D[f"{key}_cov"] = (rz + (f"{key}_param", f"{key}_param_b"), cov,
                           {"units": "", "long_name": f"{what} LSQ covariance of ({', '.join(names)})"})
        put(f"{key}_chi2", chi2, "1", f"{what} chi^2 over angular bins with counts (file errors)")
        put(f"{key}_dof", dof, "1", f"{what} degrees of freedom (bins with counts - parameters)")
        with np.errstate(invalid="ignore", divide="ignore"):
            put(f"{key}_chi2_red", np.where(dof > 0, chi2 / np.maximum(dof, 1), np.nan), "1", f"{what} reduced chi^2")
        put(f"{key}_chi2_zero", chi2z, "1", f"{what} sum over zero-count bins of (model / noise floor)^2")
        put(f"{key}_width", width, "rad", f"{what} angle from the axis where log L drops by 1")
        put(f"{key}_nfev", nfev, "1", f"{what} least-squares function evaluations")
        D[f"{key}_status"] = (rz, status, {"units": "1", "long_name": f"{what} status bits", "flags": FL.as_attr()})
        for q in mq:
            for n in mq[q]:
                put(f"{key}_{n}_mcmc_{q}", mq[q][n], _units(n), f"{what} MCMC {q} of {n}")
        for n in mtau:
            put(f"{key}_{n}_mcmc_tau", mtau[n], "steps", f"{what} integrated autocorrelation time of {n}")
        put(f"{key}_mcmc_acceptance", macc, "1", f"{what} mean MCMC acceptance fraction")
        put(f"{key}_mcmc_steps", msteps, "steps", f"{what} MCMC chain length")
        put(f"{key}_mcmc_converged", mconv, "1", f"{what} 1: chain >= n_tau tau, 0: not converged, -1: not run")
    return D


def _units(name):
    return {
        "log_mu": "log(mfp^-2 sr^-1)", "log_m": "log(mfp^-2 sr^-1)", "log_a": "log(mfp^-2 sr^-1)",
        "log_lambda": "log(1)", "lambda": "1", "kappa": "1", "gamma": "1", "beta": "1",
        "theta_p": "rad", "chi2_red": "1",
    }.get(name, "1")
