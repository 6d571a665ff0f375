"""The lobe model of the whole medium (scatterlib.lobes.lobemodel) on synthetic tables: its
diffusion limit, its far field, finiteness everywhere, range errors, the file round trip.
Built from real fits: tests/statistical/test_lobe_model_fits.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scatterlib.lobes import lobemodel as LM
from scatterlib.lobes import models as M
from scatterlib.theory.pencil import fluence_pencil_diffusion, irradiance_pencil_diffusion
from tests.helpers.lobe_model import synthetic_model as make_synthetic

G = np.array([0.0, 0.5, 0.9])
ALBEDO = np.array([0.5, 0.9, 0.99])
RHO_T = np.arange(6) * 0.5 + 0.25
Z_T = np.arange(12) * 0.5 - 0.75


def synthetic_model(seed=3, amplitude=0.3):
    """A model with smooth random deviations from the diffusion limit at every node."""
    return make_synthetic(G, ALBEDO, RHO_T, Z_T, seed, amplitude)


@pytest.mark.parametrize("lobe", LM.MODELS)
@pytest.mark.parametrize("g, albedo", [(0.0, 0.9), (0.9, 0.99), (0.5, 0.5)])
def test_diffusion_limit_has_the_diffusion_moments(lobe, g, albedo):
    """The limit lobe carries the (softened) diffusion fluence exactly and its mean cosine to
    1e-6, far from the source; its axis is E/|E|."""
    st = 1.0 - albedo * g
    rho = np.array([2.0, 5.0, 0.3]) / st
    z = np.array([6.0, -3.0, 8.0]) / st
    lim = LM.diffusion_limit(lobe, rho, z, g, albedo)
    rho_s = np.hypot(rho, LM.SOFTENING / st)
    phi = fluence_pencil_diffusion(rho_s, z, albedo, g)
    e_rho, e_z = irradiance_pencil_diffusion(rho_s, z, albedo, g)
    e_rho = e_rho * rho / rho_s
    log_amp = lim["log_amp"] + 2 * math.log(st)
    if lobe == "sg":
        lam = np.exp(lim["log_lambda"])
        phi_l = np.exp(M.sg_log_integral(log_amp, lam))
        mc = M.sg_mean_cosine(lam)
    else:
        kappa = np.exp(lim["log_kappa"]) - LM.KAPPA_EPS
        phi_l = np.exp(M.de_log_integral(log_amp, kappa, lim["gamma"]))
        mc = M.de_mean_cosine(kappa, lim["gamma"])
    np.testing.assert_allclose(phi_l, phi, rtol=1e-9)
    np.testing.assert_allclose(mc, np.hypot(e_rho, e_z) / phi, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(lim["theta_p"], np.arctan2(e_rho, e_z), atol=1e-12)


def test_softened_limit_is_diffusion_far_away():
    """Far from the source the softening changes the diffusion fluence by its first order in
    eps^2: R_s - R = eps^2 / 2R, so phi changes by (eps^2 / 2R)(1/l + 1/R) (lengths in mfp)."""
    g, albedo = 0.9, 0.99
    st = 1 - albedo * g
    rho, z = 12.0 / st, 3.0 / st
    lim = LM.diffusion_limit("sg", rho, z, g, albedo)
    phi = np.exp(M.sg_log_integral(lim["log_amp"] + 2 * math.log(st), np.exp(lim["log_lambda"])))
    exact = fluence_pencil_diffusion(rho, z, albedo, g)
    R = math.hypot(12.0, 3.0 - 1.0) / st
    eps = LM.SOFTENING / st
    inv_l = math.sqrt(3 * (1 - albedo) * st)
    first_order = eps ** 2 / (2 * R) * (inv_l + 1 / R)
    assert abs(phi / exact - 1) == pytest.approx(first_order, rel=0.05)


@pytest.mark.parametrize("lobe", LM.MODELS)
def test_far_field_approaches_diffusion(lobe):
    """Outside the nodes' box the deviation decays: at 6 transport mfp beyond it the model's
    fluence and irradiance are the diffusion limit's to 1e-6 (exp(-18) of a 0.3 deviation)."""
    model = synthetic_model()
    g, albedo = 0.5, 0.9
    st = 1 - albedo * g
    rho = np.array([RHO_T[-1] + 6.0, 1.0, 0.0]) / st
    z = np.array([2.0, Z_T[-1] + 6.0, Z_T[0] - 6.0]) / st
    phi, e_rho, e_z = model.at(g, albedo, lobe).fluence_irradiance(rho, z)
    lim = LM.MediumLobes(lobe, g, albedo, RHO_T, Z_T, np.zeros((6, 12, len(LM.COORDS[lobe]))),
                         np.zeros((6, 12, len(LM.COORDS[lobe]))))
    phi_d, er_d, ez_d = lim.fluence_irradiance(rho, z)
    np.testing.assert_allclose(phi, phi_d, rtol=1e-6)
    np.testing.assert_allclose(np.hypot(e_rho, e_z), np.hypot(er_d, ez_d), rtol=1e-5)
    # and the deviation matters inside the box (the test could fail)
    inside = model.at(g, albedo, lobe).fluence_irradiance(2.0 / st, 2.0 / st)[0]
    assert abs(inside / lim.fluence_irradiance(2.0 / st, 2.0 / st)[0] - 1) > 1e-3


