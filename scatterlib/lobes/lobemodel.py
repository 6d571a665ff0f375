"""The lobe model of the whole medium: lobe parameters as smooth functions of (rho, z, g, albedo).

Built from per-bin fits (:mod:`scatterlib.lobes.pipeline`) of a pencil sweep over g x albedo on
one grid in transport mean free paths (docs/lobe-model.md); stored in one HDF5 file whose layout
this module owns (:class:`LobeModel` writes and reads it; nobody else builds its names).

The representation, in five steps (docs/lobe-model.md says why each):

1. *Similarity.* Lengths are scaled to transport mean free paths, rho' = sigma_t' rho,
   z' = sigma_t' z with sigma_t' = 1 - albedo g, and the lobe amplitude to L' = L / sigma_t'^2
   (the radiance of a unit-power pencil beam scales so under the similarity relation), so that
   every sweep point shares the spatial nodes (rho'_i, z'_j), the fitted bins' centres.
2. *Diffusion limit.* At every point the classical-diffusion field of the beam
   (:mod:`scatterlib.theory.pencil`, fluence phi and irradiance E, its source point softened
   within SOFTENING transport mfp so that the reference is smooth) defines limit parameters: the
   lobe of the same fluence and mean cosine |E|/phi about E/|E| (SG: coth(lambda) - 1/lambda =
   |E|/phi; DE: gamma = 0, the kappa of that mean cosine). The model stores the per-bin fits as
   deviations Delta y = y_fit - y_diffusion.
3. *Holes.* Bins without a usable fit (no signal, failed, at a bound, degenerate) get the
   Gaussian-kernel mean of the usable bins' deviations (width FILL_WIDTH transport mfp) with a
   pseudo-observation Delta = 0 of weight FILL_PRIOR: holes among fitted bins take their
   neighbours' values, holes far from any data relax to the diffusion limit.
4. *Medium.* The deviations are interpolated over (g, u = -log(1 - albedo)) by monotone cubic
   (PCHIP) interpolation along each axis, exact at the sweep's points, no overshoot.
5. *Space.* Then over (rho', z') by a bicubic interpolating spline through the nodes
   (scipy RectBivariateSpline, s = 0); inside the nodes' box y = y_diffusion + Delta; rho' below
   the first node is held at the first node, except the lobe axis, whose radial component
   shrinks as rho'/rho'_0 (on the beam axis the light is symmetric about it); outside the box the deviation decays as
   exp(-d^2 / (2 FAR_WIDTH^2)) with the distance d (transport mfp) from the box, so far away the
   model is the diffusion limit, not extrapolated noise.

Units as everywhere in scatterlib: sigma_t = 1 (lengths in mfp), unit beam power, radiance in
mfp^-2 sr^-1. Directions (theta, phi) are those of the pencil tally (docs/file-format.md):
theta from +z, phi from the local radial direction.
"""

from __future__ import annotations

import datetime as _dt
import functools
import json
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from scatterlib.errors import ScatterlibError
from scatterlib.lobes import flags as FL
from scatterlib.lobes import models as M
from scatterlib.lobes.fitfile import FitFile

FORMAT = "scatterlib-lobe-model"
FORMAT_VERSION = 1
MODELS = ("sg", "de")
# The model's coordinates per lobe model, and the fit file's parameter each comes from.
COORDS = {
    "sg": ("log_amp", "log_lambda", "theta_p"),
    "de": ("log_amp", "log_kappa", "gamma", "theta_p"),
}
KAPPA_EPS = 1e-2        # log_kappa = log(kappa + KAPPA_EPS): kappa = 0 stays finite
FILL_WIDTH = 1.0        # transport mfp: kernel width of the hole filling (step 3)
FILL_PRIOR = 0.05       # weight of the Delta = 0 pseudo-observation in the hole filling
FAR_WIDTH = 1.0         # transport mfp: decay of the deviation outside the nodes' box (step 5)
SOFTENING = 0.5        # transport mfp: the diffusion limit's source point softened (diffusion_limit)
MEAN_COSINE_MAX = 0.99  # the diffusion limit's |E|/phi is clipped here (a guard; the softened field stays below)
UNUSABLE = FL.NO_SIGNAL | FL.LSQ_FAILED | FL.AT_BOUND | FL.DEGENERATE
PACKAGED = "lobe_model.h5"  # the built model shipped in scatterlib/data/


