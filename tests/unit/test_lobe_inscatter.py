"""In-scattering of the lobe models (scatterlib.lobes.inscatter) and of the once-scattered light
(scatterlib.theory.single.inscatter_single_pencil), against direct quadratures (scipy's adaptive
quad, independent of the closed-form azimuthal kernel and of the tabulation) and against the
exact once-scattered fluence and irradiance. Deterministic: fixed draws, no statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from scatterlib.lobes import models as M
from scatterlib.lobes.inscatter import LobeInscatter, hg_azimuthal_kernel
from scatterlib.phase import hg_pdf
from scatterlib.theory.single import (fluence_single_pencil, inscatter_single_pencil,
                                      irradiance_single_pencil)


def _azimuthal(ts, T, g):
    f = lambda ph: hg_pdf(math.cos(ts) * math.cos(T) + math.sin(ts) * math.sin(T) * math.cos(ph), g)
    return 2.0 * quad(f, 0.0, math.pi, limit=400, epsrel=1e-12)[0]


@pytest.mark.parametrize("g", [0.0, 0.5, 0.95, -0.4])
def test_azimuthal_kernel_is_the_azimuthal_integral(g):
    for ts, T in [(0.3, 0.5), (1.0, 1.0), (0.01, 2.0), (2.5, 0.4), (0.0, 1.2), (math.pi, 0.7),
                  (0.8, 0.0)]:
        assert float(hg_azimuthal_kernel(ts, T, g)) == pytest.approx(_azimuthal(ts, T, g),
                                                                       rel=1e-9)


def _lobe(model, p, ts):
    t = 2.0 * math.sin(0.5 * ts) ** 2
    if model == "sg":
        return math.exp(float(M.sg_log(t, p["log_mu"], p["lambda"])))
    return math.exp(float(M.de_log(math.sqrt(t), p["log_m"], p["kappa"], p["gamma"])))


def _direct(model, p, T, g):
    """int L(w') p(w . w') dw' by nested adaptive quadrature (polar angle from the lobe axis,
    azimuth numerically)."""
    inner = lambda ts: _azimuthal(ts, T, g) * _lobe(model, p, ts) * math.sin(ts)
    pts = sorted({min(max(T, 1e-9), math.pi - 1e-9), 1e-3, 1e-2, 0.1})
    return quad(inner, 0.0, math.pi, points=pts, limit=2000, epsrel=1e-10)[0]


# the tables' stated accuracy (docs/lobe-model.md): SG 2e-3, DE 2e-2, the linear interpolation
# of log Fhat over the (kappa, gamma) grid; measured worst over these draws 8e-4 and 1.0e-2,
# of the moments 1e-4 and 4e-3 (the lobe model's own error is ~10 %)
TOL = {"sg": 2e-3, "de": 2e-2}
TOL_MOMENTS = {"sg": 2e-3, "de": 1e-2}


@pytest.mark.parametrize("model", ["sg", "de"])
@pytest.mark.parametrize("g", [0.0, 0.3, 0.8, 0.95])
def test_table_matches_direct_quadrature(model, g):
    tab = LobeInscatter(model, g)
    rng = np.random.default_rng(2)
    for _ in range(8):
        if model == "sg":
            p = {"log_mu": -1.3, "lambda": 10 ** rng.uniform(-1, 3.5)}
        else:
            p = {"log_m": -1.3, "kappa": 10 ** rng.uniform(-1, 2.5), "gamma": rng.uniform(-6, 2)}
        T = rng.uniform(0, math.pi) if rng.random() < 0.6 else rng.uniform(0, 0.2)
        got = math.exp(float(tab.log_inscatter({k: np.float64(v) for k, v in p.items()}, T)))
        assert got == pytest.approx(_direct(model, p, T, g), rel=TOL[model]), (p, T)


@pytest.mark.parametrize("model, p", [("sg", {"log_mu": 0.0, "lambda": 30.0}),
                                      ("sg", {"log_mu": 0.0, "lambda": 0.3}),
                                      ("de", {"log_m": 0.0, "kappa": 12.0, "gamma": -1.5}),
                                      ("de", {"log_m": 0.0, "kappa": 2.0, "gamma": 0.8})])
@pytest.mark.parametrize("g", [0.0, 0.6, 0.9])
def test_moments_funk_hecke(model, p, g):
    """Scattering keeps the lobe's power and multiplies its mean cosine by g (Funk-Hecke:
    HG's first Legendre coefficient is g): int Fhat dOmega = 1, int cos(Theta) Fhat = g <mu>."""
    tab = LobeInscatter(model, g)
    x, w = np.polynomial.legendre.leggauss(64)
    th = np.concatenate([0.5 * (b - a) * (x + 1) + a for a, b in
                         zip(tab.theta[:-1], tab.theta[1:])])
    wt = np.concatenate([0.5 * (b - a) * w for a, b in zip(tab.theta[:-1], tab.theta[1:])])
    f = np.exp(tab.log_fhat(p, th))
    mean_cos = (M.sg_mean_cosine(p["lambda"]) if model == "sg"
                else M.de_mean_cosine(p["kappa"], p["gamma"]))
    assert 2 * math.pi * np.sum(wt * np.sin(th) * f) == pytest.approx(1.0, rel=TOL_MOMENTS[model])
    assert 2 * math.pi * np.sum(wt * np.sin(th) * np.cos(th) * f) == pytest.approx(
        g * float(mean_cos), rel=TOL_MOMENTS[model], abs=1e-5)


