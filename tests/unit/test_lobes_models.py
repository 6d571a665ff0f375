"""Lobe model formulas: log-space evaluation, sphere integrals, Jacobians, folding, bin averages."""

import numpy as np
import pytest
from scipy.integrate import quad

from scatterlib.lobes import data as D
from scatterlib.lobes import forward as F
from scatterlib.lobes import kernels, mcmc
from scatterlib.lobes import models as M
from scatterlib.lobes import synthetic as S


@pytest.mark.parametrize("lam", [0.0, 1e-12, 1e-6, 1e-3, 0.5, 1.0, 37.0, 700.0, 710.0, 1e4, 1e7])
def test_sg_log_integral_closed_form(lam):
    got = M.sg_log_integral(np.log(3.0), lam)
    assert np.isfinite(got)
    # exact: mu * 2 pi (1 - e^{-2 lam}) / lam, written independently with mpmath-free care
    if lam == 0.0:
        ref = np.log(3.0 * 4 * np.pi)
    elif lam > 50:
        ref = np.log(3.0) + np.log(2 * np.pi / lam)  # e^{-2 lam} below double precision
    else:
        ref = np.log(3.0 * 2 * np.pi * -np.expm1(-2 * lam) / lam)
    assert got == pytest.approx(ref, rel=1e-13, abs=1e-13)


@pytest.mark.parametrize("lam", [0.3, 5.0, 60.0])
def test_sg_log_integral_quadrature(lam):
    val, _ = quad(lambda mu: 2 * np.pi * np.exp(lam * (mu - 1)), -1, 1, epsabs=0, epsrel=1e-13, limit=200)
    assert M.sg_log_integral(0.0, lam) == pytest.approx(np.log(val), abs=1e-12)


@pytest.mark.parametrize(
    "kappa,gamma", [(0.0, 0.0), (1.0, 1.0), (5.0, -2.0), (300.0, 0.5), (1e4, 3.0), (2.0, 10.0), (0.1, -30.0), (50.0, 0.0)]
)
def test_de_log_integral(kappa, gamma):
    def f(s):
        return 4 * np.pi * s * np.exp(-kappa * s * M.exprel(gamma * s))

    brk = min(1.0 / max(kappa, 1e-9), 1.0)
    v1, _ = quad(f, 0, brk, epsabs=0, epsrel=1e-13, limit=400)
    v2, _ = quad(f, brk, np.sqrt(2), epsabs=0, epsrel=1e-13, limit=400)
    got = M.de_log_integral(0.7, kappa, gamma)
    assert np.isfinite(got)
    assert got == pytest.approx(0.7 + np.log(v1 + v2), abs=1e-10)


def test_de_integral_extreme_no_overflow():
    # beta e^{gamma s} would overflow in linear space; the log form stays finite
    got = M.de_log_integral(np.array([800.0, -800.0]), np.array([1e5, 1e-3]), np.array([50.0, -50.0]))
    assert np.all(np.isfinite(got))


def test_de_internal_equals_seed_form():
    s = np.linspace(0, np.sqrt(2), 101)
    for log_a, beta, gamma in [(1.0, -3.0, 2.0), (-2.0, 4.0, -0.7), (0.0, -50.0, 0.01)]:
        log_m, kappa, g = M.de_internal_from_seed(log_a, beta, gamma)
        np.testing.assert_allclose(M.de_log(s, log_m, kappa, g), M.de_log_seed(s, log_a, beta, gamma), atol=1e-9)
        back = M.de_seed_from_internal(log_m, kappa, g)
        np.testing.assert_allclose(back, (log_a, beta, gamma), rtol=1e-12, atol=1e-9)
    # gamma = 0 (a pure cusp) has no seed parameters: finite, huge beta
    la, b, _ = M.de_seed_from_internal(0.0, 2.0, 0.0)
    assert np.isfinite(la) and np.isfinite(b) and abs(b) > 1e11


def test_de_shape_is_the_log_of_the_slope_change_across_the_lobe():
    """eta = models.de_shape: the slope of -log L in s changes by e^eta between s = 0 (where it
    is kappa) and S = 1/(kappa + 1/sqrt 2) (finite differences of de_log); S -> 1/kappa for sharp lobes and
    sqrt 2 (the antipode) for a lobe too broad to fall by e."""
    for kappa, gamma in [(40.0, -5.0), (2.0, 1.5), (0.05, 3.0), (12.0, 0.0)]:
        S_ = 1.0 / (kappa + 2**-0.5)
        h = 1e-6

        def slope(s):
            return -(M.de_log(s + h, 0.0, kappa, gamma) - M.de_log(s - h, 0.0, kappa, gamma)) / (2 * h)

        assert slope(2 * h) == pytest.approx(kappa, rel=1e-4)  # kappa: the slope at the peak
        assert np.log(slope(S_) / kappa) == pytest.approx(float(M.de_shape(kappa, gamma)), rel=1e-5, abs=1e-8)
    assert float(M.de_shape(0.0, 1.0)) == pytest.approx(np.sqrt(2.0))
    assert float(M.de_shape(1e6, 1.0)) == pytest.approx(1e-6, rel=1e-6)