class LobeModelError(ScatterlibError, ValueError):
    """Bad input to a lobe model (a medium outside its range, bad coordinates, a bad file)."""


# --------------------------------------------------------------------------- #
# the diffusion limit (step 2)
# --------------------------------------------------------------------------- #
def _sg_lambda_of_mean_cosine(r):
    """lambda with coth(lambda) - 1/lambda = r, 0 < r < 1: Banerjee et al.'s (2005) start
    r (3 - r^2) / (1 - r^2), then Newton steps."""
    r = np.asarray(r, float)
    lam = r * (3.0 - r * r) / (1.0 - r * r)
    for _ in range(4):
        big = lam > 1e-4
        safe = np.where(big, lam, 1.0)
        f = np.where(big, 1.0 / np.tanh(safe) - 1.0 / safe, lam / 3.0) - r
        fp = np.where(big, 1.0 / safe ** 2 - 1.0 / np.sinh(np.minimum(safe, 700.0)) ** 2, 1.0 / 3.0)
        lam = np.maximum(lam - f / fp, 1e-12)
    return lam


@functools.lru_cache(maxsize=1)
def _de_mean_cosine_table():
    kappa = np.geomspace(1e-6, 1e5, 4000)
    return kappa, M.de_mean_cosine(kappa, 0.0)


def _de_kappa_of_mean_cosine(r):
    """kappa of the gamma = 0 DE lobe exp(-kappa s) with mean cosine r (table inversion)."""
    kappa, mc = _de_mean_cosine_table()
    return np.exp(np.interp(np.asarray(r, float), mc, np.log(kappa)))


def _de_log_integral_gamma0(kappa):
    """log int L dOmega of the gamma = 0 DE lobe exp(-kappa s) of unit peak, in closed form:
    4 pi int_0^a s e^{-kappa s} ds = 4 pi a^2 f(kappa a), a = sqrt 2, f(x) = (1 - e^-x (1 + x)) / x^2
    (series 1/2 - x/3 + x^2/8 below x = 1e-3). The same as models.de_log_integral at gamma = 0
    (tested), without its quadrature (the far field is evaluated at every pixel of a render)."""
    x = np.asarray(kappa, float) * M.S_ANTIPODE
    small = x < 1e-3
    xs = np.where(small, 1.0, x)
    f = np.where(small, 0.5 - x / 3.0 + x * x / 8.0, -np.expm1(-xs) / xs ** 2 - np.exp(-xs) / xs)
    return math.log(8.0 * math.pi) + np.log(f)


def diffusion_limit(model: str, rho, z, g: float, albedo: float) -> dict[str, np.ndarray]:
    """The model's coordinates (COORDS) of the classical-diffusion lobe of the pencil beam at
    (rho, z) in mfp: the lobe of the diffusion fluence and mean cosine about E/|E| (module
    docstring, step 2); the amplitude in transport units (log of L / sigma_t'^2).

    The diffusion source is a point at depth 1/sigma_t', where phi and E diverge and the P1
    mean cosine exceeds 1; the limit is taken of the field softened within SOFTENING transport
    mfp of it (distance R -> sqrt(R^2 + eps^2), the field's direction kept), smooth
    everywhere and the same as diffusion far away (relative change eps^2 / 2 R^2)."""
    from scatterlib.theory.pencil import irradiance_ratio_pencil_diffusion, log_fluence_pencil_diffusion

    rho, z = np.broadcast_arrays(np.asarray(rho, float), np.asarray(z, float))
    sigma_tr = 1.0 - albedo * g
    # softened distance through the theory's own formulas: rho_s = sqrt(rho^2 + eps^2)
    rho_s = np.hypot(rho, SOFTENING / sigma_tr)
    log_phi = log_fluence_pencil_diffusion(rho_s, z, albedo, g)
    e_rho, e_z = irradiance_ratio_pencil_diffusion(rho_s, z, albedo, g)  # E / phi
    e_rho = e_rho * rho / rho_s  # the field's direction is that of (rho, z - z_s)
    r = np.clip(np.hypot(e_rho, e_z), 1e-9, MEAN_COSINE_MAX)
    theta_p = np.arctan2(e_rho, e_z)
    log_phi_t = log_phi - 2.0 * math.log(sigma_tr)
    if model == "sg":
        lam = _sg_lambda_of_mean_cosine(r)
        return {"log_amp": log_phi_t - M.sg_log_integral(0.0, lam), "log_lambda": np.log(lam),
                "theta_p": theta_p}
    kappa = _de_kappa_of_mean_cosine(r)
    return {"log_amp": log_phi_t - _de_log_integral_gamma0(kappa),
            "log_kappa": np.log(kappa + KAPPA_EPS), "gamma": np.zeros_like(kappa),
            "theta_p": theta_p}