def test_model_is_exact_at_the_nodes():
    """At a sweep medium and a node the model's coordinates are limit + the stored deviation."""
    model = synthetic_model()
    i, j, a, b = 1, 2, 3, 7
    g, albedo = G[i], ALBEDO[j]
    st = 1 - albedo * g
    for lobe in LM.MODELS:
        c = model.at(g, albedo, lobe).coordinates(RHO_T[a] / st, Z_T[b] / st)
        lim = LM.diffusion_limit(lobe, RHO_T[a] / st, Z_T[b] / st, g, albedo)
        for k, name in enumerate(LM.COORDS[lobe]):
            want = lim[name] + model.delta[lobe][i, j, a, b, k]
            if name == "theta_p":
                want = LM._wrap(want)
            assert c[name] == pytest.approx(float(want), abs=1e-9)


@pytest.mark.parametrize("lobe", LM.MODELS)
def test_finite_everywhere_in_range(lobe):
    """rho = 0, z < 0, the source point, far away, media at the edges of the sweep: finite."""
    model = synthetic_model()
    rho = np.array([0.0, 0.0, 0.0, 1e-9, 300.0, 0.0])
    z = np.array([0.0, 1.0, -5.0, 1.0 / 0.55, 40.0, 1e3])
    th = np.linspace(0, math.pi, 7)[:, None]
    for g, albedo in [(0.0, 0.5), (0.9, 0.99), (0.0, 0.99), (0.9, 0.5), (0.77, 0.93)]:
        L = model.radiance(rho, z, th, 0.3, g, albedo, lobe)
        assert L.shape == (7, 6) and np.all(np.isfinite(L)) and np.all(L >= 0)
        phi = model.fluence(rho, z, g, albedo, lobe, single=False)
        e_rho, e_z = model.irradiance(rho, z, g, albedo, lobe, single=False)
        assert np.all(np.isfinite(phi)) and np.all(phi >= 0)  # 0: underflow 1000 mfp away
        assert np.all(np.isfinite(e_rho)) and np.all(np.isfinite(e_z))
        assert np.all(np.hypot(e_rho, e_z) <= phi * (1 + 1e-12))


def test_broadcasting_and_media_arrays():
    """Medium arrays broadcast with the coordinates; each (g, albedo) is its own medium."""
    model = synthetic_model()
    rho = np.array([0.5, 1.0, 2.0])
    g = np.array([0.0, 0.5, 0.9])
    phi = model.fluence(rho, 1.0, g, 0.9, single=False)
    for k in range(3):
        assert phi[k] == pytest.approx(float(model.fluence(rho[k], 1.0, g[k], 0.9, single=False)), rel=1e-12)


def test_irradiance_is_the_lobes_first_moment():
    """phi and E from the closed forms equal the numerical moments of the radiance (1000
    Gauss-Legendre nodes in cos theta, 256 in phi: 1e-12 for the smooth SG; the DE's cusp
    exp(-kappa sqrt(1 - p.w)) at its axis limits the quadrature to ~2e-6)."""
    model = synthetic_model()
    g, albedo, rho, z = 0.5, 0.9, 1.3, 2.1
    x, w = np.polynomial.legendre.leggauss(1000)
    th = np.arccos(x)[:, None]
    ph = (np.arange(256) + 0.5) * 2 * math.pi / 256
    for lobe in LM.MODELS:
        L = model.radiance(rho, z, th, ph[None, :], g, albedo, lobe)
        wt = w[:, None] * (2 * math.pi / 256)
        phi = np.sum(L * wt)
        e_rho = np.sum(L * wt * np.sin(th) * np.cos(ph))
        e_z = np.sum(L * wt * np.cos(th))
        phi_m = model.fluence(rho, z, g, albedo, lobe, single=False)
        er_m, ez_m = model.irradiance(rho, z, g, albedo, lobe, single=False)
        tol = 1e-10 if lobe == "sg" else 1e-5
        assert phi_m == pytest.approx(phi, rel=tol)
        assert er_m == pytest.approx(e_rho, rel=tol, abs=tol * phi)
        assert ez_m == pytest.approx(e_z, rel=tol, abs=tol * phi)


