"""The independence proposal of the MCMC (scatterlib.lobes.sampler.IndependenceMove): emcee
chains that use only it sample their target, the proposal's factor has the right sign, and an
angle is treated on the circle."""

import emcee
import numpy as np
import pytest
from scipy.special import i0, i1

from scatterlib.lobes import sampler as SM
from tests.helpers.lobe_fits import fitted_bin


def _chain(log_prob, move, p0, steps, seed):
    s = SM.EnsembleSampler(p0.shape[0], p0.shape[1], log_prob, vectorize=True, moves=[(move, 1.0)])
    s._random = np.random.mtrand.RandomState(seed)
    s.run_mcmc(p0, steps, progress=False)
    tau = np.max(s.get_autocorr_time(tol=0, quiet=True))
    return s.get_chain(discard=int(5 * tau), flat=True), tau, float(np.mean(s.acceptance_fraction))


def test_independence_chain_samples_a_gaussian_from_a_shifted_wider_proposal():
    """Target N(0, S); proposal a t5 centred 0.4 sd off and 1.3x wider. Mean and variance of the
    chain within 5 Monte-Carlo errors (sd of the mean sqrt(S_ii tau / N), of the variance
    S_ii sqrt(2 tau / N), N samples over all walkers): false alarm < 1e-5 for the six checks,
    fixed seed. The factor with the wrong sign (q(x')/q(x)) pulls the mean about 0.4 sd to the
    proposal's centre, ~20 of these errors."""
    S = np.array([[1.0, 0.8, 0.1], [0.8, 1.0, 0.3], [0.1, 0.3, 2.0]])
    iS = np.linalg.inv(S)

    def log_prob(X):
        return -0.5 * np.einsum("wi,ij,wj->w", X, iS, X)

    sd = np.sqrt(np.diag(S))
    move = SM.IndependenceMove(0.4 * sd, 1.3**2 * S)
    p0 = np.random.default_rng(3).standard_normal((8, 3))
    flat, tau, acc = _chain(log_prob, move, p0, 4000, 11)
    assert 0.3 < acc < 0.95 and tau < 10
    n = flat.shape[0]
    err_mean = np.sqrt(np.diag(S) * tau / n)
    np.testing.assert_array_less(np.abs(flat.mean(axis=0)), 5 * err_mean)
    var = flat.var(axis=0)
    np.testing.assert_array_less(np.abs(var / np.diag(S) - 1), 5 * np.sqrt(2 * tau / n))
    assert move.proposed > 0 and 0 < move.acceptance < 1


def test_independence_move_on_the_circle():
    """An angle: von Mises target exp(k cos(theta - mu)) with mu = 3.0 (next to pi, so the
    samples cross the cut), proposal centred on another copy of the mode (-3.2 = 3.083 - 2 pi).
    E[cos(theta - mu)] = I1(k)/I0(k) and the circular mean within 5 Monte-Carlo errors (false
    alarm < 1e-6 each, fixed seed); q is the same at theta and theta + 2 pi."""
    k, mu = 4.0, 3.0

    def log_prob(X):
        return k * np.cos(X[:, 0] - mu)

    move = SM.IndependenceMove([-3.2], [[0.6**2]], periodic=0)
    x = np.array([[0.5], [0.5 + 2 * np.pi], [-7.0]])
    np.testing.assert_allclose(move.log_density(x)[:2], move.log_density(x[:1])[0])
    p0 = mu + 0.1 * np.random.default_rng(4).standard_normal((8, 1))
    flat, tau, acc = _chain(log_prob, move, p0, 4000, 12)
    d = (flat[:, 0] - mu + np.pi) % (2 * np.pi) - np.pi
    n = d.size
    c = np.cos(d)
    r = i1(k) / i0(k)
    assert abs(c.mean() - r) < 5 * np.sqrt(c.var() * tau / n)
    assert abs(np.sin(d).mean()) < 5 * np.sqrt(np.sin(d).var() * tau / n)


def test_mixture_density_is_the_mixture_of_its_ts():
    """log q of set_mixture = log of (defensive share) t(mean, cov) + the rest shared by t's of
    scale kernel_cov on the centres (scipy's multivariate t), up to one constant."""
    from scipy import stats

    rng = np.random.default_rng(5)
    cov = np.array([[2.0, 0.3], [0.3, 0.5]])
    kcov = 0.2 * cov
    centres = rng.standard_normal((5, 2))
    move = SM.IndependenceMove([0.0, 0.0], np.eye(2))
    move.set_mixture(centres, np.broadcast_to(kcov, (5, 2, 2)), np.ones(5), [0.1, -0.2], cov, defensive=0.25)
    X = 2 * rng.standard_normal((40, 2))
    q = 0.25 * stats.multivariate_t([0.1, -0.2], cov, df=5).pdf(X)
    q += sum(0.75 / 5 * stats.multivariate_t(c, kcov, df=5).pdf(X) for c in centres)
    diff = move.log_density(X) - np.log(q)
    np.testing.assert_allclose(diff, diff[0], atol=1e-10)
    with pytest.raises(ValueError, match="defensive"):
        move.set_mixture(centres, np.broadcast_to(kcov, (5, 2, 2)), np.ones(5), [0.0, 0.0], cov, defensive=1.0)