def lobe_moments(model: str, p: dict):
    """(phi, E_rho, E_z) of a lobe with parameters ``p`` named as the fit files name them
    (:meth:`MediumLobes.parameters`): its sphere integral and first moment (mean cosine times
    phi along the axis p = (sin theta_p, 0, cos theta_p)). Broadcasts."""
    if model == "sg":
        phi = np.exp(M.sg_log_integral(p["log_mu"], p["lambda"]))
        mc = M.sg_mean_cosine(p["lambda"])
    else:
        phi = np.exp(M.de_log_integral(p["log_m"], p["kappa"], p["gamma"]))
        mc = M.de_mean_cosine(p["kappa"], p["gamma"])
    return phi, phi * mc * np.sin(p["theta_p"]), phi * mc * np.cos(p["theta_p"])


def _wrap(a):
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def _to_coords(model: str, ff: FitFile, sigma_tr: float) -> tuple[dict, dict, np.ndarray]:
    """The fit file's free-axis fits in the model's coordinates: values, errors, usable mask."""
    val, err = {}, {}
    status = ff.quantity(model, "free", "status").astype(np.int64)
    shift = -2.0 * math.log(sigma_tr)
    amp = "log_mu" if model == "sg" else "log_m"
    val["log_amp"] = ff.param(model, "free", amp) + shift
    err["log_amp"] = ff.param(model, "free", amp, "err")
    if model == "sg":
        val["log_lambda"] = ff.param(model, "free", "log_lambda")
        err["log_lambda"] = ff.param(model, "free", "log_lambda", "err")
    else:
        kappa = ff.param(model, "free", "kappa")
        val["log_kappa"] = np.log(kappa + KAPPA_EPS)
        err["log_kappa"] = ff.param(model, "free", "kappa", "err") / (kappa + KAPPA_EPS)
        val["gamma"] = ff.param(model, "free", "gamma")
        err["gamma"] = ff.param(model, "free", "gamma", "err")
    val["theta_p"] = ff.param(model, "free", "theta_p")
    err["theta_p"] = ff.param(model, "free", "theta_p", "err")
    usable = (ff.bin("fitted").astype(bool) & ((status & UNUSABLE) == 0))
    for c in COORDS[model]:
        usable &= np.isfinite(val[c]) & np.isfinite(err[c])
    return val, err, usable


def _fill_holes(delta, usable, rho_t, z_t):
    """Step 3: holes get the kernel mean of the usable deviations with a Delta = 0 prior."""
    out = delta.copy()
    if usable.all():
        return out
    R, Z = np.meshgrid(rho_t, z_t, indexing="ij")
    pr, pz = R[usable], Z[usable]
    for i, j in zip(*np.nonzero(~usable)):
        w = np.exp(-((pr - R[i, j]) ** 2 + (pz - Z[i, j]) ** 2) / (2.0 * FILL_WIDTH ** 2))
        out[i, j] = np.sum(w[:, None] * delta[usable], axis=0) / (FILL_PRIOR + w.sum())
    return out


