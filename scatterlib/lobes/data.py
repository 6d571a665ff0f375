"""Angular grid, bin-averaged model geometry, mirror folding and noise floors.

The tallied radiance is a *bin average* over each (theta, phi) bin, and the
lobes at g = 0.9 are only a few bins wide, so the models are averaged over each
bin with an ``n x n`` product rule: Gauss-Legendre in cos(theta) (weights
proportional to solid angle) times the midpoint rule in phi.

Mirror folding. Both models are symmetric about the meridional plane
(L(theta, phi) = L(theta, 2 pi - phi)); so is the expected radiance. The mirror
image of a phi bin is found from its edges (reflected about phi = 0, modulo 2 pi):
on the legacy grid (edges 0, dphi, ..., 2 pi) bins k and n_phi - 1 - k pair up; on
the centred grid (edges -dphi/2, ..., 2 pi - dphi/2) bins k and n_phi - k, and bin 0
(and bin n_phi/2 for even n_phi) is its own mirror image. For any symmetric model m,

    (m - d1)^2/s1^2 + (m - d2)^2/s2^2 = (m - dbar)^2/sf^2 + (d1 - d2)^2/(s1^2 + s2^2)

with the inverse-variance mean dbar and sf^-2 = s1^-2 + s2^-2. Fitting the
folded half therefore gives exactly the same optimum, covariance and posterior
as fitting the whole sphere, at half the cost; the model-independent constant
is added back so the reported chi^2 is the full, unfolded one.

Zero-count bins. A bin without counts has value 0 and error 0 in the file.
Such a bin still says "the radiance here is below about one count". Default
policy ``floor``: every bin's sigma is at least the radiance of one effective
count in that bin, ``q_j = c / dOmega_j``, where ``c`` is the median over bins
with counts of ``sigma^2 dOmega / L`` (for a Poisson tally of equal weights
sigma^2 / L is exactly the weight of one count). Policy ``exclude`` drops zero
bins. No division by zero either way.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

ZERO_POLICIES = ("floor", "exclude")


@dataclass(frozen=True)
class AngularGrid:
    """Direction grid of a radiance tally, with sub-sample points for bin averages."""

    theta_edges: np.ndarray
    phi_edges: np.ndarray
    n_sub: int = 2

    def __post_init__(self):
        te = np.asarray(self.theta_edges, float)
        pe = np.asarray(self.phi_edges, float)
        if te.ndim != 1 or te.size < 3 or np.any(np.diff(te) <= 0):
            raise ValueError("theta_edges must be increasing with at least 2 bins")
        if pe.ndim != 1 or pe.size < 3 or np.any(np.diff(pe) <= 0):
            raise ValueError("phi_edges must be increasing with at least 2 bins")
        if self.n_sub < 1:
            raise ValueError("n_sub must be >= 1")
        object.__setattr__(self, "theta_edges", te)
        object.__setattr__(self, "phi_edges", pe)
        self._build()

    # -- construction -------------------------------------------------------
    def _build(self):
        te, pe, n = self.theta_edges, self.phi_edges, self.n_sub
        nt, npf = te.size - 1, pe.size - 1
        mu_hi, mu_lo = np.cos(te[:-1]), np.cos(te[1:])
        dmu = mu_hi - mu_lo
        dphi = np.diff(pe)
        omega_bin = dmu[:, None] * dphi[None, :]  # (nt, nphi) solid angles
        # mirror pairs in phi: bin k <-> bin j whose interval is k's reflected about phi = 0,
        # [-hi, -lo], shifted by a multiple of 2 pi into the grid's span [pe[0], pe[0] + 2 pi)
        lo, hi = pe[:-1], pe[1:]
        two_pi = 2 * np.pi
        mirror = np.full(npf, -1)
        for k in range(npf):
            mlo = pe[0] + (-hi[k] - pe[0]) % two_pi
            if np.isclose(mlo, pe[0] + two_pi, rtol=0, atol=1e-9):
                mlo -= two_pi  # a rounding residue just below a full turn is the first edge
            mhi = mlo + (hi[k] - lo[k])
            j = np.nonzero(np.isclose(lo, mlo, atol=1e-9) & np.isclose(hi, mhi, atol=1e-9))[0]
            mirror[k] = j[0] if j.size else -1
        symmetric = bool(np.all(mirror >= 0))
        if symmetric:
            keep = np.array([k for k in range(npf) if k <= mirror[k]])
        else:  # not foldable: keep everything, pair with itself
            mirror = np.arange(npf)
            keep = np.arange(npf)
        partner = mirror[keep]
        # sub-sample nodes: Gauss-Legendre in mu, midpoint in phi
        x, w = np.polynomial.legendre.leggauss(n)
        mu_nodes = 0.5 * (mu_hi + mu_lo)[:, None] + 0.5 * dmu[:, None] * x[None, :]  # (nt, n)
        mu_w = 0.5 * w[None, :] * np.ones((nt, 1))  # fraction of the bin's dmu
        frac = (np.arange(n) + 0.5) / n
        phi_nodes = lo[keep][:, None] + dphi[keep][:, None] * frac[None, :]  # (nk, n)
        sin_nodes = np.sqrt(np.clip(1 - mu_nodes**2, 0, None))
        # (nt, nk, n_mu, n_phi, 3)
        ox = sin_nodes[:, None, :, None] * np.cos(phi_nodes)[None, :, None, :]
        oy = sin_nodes[:, None, :, None] * np.sin(phi_nodes)[None, :, None, :]
        oz = np.broadcast_to(mu_nodes[:, None, :, None], ox.shape)
        omega = np.stack([ox, oy, oz], axis=-1)
        wts = np.broadcast_to((mu_w[:, None, :, None] / n), ox.shape)
        nk = keep.size
        object.__setattr__(self, "n_theta", nt)
        object.__setattr__(self, "n_phi", npf)
        object.__setattr__(self, "solid_angle", omega_bin)
        object.__setattr__(self, "foldable", symmetric)
        object.__setattr__(self, "keep", keep)
        object.__setattr__(self, "partner", partner)
        object.__setattr__(self, "omega_sub", omega.reshape(nt * nk, n * n, 3).copy())
        object.__setattr__(self, "w_sub", np.ascontiguousarray(wts.reshape(nt * nk, n * n)))
        tc = 0.5 * (te[:-1] + te[1:])
        pc = 0.5 * (lo + hi)
        st = np.sin(tc)
        oc = np.stack(
            [
                st[:, None] * np.cos(pc)[None, :],
                st[:, None] * np.sin(pc)[None, :],
                np.broadcast_to(np.cos(tc)[:, None], (nt, npf)),
            ],
            axis=-1,
        )
        object.__setattr__(self, "omega_centre", oc)  # (nt, nphi, 3)
        object.__setattr__(self, "theta_centre", tc)
        object.__setattr__(self, "phi_centre", pc)

    @classmethod
    def uniform(cls, n_theta=36, n_phi=36, n_sub=2):
        return cls(np.linspace(0, np.pi, n_theta + 1), np.linspace(0, 2 * np.pi, n_phi + 1), n_sub)

    @property
    def n_folded(self) -> int:
        return self.n_theta * self.keep.size

    @property
    def omega_folded(self) -> np.ndarray:
        """Centre direction of each folded bin, (J, 3)."""
        ti, k1, _ = self.fold_index()
        return self.omega_centre[ti, k1]

    @property
    def solid_angle_folded(self) -> np.ndarray:
        """Solid angle covered by each folded bin (both mirror halves), (J,)."""
        ti, k1, k2 = self.fold_index()
        sa = self.solid_angle[ti, k1]
        return np.where(k1 == k2, sa, 2 * sa)

    @property
    def min_dtheta(self) -> float:
        return float(np.min(np.diff(self.theta_edges)))

    def unfold(self, v):
        """Folded values (..., J) -> full grid (..., n_theta, n_phi) by mirror symmetry."""
        v = np.asarray(v)
        ti, k1, k2 = self.fold_index()
        out = np.zeros(v.shape[:-1] + (self.n_theta, self.n_phi), dtype=v.dtype)
        out[..., ti, k1] = v
        out[..., ti, k2] = v
        return out

    def fold_index(self):
        """(theta_index, phi_index, partner_phi_index) of each folded direction, flat order."""
        ti = np.repeat(np.arange(self.n_theta), self.keep.size)
        return ti, np.tile(self.keep, self.n_theta), np.tile(self.partner, self.n_theta)


@dataclass
class LobeData:
    """One spatial bin's radiance, scaled to a peak of 1 and folded, ready to fit.

    ``d``, ``sigma`` and ``chi2_const`` are the folded data under one set of variances: the
    file's own errors after :func:`prepare`, the model-based variances after :func:`reweight`.
    """

    d: np.ndarray  # folded, scaled data (J,)
    sigma: np.ndarray  # folded, scaled sigma (J,), > 0 where used
    used: np.ndarray  # bool (J,): folded direction enters chi^2
    scale: float  # radiance scale S (data / S is fitted)
    chi2_const: float  # model-independent part of the full chi^2
    n_used_full: int  # number of unfolded angular bins in chi^2
    n_nonzero: int  # unfolded bins with counts
    snr: float  # sqrt(sum (L/sigma)^2) over bins with counts
    count_weight: float  # c: weight of one count times solid angle (scaled)
    L: np.ndarray | None = None  # unfolded scaled radiance (theta, phi)
    err: np.ndarray | None = None  # unfolded scaled errors as given (0 where no counts)
    floor: np.ndarray | None = None  # unfolded scaled sigma used for zero bins (theta, phi)
    use: np.ndarray | None = None  # unfolded bins in chi^2 (theta, phi)
    model_sigma: np.ndarray | None = None  # unfolded model-based sigma after :func:`reweight`, else None
    sigma_known: bool = False  # sigma is the exact noise (synthetic Gaussian data): never re-weighted


def noise_floor_constant(L, err, solid_angle):
    """Median of sigma^2 dOmega / L over bins with counts (weight of one count x dOmega)."""
    pos = (L > 0) & (err > 0)
    if not np.any(pos):
        return 0.0
    return float(np.median(err[pos] ** 2 * solid_angle[pos] / L[pos]))


def fold(Ls, sig, use, grid: AngularGrid):
    """Inverse-variance fold of mirror pairs: (dbar, sigma_f, used, chi2_const), see the module text."""
    ti, k1, k2 = grid.fold_index()
    d1, d2 = Ls[ti, k1], Ls[ti, k2]
    s1, s2 = sig[ti, k1], sig[ti, k2]
    u1, u2 = use[ti, k1], use[ti, k2]
    self_pair = k1 == k2
    w1 = np.where(u1, 1.0 / s1**2, 0.0)
    w2 = np.where(u2 & ~self_pair, 1.0 / s2**2, 0.0)
    wsum = w1 + w2
    used = wsum > 0
    wsafe = np.where(used, wsum, 1.0)
    dbar = (w1 * d1 + w2 * d2) / wsafe
    sf = np.where(used, 1.0 / np.sqrt(wsafe), 1.0)
    both = u1 & u2 & ~self_pair
    const = float(np.sum(np.where(both, (d1 - d2) ** 2 / (s1**2 + s2**2), 0.0)))
    return dbar, sf, used, const


def prepare(L, err, grid: AngularGrid, zero_policy: str = "floor") -> LobeData:
    """Scale, floor and fold one bin's radiance ``L[theta, phi]`` with errors ``err``."""
    if zero_policy not in ZERO_POLICIES:
        raise ValueError(f"zero_policy must be one of {ZERO_POLICIES}")
    L = np.asarray(L, float)
    err = np.asarray(err, float)
    finite = np.isfinite(L) & np.isfinite(err)
    L = np.where(finite, L, 0.0)
    err = np.where(finite, np.abs(err), 0.0)
    has = (L > 0) & (err > 0)  # a bin with counts (and a usable error)
    n_nonzero = int(np.count_nonzero(has))
    scale = float(np.max(L[has])) if n_nonzero else 1.0
    Ls, es = L / scale, err / scale
    c = noise_floor_constant(Ls, es, grid.solid_angle)
    if zero_policy == "floor" and c > 0:
        q = c / grid.solid_angle
        sig = np.where(has, np.maximum(es, q), q)
        use = np.ones_like(has)
        Ls = np.where(has, Ls, 0.0)
    else:
        sig = np.where(has, es, 1.0)
        use = has.copy()
    snr = float(np.sqrt(np.sum((Ls[has] / es[has]) ** 2))) if n_nonzero else 0.0
    dbar, sf, used, const = fold(Ls, sig, use, grid)
    return LobeData(
        d=dbar,
        sigma=sf,
        used=used,
        scale=scale,
        chi2_const=const,
        n_used_full=int(np.count_nonzero(use)),
        n_nonzero=n_nonzero,
        snr=snr,
        count_weight=c,
        L=Ls,
        err=np.where(has, es, 0.0),
        floor=np.where(has, 0.0, sig if zero_policy == "floor" and c > 0 else 0.0),
        use=use,
    )


