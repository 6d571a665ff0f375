"""The DE anchor coordinates of emcee (scatterlib.lobes.reparam) and their use in mcmc."""

import numpy as np
import pytest

from scatterlib.lobes import data as D
from scatterlib.lobes import forward as F
from scatterlib.lobes import mcmc
from scatterlib.lobes import models as M
from scatterlib.lobes import reparam as R
from scatterlib.lobes import synthetic as S

# (log M, kappa, gamma [, theta_p]) across the regimes: sharp, broad with gamma < 0, gamma ~ 0
# (the series branch of exprel), near isotropic, steep with a strong negative bend
POINTS = [
    [0.3, 4.0, 0.7],
    [-1.0, 2.0, -0.5],
    [0.1, 30.0, 1e-9],
    [0.0, 0.02, 0.1, 0.5],
    [2.0, 300.0, -20.0, 1.0],
    [-3.0, 8.0, 3.0, -2.9],
]
STEPS = [0.02, 0.2, 0.7]


def _numeric_dx_du(c, u, rel=1e-4):
    """Central differences of x(u), steps small next to the anchor differences a, b."""
    P = u.size
    out = np.empty((P, P))
    step = rel * min(1.0, u[0] - u[1], u[1] - u[2])
    for k in range(P):
        e = np.zeros(P)
        e[k] = step
        xp = c.from_sampled((u + e)[None])[0][0]
        xm = c.from_sampled((u - e)[None])[0][0]
        out[:, k] = (xp - xm) / (2 * e[k])
    return out


@pytest.mark.parametrize("h", STEPS)
@pytest.mark.parametrize("x", POINTS, ids=lambda x: ",".join(f"{v:g}" for v in x))
def test_anchor_round_trip_and_jacobians(x, h):
    x = np.array(x)
    c = R.Anchors(h, free=x.size == 4)
    u = c.to_sampled(x)
    # u are the log radiances at s = 0, h, 2h
    np.testing.assert_allclose(u[:3], M.de_log(h * np.arange(3.0), *x[:3]), rtol=0, atol=1e-13)
    X, logdet = c.from_sampled(u[None])
    np.testing.assert_allclose(X[0], x, rtol=1e-9, atol=1e-12)
    # the analytic log |det dx/du| against central differences of the inverse map
    D_num = _numeric_dx_du(c, u)
    assert logdet[0] == pytest.approx(np.log(abs(np.linalg.det(D_num))), abs=1e-5)
    # and against the forward Jacobian du/dx (inverse matrix, so det = 1 / det du/dx)
    Ju = c.jacobian(x)
    assert logdet[0] == pytest.approx(-np.log(abs(np.linalg.det(Ju))), abs=1e-9)
    np.testing.assert_allclose(Ju @ D_num, np.eye(x.size), atol=1e-5)


def test_anchor_outside_image_is_rejected():
    c = R.Anchors(0.3, free=False)
    U = np.array([[0.0, 0.1, -1.0],  # l0 < l1: kappa < 0
                  [0.0, -1.0, -0.5],  # l1 < l2
                  [0.0, -1.0, -1.0]])  # b = 0: gamma = -inf
    X, logdet = c.from_sampled(U)
    assert np.all(np.isnan(X)) and np.all(logdet == -np.inf)
    with pytest.raises(ValueError):
        R.Anchors(0.0, free=False)


def _bin(spec, x, tp, grid, rng):
    Lt = S.true_radiance(spec, x, grid, tp)
    L, sig = S.gaussian_noise(Lt, grid, rng, peak_counts=1e4)
    return D.fold_known_sigma(L, sig, grid)


@pytest.mark.parametrize("prior", mcmc.PRIORS)
@pytest.mark.parametrize("variant", ["fixed", "free"])
def test_sampled_density_is_the_fitted_density_times_the_jacobian(variant, prior):
    """log p_u(u) = log p_x(x(u)) + log |det dx/du| for both priors (flat stays flat in x),
    -inf where x(u) leaves the bounds."""
    grid = D.AngularGrid.uniform(12, 12, 2)
    spec = F.ModelSpec("de", variant)
    x = np.array([np.log(5.0), 4.0, 0.7] + ([0.4] if variant == "free" else []))
    data = _bin(spec, x, 0.4, grid, np.random.default_rng(3))
    geom = F.Geometry(grid, 0.4 if variant == "fixed" else None, mask=data.used)
    lp_x = mcmc.log_probability_factory(spec, data, geom, prior)
    c = R.Anchors(0.25, variant == "free")
    lp_u = mcmc.sampled_log_probability(lp_x, c)
    x0 = x.copy()
    x0[0] -= np.log(data.scale)
    U = c.to_sampled(x0)[None] + 0.02 * np.random.default_rng(4).standard_normal((6, x.size))
    X, logdet = c.from_sampled(U)
    np.testing.assert_allclose(lp_u(U), lp_x(X) + logdet, rtol=1e-12)
    # gamma = 60 is outside its bounds [-50, 50]
    out = c.to_sampled(np.r_[x0[0], 1.0, 60.0, x0[3:]])
    assert lp_u(out[None])[0] == -np.inf


