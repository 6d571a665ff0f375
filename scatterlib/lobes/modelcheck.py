"""Checks of the lobe model (:mod:`scatterlib.lobes.lobemodel`) against the simulations it was
built from and against media it has not seen (``scatterlib model check``, docs/lobe-model.md).

Per medium and lobe model, in every spatial bin where that medium's own per-bin fit is usable
(its status has none of lobemodel.UNUSABLE):

* chi^2 of the model's lobe, averaged over the angular bins exactly as the fits average their
  models (:func:`scatterlib.lobes.forward.predict_one`), against the simulated multiply
  scattered radiance with the data's own errors (the zero-count floor of the fits,
  :func:`scatterlib.lobes.data.prepare`); the same chi^2 of the per-bin fit's own lobe, so that
  their ratio says what the smooth model loses against fitting every bin;
* the relative error of the lobe's fluence (its sphere integral) against the simulated fluence
  of the multiply scattered light, and of its vector irradiance, |E_model - E_sim| / |E_sim|.

Held out: the model is rebuilt without one g value (all its albedos) or without one albedo
value (all its g), for each interior one, and predicts the left-out media; a tensor-product
model cannot leave out a single (g, albedo) node, so a whole line of the grid is left out, a
harder test than one point. Test media: simulated like the sweep, in no sweep.
"""

from __future__ import annotations

import math

import numpy as np

from . import forward as F
from .data import AngularGrid, prepare
from .fitfile import FitFile
from .lobemodel import COORDS, UNUSABLE, LobeModel, lobe_moments
from .pipeline import SimData

N_SUB = 3  # sub-samples per angular bin, the fits' default

COLUMNS = ["kind", "g", "albedo", "lobe", "bins", "chi2_red_model", "chi2_red_fit",
           "chi2_ratio", "fluence_err_model", "fluence_err_fit", "irradiance_err_model",
           "irradiance_err_fit"]


def _x_of(lobe: str, p: dict, log_scale: float) -> np.ndarray:
    """Fit-coordinate vector (free axis) of lobe parameters, amplitude divided by the scale."""
    if lobe == "sg":
        return np.array([p["log_mu"] - log_scale, math.log(p["lambda"]), p["theta_p"]])
    return np.array([p["log_m"] - log_scale, p["kappa"], p["gamma"], p["theta_p"]])


def _fit_params(ff: FitFile, lobe: str, i: int, j: int) -> dict:
    get = lambda n: float(ff.param(lobe, "free", n)[i, j])  # noqa: E731
    if lobe == "sg":
        return {"log_mu": get("log_mu"), "lambda": math.exp(get("log_lambda")), "theta_p": get("theta_p")}
    return {"log_m": get("log_m"), "kappa": get("kappa"), "gamma": get("gamma"), "theta_p": get("theta_p")}


def read_moments(path: str):
    """(fluence, E_rho, E_z) of the multiply scattered light of a pencil simulation, (rho, z)."""
    from scatterlib.io import read_result

    res = read_result(path)
    t = res.tallies
    return (np.asarray(t["fluence_multiple"].values), np.asarray(t["irradiance_rho_multiple"].values),
            np.asarray(t["irradiance_z_multiple"].values))


def check_medium(model: LobeModel, sim: SimData, moments, fits: FitFile, lobe: str) -> dict:
    """The module docstring's numbers for one medium: medians over the usable bins."""
    g, albedo = float(fits.source("g")), float(fits.source("albedo"))
    med = model.at(g, albedo, lobe)
    grid = AngularGrid(sim.theta_edges, sim.phi_edges, N_SUB)
    geom = F.Geometry(grid)
    spec = F.ModelSpec(lobe, "free")
    status = fits.quantity(lobe, "free", "status").astype(np.int64)
    ok = fits.bin("fitted").astype(bool) & ((status & UNUSABLE) == 0)
    R, Z = np.meshgrid(sim.rho, sim.z, indexing="ij")
    pm = med.parameters(R, Z)
    shape = R.shape
    out = {k: np.full(shape, np.nan) for k in ("chi2_red_model", "chi2_red_fit", "fluence_err_model",
                                                "fluence_err_fit", "irradiance_err_model",
                                                "irradiance_err_fit")}
    phi_s, er_s, ez_s = moments
    n_par = len(COORDS[lobe])
    for i, j in zip(*np.nonzero(ok)):
        data = prepare(sim.radiance[i, j], sim.radiance_err[i, j], grid)
        dof = data.n_used_full - n_par
        if dof <= 0:
            continue
        log_scale = math.log(data.scale)
        p_model = {k: float(v[i, j]) for k, v in pm.items()}
        p_fit = _fit_params(fits, lobe, i, j)
        for tag, p in (("model", p_model), ("fit", p_fit)):
            m = F.predict_one(spec, _x_of(lobe, p, log_scale), geom)
            r = (m - data.d) / data.sigma
            out[f"chi2_red_{tag}"][i, j] = (np.sum(r[data.used] ** 2) + data.chi2_const) / dof
            phi, e_r, e_z = (float(v) for v in lobe_moments(lobe, p))
            if phi_s[i, j] > 0:
                out[f"fluence_err_{tag}"][i, j] = phi / phi_s[i, j] - 1.0
            e_norm = math.hypot(er_s[i, j], ez_s[i, j])
            if e_norm > 0:
                out[f"irradiance_err_{tag}"][i, j] = math.hypot(e_r - er_s[i, j], e_z - ez_s[i, j]) / e_norm
    summary = {"g": g, "albedo": albedo, "lobe": lobe, "bins": int(np.count_nonzero(np.isfinite(out["chi2_red_model"])))}
    for k, v in out.items():
        vals = np.abs(v[np.isfinite(v)]) if "err" in k else v[np.isfinite(v)]
        summary[k] = float(np.median(vals)) if vals.size else float("nan")
    summary["chi2_ratio"] = summary["chi2_red_model"] / summary["chi2_red_fit"]
    return summary


def held_out(fits: list[FitFile]):
    """(kind, left-out value, the fits kept, the fits left out) for every interior g and albedo."""
    gs = sorted({float(f.source("g")) for f in fits})
    albedos = sorted({float(f.source("albedo")) for f in fits})
    for kind, values, key in (("leave_g_out", gs, "g"), ("leave_albedo_out", albedos, "albedo")):
        for v in values[1:-1]:
            keep = [f for f in fits if float(f.source(key)) != v]
            out = [f for f in fits if float(f.source(key)) == v]
            yield kind, v, keep, out
