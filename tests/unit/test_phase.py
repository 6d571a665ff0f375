"""Henyey-Greenstein pdf and sampler (docs/physics.md, Henyey-Greenstein phase function).

Statistical tests use fixed seeds; each chi-square test has a false-alarm rate of 1e-4
(threshold at the 0.9999 quantile), so the 5 g values together alarm with probability 5e-4.
"""

from fractions import Fraction

import numpy as np
import pytest
from scipy import integrate, stats

from scatterlib.phase import hg_cdf, hg_cos_sin, hg_mu, hg_one_minus_mu, hg_pdf

G_VALUES = [-0.9, 0.0, 0.5, 0.99, 0.999]


@pytest.mark.parametrize("g", G_VALUES + [-0.999])
def test_pdf_normalised_and_mean_cosine(g):
    # integrate in the variable mu with breakpoints near the peak (mu = sign(g))
    pts = [np.sign(g) * (1 - 10.0 ** -k) for k in range(1, 7)] if g else None
    norm = 2 * np.pi * integrate.quad(lambda m: hg_pdf(m, g), -1, 1, points=pts, limit=400)[0]
    mean = 2 * np.pi * integrate.quad(lambda m: m * hg_pdf(m, g), -1, 1, points=pts,
                                      limit=400)[0]
    assert norm == pytest.approx(1.0, abs=1e-9)
    assert mean == pytest.approx(g, abs=1e-9)


@pytest.mark.parametrize("g", G_VALUES)
def test_sampler_mean_cosine(g):
    xi = np.random.default_rng(11).random(400_000)
    mu = hg_mu(xi, g)
    sem = mu.std() / np.sqrt(mu.size)
    assert abs(mu.mean() - g) < 4 * sem  # false alarm 6e-5 per g


@pytest.mark.parametrize("g", G_VALUES)
def test_sampler_chi_square_against_pdf(g):
    """Samples in 50 bins equiprobable under the closed-form CDF follow the pdf."""
    n, nbins = 200_000, 50
    mu = hg_mu(np.random.default_rng(12).random(n), g)
    # bin edges in mu with equal probability under the CDF (invert numerically)
    grid = -1 + 2 * (1 - np.cos(np.linspace(0, np.pi / 2, 200_001)))  # dense near +-1
    grid = np.unique(np.concatenate([grid, -grid]))
    cdf = hg_cdf(grid, g)
    edges = np.interp(np.linspace(0, 1, nbins + 1), cdf, grid)
    edges[0], edges[-1] = -1.0, 1.0
    counts = np.histogram(mu, edges)[0]
    expected = n * np.diff(hg_cdf(edges, g))
    chi2 = np.sum((counts - expected) ** 2 / expected)
    assert chi2 < stats.chi2.ppf(0.9999, nbins - 1), chi2


def _exact_one_minus_mu(xi: float, g: float) -> Fraction:
    """1 - mu of the textbook inversion in exact rational arithmetic (xi, g are binary floats)."""
    x, gg = Fraction(xi), Fraction(g)
    s = (1 - gg * gg) / (1 - gg + 2 * gg * x)
    mu = (1 + gg * gg - s * s) / (2 * gg)
    return 1 - mu


@pytest.mark.parametrize("g", [0.999, 0.9999999, -0.999, 0.3, 1e-8])
def test_one_minus_mu_full_precision(g):
    """The cancellation-free form keeps ~1e-15 relative precision in 1 - mu where the
    textbook float formula loses it all (g = 0.999)."""
    xis = np.random.default_rng(13).random(200)
    got = hg_one_minus_mu(xis, g)
    exact = np.array([float(_exact_one_minus_mu(x, g)) for x in xis])
    rel = np.abs(got - exact) / exact
    assert rel.max() < 4e-15, rel.max()