def test_exprel_and_derivative():
    x = np.array([-40.0, -1.0, -0.1000001, -0.0999999, -1e-5, 0.0, 1e-9, 0.05, 0.0999999, 0.1000001, 3.0, 40.0])
    np.testing.assert_allclose(M.exprel(x), np.where(x == 0, 1.0, np.expm1(x) / np.where(x == 0, 1, x)), rtol=1e-14)
    h = 1e-5
    num = (M.exprel(x + h) - M.exprel(x - h)) / (2 * h)
    np.testing.assert_allclose(M.exprel_prime(x), num, rtol=2e-7)


def test_one_minus_cos_no_cancellation():
    delta = np.array([1e-9, 1e-6, 1e-3, 0.5, 3.0])
    for tp in (0.0, 0.7, -2.5, np.pi):
        om = np.stack([np.sin(tp + delta), np.zeros_like(delta), np.cos(tp + delta)], axis=-1)
        # rtol limited by rounding of omega itself (1e-16 absolute on |p - omega| ~ 1e-9);
        # 1 - p.omega computed directly would give 0 at delta = 1e-9
        np.testing.assert_allclose(M.one_minus_cos(om, tp), 2 * np.sin(delta / 2) ** 2, rtol=1e-6)


def test_sg_sharp_log_space_finite():
    t = np.array([0.0, 1e-6, 0.5, 2.0])
    v = M.sg_log(t, 0.0, 1e4)
    assert np.all(np.isfinite(v)) and v[0] == 0 and v[-1] == -2e4


SPECS = [F.ModelSpec(m, v) for m in F.MODELS for v in F.VARIANTS]
XS = {"sg": [0.1, np.log(30.0)], "de": [0.1, 8.0, 1.2]}


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.key)
def test_jacobian_matches_finite_differences(spec):
    grid = D.AngularGrid.uniform(12, 12, 2)
    x = np.array(XS[spec.model] + ([2.6] if spec.variant == "free" else []))
    geom = F.Geometry(grid, 2.6 if spec.variant == "fixed" else None)
    m, J = F.predict(spec, x[None], geom, jac=True)
    for k in range(x.size):
        h = 1e-6
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        num = (F.predict(spec, xp[None], geom)[0] - F.predict(spec, xm[None], geom)[0]) / (2 * h)
        np.testing.assert_allclose(J[0, :, k], num, rtol=1e-5, atol=1e-9 * np.max(np.abs(num)))


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.key)
def test_numba_kernel_matches_numpy(spec):
    grid = D.AngularGrid.uniform(12, 12, 3)
    rng = np.random.default_rng(4)
    x = np.array(XS[spec.model] + ([0.4] if spec.variant == "free" else []))
    L, err = S.gaussian_noise(S.true_radiance(spec, x, grid, 0.4), grid, rng)
    data = D.fold_known_sigma(L, err, grid)
    geom = F.Geometry(grid, 0.4 if spec.variant == "fixed" else None, mask=data.used)
    X = x[None] + 0.01 * rng.standard_normal((7, x.size))
    X[:, 0] -= np.log(data.scale)
    m, Jm = F.predict(spec, X, geom, jac=True)
    r = (m - data.d[data.used]) / data.sigma[data.used]
    loglike = -0.5 * np.sum(r * r, axis=1)
    lp_flat = mcmc.log_probability_factory(spec, data, geom, prior="flat")
    np.testing.assert_allclose(lp_flat(X), loglike, rtol=1e-10)
    # Jeffreys: + log sqrt(det F), F = J^T W J of the bin-averaged model (numpy's Jacobian)
    Jw = Jm / data.sigma[data.used][None, :, None]
    logdet = np.array([0.5 * np.linalg.slogdet(J.T @ J)[1] for J in Jw])
    lp_jeff = mcmc.log_probability_factory(spec, data, geom, prior="jeffreys")
    np.testing.assert_allclose(lp_jeff(X), loglike + logdet, rtol=1e-8)
    # DE shape prior: + log N(eta; 0, 3^2), eta = gamma / (kappa + 1/sqrt 2); none for SG
    lp_shape = mcmc.log_probability_factory(spec, data, geom, prior="jeffreys", de_shape_scale=3.0)
    shape = -0.5 * (X[:, 2] / (X[:, 1] + 2**-0.5) / 3.0) ** 2 if spec.model == "de" else 0.0
    np.testing.assert_allclose(lp_shape(X), loglike + logdet + shape, rtol=1e-8)
    kernels.warm_up()


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.key)
def test_least_squares_kernel_matches_numpy(spec):
    """forward.predict_one (the fused numba kernel of the least squares) == forward.predict
    (numpy), values and Jacobian, at random parameters including gamma in the kernel's series
    range (|gamma| < 1e-3) and a lobe pointing backwards."""
    grid = D.AngularGrid.uniform(12, 12, 3)
    rng = np.random.default_rng(5)
    base = np.array(XS[spec.model] + ([0.4] if spec.variant == "free" else []))
    geom = F.Geometry(grid, 0.4 if spec.variant == "fixed" else None)
    trials = [base + 0.3 * rng.standard_normal(base.size) for _ in range(5)]
    if spec.model == "de":
        trials += [np.r_[base[:2], g, base[3:]] for g in (0.0, 4e-4, -2e-3, -3.0)]
    if spec.variant == "free":
        trials.append(np.r_[base[:-1], 3.0])
    for x in trials:
        m_ref, J_ref = F.predict(spec, x[None], geom, jac=True)
        m, J = F.predict_one(spec, x, geom, jac=True)
        np.testing.assert_allclose(m, m_ref[0], rtol=1e-11, atol=1e-300)
        np.testing.assert_allclose(F.predict_one(spec, x, geom), m, rtol=0, atol=0)
        scale = np.max(np.abs(J_ref[0]), axis=0)
        np.testing.assert_allclose(J, J_ref[0], rtol=1e-7, atol=1e-9 * np.max(scale))


