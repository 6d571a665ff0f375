"""Synthetic lobes with known parameters and simulation-like noise (for tests and benchmarks)."""

from __future__ import annotations

import numpy as np

from . import forward as F
from .data import AngularGrid


def true_radiance(spec: F.ModelSpec, x, grid: AngularGrid, theta_p: float | None = None, n_sub=None):
    """Exact bin averages L[theta, phi] of the model (unscaled parameters).

    ``n_sub`` overrides the grid's sub-sampling (use a large value for a
    reference independent of the fit's quadrature).
    """
    g = grid if n_sub is None else AngularGrid(grid.theta_edges, grid.phi_edges, n_sub)
    geom = F.Geometry(g, theta_p if spec.variant == "fixed" else None)
    m = F.predict(spec, np.asarray(x, float)[None], geom)[0]  # folded
    out = np.zeros((g.n_theta, g.n_phi))
    ti, k1, k2 = g.fold_index()
    out[ti, k1] = m
    out[ti, k2] = m
    return out


# Calibration of the scores' weights, from a g = 0.9, albedo 0.5 pencil run (1e6 photons, the
# tracer's 32 batches): there q = err^2 dOmega / L, the radiance of one "count-equivalent",
# is 0.35-0.5x its median in the dim third of a lobe's bins and 2.6-3.2x in the bins with
# >= 100 count-equivalents (implicit capture: light reaching dim directions scattered more
# often, and each collision multiplies a photon's weight by the albedo). ORDER_SLOPE extra
# collisions per e-fold of dimness give 0.25-0.5x and 3-4x on the DE fits of those bins
# (a slightly wider spread than the run's, so the tests see at least the real one). The
# weights of equal-order photons are equal here; correlated scores of one photon in the same
# bin are not modelled.
ORDER_SLOPE = 0.3
ALBEDO = 0.5
BATCHES = 32  # the tracer's default batches per run


def _order_probabilities(k_mean, kmax):
    """P(K = k), k = 0..kmax, of a Poisson number K of extra collisions (mean ``k_mean``, any shape)."""
    k = np.arange(kmax + 1)
    from scipy.stats import poisson

    return poisson.pmf(k, np.asarray(k_mean)[..., None])


def batch_noise(L_true, grid: AngularGrid, rng, peak_counts=1e4, batches=BATCHES, albedo=ALBEDO,
                order_slope=ORDER_SLOPE):
    """Scores of weighted counts in independent batches, summarised like the tracer does.

    A count (a scoring collision) in bin j has the weight albedo^K, where K, the number of
    extra collisions, is Poisson with mean ``order_slope * log(L_max / L_j)`` (dimmer bins see
    more-scattered, lighter photons; ``order_slope = 0``: equal weights, pure Poisson counts).
    The expected number of counts in the brightest bin is ``peak_counts``; every bin's
    expected radiance is exactly ``L_true``. Each batch holds a Poisson number of counts of
    each weight (the thinning of one Poisson stream by K), and the result is the batch mean
    and its standard error, as :mod:`scatterlib.tally` computes them (ddof 1; value 0 and
    error 0 in bins without counts).

    Returns:
        (L, err), each shaped like ``L_true``.
    """
    L_true = np.asarray(L_true, float)
    sa = grid.solid_angle
    pos = L_true > 0
    k_mean = np.zeros(L_true.shape)  # in logs: the ratio of the peak to a denormal tail overflows
    k_mean[pos] = order_slope * (np.log(np.max(L_true)) - np.log(L_true[pos]))
    kmax = int(np.ceil(np.max(k_mean) + 8 * np.sqrt(np.max(k_mean)) + 8))
    pk = _order_probabilities(k_mean, kmax)  # (..., kmax + 1)
    wk = float(albedo) ** np.arange(kmax + 1)
    mean_w = np.sum(pk * wk, axis=-1)  # E[weight] per bin
    # counts per bin: radiance x solid angle / (radiance of one unit-weight count)
    n_exp = L_true * sa / mean_w
    unit = float(np.max(n_exp)) / peak_counts  # the weight-1 count's L dOmega
    lam = (n_exp / unit)[..., None] * pk / batches  # (..., kmax + 1) expected counts per batch
    counts = rng.poisson(np.broadcast_to(lam, (batches,) + lam.shape))
    vals = (counts @ wk) * (unit * batches / sa)  # per-batch radiance estimates, mean = L_true
    L = vals.mean(axis=0)
    err = vals.std(axis=0, ddof=1) / np.sqrt(batches)
    return L, err