def test_limits_isotropic_and_narrow():
    """g = 0: isotropic whatever the lobe; a lobe far narrower than the phase function's peak:
    Fhat -> p_HG(cos Theta); the sphere integral is the closed form's (SG)."""
    th = np.linspace(0, math.pi, 50)
    for model, p in [("sg", {"log_mu": 0.0, "lambda": 200.0}),
                     ("de", {"log_m": 0.0, "kappa": 50.0, "gamma": 0.5})]:
        f = np.exp(LobeInscatter(model, 0.0).log_fhat(p, th))
        np.testing.assert_allclose(f, 1 / (4 * math.pi), rtol=1e-9)
    g = 0.7
    f = np.exp(LobeInscatter("sg", g).log_fhat({"lambda": 1e5}, th))
    np.testing.assert_allclose(f, hg_pdf(np.cos(th), g), rtol=1e-3)
    tab = LobeInscatter("de", g)
    p = {"log_m": 0.4, "kappa": 5.0, "gamma": -0.7}
    want = math.log(2 * math.pi * quad(lambda t: _lobe("de", p, t) * math.sin(t), 0, math.pi,
                                       limit=400, epsrel=1e-12)[0])
    assert float(tab.log_integral({k: np.float64(v) for k, v in p.items()})) == pytest.approx(
        want, abs=2e-3)


# --------------------------------------------------------------------------- #
# the once-scattered light's in-scattering (order 2's source)
# --------------------------------------------------------------------------- #
def _single_direct(rho, z, wr, wz, albedo, g):
    length = math.atan2(rho, -z)
    f = lambda e: (hg_pdf(-math.cos(e), g) * hg_pdf(wr * math.sin(e) - wz * math.cos(e), g)
                   * math.exp(-rho / math.tan(0.5 * e)))
    peak = math.atan2(wr, -wz)
    v = quad(f, 0, length, points=[peak] if 0 < peak < length else None, limit=2000,
             epsabs=0, epsrel=1e-12)[0]
    return albedo * math.exp(-z) / rho * v


@pytest.mark.parametrize("g", [0.0, 0.5, 0.9, 0.95, 0.99])
def test_single_inscatter_matches_direct_quadrature(g):
    """Against adaptive quadrature of the same integral: 1e-4 (measured worst 4e-5), positions
    from 1e-3 to 10 mfp off the beam, in front of and behind its entry point."""
    rng = np.random.default_rng(1)
    for _ in range(40):
        rho, z = 10 ** rng.uniform(-3, 1), rng.uniform(-3, 10)
        w = rng.standard_normal(3)
        w /= np.linalg.norm(w)
        got = float(inscatter_single_pencil(rho, z, w[0], w[2], 0.9, g))
        assert got == pytest.approx(_single_direct(rho, z, w[0], w[2], 0.9, g), rel=1e-4)


@pytest.mark.parametrize("rho, z", [(0.5, 1.0), (2.0, -1.0), (0.1, 4.0), (3.0, 6.0)])
def test_single_inscatter_moments_are_the_exact_fluence_and_irradiance(rho, z):
    """Integrated over the outgoing direction: phi_1 (the phase function is normalised); its
    first moment: g E_1 (scatterlib.theory.single's exact values); product Gauss rule over the
    sphere (the azimuth of w about rho-hat matters through wr only)."""
    albedo, g = 0.8, 0.5
    mu, wmu = np.polynomial.legendre.leggauss(200)
    ph, wph = np.polynomial.legendre.leggauss(200)
    ph, wph = math.pi * (ph + 1), math.pi * wph
    s = np.sqrt(1 - mu ** 2)
    wr = s[:, None] * np.cos(ph)[None, :]
    wz = np.broadcast_to(mu[:, None], wr.shape)
    w = wmu[:, None] * wph[None, :]
    f = inscatter_single_pencil(rho, z, wr, wz, albedo, g)
    phi = fluence_single_pencil(rho, z, albedo, g)
    e_rho, e_z = irradiance_single_pencil(rho, z, albedo, g)
    assert np.sum(w * f) == pytest.approx(float(phi), rel=1e-5)
    assert np.sum(w * f * wr) == pytest.approx(g * float(e_rho), rel=1e-4, abs=1e-9)
    assert np.sum(w * f * wz) == pytest.approx(g * float(e_z), rel=1e-4, abs=1e-9)


def test_single_inscatter_errors_and_shapes():
    from scatterlib.theory._params import TheoryParameterError

    assert inscatter_single_pencil(np.ones((3, 1)), np.ones(4), 0.0, 1.0, 0.9, 0.5).shape == (3, 4)
    assert np.isfinite(inscatter_single_pencil(0.0, 2.0, 0.6, 0.8, 0.9, 0.5))   # on the beam
    assert float(inscatter_single_pencil(1.0, 1.0, 0.0, 1.0, 0.0, 0.5)) == 0.0
    with pytest.raises(TheoryParameterError):
        inscatter_single_pencil(-1.0, 1.0, 0.0, 1.0, 0.9, 0.5)
    with pytest.raises(TheoryParameterError):
        inscatter_single_pencil(1.0, np.nan, 0.0, 1.0, 0.9, 0.5)