def reweight(data: LobeData, grid: AngularGrid, variance) -> LobeData:
    """The same data folded with the variances ``variance`` (theta, phi) instead of its own errors.

    Only ``d``, ``sigma``, ``chi2_const`` and ``model_sigma`` change; the bins in use, the scale, the counts and
    the file's errors stay. Variances symmetric under phi -> -phi (as a model's are) fold the
    mirror pair into its plain mean.
    """
    variance = np.asarray(variance, float)
    if variance.shape != data.L.shape or not np.all(variance[data.use] > 0):
        raise ValueError("variance must be > 0 in every bin in use")
    sig = np.sqrt(np.where(data.use, variance, 1.0))
    dbar, sf, used, const = fold(data.L, sig, data.use, grid)
    return replace(data, d=dbar, sigma=sf, used=used, chi2_const=const, model_sigma=sig)


def fold_known_sigma(L, sigma, grid: AngularGrid, scale: float | None = None) -> LobeData:
    """Fold data with known, strictly positive Gaussian errors (negative values allowed).

    For synthetic tests with exactly known noise; real files go through :func:`prepare`.
    Least squares keeps these errors (no model-based re-weighting: they are exact).
    """
    L = np.asarray(L, float)
    sigma = np.asarray(sigma, float)
    if np.any(~(sigma > 0)):
        raise ValueError("sigma must be > 0")
    scale = float(np.max(np.abs(L))) if scale is None else float(scale)
    Ls, ss = L / scale, sigma / scale
    use = np.ones(L.shape, bool)
    dbar, sf, used, const = fold(Ls, ss, use, grid)
    return LobeData(
        d=dbar, sigma=sf, used=used, scale=scale,
        chi2_const=const, n_used_full=L.size, n_nonzero=int(np.count_nonzero(L > 0)),
        snr=float(np.sqrt(np.sum((Ls / ss) ** 2))), count_weight=0.0,
        L=Ls, err=ss, floor=np.zeros_like(Ls), use=use, sigma_known=True,
    )