# --------------------------------------------------------------------------- #
# one medium: the spatial interpolation (step 5)
# --------------------------------------------------------------------------- #
@dataclass
class MediumLobes:
    """The lobe model of one medium (g, albedo), one lobe model: parameters anywhere in space.

    Made by :meth:`LobeModel.at`; evaluation is vectorised numpy (no per-point Python)."""

    model: str
    g: float
    albedo: float
    rho_t: np.ndarray      # the nodes, transport mfp
    z_t: np.ndarray
    delta: np.ndarray      # (n_rho, n_z, P) deviations from the diffusion limit
    err: np.ndarray        # (n_rho, n_z, P) their standard errors

    def __post_init__(self):
        from scipy.interpolate import RectBivariateSpline

        self.sigma_tr = 1.0 - self.albedo * self.g
        self._splines = [RectBivariateSpline(self.rho_t, self.z_t, self.delta[..., k], kx=3, ky=3, s=0)
                         for k in range(self.delta.shape[-1])]

    @property
    def coords(self) -> tuple[str, ...]:
        return COORDS[self.model]

    def _box(self, rho_t, z_t):
        r0, r1, z0, z1 = self.rho_t[0], self.rho_t[-1], self.z_t[0], self.z_t[-1]
        rc, zc = np.clip(rho_t, r0, r1), np.clip(z_t, z0, z1)
        # distance outside the box; rho below the first node counts as inside (held there)
        d = np.hypot(np.maximum(rho_t - r1, 0.0), z_t - zc)
        return rc, zc, d

    def coordinates(self, rho, z, errors: bool = False) -> dict[str, np.ndarray]:
        """The model's coordinates (COORDS[model]) at (rho, z) in mfp (broadcast arrays):
        y = y_diffusion + Delta (module docstring). With ``errors``, also ``<name>_err``: the
        per-bin fits' standard errors, interpolated bilinearly (not reduced by the smoothing)."""
        rho, z = np.broadcast_arrays(np.asarray(rho, float), np.asarray(z, float))
        rho_t, z_t = rho * self.sigma_tr, z * self.sigma_tr
        rc, zc, d = self._box(rho_t, z_t)
        inside = d == 0.0
        # diffusion limit: at the held point inside the box, at the point itself outside it
        lim = diffusion_limit(self.model, np.where(inside, rc, rho_t) / self.sigma_tr,
                              np.where(inside, zc, z_t) / self.sigma_tr, self.g, self.albedo)
        decay = np.exp(-0.5 * (d / FAR_WIDTH) ** 2)
        out = {}
        for k, name in enumerate(self.coords):
            dev = self._splines[k].ev(rc.ravel(), zc.ravel()).reshape(rc.shape)
            out[name] = lim[name] + decay * dev
        # below the first node the axis tilts back to +-z as rho -> 0 (its radial component
        # scaled by rho'/rho'_0): on the beam axis the light is symmetric about it
        near = rho_t < self.rho_t[0]
        if np.any(near):
            tp = out["theta_p"]
            shrink = np.where(near, rho_t / self.rho_t[0], 1.0)
            out["theta_p"] = np.where(near, np.arctan2(np.sin(tp) * shrink, np.cos(tp)), tp)
        out["theta_p"] = _wrap(out["theta_p"])
        if errors:
            from scipy.interpolate import RegularGridInterpolator

            pts = np.stack([rc.ravel(), zc.ravel()], axis=-1)
            for k, name in enumerate(self.coords):
                rgi = RegularGridInterpolator((self.rho_t, self.z_t), self.err[..., k])
                out[name + "_err"] = decay * rgi(pts).reshape(rc.shape)
        return out

    def parameters(self, rho, z) -> dict[str, np.ndarray]:
        """The lobe's parameters at (rho, z) in mfp, as the fit files name them (SG: log_mu,
        lambda, theta_p; DE: log_m, kappa, gamma, theta_p), amplitude in mfp^-2 sr^-1."""
        c = self.coordinates(rho, z)
        log_amp = c["log_amp"] + 2.0 * math.log(self.sigma_tr)
        if self.model == "sg":
            return {"log_mu": log_amp, "lambda": np.exp(c["log_lambda"]), "theta_p": c["theta_p"]}
        return {"log_m": log_amp, "kappa": np.maximum(np.exp(c["log_kappa"]) - KAPPA_EPS, 0.0),
                "gamma": c["gamma"], "theta_p": c["theta_p"]}

    def log_radiance(self, rho, z, wr, wphi, wz):
        """log L of the multiply scattered light at (rho, z) travelling along the unit vector
        (wr, wphi, wz) of the local frame (rho-hat, phi-hat, z-hat)."""
        p = self.parameters(rho, z)
        sp, cp = np.sin(p["theta_p"]), np.cos(p["theta_p"])
        # t = 1 - p.w = |p - w|^2 / 2, without cancellation near the axis
        t = 0.5 * ((wr - sp) ** 2 + wphi ** 2 + (wz - cp) ** 2)
        if self.model == "sg":
            return M.sg_log(t, p["log_mu"], p["lambda"])
        return M.de_log(np.sqrt(t), p["log_m"], p["kappa"], p["gamma"])

    def fluence_irradiance(self, rho, z):
        """(phi, E_rho, E_z) of the multiply scattered light (:func:`lobe_moments`)."""
        return lobe_moments(self.model, self.parameters(rho, z))