def test_mixture_chain_samples_two_modes():
    """Target: two Gaussian modes 6 sd apart (weights 0.3 and 0.7). One t fitted to the
    target's mean and covariance (the proposal before a mixture refit) proposes mostly between
    the modes; the mixture that a refit fits to 200 draws of the target (mcmc._mixture_fit, as
    from a chain that found both modes) proposes where the mass is. Chains of the move alone,
    both from fixed seeds: the mixture's mode weight and each coordinate's mean within 5
    Monte-Carlo errors of the exact ones (sd from tau and N as in the tests above; false alarm
    < 1e-5 each), and its tau less than half the single t's (here 2.9 against 8.3)."""
    from scatterlib.lobes import mcmc

    w1, mu, sd = 0.7, np.array([3.0, 0.0]), 0.5

    def log_prob(X):
        a = -0.5 * np.sum(((X + mu) / sd) ** 2, axis=1) + np.log(1 - w1)
        b = -0.5 * np.sum(((X - mu) / sd) ** 2, axis=1) + np.log(w1)
        return np.logaddexp(a, b)

    rng = np.random.default_rng(8)
    draws = rng.standard_normal((200, 2)) * sd + np.where(rng.random(200) < w1, 1.0, -1.0)[:, None] * mu
    mean = (2 * w1 - 1) * mu
    cov = np.diag([sd**2 + 9.0 * (1 - (2 * w1 - 1) ** 2), sd**2])
    p0 = mu + 0.1 * rng.standard_normal((8, 2))
    single = SM.IndependenceMove(mean, cov)
    _, tau_single, _ = _chain(log_prob, single, p0, 3000, 13)
    mix = SM.IndependenceMove(mean, cov)
    mix.set_mixture(*mcmc._mixture_fit(draws, np.random.default_rng(9)))
    flat, tau, _ = _chain(log_prob, mix, p0, 3000, 13)
    n = flat.shape[0]
    share = np.mean(flat[:, 0] > 0)
    assert abs(share - w1) < 5 * np.sqrt(w1 * (1 - w1) * tau / n), share
    exact_var = np.diag(cov)
    np.testing.assert_array_less(np.abs(flat.mean(axis=0) - mean), 5 * np.sqrt(exact_var * tau / n))
    assert tau < tau_single / 2, (tau, tau_single)


def test_spread_of_samples_against_the_proposal():
    """spread(): 1 for draws of the proposal's own t, the variance ratio along the widest
    direction for draws spread wider (within 5 % for 20000 draws)."""
    cov = np.array([[1.0, 0.5], [0.5, 2.0]])
    move = SM.IndependenceMove([0.0, 0.0], cov)
    rng = np.random.default_rng(2)
    t = rng.standard_normal((20000, 2)) @ np.linalg.cholesky(cov).T / np.sqrt(rng.chisquare(5, 20000) / 5)[:, None]
    assert move.spread(t) == pytest.approx(1.0, rel=0.05)
    g = rng.standard_normal((20000, 2)) @ np.linalg.cholesky(9 * cov).T  # 3x the scale: 9 cov
    assert move.spread(g) == pytest.approx(9 * 3 / 5, rel=0.05)  # against the t's covariance 5/3 cov


def test_independence_move_refuses_a_singular_scale():
    with pytest.raises(np.linalg.LinAlgError):
        SM.IndependenceMove([0.0, 0.0], [[1.0, 1.0], [1.0, 1.0]])


def test_stock_emcee_accepts_the_move():
    """The move is a plain emcee MHMove: stock emcee runs it (no private hooks needed)."""
    move = SM.IndependenceMove([0.0], [[1.0]])
    s = emcee.EnsembleSampler(6, 1, lambda x: -0.5 * float(x @ x), moves=[(move, 1.0)])
    s.run_mcmc(np.random.default_rng(0).standard_normal((6, 1)), 50, progress=False)
    assert 0 < np.mean(s.acceptance_fraction) <= 1


def test_settings_of_the_independence_proposal():
    """Bad shares are refused by name; files written before the proposal existed are read back
    with the DE moves alone (their chains) and no DE shape prior, new settings round-trip."""
    from scatterlib.lobes import mcmc
    from scatterlib.lobes import pipeline as P

    for bad in (-0.1, 1.0):
        with pytest.raises(P.SettingsError, match="independence"):
            P.FitSettings(mcmc_settings=mcmc.McmcSettings(independence=bad)).validate()
    with pytest.raises(P.SettingsError, match="pilot"):
        P.FitSettings(mcmc_settings=mcmc.McmcSettings(pilot=-1)).validate()
    st = P.FitSettings()
    d = st.to_attrs()
    assert P.FitSettings.from_attrs(d).mcmc_settings == st.mcmc_settings
    old = dict(d, mcmc_settings={k: v for k, v in d["mcmc_settings"].items()
                                 if k not in ("independence", "pilot", "de_coords", "prior", "de_shape_scale")})
    ms = P.FitSettings.from_attrs(old).mcmc_settings
    assert ms.independence == 0.0 and ms.de_coords == "native" and ms.prior == "flat" and ms.de_shape_scale == 0.0
    assert st.mcmc_settings.de_shape_scale == 3.0