def test_folding_is_exact():
    """chi^2 on the folded half + constant == chi^2 on the full sphere, for any symmetric model."""
    grid = D.AngularGrid.uniform(10, 12, 2)
    rng = np.random.default_rng(0)
    spec = F.ModelSpec("de", "free")
    Lt = S.true_radiance(spec, [0.0, 3.0, 0.5, 0.8], grid)
    L = Lt * (1 + 0.1 * rng.standard_normal(Lt.shape))
    sig = 0.1 * Lt + 0.01 * rng.random(Lt.shape) + 1e-3
    data = D.fold_known_sigma(L, sig, grid, scale=1.0)
    geom = F.Geometry(grid)
    for x in ([0.1, 2.0, 0.3, 0.7], [-0.5, 5.0, -1.0, 1.0]):
        m = F.predict(spec, np.array(x)[None], geom)[0]
        folded = np.sum(((m - data.d) / data.sigma) ** 2) + data.chi2_const
        full = np.sum(((grid.unfold(m) - L) / sig) ** 2)
        assert folded == pytest.approx(full, rel=1e-12)


def test_mirror_pairs_and_solid_angles():
    grid = D.AngularGrid.uniform(36, 36, 3)
    assert grid.foldable and grid.keep.size == 18
    assert np.all(grid.partner == 35 - grid.keep)
    assert grid.solid_angle.sum() == pytest.approx(4 * np.pi, rel=1e-12)
    assert grid.solid_angle_folded.sum() == pytest.approx(4 * np.pi, rel=1e-12)
    np.testing.assert_allclose(grid.w_sub.sum(axis=1), 1.0, rtol=1e-12)
    odd = D.AngularGrid.uniform(6, 5, 2)  # phi bin 2 straddles pi: its own mirror
    assert odd.foldable and list(odd.keep) == [0, 1, 2] and list(odd.partner) == [4, 3, 2]


@pytest.mark.parametrize("model,x,tol", [("sg", [0, np.log(100.0), 0.3], 0.01), ("de", [0, 20.0, 1.5, 0.3], 0.005)])
def test_bin_average_converges(model, x, tol):
    """3 x 3 sub-samples reproduce 12 x 12 bin averages to 1 % (SG lambda = 100) where L > 1e-2 peak."""
    grid = D.AngularGrid.uniform(36, 36, 3)
    spec = F.ModelSpec(model, "free")
    ref = S.true_radiance(spec, x, grid, n_sub=12)
    got = S.true_radiance(spec, x, grid)
    sel = ref > 1e-2 * ref.max()
    assert np.max(np.abs(got[sel] / ref[sel] - 1)) < tol