@pytest.mark.parametrize("g, albedo", [(0.95, 0.9), (-0.1, 0.9), (0.5, 0.3), (0.5, 0.999)])
def test_medium_outside_the_model_is_an_error(g, albedo):
    model = synthetic_model()
    with pytest.raises(LM.LobeModelError, match="outside the lobe model's range"):
        model.radiance(1.0, 1.0, 0.5, 0.0, g, albedo)


def test_bad_coordinates_are_errors():
    model = synthetic_model()
    with pytest.raises(LM.LobeModelError, match="rho must be >= 0"):
        model.fluence(-1.0, 1.0, 0.5, 0.9)
    with pytest.raises(LM.LobeModelError, match="finite"):
        model.fluence(1.0, np.nan, 0.5, 0.9)
    with pytest.raises(LM.LobeModelError, match="unknown lobe model"):
        model.fluence(1.0, 1.0, 0.5, 0.9, lobe="gauss")


def test_file_round_trip(tmp_path):
    model = synthetic_model()
    model.attrs.update({"format_version": LM.FORMAT_VERSION, "software_version": "x"})
    path = tmp_path / "m.h5"
    model.save(str(path))
    back = LM.LobeModel.load(str(path))
    for m in LM.MODELS:
        np.testing.assert_array_equal(back.delta[m], model.delta[m])
    assert back.fluence(1.0, 2.0, 0.3, 0.7) == model.fluence(1.0, 2.0, 0.3, 0.7)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left


def test_not_a_model_file(tmp_path):
    import h5py

    path = tmp_path / "x.h5"
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "something else"
    with pytest.raises(LM.LobeModelError, match="not a scatterlib lobe model"):
        LM.LobeModel.load(str(path))
    with pytest.raises(LM.LobeModelError, match="cannot read"):
        LM.LobeModel.load(str(tmp_path / "missing.h5"))


def test_packaged_model_loads():
    """The model shipped with scatterlib loads, says where it came from and evaluates."""
    model = LM.LobeModel.load()
    for key in ("software_version", "photons", "config_files", "fit_settings", "created_utc"):
        assert key in model.attrs
    assert model.g.size >= 7 and model.albedo.size >= 7
    phi = model.fluence(1.0, 2.0, 0.75, 0.97, "de", single=False)
    assert np.isfinite(phi) and phi > 0


def test_de_limit_integral_closed_form():
    """The gamma = 0 DE sphere integral in closed form equals the quadrature of
    models.de_log_integral (accurate to ~1e-10) from kappa = 0 to 1e4, across the series' switch."""
    kappa = np.array([0.0, 1e-7, 1e-4, 7.07e-4, 7.08e-4, 1e-2, 0.3, 1.0, 5.0, 30.0, 300.0, 1e4])
    np.testing.assert_allclose(LM._de_log_integral_gamma0(kappa), M.de_log_integral(0.0, kappa, 0.0),
                               rtol=0, atol=1e-9)


def test_lobe_axis_turns_to_the_beam_axis():
    """Below the first node the axis's radial component shrinks with rho: on the beam axis the
    lobe points along +-z (the light is symmetric about the beam), continuously from the node."""
    model = synthetic_model()
    g, albedo = 0.5, 0.9
    st = 1 - albedo * g
    for lobe in LM.MODELS:
        med = model.at(g, albedo, lobe)
        z = np.linspace(-0.5, 5.0, 12) / st
        on_axis = med.coordinates(np.zeros_like(z), z)["theta_p"]
        assert np.all(np.minimum(np.abs(on_axis), np.pi - np.abs(on_axis)) < 1e-12)
        at_node = med.coordinates(RHO_T[0] / st, z)["theta_p"]
        just_inside = med.coordinates(RHO_T[0] * (1 - 1e-9) / st, z)["theta_p"]
        np.testing.assert_allclose(just_inside, at_node, atol=1e-6)