def test_anchor_step_spans_the_informative_range():
    """2h is the Fisher-weighted quantile of s: a sharper lobe (its information at small s)
    gets a smaller h, and the quantile orders h."""
    grid = D.AngularGrid.uniform(36, 36, 2)
    spec = F.ModelSpec("de", "fixed")
    rng = np.random.default_rng(5)
    hs = {}
    for name, x in (("sharp", [np.log(5.0), 20.0, 0.5]), ("broad", [np.log(5.0), 2.0, -0.3])):
        data = _bin(spec, np.array(x), 0.4, grid, rng)
        geom = F.Geometry(grid, 0.4, mask=data.used)
        xs = np.array(x)
        xs[0] -= np.log(data.scale)
        hs[name] = [R.anchor_step(xs, geom, data.sigma[data.used], q) for q in (0.5, 0.9)]
    assert hs["sharp"][1] < hs["broad"][1]
    for name in hs:
        assert R.H_MIN <= hs[name][0] < hs[name][1] <= R.H_MAX


def test_fast_sampler_draws_the_same_chain_as_stock_emcee():
    """scatterlib.lobes.sampler cuts per-step work only: same seed, same chain, bit for bit."""
    import emcee

    from scatterlib.lobes import sampler as SM

    cov = np.array([[1.0, 0.8, 0.1], [0.8, 1.0, 0.3], [0.1, 0.3, 2.0]])
    icov = np.linalg.inv(cov)

    def log_prob(X):
        X = np.atleast_2d(X)
        lp = -0.5 * np.einsum("wi,ij,wj->w", X, icov, X)
        return np.where(X[:, 0] < 2.5, lp, -np.inf)  # a wall, so some proposals are rejected

    p0 = np.random.default_rng(1).standard_normal((10, 3))
    chains = []
    for Sampler in (emcee.EnsembleSampler, SM.EnsembleSampler):
        moves = [(SM.IndependenceMove(np.zeros(3), cov), 0.7), (emcee.moves.DEMove(), 0.3)]  # as mcmc.run
        s = Sampler(10, 3, log_prob, vectorize=True, moves=moves)
        s._random = np.random.mtrand.RandomState(7)
        state = s.run_mcmc(p0, 150, progress=False)
        s.run_mcmc(state, 150, progress=False)  # continued in chunks, as mcmc.run does
        chains.append((s.get_chain(), s.get_log_prob(), s.acceptance_fraction))
    for a, b in zip(*chains):
        np.testing.assert_array_equal(a, b)
    assert 0.1 < np.mean(chains[1][2]) < 0.9


def test_chain_restarts_at_a_better_optimum_and_matches_the_least_squares():
    """A least-squares result left far from the optimum (the free DE axis 40 errors off, as
    where the least squares stop in a local optimum of theta_p) makes the chain restart where
    its walkers found the better optimum; the posterior then matches the least squares at the
    true optimum. Bounds: the median within 4 posterior half-widths of the LSQ optimum (in the
    Gaussian regime the median's offset is at most a few tenths of a half-width: 1e5 peak counts,
    known errors; a chain of >= 50 tau has Monte-Carlo error <= 0.15 half-widths, so 4 is > 10
    sd of noise: false alarm < 1e-6 per parameter, fixed seed), and each half-width within 30 %
    of the LSQ error (5.5 sd of one chain's half-width, as in the statistical coverage test)."""
    from dataclasses import replace

    from tests.helpers.lobe_fits import fitted_bin

    spec, data, grid, r = fitted_bin("de", "free", [np.log(10.0), 4.0, 0.7, 0.5], seed=21)
    off = r.x.copy()
    off[3] += 40 * r.err[3]
    bad = replace(r, x=off, theta_p=float(off[3]))
    res = mcmc.run(spec, data, grid, bad, seed=[3], settings=mcmc.McmcSettings())
    assert res.restarts >= 1 and res.converged and res.status == 0
    half = 0.5 * (res.p84 - res.p16)
    assert np.all(np.abs(res.median - r.x) < 4 * half), (res.median - r.x) / half
    np.testing.assert_allclose(half, r.err, rtol=0.3)