def test_chain_starts_from_a_rank_deficient_covariance():
    """A least-squares covariance of rank 1 with a huge error along one direction (all
    parameters perfectly correlated, as the Jacobian of a degenerate fit gives) used to start
    every walker near one line: here the chain did not converge in its budget, and in bins of
    real fits (innermost rho, free DE axis) emcee refused such walkers outright ("large
    condition number", the chain failed). The start ball now keeps every direction, a chain
    under way is not refused, and in this well-determined case the chain converges."""

    from dataclasses import replace

    from scatterlib.lobes import flags as FL
    from scatterlib.lobes import mcmc

    spec, data, grid, r = fitted_bin("de", "fixed", [np.log(10.0), 4.0, 0.7], seed=5)
    v = np.array([1e-3, 1.0, 1e-3])  # a poorly determined kappa dragging the others along
    bad = replace(r, cov=1e8 * np.outer(v, v))
    res = mcmc.run(spec, data, grid, bad, seed=[8], settings=mcmc.McmcSettings())
    assert not res.status & FL.MCMC_FAILED, res.error
    assert res.converged


def test_chain_that_refits_its_proposal_to_the_end_of_its_budget(monkeypatch):
    """A chain whose proposal is refitted after every chunk (forced here) reaches the end of its
    step budget with a chain to summarise: the refit that would leave none is not made (it
    left an empty sampler, and emcee's AttributeError stopped the whole fit)."""
    from scatterlib.lobes import flags as FL
    from scatterlib.lobes import mcmc

    monkeypatch.setattr(mcmc, "MIN_INDEPENDENCE_ACCEPTANCE", 1.01)  # every chunk "fails"
    spec, data, grid, r = fitted_bin("sg", "fixed", [np.log(10.0), np.log(8.0)], seed=6)
    res = mcmc.run(spec, data, grid, r, seed=[9], settings=mcmc.McmcSettings(max_steps=50, chunk=20))
    assert res.steps == 50 and not res.converged and res.status & FL.MCMC_NOT_CONVERGED
    assert not res.status & FL.MCMC_FAILED and np.all(np.isfinite(res.median))


@pytest.mark.slow
@pytest.mark.parametrize("independence", [0.0, 0.7], ids=["de_moves", "independence"])
def test_production_moves_sample_a_skewed_target(independence):
    """The moves of mcmc.run (DE moves alone, and with the independence proposal) on a skewed
    target with a hard edge, x0 ~ Gamma(3), x1 | x0 ~ N(0.8 x0, 0.5^2), x2 ~ N(0, 1): the 16-84 %
    half-width of x0 within 4 Monte-Carlo errors of the exact one (sd of a half-width from
    N_eff samples: 0.96 / sqrt(N_eff) of it, N_eff = samples / tau; false alarm 6e-5, fixed
    seed). With emcee 3.1.6's DESnookerMove as 20 % of the moves (as here before) the same chain
    gives it 3.2 % too narrow (4.3 errors), with the snooker move alone 6 % (5.9 errors)."""
    from scipy import stats

    from scatterlib.lobes import mcmc

    def log_prob(X):
        x0 = X[:, 0]
        lp = np.where(x0 > 0, 2.0 * np.log(np.where(x0 > 0, x0, 1.0)) - x0, -np.inf)
        return lp - 0.5 * ((X[:, 1] - 0.8 * x0) / 0.5) ** 2 - 0.5 * X[:, 2] ** 2

    mean = np.array([3.0, 2.4, 0.0])
    cov = np.array([[3.0, 2.4, 0.0], [2.4, 0.8**2 * 3 + 0.25, 0.0], [0.0, 0.0, 1.0]])
    prop = SM.IndependenceMove(mean, cov) if independence else None
    s = SM.EnsembleSampler(10, 3, log_prob, vectorize=True,
                           moves=mcmc.McmcSettings(independence=independence).moves(prop))
    s._random = np.random.mtrand.RandomState(21)
    s.run_mcmc(mean + 0.1 * np.random.default_rng(21).standard_normal((10, 3)), 30000, progress=False)
    tau = np.max(s.get_autocorr_time(tol=0))
    x0 = s.get_chain(discard=int(20 * tau), flat=True)[:, 0]
    q = np.percentile(x0, [16, 84])
    exact = stats.gamma(3.0).ppf([0.16, 0.84])
    half, half_exact = 0.5 * (q[1] - q[0]), 0.5 * (exact[1] - exact[0])
    err = 0.96 / np.sqrt(x0.size / tau)
    assert abs(half / half_exact - 1) < 4 * err, (half / half_exact, err)