# --------------------------------------------------------------------------- #
# the model of all media
# --------------------------------------------------------------------------- #
class LobeModel:
    """Lobe parameters of the multiply scattered light of a pencil beam across (rho, z, g, albedo).

    ``LobeModel.load()`` reads the model shipped with scatterlib, ``LobeModel.load(path)`` a
    file of ``scatterlib model build``; :meth:`build` makes one from fit files. The whole light
    of the model is ``radiance`` (the multiply scattered lobe) + the once-scattered light
    (:meth:`single_radiance`, a delta in azimuth, closed form) + the uncollided beam (a delta on
    the axis, e^-z).
    """

    def __init__(self, g, albedo, rho_t, z_t, delta: dict, err: dict, usable: dict, attrs: dict,
                 path: str = ""):
        self.g = np.asarray(g, float)
        self.albedo = np.asarray(albedo, float)
        self.rho_t = np.asarray(rho_t, float)
        self.z_t = np.asarray(z_t, float)
        self.delta, self.err, self.usable = delta, err, usable
        self.attrs = dict(attrs)
        self.path = path
        self._cache: dict = {}

    # -- building ---------------------------------------------------------
    @classmethod
    def build(cls, fit_files, attrs: dict | None = None, progress=None) -> LobeModel:
        """The model of the fits of a sweep (paths or FitFile objects), one per (g, albedo) of a
        full g x albedo grid, all on the same grid in transport mfp, each with the free-axis
        fits of both models.

        Raises:
            LobeModelError: missing or repeated points, grids that differ, missing fits.
        """
        files = [f if isinstance(f, FitFile) else FitFile.open(str(f)) for f in fit_files]
        if not files:
            raise LobeModelError("model build: no fit files")
        points = {}
        for ff in files:
            key = (float(ff.source("g")), float(ff.source("albedo")))
            if key in points:
                raise LobeModelError(f"model build: two fit files of g {key[0]}, albedo {key[1]}: "
                                     f"{points[key].path} and {ff.path}")
            for m in MODELS:
                if not ff.has(m, "free"):
                    raise LobeModelError(f"{ff.path}: no free-axis {m} fit (the model needs both lobe "
                                         "models fitted with the free axis)")
            if ff.light != "multiple":
                raise LobeModelError(f"{ff.path}: fitted to the {ff.light} light; the model "
                                     "needs fits of the multiply scattered light")
            points[key] = ff
        gs = np.array(sorted({k[0] for k in points}))
        albedos = np.array(sorted({k[1] for k in points}))
        missing = [(g, a) for g in gs for a in albedos if (g, a) not in points]
        if missing:
            raise LobeModelError("model build: the fits must cover a full g x albedo grid; missing "
                                 + ", ".join(f"(g {g}, albedo {a})" for g, a in missing[:5]))
        if len(gs) < 2 or len(albedos) < 2:
            raise LobeModelError("model build: needs at least two g and two albedo values")
        if np.any(albedos >= 1.0):
            raise LobeModelError("model build: albedo 1 is not supported (u = -log(1 - albedo))")
        ref = points[(gs[0], albedos[0])]
        st0 = 1.0 - gs[0] * albedos[0]
        rho_t, z_t = ref.rho * st0, ref.z * st0
        n_r, n_z = rho_t.size, z_t.size
        delta = {m: np.zeros((gs.size, albedos.size, n_r, n_z, len(COORDS[m]))) for m in MODELS}
        err = {m: np.zeros_like(delta[m]) for m in MODELS}
        usable = {m: np.zeros((gs.size, albedos.size, n_r, n_z), bool) for m in MODELS}
        R, Z = np.meshgrid(rho_t, z_t, indexing="ij")
        for i, g in enumerate(gs):
            for j, a in enumerate(albedos):
                ff = points[(g, a)]
                st = 1.0 - g * a
                if (ff.rho.shape != ref.rho.shape or ff.z.shape != ref.z.shape
                        or not np.allclose(ff.rho * st, rho_t, rtol=1e-6, atol=1e-9)
                        or not np.allclose(ff.z * st, z_t, rtol=1e-6, atol=1e-9)):
                    raise LobeModelError(f"{ff.path}: its bins are not those of the model's grid "
                                         "in transport mfp (rho x sigma_t', z x sigma_t')")
                for m in MODELS:
                    val, e, ok = _to_coords(m, ff, st)
                    lim = diffusion_limit(m, R / st, Z / st, g, a)
                    dev = np.stack([val[c] - lim[c] for c in COORDS[m]], axis=-1)
                    dev[..., -1] = _wrap(dev[..., -1])
                    dev = np.where(ok[..., None], dev, 0.0)
                    filled = _fill_holes(dev, ok, rho_t, z_t)
                    delta[m][i, j] = filled
                    ev = np.stack([e[c] for c in COORDS[m]], axis=-1)
                    # holes: no fit error; their deviation's size stands in for it
                    err[m][i, j] = np.where(ok[..., None], ev, np.abs(filled))
                    usable[m][i, j] = ok
                if progress:
                    progress(f"model build: g {g:g}, albedo {a:g}: usable bins "
                             + ", ".join(f"{m} {int(usable[m][i, j].sum())}/{n_r * n_z}" for m in MODELS))
        base = {
            "format": FORMAT, "format_version": FORMAT_VERSION,
            "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "photons": json.dumps({f"{g:g},{a:g}": int(points[(g, a)].source("photons"))
                                   for g in gs for a in albedos}),
            "seed": json.dumps(sorted({int(ff.source("seed")) for ff in files})),
            "fit_settings": json.dumps(ref.settings),
            "fit_files": json.dumps([ff.path for ff in files]),
        }
        from scatterlib import __version__

        base["software_version"] = __version__
        base.update(attrs or {})
        return cls(gs, albedos, rho_t, z_t, delta, err, usable, base)

    # -- the file ---------------------------------------------------------
    def save(self, path: str) -> None:
        """Write the model (atomically: :func:`scatterlib.io.atomic_h5`)."""
        from scatterlib.io import atomic_h5

        os.makedirs(os.path.dirname(os.path.abspath(str(path))), exist_ok=True)
        with atomic_h5(path) as f:
            for k, v in self.attrs.items():
                f.attrs[k] = v
            f.attrs["description"] = (
                "lobe parameters of the multiply scattered light of a unit-power pencil beam "
                "in an infinite Henyey-Greenstein medium, as deviations from the classical "
                "diffusion limit on nodes in transport mfp (rho', z') per (g, albedo); "
                "read with scatterlib.lobes.LobeModel.load (docs/lobe-model.md)")
            for name, arr in (("g", self.g), ("albedo", self.albedo), ("rho_t", self.rho_t),
                              ("z_t", self.z_t)):
                f.create_dataset(name, data=arr)
            for m in MODELS:
                grp = f.create_group(m)
                grp.attrs["coords"] = json.dumps(COORDS[m])
                opts = {"compression": "gzip", "shuffle": True}
                grp.create_dataset("delta", data=self.delta[m], **opts)
                grp.create_dataset("err", data=self.err[m], **opts)
                grp.create_dataset("usable", data=self.usable[m].astype(np.uint8), **opts)

    @classmethod
    def load(cls, path: str | None = None) -> LobeModel:
        """The model in ``path``, or without a path the one shipped with scatterlib.

        Raises:
            LobeModelError: the file cannot be read or is not a lobe model.
        """
        import h5py

        if path is None:
            ref = resources.files("scatterlib") / "data" / PACKAGED
            with resources.as_file(ref) as p:
                if not Path(p).exists():
                    raise LobeModelError("this scatterlib has no packaged lobe model "
                                         f"(scatterlib/data/{PACKAGED}); build one with the "
                                         "workflow's config/model.yaml (docs/lobe-model.md)")
                return cls.load(str(p))
        try:
            with h5py.File(path, "r") as f:
                attrs = dict(f.attrs)
                if attrs.get("format") != FORMAT:
                    raise LobeModelError(f"{path}: not a scatterlib lobe model file")
                if int(attrs.get("format_version", 0)) != FORMAT_VERSION:
                    raise LobeModelError(f"{path}: lobe model format version "
                                         f"{attrs.get('format_version')}, this scatterlib reads "
                                         f"{FORMAT_VERSION}")
                coords = [f[n][()] for n in ("g", "albedo", "rho_t", "z_t")]
                delta = {m: f[m]["delta"][()] for m in MODELS}
                err = {m: f[m]["err"][()] for m in MODELS}
                usable = {m: f[m]["usable"][()].astype(bool) for m in MODELS}
        except (OSError, KeyError) as exc:
            raise LobeModelError(f"cannot read lobe model {path}: {exc}") from None
        return cls(*coords, delta, err, usable, attrs, path=str(path))

    # -- evaluation -------------------------------------------------------
    def check_medium(self, g: float, albedo: float) -> None:
        """Raise LobeModelError for a (g, albedo) outside the model's sweep."""
        g, albedo = float(g), float(albedo)
        if not (self.g[0] <= g <= self.g[-1]) or not (self.albedo[0] <= albedo <= self.albedo[-1]):
            raise LobeModelError(
                f"g {g:g}, albedo {albedo:g} is outside the lobe model's range: g in "
                f"[{self.g[0]:g}, {self.g[-1]:g}], albedo in [{self.albedo[0]:g}, "
                f"{self.albedo[-1]:g}] (the model does not extrapolate in the medium)")

    def at(self, g: float, albedo: float, lobe: str = "sg") -> MediumLobes:
        """The model of one medium and lobe model (cached)."""
        from scipy.interpolate import PchipInterpolator

        if lobe not in MODELS:
            raise LobeModelError(f"unknown lobe model {lobe!r}; known: {', '.join(MODELS)}")
        self.check_medium(g, albedo)
        key = (float(g), float(albedo), lobe)
        if key not in self._cache:
            u_nodes = -np.log1p(-self.albedo)
            u = -math.log1p(-float(albedo))
            out = []
            for arr in (self.delta[lobe], self.err[lobe]):
                along_g = PchipInterpolator(self.g, arr, axis=0)(float(g))
                out.append(PchipInterpolator(u_nodes, along_g, axis=0)(u))
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = MediumLobes(lobe, float(g), float(albedo), self.rho_t, self.z_t,
                                           out[0], np.maximum(out[1], 0.0))
        return self._cache[key]

    def _each_medium(self, g, albedo, fn, *arrays):
        """fn(MediumLobes args...) over the (g, albedo) pairs of broadcast arrays."""
        g, albedo, *arrays = np.broadcast_arrays(np.asarray(g, float), np.asarray(albedo, float),
                                                 *(np.asarray(a, float) for a in arrays))
        pairs = np.unique(np.stack([g.ravel(), albedo.ravel()], axis=-1), axis=0)
        results = None
        for gv, av in pairs:
            sel = (g == gv) & (albedo == av)
            vals = fn(gv, av, *(a[sel] for a in arrays))
            vals = vals if isinstance(vals, tuple) else (vals,)
            if results is None:
                results = tuple(np.empty(g.shape) for _ in vals)
            for r, v in zip(results, vals):
                r[sel] = v
        return results if len(results) > 1 else results[0]

    @staticmethod
    def _check_rz(rho, z):
        rho, z = np.asarray(rho, float), np.asarray(z, float)
        if not (np.all(np.isfinite(rho)) and np.all(np.isfinite(z))):
            raise LobeModelError("rho and z must be finite")
        if np.any(rho < 0):
            raise LobeModelError("rho must be >= 0")

    def radiance(self, rho, z, theta, phi, g, albedo, lobe: str = "sg"):
        """Radiance of the multiply scattered light [mfp^-2 sr^-1], unit-power pencil beam along
        +z at the origin, at (rho, z) in mfp, travelling along (theta from +z, phi from the local
        radial direction). All arguments broadcast.

        Raises:
            LobeModelError: (g, albedo) outside the model, rho < 0, non-finite input.
        """
        self._check_rz(rho, z)

        def one(gv, av, r, zz, th, ph):
            st = np.sin(th)
            med = self.at(gv, av, lobe)
            return np.exp(med.log_radiance(r, zz, st * np.cos(ph), st * np.sin(ph), np.cos(th)))

        if np.ndim(g) == 0 and np.ndim(albedo) == 0:
            # one medium: the parameters on the shape of (rho, z) only, then the directions
            return one(float(g), float(albedo), np.asarray(rho, float), np.asarray(z, float),
                       np.asarray(theta, float), np.asarray(phi, float))
        return self._each_medium(g, albedo, one, rho, z, theta, phi)

    def fluence(self, rho, z, g, albedo, lobe: str = "sg", single: bool = True):
        """Fluence [mfp^-2]: the lobe's (multiply scattered) plus, with ``single``, the
        once-scattered light's in closed form (+inf on the axis, rho = 0, where it diverges as
        1/rho); the uncollided beam is a delta on the axis and not included."""
        return self._moments(rho, z, g, albedo, lobe, single)[0]

    def irradiance(self, rho, z, g, albedo, lobe: str = "sg", single: bool = True):
        """(E_rho, E_z) [mfp^-2] of the same light as :meth:`fluence`."""
        _, e_rho, e_z = self._moments(rho, z, g, albedo, lobe, single)
        return e_rho, e_z

    def _moments(self, rho, z, g, albedo, lobe, single):
        from scatterlib.theory.single import fluence_single_pencil, irradiance_single_pencil

        self._check_rz(rho, z)

        def one(gv, av, r, zz):
            phi, e_rho, e_z = self.at(gv, av, lobe).fluence_irradiance(r, zz)
            if single:
                phi = phi + fluence_single_pencil(r, zz, av, gv)
                s_rho, s_z = irradiance_single_pencil(r, zz, av, gv)
                e_rho, e_z = e_rho + s_rho, e_z + s_z
            return phi, e_rho, e_z

        return self._each_medium(g, albedo, one, rho, z)

    @staticmethod
    def single_radiance(rho, z, theta, g, albedo):
        """The once-scattered light, Lambda(rho, z, theta) delta(phi) [mfp^-2 sr^-1 rad]: the
        coefficient of the azimuthal delta (closed form, scatterlib.theory.single)."""
        from scatterlib.theory.single import radiance_single_pencil

        return radiance_single_pencil(rho, z, theta, float(albedo), float(g))

    def describe(self) -> str:
        n = self.g.size * self.albedo.size
        used = {m: float(self.usable[m].mean()) for m in MODELS}
        return (f"lobe model {self.path or '(in memory)'}: {n} media, g {self.g.tolist()}, albedo "
                f"{self.albedo.tolist()}; {self.rho_t.size} x {self.z_t.size} nodes, rho' "
                f"{self.rho_t[0]:g}..{self.rho_t[-1]:g}, z' {self.z_t[0]:g}..{self.z_t[-1]:g} "
                f"transport mfp; usable fits SG {used['sg']:.0%}, DE {used['de']:.0%}; built "
                f"{self.attrs.get('created_utc', '?')} by scatterlib "
                f"{self.attrs.get('software_version', '?')}")