def gaussian_noise(L_true, grid: AngularGrid, rng, peak_counts=1e4, floor_counts=1.0):
    """Gaussian noise of known sigma_j = c sqrt(N_j + floor)/dOmega_j (Poisson-like). Returns (L, sigma)."""
    sa = grid.solid_angle
    n_exp = L_true * sa
    c = float(np.max(n_exp)) / peak_counts
    sigma = c * np.sqrt(n_exp / c + floor_counts) / sa
    return L_true + sigma * rng.standard_normal(L_true.shape), sigma


def write_fake_simulation(path, n_rho=4, n_z=5, n_theta=18, n_phi=18, seed=0, peak_counts=3e3,
                          batches=BATCHES, model="de", empty_bins=((0, 0),), orders=True, ridge=0.0):
    """A small pencil-like file in the tracer's format, with known DE or SG lobes.

    The lobe in bin (i, j) points at theta_p = 0.3 + 0.6 i - 0.3 j with
    sharpness falling with distance from the source; bins in ``empty_bins``
    have no counts at all. The lobes are the multiply scattered light: with ``orders`` the
    file also holds ``radiance_multiple`` and ``irradiance_{rho,z}_multiple`` (the same
    values), and ``radiance`` adds a once-scattered ridge in phi bin 0 (the first bin, at
    phi = 0), in each theta bin ``ridge`` times the lobe's largest value there, without noise.
    Returns the dict of true parameters per bin.
    """
    rng = np.random.default_rng(seed)
    rho_e = np.linspace(0, 1.5, n_rho + 1)
    z_e = np.linspace(-1, 3, n_z + 1)
    grid = AngularGrid(np.linspace(0, np.pi, n_theta + 1), np.linspace(0, 2 * np.pi, n_phi + 1), 4)
    L = np.zeros((n_rho, n_z, n_theta, n_phi))
    E = np.zeros_like(L)
    er = np.zeros((n_rho, n_z))
    ez = np.zeros((n_rho, n_z))
    truth = {}
    spec = F.ModelSpec(model, "free")
    for i in range(n_rho):
        for j in range(n_z):
            tp = 0.3 + 0.6 * i - 0.3 * j
            r = np.hypot(0.5 * (rho_e[i] + rho_e[i + 1]), 0.5 * (z_e[j] + z_e[j + 1]))
            amp = np.log(10.0) - r
            x = [amp, np.log(30.0 / (1 + r)), tp] if model == "sg" else [amp, 12.0 / (1 + r), 1.0, tp]
            truth[(i, j)] = np.array(x)
            Lt = true_radiance(spec, x, grid)
            if (i, j) in set(map(tuple, empty_bins)):
                continue
            L[i, j], E[i, j] = batch_noise(Lt, grid, rng, peak_counts=peak_counts, batches=batches)
            oc = grid.omega_centre
            er[i, j] = np.sum(Lt * oc[..., 0] * grid.solid_angle)
            ez[i, j] = np.sum(Lt * oc[..., 2] * grid.solid_angle)
    from scatterlib.grid import Axis
    from scatterlib.io import write_result
    from scatterlib.tally import Result, Tally

    axes = {name: Axis(name, edges, units, name) for name, edges, units in (
        ("rho", rho_e, "mfp"), ("z", z_e, "mfp"),
        ("theta", grid.theta_edges, "rad"), ("phi", grid.phi_edges, "rad"))}
    zero = np.zeros_like(er)
    dims4 = ("rho", "z", "theta", "phi")
    total = L.copy()
    total[..., 0] += ridge * L.max(axis=-1)
    tallies = {"radiance": Tally(total, E, dims4, "mfp^-2 sr^-1", "synthetic lobes with batch-like noise")}
    spatial = [("irradiance_rho", er), ("irradiance_z", ez), ("fluence_uncollided", zero)]
    if orders:
        tallies["radiance_multiple"] = Tally(L, E, dims4, "mfp^-2 sr^-1", "synthetic lobes (multiple)")
        spatial += [("irradiance_rho_multiple", er), ("irradiance_z_multiple", ez)]
    for name, arr in spatial:
        tallies[name] = Tally(arr, zero, ("rho", "z"), "mfp^-2", f"synthetic {name}")
    attrs = {"scene": "pencil", "g": 0.9, "albedo": 0.5, "batches": batches,
             "config": '{"include_uncollided": false}'}
    write_result(path, Result(tallies=tallies, axes=axes, attrs=attrs))
    return truth