@pytest.mark.parametrize("g", [0.999, 0.9999999, -0.999, 0.3, 1e-8])
def test_tracer_cos_sin_full_precision(g):
    """The (cos theta, sin theta) pair the tracer rotates with (phase.hg_cos_sin, the function
    tracer_numba calls) against the textbook inversion in exact arithmetic: cos theta within
    4e-15 of the nearer of 1 -+ mu (the side it is computed from, as for 1 - mu above) plus its
    own rounding (half an ulp, 1.2e-16 |mu|); sin theta within 4e-15 relative.
    sin theta from sqrt(1 - mu^2) with mu in float would be wrong by 1e-7 relative at g = 0.999,
    1 - mu = 1e-9 (eps / (1 - mu))."""
    xis = np.random.default_rng(15).random(200)
    for xi in xis:
        c, s = hg_cos_sin(float(xi), g)
        omm = _exact_one_minus_mu(float(xi), g)          # 1 - mu, exact rational
        opm = 2 - omm                                     # 1 + mu
        near = min(omm, opm)
        assert abs(Fraction(c) - (1 - omm)) <= 4e-15 * near + 1.2e-16 * abs(c), (xi, c)
        sin_exact = float(omm * opm) ** 0.5               # sqrt of an exactly rounded product
        assert abs(s - sin_exact) <= 4e-15 * sin_exact, (xi, s, sin_exact)


@pytest.mark.parametrize("g", [-0.999, -0.5, 0.0, 1e-6, 0.5, 0.9, 0.999])
def test_cdf_is_the_integral_of_the_pdf(g):
    """hg_cdf(mu) = 2 pi int_{-1}^{mu} hg_pdf dmu' (adaptive quadrature, breakpoints graded
    towards the peak), at 43 cosines graded towards mu = +-1.

    Tolerance, twice the rounding of both sides, propagated (else 1e-13, the quadrature's):
    a = 1 + g^2 - 2 g mu is off by up to delta_a = 4 eps (1 + |g|)^2 (it cancels near the peak,
    where a = (1 - |g|)^2); the closed form (1 - g^2)/(2 g) (a^(-1/2) - 1/(1 + g)) turns that
    into (1 - g^2)/(2|g|) [a^(-3/2) delta_a / 2 + 2 eps (a^(-1/2) + 1/(1 + g))], and the pdf's
    relative error 1.5 delta_a / a, integrated, into at most 1.5 delta_a / a_min times the
    integral (a_min: the smallest a on [-1, mu]). Largest at g = +-0.999 near the peak (5e-9)
    and at g = 1e-6 (4e-10); a cancellation-free closed form would not lose these digits (see
    the project notes). A wrong factor or sign in hg_cdf is off by far more."""
    eps = np.finfo(float).eps
    mus = np.unique(np.concatenate([-1 + np.geomspace(1e-8, 1, 20), 1 - np.geomspace(1e-8, 1, 20),
                                    [-1.0, 0.0, 1.0]]))
    peak = np.sign(g) if g else 0.0
    delta_a = 4 * eps * (1 + abs(g)) ** 2
    for mu in mus:
        pts = [x for x in peak * (1 - np.geomspace(1e-10, 1, 34)) if -1 < x < mu] or None
        quad = 2 * np.pi * integrate.quad(lambda m: hg_pdf(m, g), -1, mu, points=pts,
                                          limit=400, epsabs=1e-14, epsrel=1e-13)[0]
        tol = 1e-13
        if g:
            a = 1 + g * g - 2 * g * mu
            a_min = a if g > 0 else (1 - abs(g)) ** 2
            closed = (1 - g * g) / (2 * abs(g)) * (0.5 * a ** -1.5 * delta_a
                                                   + 2 * eps * (a ** -0.5 + 1 / (1 + g)))
            tol += 2 * (closed + 1.5 * delta_a / a_min * abs(quad))
        assert float(hg_cdf(mu, g)) == pytest.approx(quad, abs=tol), mu


@pytest.mark.parametrize("g", G_VALUES)
def test_sampler_kolmogorov_smirnov(g):
    """The sampled cosines' empirical CDF against hg_cdf: KS p-value above 1e-4 (false alarm
    1e-4 per g; the exact KS distribution for continuous F)."""
    mu = hg_mu(np.random.default_rng(16).random(100_000), g)
    assert stats.kstest(mu, lambda m: hg_cdf(m, g)).pvalue > 1e-4
