"""Exact transport fluence of an isotropic point source in an infinite medium.

Units: sigma_t = 1, lengths in mean free paths, unit source power; every
function returns the fluence phi in mfp^-2.

Two independent methods (derivations in ``docs/theory.md``):

* :func:`fluence_exact_case` -- isotropic scattering only, the Case & Zweifel
  singular-eigenfunction expansion (discrete mode nu0 + continuum integral,
  docs/physics.md, Point-source fluence), continuum integral by adaptive ``scipy.integrate.quad``.
* :func:`fluence_exact_fourier` -- any Henyey-Greenstein g: the Fourier transform
  phi_hat(k) = 1/(1 - albedo + k r_1(k)) from the Legendre continued fraction
  (f_l = g**l) is inverted with the uncollided part e^{-r}/(4 pi r^2) split off.
  The inversion integral is deformed from the real k axis onto the imaginary
  axis: the collided fluence becomes a finite sum of discrete modes (poles of
  phi_hat at k = i s_j, 0 < s_j < 1) plus an integral along the branch cut
  k = i/v, 0 < v < 1, of the jump of phi_hat.  Both pieces are exponentially
  decaying and non-oscillatory, so the result keeps its relative accuracy at
  large r where phi is exponentially small (a real-axis sine transform cannot).

:func:`fluence_exact` dispatches: Case for g == 0, Fourier otherwise.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
from numpy.polynomial.legendre import leggauss
from scipy import integrate, optimize

from scatterlib.errors import ScatterlibError

__all__ = [
    "G_MAX",
    "R_MIN",
    "fluence_uncollided",
    "case_discrete_eigenvalue",
    "fluence_exact_case",
    "fluence_exact_fourier",
    "fluence_exact",
    "hg_discrete_modes",
    "phi_hat_hg",
]

#: Largest |g| for which the Fourier/continued-fraction inversion is supported
#: (its internal energy and <r^2> checks pass to 1e-9 and it runs in seconds).
G_MAX = 0.95
#: Smallest r (mfp) for which the cut quadrature is converged.
R_MIN = 1e-6
#: Legendre orders with |albedo g^l| below this are dropped (f_l -> 0).
_F_TRUNC = 1e-17
#: Relative tolerance of the self-checks (energy balance and <r^2>).
_SELF_CHECK_TOL = 1e-9


class ExactSolutionError(ScatterlibError, ValueError):
    """Parameters outside the range where the exact solution is converged."""


# --------------------------------------------------------------------------- #
# checks and the uncollided term
# --------------------------------------------------------------------------- #
def _check_params(albedo: float, g: float) -> tuple[float, float]:
    albedo = float(albedo)
    g = float(g)
    if not (0.0 <= albedo < 1.0) or not math.isfinite(albedo):
        raise ExactSolutionError(f"albedo must be in [0, 1), got {albedo!r}")
    if not (abs(g) < 1.0) or not math.isfinite(g):
        raise ExactSolutionError(f"Henyey-Greenstein g must satisfy |g| < 1, got {g!r}")
    return albedo, g


def _as_r(r) -> np.ndarray:
    r = np.asarray(r, dtype=float)
    if np.any(~np.isfinite(r)) or np.any(r <= 0):
        raise ExactSolutionError("r must be finite and > 0 (the fluence is singular at r = 0)")
    return r


def fluence_uncollided(r):
    """Uncollided fluence e^{-r}/(4 pi r^2) of a unit isotropic point source."""
    r = _as_r(r)
    return np.exp(-r) / (4.0 * np.pi * r * r)


# --------------------------------------------------------------------------- #
# Case expansion (g = 0)
# --------------------------------------------------------------------------- #
@functools.lru_cache(maxsize=256)
def _case_eps(albedo: float) -> float:
    """eps = nu0 - 1 of the discrete root of 1 = albedo nu0 artanh(1/nu0).

    Written as albedo (1 + eps)/2 log1p(2/eps) = 1 and solved in log(eps), so
    that eps ~ 2 exp(-2/albedo) keeps full relative precision for small albedo.
    Returns 0.0 when eps underflows (the discrete term is then < 1e-300).
    """

    def h(t):
        e = math.exp(t)
        l2e = math.log1p(2.0 * math.exp(-t)) if t > 0.0 else math.log(2.0 + e) - t  # log1p(2/e)
        return albedo * (1.0 + e) * 0.5 * l2e - 1.0

    lo = -740.0
    if h(lo) < 0.0:  # eps below the smallest double: no measurable discrete mode
        return 0.0
    t = optimize.brentq(h, lo, 60.0, xtol=1e-15, rtol=1e-15, maxiter=500)
    return math.exp(t)


def case_discrete_eigenvalue(albedo: float) -> float:
    """nu0 > 1 with 1 = albedo nu0 artanh(1/nu0) (isotropic scattering)."""
    albedo, _ = _check_params(albedo, 0.0)
    if albedo == 0.0:
        return 1.0
    return 1.0 + _case_eps(albedo)


def _case_discrete_coefficient(albedo: float) -> tuple[float, float]:
    """(1/nu0, 1/(nu0 N0)) of the discrete Case mode, cancellation-free.

    N0 = (a nu0^3/2)(a/(nu0^2-1) - 1/nu0^2) = a nu0 (1 - (1-a) nu0^2)/(2 eps (2+eps)).
    """
    e = _case_eps(albedo)
    if e == 0.0:
        return 1.0, 0.0
    nu0 = 1.0 + e
    coef = 2.0 * e * (2.0 + e) / (albedo * nu0 * nu0 * (1.0 - (1.0 - albedo) * nu0 * nu0))
    return 1.0 / nu0, coef


def _case_continuum_collided(r: float, albedo: float) -> float:
    """(1/4 pi r) int_0^1 e^{-r/v} [1/(v N(v)) - 1/v^2] dv (uncollided removed)."""

    def f(v):
        if v <= 0.0:
            return 0.0
        at = math.atanh(v) if v < 1.0 else math.inf
        den = (1.0 - albedo * v * at) ** 2 + (0.5 * math.pi * albedo * v) ** 2
        return math.exp(-r / v) / (v * v) * (1.0 / den - 1.0)

    # the peak of e^{-r/v}/v^2 sits near v = r/2; split there for small r
    pts = [p for p in (0.5 * r, 2.0 * r, 0.5, 0.9) if 0.0 < p < 1.0]
    with warnings.catch_warnings():
        # for small albedo the integrand is O(albedo) and QUADPACK reports
        # round-off at epsrel 1e-13; the result is still good to ~1e-15 relative
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        val, _err = integrate.quad(f, 0.0, 1.0, points=sorted(set(pts)) or None,
                                   epsabs=0.0, epsrel=1e-13, limit=400)
    return val / (4.0 * math.pi * r)


def fluence_exact_case(r, albedo: float):
    """Exact fluence for isotropic scattering (g = 0), Case & Zweifel expansion.

    phi = e^{-r/nu0}/(4 pi r nu0 N0) + (1/4 pi r) int_0^1 e^{-r/v}/(v N(v)) dv,
    evaluated as uncollided + discrete + (continuum - uncollided) so that the
    integrand is bounded at v -> 0.
    """
    albedo, _ = _check_params(albedo, 0.0)
    r = _as_r(r)
    out = fluence_uncollided(r)
    if albedo == 0.0:
        return out
    inv_nu0, coef = _case_discrete_coefficient(albedo)
    flat = r.ravel()
    coll = np.array([_case_continuum_collided(float(x), albedo) for x in flat]).reshape(r.shape)
    disc = coef * np.exp(-r * inv_nu0) / (4.0 * np.pi * r)
    return out + disc + coll


# --------------------------------------------------------------------------- #
# Fourier continued fraction (any HG g)
# --------------------------------------------------------------------------- #
def _lmax(albedo: float, g: float) -> int:
    """First Legendre order L with albedo |g|^L < 1e-17 (f_l set to 0 from L on)."""
    if g == 0.0 or albedo == 0.0:
        return 1
    return max(1, int(math.ceil(math.log(_F_TRUNC / albedo) / math.log(abs(g)))))


def _free_forward(k, q0, dq0, L):
    """Forward Legendre-Q recurrence of the free-streaming moments.

    Beyond order L (f_l = 0) the moments obey the Legendre recurrence with
    z = i/k; the physical solution is Q_l(z), written q_l with r_l = q_l/q_{l-1}:
    q_0 = arctan k, q_1 = 1 - q_0/k, q_{l+1} = (l q_{l-1} - (2l+1) q_l / k)/(l+1).
    Stable on the cut (0 < z < 1) and whenever 2 L acosh|z| is small.
    Returns r_L and dr_L/dk.
    """
    x = 1.0 / k
    dx = -x * x
    qm, dqm = q0, dq0
    q = 1.0 - q0 * x
    dq = -(dq0 * x + q0 * dx)
    for l in range(1, L):
        qn = (l * qm - (2 * l + 1) * x * q) / (l + 1)
        dqn = (l * dqm - (2 * l + 1) * (dx * q + x * dq)) / (l + 1)
        qm, q, dqm, dq = q, qn, dq, dqn
    return q / qm, (dq * qm - q * dqm) / (qm * qm)


def _free_backward(k, n_start, L):
    """Backward evaluation of the free continued fraction from order n_start to L."""
    r = np.zeros_like(k)
    dr = np.zeros_like(k)
    for l in range(n_start, L - 1, -1):
        D = (2 * l + 1) + k * (l + 1) * r
        dD = (l + 1) * (r + k * dr)
        dr = l / D - k * l * dD / (D * D)
        r = k * l / D
    return r, dr


def _sweep(k, albedo, g, L, seed, dseed):
    """Continued fraction with f_l = g^l from order L down to 1.

    r_l = k l / [(2l+1)(1 - a f_l) + k (l+1) r_{l+1}], seeded with the free tail
    r_L.  The free fraction r0_l (f_l = 0) is run alongside and the difference
    delta_l = r0_l - r_l is propagated directly, so that the collided transform
    phi_hat_c = phi_hat - arctan(k)/k = (a + k delta_1)/(Lam Lam0) has no
    cancellation even at |k| ~ 1e7.
    Returns Lam = 1 - a + k r_1, Lam0 = 1 + k r0_1, phi_hat_c, dLam/dk.
    """
    r = seed.copy()
    r0 = seed.copy()
    dr = dseed.copy()
    d = np.zeros_like(seed)
    for l in range(L - 1, 0, -1):
        af = albedo * g**l
        D = (2 * l + 1) * (1.0 - af) + k * (l + 1) * r
        D0 = (2 * l + 1) + k * (l + 1) * r0
        dD = (l + 1) * (r + k * dr)
        d = -k * l * ((2 * l + 1) * af + k * (l + 1) * d) / (D * D0)
        dr = l / D - k * l * dD / (D * D)
        r = k * l / D
        r0 = k * l / D0
    lam = 1.0 - albedo + k * r
    lam0 = 1.0 + k * r0
    phic = (albedo + k * d) / (lam * lam0)
    dlam = r + k * dr
    return lam, lam0, phic, dlam


def phi_hat_hg(k, albedo: float, g: float):
    """Fourier transform phi_hat(k) of the exact fluence for real k >= 0 (HG).

    phi_hat(k) = 1/(1 - albedo + k r_1(k)); phi_hat(0) = 1/(1 - albedo).
    Used by the tests (forward transform of the real-space solution); the free
    tail uses the forward Q recurrence when stable (k >= L/2) and the backward
    fraction from deep otherwise.
    """
    albedo, g = _check_params(albedo, g)
    k = np.atleast_1d(np.asarray(k, dtype=float)).astype(complex)
    out = np.empty(k.shape, dtype=float)
    small = np.abs(k) < 1e-8
    out[small] = 1.0 / (1.0 - albedo)
    L = _lmax(albedo, g)
    kk = k[~small]
    if kk.size:
        q0 = np.arctan(kk)
        dq0 = 1.0 / (1.0 + kk * kk)
        fwd = np.abs(kk) >= 0.5 * L
        seed = np.empty_like(kk)
        dseed = np.empty_like(kk)
        if np.any(fwd):
            seed[fwd], dseed[fwd] = _free_forward(kk[fwd], q0[fwd], dq0[fwd], L)
        if np.any(~fwd):
            n = int(L + 25 * np.max(np.abs(kk[~fwd])) + 60)
            seed[~fwd], dseed[~fwd] = _free_backward(kk[~fwd], n, L)
        lam, _, _, _ = _sweep(kk, albedo, g, L, seed, dseed)
        out[~small] = (1.0 / lam).real
    return out


# --- the imaginary axis below the branch point: discrete modes ------------- #
def _lambda_imag_axis(t, albedo, g, L):
    """lambda(s) = Lam(i s) (real) and d lambda/dt on 0 < s < 1, s = 1 - e^{-t}.

    The free tail at z = 1/s > 1 is taken from the forward recurrence where it
    is stable (2 L acosh z < 3) and from the backward fraction (depth
    20/acosh z beyond L) elsewhere; points are grouped by depth.
    """
    t = np.asarray(t, dtype=float)
    eps = np.exp(-t)
    s = -np.expm1(-t)
    k = 1j * s
    q0 = 1j * 0.5 * np.log((2.0 - eps) / eps)  # arctan(i s) = i artanh(s)
    dq0 = 1.0 / (1.0 - s * s + 0j)
    zm1 = eps / s  # z - 1
    ach = np.log1p(zm1 + np.sqrt(zm1 * (zm1 + 2.0)))  # acosh(z)
    seed = np.empty_like(k)
    dseed = np.empty_like(k)
    fwd = 2.0 * L * ach < 3.0  # (q_1 = 1 - artanh(s)/s cancels at small s: use the fraction)
    if np.any(fwd):
        seed[fwd], dseed[fwd] = _free_forward(k[fwd], q0[fwd], dq0[fwd], L)
    idx = np.flatnonzero(~fwd)
    if idx.size:
        depth = L + np.ceil(20.0 / ach[idx]).astype(int) + 10
        order = np.argsort(depth)
        # geometric chunks of depth so that shallow points do not pay for deep ones
        chunk_edges = [0]
        lo = depth[order[0]]
        for j, i in enumerate(order):
            if depth[i] > 1.5 * lo:
                chunk_edges.append(j)
                lo = depth[i]
        chunk_edges.append(idx.size)
        for a, b in zip(chunk_edges[:-1], chunk_edges[1:]):
            sel = idx[order[a:b]]
            n = int(depth[order[b - 1]])
            seed[sel], dseed[sel] = _free_backward(k[sel], n, L)
    with np.errstate(all="ignore"):  # poles of lambda on the scan grid give inf
        lam, _, _, dlam = _sweep(k, albedo, g, L, seed, dseed)
    # d lambda/ds = i dLam/dk ; ds/dt = eps
    return lam.real, (1j * dlam).real * eps


def _find_modes(albedo, g, L, density):
    """All roots 0 < s_j < 1 of lambda(s) (discrete modes): scan + safeguarded Newton."""
    n1 = int(density * 400 / max(1.0 - abs(g), 0.05))
    grid = np.unique(np.concatenate([
        np.geomspace(1e-9, 0.02, 60),
        np.linspace(0.02, 6.0, n1),
        np.linspace(6.0, 37.0, max(200, n1 // 4)),
    ]))
    vals, _ = _lambda_imag_axis(grid, albedo, g, L)
    sgn = np.sign(vals)
    br = np.flatnonzero(sgn[:-1] * sgn[1:] < 0)
    if br.size == 0:
        return np.empty(0), np.empty(0)
    lo = grid[br].copy()
    hi = grid[br + 1].copy()
    flo = vals[br].copy()
    t = 0.5 * (lo + hi)
    for _ in range(80):
        f, df = _lambda_imag_axis(t, albedo, g, L)
        same = np.sign(f) == np.sign(flo)
        lo = np.where(same, t, lo)
        flo = np.where(same, f, flo)
        hi = np.where(same, hi, t)
        with np.errstate(divide="ignore", invalid="ignore"):
            tn = t - f / df
        ok = np.isfinite(tn) & (tn > lo) & (tn < hi)
        t_new = np.where(ok, tn, 0.5 * (lo + hi))
        if np.all(np.abs(t_new - t) <= 1e-15 * np.maximum(1.0, t)):
            t = t_new
            break
        t = t_new
    f, df = _lambda_imag_axis(t, albedo, g, L)
    root = np.isfinite(f) & (np.abs(f) < 1e-7)  # sign changes through poles of lambda have |f| >> 1
    t = t[root]
    s = -np.expm1(-t)
    dlam_ds = df[root] / np.exp(-t)
    return s, dlam_ds


# --- the branch cut: continuum ------------------------------------------- #
@functools.lru_cache(maxsize=4)
def _cut_nodes(density: int):
    """Composite Gauss-Legendre nodes on 0 < v < 1 for the cut integral.

    log-spaced panels on [1e-8, 1/2] (the factor e^{-r/v} switches on at
    v ~ r), and v = 1 - e^{-w} panels on [1/2, 1) (log singularity at v = 1).
    Returns v, 1 - v and weights.
    """
    x, w = leggauss(12)
    V, E, W = [], [], []
    edges = np.linspace(np.log(1e-8), np.log(0.5), 80 * density + 1)
    for a, b in zip(edges[:-1], edges[1:]):
        tt = 0.5 * (b - a) * x + 0.5 * (a + b)
        V.append(np.exp(tt))
        E.append(-np.expm1(tt))
        W.append(0.5 * (b - a) * w * np.exp(tt))
    edges = np.concatenate([np.linspace(np.log(2.0), 4.0, 8 * density + 1),
                            np.geomspace(4.0, 60.0, 25 * density + 1)[1:]])
    for a, b in zip(edges[:-1], edges[1:]):
        tt = 0.5 * (b - a) * x + 0.5 * (a + b)
        V.append(-np.expm1(-tt))
        E.append(np.exp(-tt))
        W.append(0.5 * (b - a) * w * np.exp(-tt))
    return np.concatenate(V), np.concatenate(E), np.concatenate(W)


def _cut_weights(albedo, g, L, density):
    """v and c(v) = -Im phi_hat_c(i/v + 0) / v^3 * weight on the cut nodes."""
    v, e, w = _cut_nodes(density)
    k = 1j / v
    q0 = 0.5 * np.pi + 1j * 0.5 * np.log((1.0 + v) / e)  # arctan(i/v + 0)
    dq0 = np.zeros_like(k)  # derivatives are not needed on the cut
    if L == 1:
        seed = (1.0 - q0 / k) / q0
        dseed = np.zeros_like(seed)
    else:
        seed, dseed = _free_forward(k, q0, dq0, L)
    with np.errstate(all="ignore"):
        _, _, phic, _ = _sweep(k, albedo, g, L, seed, dseed)
    return v, -phic.imag / v**3 * w


@functools.lru_cache(maxsize=64)
def hg_discrete_modes(albedo: float, g: float, density: int = 1, lmax: int | None = None):
    """Solution data for (albedo, g): modes (s_j, dlambda/ds), cut nodes, checks.

    Returns a dict with ``s``, ``dlam`` (discrete modes), ``v``, ``c`` (cut
    nodes and weights), ``L`` and the relative errors of the built-in energy
    balance and <r^2> checks.  Cached.
    """
    albedo, g = _check_params(albedo, g)
    L = _lmax(albedo, g) if lmax is None else max(int(lmax), _lmax(albedo, g))
    s, dlam = _find_modes(albedo, g, L, density)
    v, c = _cut_weights(albedo, g, L, density)
    sa = 1.0 - albedo
    # int sigma_a phi dV: uncollided 1 - a, mode j -2 sa/(s dlam), cut (2 sa/pi) sum c v^2
    energy = sa - np.sum(2.0 * sa / (s * dlam)) + (2.0 * sa / np.pi) * np.sum(c * v**2)
    # int r^2 phi dV = <r^2>/sigma_a = 2/((1-a)^2 (1-a g))
    r2 = 2.0 - np.sum(12.0 / (dlam * s**3)) + (12.0 / np.pi) * np.sum(c * v**4)
    r2_exact = 2.0 / (sa * sa * (1.0 - albedo * g))
    return {
        "s": s, "dlam": dlam, "v": v, "c": c, "L": L,
        "energy_error": float(energy - 1.0),
        "r2_error": float(r2 / r2_exact - 1.0),
    }


def _modes_checked(albedo, g, lmax=None):
    for density in (1, 2, 4):
        sol = hg_discrete_modes(albedo, g, density, lmax)
        if (abs(sol["energy_error"]) < _SELF_CHECK_TOL
                and abs(sol["r2_error"]) < _SELF_CHECK_TOL):
            return sol
    raise ExactSolutionError(
        f"exact HG solution did not converge for albedo={albedo}, g={g} "
        f"(energy error {sol['energy_error']:.1e}, <r^2> error {sol['r2_error']:.1e})")


def fluence_exact_fourier(r, albedo: float, g: float, *, allow_unsupported: bool = False,
                          lmax: int | None = None):
    """Exact fluence for Henyey-Greenstein scattering (any supported g).

    phi = e^{-r}/(4 pi r^2)
          - sum_j s_j e^{-s_j r} / (2 pi r lambda'(s_j))                (discrete modes)
          - 1/(2 pi^2 r) int_0^1 Im phi_hat_c(i/v + 0) e^{-r/v} dv/v^3  (branch cut)
    with lambda(s) = 1 - albedo + k r_1(k) at k = i s.  Supported: |g| <= G_MAX,
    albedo in [0, 1), r >= R_MIN; outside, :class:`ExactSolutionError` is raised
    (``allow_unsupported=True`` lifts the g limit; the built-in energy and <r^2>
    checks still guard the result).  ``lmax`` forces at least that many
    continued-fraction levels (f_l = g^l, zero beyond; a test hook at g = 0).
    """
    albedo, g = _check_params(albedo, g)
    if abs(g) > G_MAX and not allow_unsupported:
        raise ExactSolutionError(
            f"exact HG solution is supported for |g| <= {G_MAX} (got g={g}); "
            "the continued fraction needs ~39/(1-|g|) orders and the mode scan "
            "becomes slow beyond that")
    r = _as_r(r)
    if np.any(r < R_MIN):
        raise ExactSolutionError(f"exact solution needs r >= {R_MIN} mfp (got {r.min():g})")
    out = fluence_uncollided(r)
    if albedo == 0.0:
        return out
    sol = _modes_checked(albedo, g, lmax)
    flat = r.ravel()
    coll = np.zeros_like(flat)
    for sj, dj in zip(sol["s"], sol["dlam"]):
        coll -= sj * np.exp(-sj * flat) / (2.0 * np.pi * flat * dj)
    v, c = sol["v"], sol["c"]
    for a in range(0, flat.size, 256):  # bounded memory for long r arrays
        rr = flat[a:a + 256]
        coll[a:a + 256] += (np.exp(-rr[:, None] / v[None, :]) @ c) / (2.0 * np.pi**2 * rr)
    return out + coll.reshape(r.shape)


def fluence_exact(r, albedo: float, g: float = 0.0):
    """Exact transport fluence phi(r) [mfp^-2] of a unit isotropic point source.

    g == 0: Case expansion (:func:`fluence_exact_case`); otherwise the HG
    Fourier continued fraction (:func:`fluence_exact_fourier`).  albedo = 0
    gives e^{-r}/(4 pi r^2) exactly.
    """
    albedo, g = _check_params(albedo, g)
    if g == 0.0:
        return fluence_exact_case(r, albedo)
    return fluence_exact_fourier(r, albedo, g)
