"""Once-scattered light in an infinite medium: pencil beam and isotropic point source.

Units: sigma_t = 1 (lengths in mfp), unit source power, fluence in mfp^-2,
radiance in mfp^-2 sr^-1.  "Once scattered" is the light that has scattered
exactly once: the flights after the first scattering, up to the second
collision.  Derivations, singularities and the quadratures are in
``docs/single-scattering.md``; the formulas in short:

Pencil beam from the origin along +z.  Light scattered once at (0, 0, z'),
z' >= 0, reaches x = (rho, z) in the meridional plane (local azimuth phi = 0)
with polar angle psi, cot psi = (z - z')/rho; its path z' + R equals
z + rho tan(psi/2), so

    phi_1(rho, z) = (a/rho) e^{-z} int_{psi0}^{pi} p(cos psi) e^{-rho tan(psi/2)} dpsi,
    cot psi0 = z/rho,
    L_1(rho, z; theta, phi) = Lambda(rho, z, theta) delta(phi),
    Lambda = (a/(rho sin theta)) p(cos theta) e^{-z - rho tan(theta/2)}  (theta > psi0).

Bin averages over (rho, z) cells are reduced to one integral over psi: the
integrals over rho and z are done in closed form (2 pi rho phi_1 is bounded,
so the axis and the source are harmless there).

Isotropic point source, as a superposition of pencil beams:

    phi_1(r) = (a/r) int_0^pi dpsi p(cos psi) int_0^{psi/2} e^{-r cos(gamma)/cos(psi/2)} dgamma,
    E_r,1(r) = (a/r) int_0^pi dpsi p(cos psi) cos(psi/2) int_0^{psi/2} cos(gamma) e^{...} dgamma,

with the integral over r of a shell in closed form for the shell averages.

All quadratures are composite Gauss-Legendre with panels graded
geometrically toward the ends where the integrands have their boundary layers
(the Henyey-Greenstein peak, e^{-rho tan(psi/2)} near psi = pi) and split at
the directions of the cell corners, where the integrands have kinks.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial.legendre import leggauss
from numba import njit, prange
from scipy.special import exprel, expn, gammainc

from scatterlib.phase import hg_pdf
from scatterlib.theory._params import TheoryParameterError, check_albedo_g

__all__ = [
    "fluence_single_pencil",
    "irradiance_single_pencil",
    "radiance_single_pencil",
    "inscatter_single_pencil",
    "fluence_single_pencil_bins",
    "irradiance_single_pencil_bins",
    "fluence_single_pencil_theta_bins",
    "radiance_single_pencil_bins",
    "azimuth_delta_shares",
    "fluence_single_point",
    "irradiance_single_point",
    "fluence_single_point_bins",
    "irradiance_single_point_bins",
    "scattering_order_probability",
    "mean_scatterings",
]

#: Gauss-Legendre nodes per panel (bin averages and point values).
N_NODES = 16
#: Gauss-Legendre nodes per panel of the point source's double integral (1e-11 relative).
N_NODES_POINT = 12
#: Geometric grading ratio of the panels toward a boundary layer.
_RATIO = 0.25
#: Panels graded toward each end of [0, pi] in the bin averages: down to
#: (pi/2) 4^-_DEPTH_BINS ~ 1e-12, far below the HG peak width (1 - |g|) >= 1e-3
#: supported here to full accuracy (docs/single-scattering.md has the convergence).
_DEPTH_BINS = 20
#: Uniform panels of [0, pi] under the graded ones (the exponentials e^{-rho/sin psi}
#: of cells far from the source vary on a scale ~ 1/rho).
_N_UNIFORM = 16
#: Panels graded toward each end of the psi interval of a point value (relative 4^-24 ~ 4e-15).
_DEPTH_POINT = 24
#: Panels graded toward nu = 0 in the point-source inner integral (relative 4^-24).
_DEPTH_INNER = 24
#: Cells (or points) per vectorised chunk: bounds the memory to ~100 MB.
_CHUNK_NODES = 2_000_000


# --------------------------------------------------------------------------- #
# input checks
# --------------------------------------------------------------------------- #
def _params(albedo, g):
    # albedo = 1 is fine for once-scattered light (nothing diverges)
    return check_albedo_g(albedo, g, allow_albedo_one=True)


def _finite(x, name):
    x = np.asarray(x, dtype=float)
    if np.any(~np.isfinite(x)):
        raise TheoryParameterError(f"{name} must be finite")
    return x


def _rho(rho):
    rho = _finite(rho, "rho")
    if np.any(rho < 0):
        raise TheoryParameterError("rho must be >= 0")
    return rho


def _edges(e, name, lo=None, hi=None):
    e = np.asarray(e, dtype=float)
    if e.ndim != 1 or e.size < 2 or np.any(~np.isfinite(e)) or np.any(np.diff(e) <= 0):
        raise TheoryParameterError(f"{name} edges must be finite and increasing, at least two")
    if lo is not None and e[0] < lo or hi is not None and e[-1] > hi:
        raise TheoryParameterError(f"{name} edges must lie in [{lo}, {hi}]")
    return e


# --------------------------------------------------------------------------- #
# quadrature helpers
# --------------------------------------------------------------------------- #
def _graded_unit(depth: int) -> tuple[np.ndarray, np.ndarray]:
    """Break points in [0, 1] graded geometrically toward 0 (low) and toward 1 (high)."""
    q = _RATIO ** np.arange(1, depth + 1)
    return 0.5 * q, 1.0 - 0.5 * q


def _panels(breaks: np.ndarray, n: int):
    """Composite Gauss-Legendre on sorted break points (..., m): nodes, weights (..., m-1, n)."""
    x, w = leggauss(n)
    a = breaks[..., :-1, None]
    h = 0.5 * (breaks[..., 1:, None] - a)
    return a + h * (x + 1.0), h * w


def _chunks(n_items: int, nodes_per_item: int):
    step = max(1, _CHUNK_NODES // max(1, nodes_per_item))
    for s in range(0, n_items, step):
        yield slice(s, min(n_items, s + step))


# --------------------------------------------------------------------------- #
# pencil beam: point values
# --------------------------------------------------------------------------- #
#: Weights of the psi integrand as functions of eps = pi - psi (sin psi = sin eps, cos psi = -cos eps).
_EPS_WEIGHTS = {"one": lambda eps: 1.0, "sin": np.sin, "cos": lambda eps: -np.cos(eps)}


def _pencil_psi_integral(rho, z, albedo, g, weights, n):
    """(a e^{-z}/rho) int_{psi0}^{pi} p(cos psi) e^{-rho tan(psi/2)} w(psi) dpsi for rho > 0, per weight.

    Integrated over eps = pi - psi in (0, pi - psi0): the nodes never reach psi = pi
    and tan(psi/2) = 1/tan(eps/2) keeps its precision where the boundary layer
    e^{-2 rho/eps} sits (eps ~ rho).
    """
    length = np.arctan2(rho, -z)  # pi - psi0, cot psi0 = z/rho; exact also when psi0 is close to pi
    lo_u, hi_u = _graded_unit(_DEPTH_POINT)
    unit = np.sort(np.concatenate([np.linspace(0.0, 1.0, _N_UNIFORM + 1), lo_u, hi_u]))
    out = [np.empty(rho.shape) for _ in weights]
    for sl in _chunks(rho.size, unit.size * n):
        eps, w = _panels(length[sl, None] * unit[None, :], n)
        r = rho[sl, None, None]
        base = hg_pdf(-np.cos(eps), g) * np.exp(-r / np.tan(0.5 * eps)) * w
        for o, name in zip(out, weights):
            o[sl] = np.sum(base * _EPS_WEIGHTS[name](eps), axis=(1, 2))
    return [albedo * np.exp(-z) * o / rho for o in out]


def _pencil_point(rho, z, albedo, g, weights, n):
    albedo, g = _params(albedo, g)
    rho = _rho(rho)
    z = _finite(z, "z")
    rho, z = np.broadcast_arrays(rho, z)
    shape = rho.shape
    rho = rho.ravel()
    z = z.ravel()
    res = [np.empty(rho.size) for _ in weights]
    off = rho > 0
    if np.any(off):
        for out, val in zip(res, _pencil_psi_integral(rho[off], z[off], albedo, g, weights, n)):
            out[off] = val
    on = ~off
    if np.any(on):  # on the axis: the limits rho -> 0 (docs/single-scattering.md)
        zz = z[on]
        behind = zz < 0
        # behind the source all the light arrives along -z and the limit is finite:
        # phi_1(0, z < 0) = a p(-1) e^{|z|} E_2(2|z|)/|z|; on the beam line (z >= 0) it is +inf
        with np.errstate(divide="ignore", invalid="ignore"):
            lim = albedo * float(hg_pdf(-1.0, g)) * np.exp(-zz) * expn(2, -2.0 * zz) / (-zz)
        phi_on = np.where(behind, lim, np.inf)
        on_values = {"one": phi_on, "sin": np.where(behind, 0.0, np.inf),
                     "cos": np.where(behind, -phi_on, -np.inf if g < 0 else np.inf)}
        for out, name in zip(res, weights):
            out[on] = on_values[name]
    if albedo == 0.0:  # no scattering: no once-scattered light, also on the axis
        res = [np.zeros_like(v) for v in res]
    return [v.reshape(shape) for v in res]


def fluence_single_pencil(rho, z, albedo: float, g: float, n: int = N_NODES):
    """Once-scattered fluence phi_1(rho, z) of the unit pencil beam [mfp^-2].

    Args:
        rho, z: positions (broadcast together); rho >= 0, any finite z.
        albedo: single-scattering albedo in [0, 1].
        g: Henyey-Greenstein anisotropy, |g| < 1.
        n: Gauss-Legendre nodes per panel.

    Returns:
        phi_1, the shape of the broadcast inputs.  On the beam line (rho = 0,
        z >= 0) it is +inf (phi_1 ~ a e^{-z} C/rho there, C = int_0^pi p dpsi);
        at rho = 0, z < 0 it is the finite limit a p(-1) e^{|z|} E_2(2|z|)/|z|.

    Raises:
        TheoryParameterError: albedo or g out of range, rho < 0, non-finite input.
    """
    return _pencil_point(rho, z, albedo, g, ["one"], n)[0]


def irradiance_single_pencil(rho, z, albedo: float, g: float, n: int = N_NODES):
    """Once-scattered vector irradiance (E_rho, E_z) of the unit pencil beam [mfp^-2].

    E_rho, E_z are phi_1's integrand weighted by sin psi and cos psi.  On the
    beam line (rho = 0, z >= 0) E_rho = +inf and E_z = +inf for g >= 0, -inf
    for g < 0 (E_z diverges like 1/rho with the sign of g, logarithmically at
    g = 0); at rho = 0, z < 0: E_rho = 0, E_z = -phi_1.  Raises as
    :func:`fluence_single_pencil`.
    """
    e_rho, e_z = _pencil_point(rho, z, albedo, g, ["sin", "cos"], n)
    return e_rho, e_z


def radiance_single_pencil(rho, z, theta, albedo: float, g: float):
    """Once-scattered radiance of the pencil beam: L_1 = Lambda(rho, z, theta) delta(phi).

    The light travels in the meridional plane, local azimuth phi = 0 exactly;
    Lambda is the coefficient of delta(phi) [mfp^-2 sr^-1 rad], so that
    int_0^pi Lambda sin(theta) dtheta = phi_1(rho, z):

        Lambda = (a/(rho sin theta)) p(cos theta) e^{-z - rho tan(theta/2)}  for theta > psi0,
        cot psi0 = z/rho, and 0 for theta < psi0 (no scatterer at z' < 0).

    Args:
        rho, z, theta: broadcast together; rho > 0, theta in [0, pi].

    Raises:
        TheoryParameterError: bad albedo/g, rho <= 0 (the radiance is a line
        delta on the axis), theta outside [0, pi].
    """
    albedo, g = _params(albedo, g)
    rho = _rho(rho)
    if np.any(rho == 0):
        raise TheoryParameterError("radiance_single_pencil needs rho > 0 (a delta on the beam axis)")
    z = _finite(z, "z")
    theta = _finite(theta, "theta")
    if np.any((theta < 0) | (theta > math.pi)):
        raise TheoryParameterError("theta must be in [0, pi]")
    rho, z, theta = np.broadcast_arrays(rho, z, theta)
    psi0 = np.arctan2(rho, z)
    s = np.sin(theta)
    inside = (theta > psi0) & (s > 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        val = albedo * hg_pdf(np.cos(theta), g) * np.exp(-z - rho * s / (1.0 + np.cos(theta))) / (rho * s)
    return np.where(inside, val, 0.0)


# --------------------------------------------------------------------------- #
# pencil beam: in-scattering of the once-scattered light (the source of order 2)
# --------------------------------------------------------------------------- #
#: Panels of the in-scattering integral (render grade: relative error below 1e-4, tested):
#: uniform ones, and panels graded (ratio _RATIO) toward both ends and toward both sides of the
#: phase function's peak.
_INSCATTER_UNIFORM = 4
_INSCATTER_DEPTH = 5
_INSCATTER_NODES = 5
#: mfp: positions nearer the beam line are moved out to this distance (phi_1 ~ 1/rho there).
INSCATTER_RHO_MIN = 1e-6


@njit(parallel=True, cache=True)
def _inscatter_single_kernel(rho, z, wr, wz, g, xg, wg, n_uniform, depth, ratio, out):
    nb = n_uniform + 1 + 4 * depth + 1
    for i in prange(rho.size):
        r = max(rho[i], INSCATTER_RHO_MIN)
        length = math.atan2(r, -z[i])           # eps runs over (0, pi - psi0)
        # the phase function's peak: omega' = (sin eps, -cos eps) along (wr, wz)
        u_peak = math.atan2(wr[i], -wz[i]) / length
        breaks = np.empty(nb)
        k = 0
        for j in range(n_uniform + 1):
            breaks[k] = j / n_uniform
            k += 1
        q = 0.5
        for _ in range(depth):
            q *= ratio
            breaks[k] = q
            breaks[k + 1] = 1.0 - q
            breaks[k + 2] = min(max(u_peak - q, 0.0), 1.0)
            breaks[k + 3] = min(max(u_peak + q, 0.0), 1.0)
            k += 4
        breaks[k] = min(max(u_peak, 0.0), 1.0)
        breaks.sort()
        acc = 0.0
        for j in range(nb - 1):
            h = 0.5 * (breaks[j + 1] - breaks[j]) * length
            if h <= 0.0:
                continue
            a = breaks[j] * length
            for m in range(xg.size):
                eps = a + h * (xg[m] + 1.0)
                se, ce = math.sin(eps), math.cos(eps)
                # e^{-rho / tan(eps/2)}, tan(eps/2) = sin eps / (1 + cos eps)
                acc += (wg[m] * h * hg_pdf(-ce, g) * hg_pdf(wr[i] * se - wz[i] * ce, g)
                        * math.exp(-r * (1.0 + ce) / se))
        out[i] = acc * math.exp(-z[i]) / r


def inscatter_single_pencil(rho, z, wr, wz, albedo: float, g: float):
    """(p * L_1)(x, omega) = int p(omega' . omega) L_1(x, omega') d omega' [mfp^-2 sr^-1]: the
    once-scattered light of the unit pencil beam, weighted by the phase function into the
    direction omega; times the albedo, the source of the twice-scattered light.

    With L_1 = Lambda delta(phi) (:func:`radiance_single_pencil`), in eps = pi - theta:

        (p * L_1) = (a/rho) e^{-z} int_0^{pi - psi0} p(-cos eps) p(wr sin eps - wz cos eps)
                    e^{-rho / tan(eps/2)} d eps,

    integrated by composite Gauss-Legendre (a numba kernel, render grade: below 1e-4 relative)
    on panels graded toward both ends and toward the peak of p(omega' . omega). Integrated
    over omega it is phi_1 (the phase function is normalised), its first moment g E_1 (tested).

    Args:
        rho, z: position (mfp), broadcast with the direction; rho >= 0 (points nearer the beam
            line than INSCATTER_RHO_MIN are moved out to it: phi_1 ~ 1/rho there).
        wr, wz: the direction's components along rho-hat and z-hat (local frame; its
            azimuthal component does not enter except through |omega| = 1).
        albedo, g: the medium.

    Returns:
        ndarray of the broadcast shape.

    Raises:
        TheoryParameterError: albedo / g out of range, rho < 0, non-finite input.
    """
    albedo, g = _params(albedo, g)
    rho = _rho(rho)
    z, wr, wz = (_finite(v, n) for v, n in ((z, "z"), (wr, "wr"), (wz, "wz")))
    rho, z, wr, wz = np.broadcast_arrays(rho, z, wr, wz)
    out = np.empty(rho.size)
    xg, wg = leggauss(_INSCATTER_NODES)
    _inscatter_single_kernel(np.ascontiguousarray(rho).ravel(), np.ascontiguousarray(z).ravel(),
                             np.ascontiguousarray(wr).ravel(), np.ascontiguousarray(wz).ravel(),
                             g, xg, wg, _INSCATTER_UNIFORM, _INSCATTER_DEPTH, _RATIO, out)
    return albedo * out.reshape(rho.shape)


# --------------------------------------------------------------------------- #
# pencil beam: bin averages
# --------------------------------------------------------------------------- #
def _exp_segment(k, lo, hi, shift):
    """int_lo^hi e^{-shift - k rho} d rho for k >= 0 (0 where hi <= lo), cancellation-free."""
    length = hi - lo
    arg = np.where(length > 0, shift + k * lo, np.inf)
    return np.exp(-arg) * np.maximum(length, 0.0) * exprel(-k * np.maximum(length, 0.0))


def _pencil_cell_kernel(psi, r0, r1, z0, z1):
    """G(psi) = int_{r0}^{r1} drho int_{z0}^{z1} dz e^{-z - rho tan(psi/2)} [z - rho cot psi >= 0].

    The bin integral of 2 pi rho phi_1 is 2 pi a int_0^pi p(cos psi) G(psi) dpsi.
    The z integral gives e^{-max(z0, rho c)} - e^{-z1} where rho c < z1 (c = cot psi);
    the rho integral is then a sum of exponentials over the rho intervals
    S_j = {rho c < z_j}: every exponent below is a path length >= 0.
    """
    s = np.sin(psi)
    co = np.cos(psi)
    t = np.tan(0.5 * psi)  # finite: nodes are < pi
    kb = 1.0 / s  # tan(psi/2) + cot(psi)
    pos = co > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        x0 = np.clip(z0 * s / co, r0, r1)  # rho where rho cot psi = z0
        x1 = np.clip(z1 * s / co, r0, r1)
    a_lo = np.where(pos, r0, x0)
    a_hi = np.where(pos, x0, r1)
    b_lo = np.where(pos, x0, x1)
    b_hi = np.where(pos, x1, x0)
    part_a = -np.expm1(-(z1 - z0)) * _exp_segment(t, a_lo, a_hi, z0)
    part_b = _exp_segment(kb, b_lo, b_hi, 0.0) - _exp_segment(t, b_lo, b_hi, z1)
    return part_a + part_b


def _pencil_bin_integrals(rho_edges, z_edges, albedo, g, n, theta_edges=None, weights=("one",)):
    """(1/V) int_cell 2 pi rho drho dz int dpsi a p G(psi) w(psi), per weight.

    Returns a list of arrays (n_rho, n_z), or (n_rho, n_z, n_theta) with theta_edges:
    then the psi integral is split over the theta bins.
    """
    albedo, g = _params(albedo, g)
    re = _edges(rho_edges, "rho", lo=0.0)
    ze = _edges(z_edges, "z")
    r0, z0 = np.meshgrid(re[:-1], ze[:-1], indexing="ij")
    r1, z1 = np.meshgrid(re[1:], ze[1:], indexing="ij")
    r0, r1, z0, z1 = (a.ravel()[:, None] for a in (r0, r1, z0, z1))
    n_cell = r0.shape[0]
    lo_u, hi_u = _graded_unit(_DEPTH_BINS)
    fixed = np.concatenate([np.linspace(0.0, math.pi, _N_UNIFORM + 1), math.pi * lo_u, math.pi * hi_u])
    if theta_edges is not None:
        te = _edges(theta_edges, "theta", lo=0.0, hi=math.pi)
        fixed = np.concatenate([fixed, te])
        n_bins = te.size - 1
    # the directions of the four cell corners seen from the origin: kinks of G
    corners = np.concatenate([np.arctan2(r, z) for r in (r0, r1) for z in (z0, z1)], axis=1)
    n_brk = fixed.size + 4
    wfun = {"one": lambda p: 1.0, "sin": np.sin, "cos": np.cos}
    out = [np.empty((n_cell,) if theta_edges is None else (n_cell, n_bins)) for _ in weights]
    for sl in _chunks(n_cell, n_brk * n):
        m = sl.stop - sl.start
        brk = np.sort(np.concatenate([np.broadcast_to(fixed, (m, fixed.size)), corners[sl]], axis=1), axis=1)
        psi, w = _panels(brk, n)  # (m, panels, n)
        psi = np.where(w > 0, psi, 0.5 * math.pi)  # zero-width panels (repeated breaks): harmless node
        rr0, rr1, zz0, zz1 = (a[sl][:, :, None] for a in (r0, r1, z0, z1))
        base = hg_pdf(np.cos(psi), g) * _pencil_cell_kernel(psi, rr0, rr1, zz0, zz1) * w
        for o, name in zip(out, weights):
            panel_sum = np.sum(base * wfun[name](psi), axis=2)  # (m, panels)
            if theta_edges is None:
                o[sl] = np.sum(panel_sum, axis=1)
            else:
                mid = 0.5 * (brk[:, :-1] + brk[:, 1:])
                idx = np.clip(np.searchsorted(te, mid, side="right") - 1, 0, n_bins - 1)
                inside = (mid >= te[0]) & (mid <= te[-1])
                flat = (np.arange(m)[:, None] * n_bins + idx)[inside]
                o[sl] = np.bincount(flat, weights=panel_sum[inside], minlength=m * n_bins).reshape(m, n_bins)
    vol = math.pi * (r1**2 - r0**2) * (z1 - z0)  # (n_cell, 1)
    if theta_edges is None:
        vol = vol[:, 0]
    shape = (re.size - 1, ze.size - 1) + (() if theta_edges is None else (n_bins,))
    return [(2.0 * math.pi * albedo * o / vol).reshape(shape) for o in out]


def fluence_single_pencil_bins(rho_edges, z_edges, albedo: float, g: float, n: int = N_NODES):
    """Cell averages (1/V) int phi_1 dV of the once-scattered pencil fluence, shape (n_rho, n_z) [mfp^-2].

    Exact to ~1e-12 relative in every cell, including the cells on the axis and
    at the source where phi_1 is singular (the rho and z integrals are done in
    closed form, leaving one integral over the scattering angle).

    Args:
        rho_edges: increasing, >= 0 (any spacing). z_edges: increasing, any sign.
    """
    return _pencil_bin_integrals(rho_edges, z_edges, albedo, g, n)[0]


def irradiance_single_pencil_bins(rho_edges, z_edges, albedo: float, g: float, n: int = N_NODES):
    """Cell averages (E_rho, E_z) of the once-scattered vector irradiance, each (n_rho, n_z) [mfp^-2]."""
    e_rho, e_z = _pencil_bin_integrals(rho_edges, z_edges, albedo, g, n, weights=("sin", "cos"))
    return e_rho, e_z


def fluence_single_pencil_theta_bins(rho_edges, z_edges, theta_edges, albedo: float, g: float,
                                     n: int = N_NODES):
    """The once-scattered fluence carried by each polar-angle band, shape (n_rho, n_z, n_theta) [mfp^-2].

    Element [i, j, k] = (1/V_ij) int_cell dV int_{theta_k < theta < theta_k+1} L_1 dOmega
    (all azimuths).  This is what a radiance tally gives as
    sum over phi of (radiance bin value x bin solid angle); summed over theta it is
    :func:`fluence_single_pencil_bins` (when the theta edges cover [0, pi]).
    """
    return _pencil_bin_integrals(rho_edges, z_edges, albedo, g, n, theta_edges=theta_edges)[0]


def azimuth_delta_shares(phi_edges, on_edge: str = "split") -> np.ndarray:
    """Share of a delta at azimuth phi = 0 (mod 2 pi) held by each azimuth bin, shape (n_phi,).

    Args:
        phi_edges: increasing, spanning at most 2 pi (e.g. [-dphi/2, ..., 2 pi - dphi/2]
            for bins centred on 0, or the legacy [0, ..., 2 pi]).
        on_edge: when phi = 0 falls on an edge (the legacy grid, or an even number of
            bins centred on pi): "split" gives half to each side (the limit of a
            symmetric smearing), "above" all to the bin starting at 0 (legacy: the first
            bin), "below" all to the bin ending at 0 (legacy: the last bin).  The
            Monte-Carlo tally splits such a ridge by the sign of a rounding error,
            so compare the sum of the two bins there.

    Returns:
        Shares summing to 1, or all zero when no bin contains phi = 0.
    """
    e = _edges(phi_edges, "phi")
    two_pi = 2.0 * math.pi
    span = e[-1] - e[0]
    tol = 1e-12 * two_pi
    if span > two_pi + tol:
        raise TheoryParameterError("phi edges must span at most 2 pi")
    if on_edge not in ("split", "above", "below"):
        raise TheoryParameterError(f"on_edge must be 'split', 'above' or 'below', got {on_edge!r}")
    full = abs(span - two_pi) <= tol
    nb = e.size - 1
    t = e[0] + (-e[0]) % two_pi  # the representative of phi = 0 in [e0, e0 + 2 pi)
    if abs(t - e[0] - two_pi) <= tol:
        t = e[0]
    out = np.zeros(nb)
    hit = np.flatnonzero(np.abs(e - t) <= tol)
    if hit.size:  # on an edge: the bins below and above it (wrapping on a full circle)
        i = int(hit[0])
        above = i if i < nb else (0 if full else None)
        below = i - 1 if i > 0 else (nb - 1 if full else None)
        if on_edge == "split":
            for b in (above, below):
                if b is not None:
                    out[b] += 0.5
        else:
            b = above if on_edge == "above" else below
            if b is not None:
                out[b] = 1.0
        return out
    if t < e[-1]:
        out[int(np.searchsorted(e, t, side="right")) - 1] = 1.0
    return out


def radiance_single_pencil_bins(rho_edges, z_edges, theta_edges, phi_edges, albedo: float, g: float,
                                on_edge: str = "split", n: int = N_NODES):
    """Bin averages (1/(V dOmega)) int int L_1 dOmega dV, shape (n_rho, n_z, n_theta, n_phi) [mfp^-2 sr^-1].

    The once-scattered radiance is a delta at phi = 0: it is placed in the azimuth
    bin(s) holding phi = 0 (:func:`azimuth_delta_shares`, ``on_edge``), the other
    bins are zero.  Summed over (theta, phi) with the bin solid angles it gives
    :func:`fluence_single_pencil_bins`.
    """
    band = fluence_single_pencil_theta_bins(rho_edges, z_edges, theta_edges, albedo, g, n)
    te = np.asarray(theta_edges, dtype=float)
    pe = _edges(phi_edges, "phi")
    share = azimuth_delta_shares(pe, on_edge)
    d_omega = (-np.diff(np.cos(te)))[:, None] * np.diff(pe)[None, :]
    return band[..., None] * (share[None, :] / d_omega)


# --------------------------------------------------------------------------- #
# isotropic point source
# --------------------------------------------------------------------------- #
def _point_grid(g, n):
    """Tensor (psi, nu) nodes for the double integral over [0, pi] x [0, psi/2].

    Returns psi, the inner angle gamma = psi/2 - nu, and the weights (dpsi dgamma),
    flattened.  Graded toward psi = 0 and pi (HG peaks, cos(psi/2) -> 0) and toward
    nu = 0 (gamma = psi/2: the scattering point near the straight source-receiver
    line, where e^{-r k} has its boundary layer).
    """
    lo_u, hi_u = _graded_unit(_DEPTH_BINS)
    outer = math.pi * np.sort(np.concatenate([[0.0, 1.0, 0.5], lo_u, hi_u]))
    psi, wp = _panels(outer, n)
    inner = np.sort(np.concatenate([[0.0, 1.0], _RATIO ** np.arange(1, _DEPTH_INNER + 1)]))
    u, wu = _panels(inner, n)
    psi, wp, u, wu = psi.ravel(), wp.ravel(), u.ravel(), wu.ravel()
    half = 0.5 * psi[:, None]
    nu = half * u[None, :]
    gamma = half - nu
    w = (wp * hg_pdf(np.cos(psi), g))[:, None] * (half * wu[None, :])
    c = np.cos(half)
    t = np.tan(half)
    # k = cos(gamma)/cos(psi/2) = cos nu + tan(psi/2) sin nu;  k - 1 without cancellation
    km1 = t * np.sin(nu) - 2.0 * np.sin(0.5 * nu) ** 2
    return km1.ravel(), (np.cos(gamma) * c).ravel(), w.ravel()


def _point_values(r, albedo, g, n, kind):
    albedo, g = _params(albedo, g)
    r = _finite(r, "r")
    if np.any(r < 0):
        raise TheoryParameterError("r must be >= 0")
    km1, ecos, w = _point_grid(g, n)
    flat = r.ravel()
    out = np.full(flat.size, np.inf)
    pos = np.flatnonzero(flat > 0)
    wk = w * (ecos if kind == "E" else 1.0)
    for sl in _chunks(pos.size, km1.size):
        rr = flat[pos[sl]][:, None]
        out[pos[sl]] = np.exp(-rr[:, 0]) * np.sum(np.exp(-rr * km1[None, :]) * wk[None, :], axis=1)
    out[pos] *= albedo / flat[pos]
    if albedo == 0.0:
        out[:] = 0.0
    return out.reshape(r.shape)


def fluence_single_point(r, albedo: float, g: float, n: int = N_NODES_POINT):
    """Once-scattered fluence phi_1(r) of a unit isotropic point source [mfp^-2].

    At r = 0 it is +inf (phi_1 ~ (a/r) int_0^pi p(cos psi) psi/2 dpsi).
    Raises TheoryParameterError for bad albedo/g or r < 0.
    """
    return _point_values(r, albedo, g, n, "phi")


def irradiance_single_point(r, albedo: float, g: float, n: int = N_NODES_POINT):
    """Once-scattered radial irradiance E_r,1(r) = int L_1 omega.r_hat dOmega of the point source [mfp^-2].

    +inf at r = 0 (like phi_1, ~1/r).
    """
    return _point_values(r, albedo, g, n, "E")


def _point_bins(r_edges, albedo, g, n, kind):
    albedo, g = _params(albedo, g)
    e = _edges(r_edges, "r", lo=0.0)
    km1, ecos, w = _point_grid(g, n)
    k = 1.0 + km1
    wk = w * (ecos if kind == "E" else 1.0) / (k * k)
    # int_{r0}^{r0+d} r e^{-k r} dr = e^{-k r0} [k r0 (1 - e^{-k d}) + P(2, k d)]/k^2,
    # P(2, x) = 1 - (1 + x) e^{-x} (regularised incomplete gamma): two positive terms
    shell = np.array([np.sum(np.exp(-k * a) * (k * a * -np.expm1(-k * (b - a)) + gammainc(2.0, k * (b - a))) * wk)
                      for a, b in zip(e[:-1], e[1:])])
    vol = 4.0 / 3.0 * math.pi * np.diff(e**3)
    return 4.0 * math.pi * albedo * shell / vol


def fluence_single_point_bins(r_edges, albedo: float, g: float, n: int = N_NODES_POINT):
    """Shell averages (1/V) int_shell phi_1 dV of the once-scattered point-source fluence [mfp^-2].

    The r integral is done in closed form, so the first shell (containing the 1/r
    singularity at the source) is as accurate as the others.
    """
    return _point_bins(r_edges, albedo, g, n, "phi")


def irradiance_single_point_bins(r_edges, albedo: float, g: float, n: int = N_NODES_POINT):
    """Shell averages of the once-scattered radial irradiance E_r,1 [mfp^-2]."""
    return _point_bins(r_edges, albedo, g, n, "E")


# --------------------------------------------------------------------------- #
# scattering orders
# --------------------------------------------------------------------------- #
def scattering_order_probability(n_scatterings, albedo: float):
    """P(a source photon scatters exactly n times before absorption) = a^n (1 - a), infinite medium."""
    albedo, _ = check_albedo_g(albedo, 0.0)
    n_s = np.asarray(n_scatterings)
    if np.any(n_s < 0) or np.any(n_s != np.floor(n_s)):
        raise TheoryParameterError("the number of scatterings must be an integer >= 0")
    return albedo ** n_s * (1.0 - albedo)


def mean_scatterings(albedo: float) -> float:
    """Mean number of scatterings per source photon (weighted by absorbed weight): a/(1 - a)."""
    albedo, _ = check_albedo_g(albedo, 0.0)
    return albedo / (1.0 - albedo)
