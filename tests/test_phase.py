"""Henyey-Greenstein pdf and sampler (docs/physics.md, Henyey-Greenstein phase function).

Statistical tests use fixed seeds; each chi-square test has a false-alarm rate of 1e-4
(threshold at the 0.9999 quantile), so the 5 g values together alarm with probability 5e-4.
"""

from fractions import Fraction

import numpy as np
import pytest
from scipy import integrate, stats

from scatterlib.phase import hg_cdf, hg_mu, hg_one_minus_mu, hg_pdf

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


def test_textbook_formula_would_fail_at_0999():
    """Documents why: the naive float form has large relative error in 1 - mu at g = 0.999."""
    g, xi = 0.999, np.random.default_rng(14).random(200)
    s = (1 - g * g) / (1 - g + 2 * g * xi)
    naive = 1 - (1 + g * g - s * s) / (2 * g)
    exact = np.array([float(_exact_one_minus_mu(x, g)) for x in xi])
    assert (np.abs(naive - exact) / exact).max() > 1e-10
