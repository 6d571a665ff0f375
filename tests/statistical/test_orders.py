"""Scattering-order tallies, mean_scatterings and the centred phi grid.

Deterministic checks (fixed seeds; they fail only on a bug):
- order sums: total = uncollided + once + multiply scattered, bin by bin, for every tally,
  both scenes, both estimators, both backends, to rounding (numba: float64 sums of the same
  contributions, tolerance 1e-9 of the tally's largest value; OpenCL: each row rounds every
  contribution to 2^-32 on its own, so the bound is derived from the number of contributions,
  below); the fluence by order sums to once + multiply scattered and its first row is the
  once-scattered fluence; the radiance of the uncollided beam (include_uncollided) is exactly
  the on-axis, theta-bin-0 part;
- the once-scattered radiance lies in phi bin 0 of the centred grid and nowhere else (in the
  first and last bin of the legacy grid);
- numba and OpenCL give the same new tallies with the same seed (tests/statistical/test_opencl.py's
  comparison) and agree statistically with different seeds (tests/statistical/test_opencl_chi2.py's).

Statistical checks against the exact once-scattered light (scatterlib.theory.single):
with the collision estimator each source photon adds at most one once-scattered collision
(its second), of weight w1 = 1 - (1 - albedo) (implicit capture) or 1 (analog), so the count
in a bin is binomial with the exact mean: chi2 with these exact errors over the bins expecting
>= 50 counts is referred to chi2(dof). The file's own batch-means errors are checked with the
project's convention, chi2 against dof x F(dof, 31), over bins expecting >= 160 counts (>= 5
per batch), which also covers the irradiance; and the grid total by a z-test (|z| < 4).
The cut-off sphere (5 mfp, outside the grid) ends photons early and cannot change the
once-scattered light inside the grid (a sphere is convex: a flight ending inside it never
left it). mean_scatterings: within 4 sigma of albedo / (1 - albedo).

False-alarm rates (under the reference laws; the seeds are fixed, so a pass is reproducible):
chi2 tests two-sided at 1e-4 per tail: 6 statistics per pencil case (5 cases), 1 on the legacy
grid, 3 per point case (3 cases), 5 tallies x 2 cases of OpenCL against numba: 100 tails, 1e-2
for the file; z-tests at 4 sigma (6.3e-5 each): 8 grid totals and 7 mean_scatterings cases
(run on both backends with the same photons, so 7 independent): 1e-3. The dof x F(dof, 31)
reference is wider than the law of a sum of independent F(1, 31) terms, so its false-alarm
rate is below the nominal one.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from scatterlib.grid import cylinder_volumes, shell_volumes, solid_angles
from tests.conftest import simulate

ALPHA = 1e-4
NBATCH = 32
PENCIL_GRID = {"n_theta": 18, "n_phi": 4}
POINT_GRID = {"r_max": 4.0, "n_r": 40}
CUTOFF = 5.0  # beyond both grids (pencil extent hypot(1.5, 3) = 3.35 mfp)


# ---------------------------------------------------------------------------------------
# helpers


def _close(actual, expected, atol, what):
    np.testing.assert_allclose(actual, expected, rtol=0, atol=atol, err_msg=what)


def _tolerance(res, backend, scale):
    """Rounding bound of a sum of separately accumulated rows, per bin, normalised.

    numba: float64 sums; 1e-9 of the tally's largest value is far above their rounding and far
    below one contribution. OpenCL: every contribution to every row is rounded to 2^-32 on its
    own, so |total - sum of parts| <= (contributions to the bin, at most 4 x events: four rows)
    x 2^-33 in raw units, divided by N x (smallest bin volume x solid angle)."""
    if backend == "numba":
        return 1e-9 * scale
    ax = res.axes
    if "r" in ax:
        vol = shell_volumes(ax["r"].edges).min()
    else:
        vol = cylinder_volumes(ax["rho"].edges, ax["z"].edges).min()
        if "theta" in ax:
            vol *= solid_angles(ax["theta"].edges, ax["phi"].edges).min()
    return 1e-9 * scale + 4 * res.attrs["events"] * 2.0 ** -33 / (res.attrs["photons"] * vol)


def _sum_check(res, total, parts, backend):
    t = res.tallies
    v = t[total].values
    s = sum(t[p].values for p in parts)
    assert np.abs(v).max() > 0 and all(np.abs(t[p].values).max() > 0 for p in parts), total
    _close(s, v, _tolerance(res, backend, np.abs(v).max()), f"{total} != {' + '.join(parts)}")


# ---------------------------------------------------------------------------------------
# order sums equal the totals


@pytest.mark.parametrize("estimator", ["collision", "track-length"])
def test_pencil_order_sums_equal_totals(estimator, backend):
    kw = dict(scene="pencil", g=0.8, albedo=0.9, photons=3000, seed=3, backend=backend,
              grid={"n_rho": 6, "n_z": 10, "n_theta": 6, "n_phi": 4}, order_split=3)
    res = simulate(estimator=estimator, **kw)
    coll = simulate(estimator="collision", **kw)  # same photons: its irradiance rows are res's
    t = res.tallies
    _sum_check(res, "fluence", ["fluence_uncollided", "fluence_single", "fluence_multiple"],
               backend)
    _sum_check(res, "radiance", ["radiance_single", "radiance_multiple"], backend)
    _sum_check(res, "irradiance_rho", ["irradiance_rho_single", "irradiance_rho_multiple"],
               backend)
    # the uncollided beam's irradiance (collision estimator, u = +z exactly) is its fluence
    for name in ("irradiance_z", "irradiance_z_single", "irradiance_z_multiple"):
        assert t[name].values.tobytes() == coll.tallies[name].values.tobytes(), name
    unc = coll.tallies["fluence_uncollided"].values
    rest = t["irradiance_z"].values - t["irradiance_z_single"].values \
        - t["irradiance_z_multiple"].values
    _close(rest, unc, _tolerance(res, backend, np.abs(t["irradiance_z"].values).max()),
           "irradiance_z - single - multiple != uncollided")
    # the fluence by order 1, 2, >= 3
    order = t["fluence_order"].values
    assert order.shape == (3,) + t["fluence"].values.shape
    assert order[0].tobytes() == t["fluence_single"].values.tobytes()
    tol = _tolerance(res, backend, np.abs(t["fluence_multiple"].values).max())
    _close(order[1] + order[2], t["fluence_multiple"].values, tol, "orders 2 + (>= 3)")
    assert np.all(order[2] > 0) == np.all(t["fluence_multiple"].values > 0)


def test_pencil_uncollided_radiance_is_the_on_axis_theta0_part(backend):
    """include_uncollided: radiance - single - multiple is the uncollided beam, all of it in
    rho bin 0, theta bin 0, phi bin 0, equal there to fluence_uncollided / dOmega."""
    res = simulate(scene="pencil", g=0.8, albedo=0.9, photons=3000, seed=4, backend=backend,
                   include_uncollided=True, grid={"n_rho": 6, "n_z": 10, "n_theta": 6,
                                                  "n_phi": 4})
    t = res.tallies
    rest = t["radiance"].values - t["radiance_single"].values - t["radiance_multiple"].values
    expected = np.zeros_like(rest)
    dom = solid_angles(res.axes["theta"].edges, res.axes["phi"].edges)
    expected[0, :, 0, 0] = t["fluence_uncollided"].values[0] / dom[0, 0]
    assert expected.max() > 0
    _close(rest, expected, _tolerance(res, backend, t["radiance"].values.max()),
           "uncollided radiance")


@pytest.mark.parametrize("estimator", ["collision", "track-length"])
def test_point_order_sums_equal_totals(estimator, backend):
    kw = dict(scene="point", g=0.5, albedo=0.9, photons=3000, seed=5, backend=backend,
              grid={"r_max": 5.0, "n_r": 20}, orders=True, order_split=4)
    res = simulate(estimator=estimator, **kw)
    coll = simulate(estimator="collision", **kw)
    t = res.tallies
    _sum_check(res, "fluence", ["fluence_uncollided", "fluence_single", "fluence_multiple"],
               backend)
    # the uncollided light's radial irradiance (collision estimator, u = r-hat to rounding)
    # is its fluence
    rest = t["irradiance_r"].values - t["irradiance_r_single"].values \
        - t["irradiance_r_multiple"].values
    _close(rest, coll.tallies["fluence_uncollided"].values,
           _tolerance(res, backend, t["irradiance_r"].values.max()), "irradiance_r")
    order = t["fluence_order"].values
    assert order.shape == (4, 20)
    assert order[0].tobytes() == t["fluence_single"].values.tobytes()
    _close(order[1:].sum(axis=0), t["fluence_multiple"].values,
           _tolerance(res, backend, t["fluence_multiple"].values.max()), "orders 2..(>= 4)")


@pytest.mark.parametrize("estimator", ["collision", "track-length"])
def test_orders_off_and_defaults(estimator, backend):
    """orders: on by default for the pencil scene, off for the point scene; off writes none
    of the order tallies and leaves the totals and their errors bitwise unchanged (same
    seed; OpenCL forms a total with orders on as the integer sum of its uncollided part, the
    once and the multiply scattered bins, so this checks that sum)."""
    kw = dict(g=0.8, albedo=0.9, photons=2000, seed=6, estimator=estimator, backend=backend)
    pen_on = simulate(scene="pencil", grid={"n_rho": 6, "n_z": 10, "n_theta": 6, "n_phi": 4},
                      **kw)
    pen_off = simulate(scene="pencil", orders=False,
                       grid={"n_rho": 6, "n_z": 10, "n_theta": 6, "n_phi": 4}, **kw)
    pt_off = simulate(scene="point", **kw)
    pt_on = simulate(scene="point", orders=True, **kw)
    assert pen_on.attrs["orders"] == 1 and pt_off.attrs["orders"] == 0
    assert set(pen_on.tallies) - set(pen_off.tallies) == {
        "radiance_single", "radiance_multiple", "fluence_single", "fluence_multiple",
        "irradiance_rho_single", "irradiance_rho_multiple", "irradiance_z_single",
        "irradiance_z_multiple"}
    assert set(pt_on.tallies) - set(pt_off.tallies) == {
        "fluence_uncollided", "fluence_single", "fluence_multiple", "irradiance_r_single",
        "irradiance_r_multiple"}
    for on, off in ((pen_on, pen_off), (pt_on, pt_off)):
        for name, t in off.tallies.items():
            assert t.values.tobytes() == on.tallies[name].values.tobytes(), name
            assert t.errors.tobytes() == on.tallies[name].errors.tobytes(), name
        for name in ("absorbed", "escaped", "mean_z", "mean_r2", "mean_scatterings"):
            assert off.attrs[name] == on.attrs[name], name


# ---------------------------------------------------------------------------------------
# the once-scattered light against the closed form


def _w1(albedo, weighting):
    """Weight of a once-scattered photon at its second collision."""
    return 1.0 - (1.0 - albedo) if weighting == "implicit" else 1.0


def _exact_chi2(values, exact, vol, photons, w1, min_count=50):
    """(chi2, dof, lo, hi) with the exact binomial errors of a once-per-photon tally."""
    count = exact * photons * vol / w1
    m = count >= min_count
    p = count / photons
    sigma = w1 * np.sqrt(photons * p * (1 - p)) / (photons * vol)
    chi2 = float(np.sum(((values - exact) / np.where(m, sigma, 1.0))[m] ** 2))
    dof = int(m.sum())
    return chi2, dof, stats.chi2.ppf(ALPHA, dof), stats.chi2.ppf(1 - ALPHA, dof)


def _batch_chi2(values, errors, exact, mask):
    """(chi2, dof, lo, hi) with the file's batch-means errors, reference dof x F(dof, 31)."""
    m = mask & (errors > 0)
    chi2 = float(np.sum(((values - exact)[m] / errors[m]) ** 2))
    dof = int(m.sum())
    return (chi2, dof, dof * stats.f.ppf(ALPHA, dof, NBATCH - 1),
            dof * stats.f.ppf(1 - ALPHA, dof, NBATCH - 1))


def _total_z(values, exact, vol, photons, w1):
    """z of the grid total of a once-per-photon tally (exact binomial error)."""
    s, x = float(np.sum(values * vol)), float(np.sum(exact * vol))
    p = x / w1  # expected once-scattered collisions in the grid per photon
    return (s - x) / (w1 * np.sqrt(p * (1 - p) / photons))


def _report(rows):
    text = "; ".join(f"{n}: chi2/dof {c / max(d, 1):.3f} (dof {d}, [{lo / max(d, 1):.3f}, "
                     f"{hi / max(d, 1):.3f}])" for n, c, d, lo, hi in rows)
    print(text)
    assert all(d >= 10 and lo < c < hi for _, c, d, lo, hi in rows), text


COARSE = {"n_rho": 5, "n_z": 10, "n_theta": 6, "n_phi": 4}  # isotropic light: fewer bins
PENCIL_CASES = [  # (g, albedo, weighting, photons, grid)
    (0.9, 0.5, "implicit", 200_000, PENCIL_GRID),
    (-0.7, 0.9, "implicit", 200_000, PENCIL_GRID),
    (0.99, 0.999, "implicit", 200_000, PENCIL_GRID),
    (-0.99, 0.5, "analog", 200_000, PENCIL_GRID),
    (0.0, 0.999, "implicit", 100_000, COARSE),
]


@pytest.mark.slow
@pytest.mark.parametrize("g,albedo,weighting,photons,grid", PENCIL_CASES,
                         ids=lambda v: "grid" if isinstance(v, dict) else str(v))
def test_pencil_single_against_closed_form(g, albedo, weighting, photons, grid):
    """fluence_single, the theta distribution of radiance_single summed over phi (all of it
    in phi bin 0 of the centred grid), irradiance_{rho,z}_single against the exact cell
    averages."""
    from scatterlib import theory as th

    res = simulate(scene="pencil", g=g, albedo=albedo, weighting=weighting, photons=photons,
                   seed=101, cutoff_radius=CUTOFF, grid=grid)
    t, ax = res.tallies, res.axes
    re, ze, te, pe = (ax[k].edges for k in ("rho", "z", "theta", "phi"))
    assert ax["phi"].attrs["edges_layout"] == "centred" and pe[0] < 0
    vol = cylinder_volumes(re, ze)
    w1 = _w1(albedo, weighting)
    # the once-scattered light is a delta at phi = 0: phi bin 0 holds all of it
    rad = t["radiance_single"]
    assert np.all(rad.values[..., 1:] == 0) and rad.values[..., 0].max() > 0
    assert np.all(t["radiance_multiple"].values[..., 1:].sum(axis=(0, 1, 2)) > 0)
    dom = solid_angles(te, pe)
    band = np.sum(rad.values * dom, axis=-1)
    band_err = np.sqrt(np.sum((rad.errors * dom) ** 2, axis=-1))
    exact_band = th.fluence_single_pencil_theta_bins(re, ze, te, albedo, g)
    exact_phi = th.fluence_single_pencil_bins(re, ze, albedo, g)
    e_rho, e_z = th.irradiance_single_pencil_bins(re, ze, albedo, g)
    well = exact_phi * photons * vol / w1 >= 160
    fl = t["fluence_single"]
    rows = [
        ("fluence (exact errors)", *_exact_chi2(fl.values, exact_phi, vol, photons, w1)),
        ("theta bands (exact errors)",
         *_exact_chi2(band, exact_band, vol[:, :, None], photons, w1)),
        ("fluence (batch errors)", *_batch_chi2(fl.values, fl.errors, exact_phi, well)),
        ("theta bands (batch errors)",
         *_batch_chi2(band, band_err, exact_band,
                      exact_band * photons * vol[:, :, None] / w1 >= 160)),
        ("irradiance_rho (batch errors)", *_batch_chi2(
            t["irradiance_rho_single"].values, t["irradiance_rho_single"].errors, e_rho, well)),
        ("irradiance_z (batch errors)", *_batch_chi2(
            t["irradiance_z_single"].values, t["irradiance_z_single"].errors, e_z, well)),
    ]
    _report(rows)
    z = _total_z(fl.values, exact_phi, vol, photons, w1)
    assert abs(z) < 4, z


def test_pencil_single_on_legacy_phi_grid():
    """Legacy phi edges (0 is an edge): the ridge lies in the first and last phi bins only,
    and their sum gives the same theta distribution as the closed form."""
    from scatterlib import theory as th

    g, albedo, photons = 0.9, 0.5, 100_000
    res = simulate(scene="pencil", g=g, albedo=albedo, photons=photons, seed=102,
                   cutoff_radius=CUTOFF, grid={**PENCIL_GRID, "phi_edges": "legacy"})
    ax, rad = res.axes, res.tallies["radiance_single"]
    re, ze, te, pe = (ax[k].edges for k in ("rho", "z", "theta", "phi"))
    assert ax["phi"].attrs["edges_layout"] == "legacy" and pe[0] == 0.0
    assert np.all(rad.values[..., 1:-1] == 0)
    assert rad.values[..., 0].max() > 0 and rad.values[..., -1].max() > 0
    dom = solid_angles(te, pe)
    band = np.sum(rad.values * dom, axis=-1)
    exact = th.fluence_single_pencil_theta_bins(re, ze, te, albedo, g)
    vol = cylinder_volumes(re, ze)[:, :, None]
    _report([("theta bands, legacy phi (exact errors)",
              *_exact_chi2(band, exact, vol, photons, _w1(albedo, "implicit")))])


POINT_CASES = [  # (g, albedo, weighting, photons)
    (0.9, 0.5, "implicit", 100_000),
    (-0.99, 0.999, "implicit", 100_000),
    (0.0, 0.9, "analog", 100_000),
]


@pytest.mark.slow
@pytest.mark.parametrize("g,albedo,weighting,photons", POINT_CASES)
def test_point_single_against_closed_form(g, albedo, weighting, photons):
    from scatterlib import theory as th

    res = simulate(scene="point", g=g, albedo=albedo, weighting=weighting, photons=photons,
                   seed=103, cutoff_radius=CUTOFF, orders=True, grid=POINT_GRID)
    t, re = res.tallies, res.axes["r"].edges
    vol = shell_volumes(re)
    w1 = _w1(albedo, weighting)
    exact = th.fluence_single_point_bins(re, albedo, g)
    e_r = th.irradiance_single_point_bins(re, albedo, g)
    fl, ir = t["fluence_single"], t["irradiance_r_single"]
    well = exact * photons * vol / w1 >= 160
    _report([
        ("fluence (exact errors)", *_exact_chi2(fl.values, exact, vol, photons, w1)),
        ("fluence (batch errors)", *_batch_chi2(fl.values, fl.errors, exact, well)),
        ("irradiance_r (batch errors)", *_batch_chi2(ir.values, ir.errors, e_r, well)),
    ])
    z = _total_z(fl.values, exact, vol, photons, w1)
    assert abs(z) < 4, z


# ---------------------------------------------------------------------------------------
# mean_scatterings


@pytest.mark.parametrize("scene,g,albedo,weighting,photons", [
    ("pencil", 0.9, 0.5, "implicit", 20_000),
    ("pencil", -0.7, 0.99, "implicit", 5_000),
    ("point", 0.0, 0.999, "implicit", 1_000),
    ("pencil", 0.99, 0.9, "implicit", 5_000),
    ("point", 0.0, 0.9, "implicit", 20_000),
    ("point", -0.99, 0.3, "analog", 40_000),
    ("pencil", 0.5, 0.95, "analog", 20_000),
])
def test_mean_scatterings_is_albedo_over_one_minus_albedo(scene, g, albedo, weighting, photons,
                                                          backend):
    """Absorbed-weight-weighted mean number of scatterings within 4 sigma of a/(1 - a)
    (cut-off sphere at 500 mfp: the escaped weight, which the attribute leaves out, is below
    1e-12 in every case and is checked to be 0)."""
    from scatterlib.theory import mean_scatterings

    res = simulate(scene=scene, g=g, albedo=albedo, weighting=weighting, photons=photons,
                   seed=104, backend=backend,
                   grid={"n_theta": 2, "n_phi": 2} if scene == "pencil" else {})
    a = res.attrs
    assert a["escaped"] == 0
    z = (a["mean_scatterings"] - mean_scatterings(albedo)) / a["mean_scatterings_err"]
    print(f"{scene} g={g} albedo={albedo} {weighting}: mean_scatterings "
          f"{a['mean_scatterings']:.5g} +- {a['mean_scatterings_err']:.2g}, exact "
          f"{mean_scatterings(albedo):.5g}, z = {z:+.2f}")
    assert abs(z) < 4, z


def test_mean_scatterings_limits():
    """albedo 0: every photon is absorbed at its first collision, unscattered: exactly 0.
    albedo 1: nothing is absorbed, so the absorbed-weight mean is 0 (exact value infinite;
    inspect says so)."""
    for albedo in (0.0, 1.0):
        res = simulate(scene="point", g=0.5, albedo=albedo, photons=500, seed=105,
                       cutoff_radius=20.0 if albedo == 1 else 500.0)
        assert res.attrs["mean_scatterings"] == 0.0 and res.attrs["mean_scatterings_err"] == 0.0


# ---------------------------------------------------------------------------------------
# numba and OpenCL


@pytest.fixture
def opencl_backend():
    """The conftest ``backend`` fixture's rule for OpenCL alone: skipped without a device,
    a failure under CI."""
    import os

    from tests.conftest import opencl_available

    if not opencl_available():
        msg = "no OpenCL device (install PoCL: pip install 'pyopencl[pocl]')"
        if os.environ.get("CI"):
            pytest.fail(f"{msg}; CI must have one")
        pytest.skip(msg)
    return "opencl"


@pytest.mark.opencl
@pytest.mark.parametrize("kw", [
    dict(scene="pencil", g=0.9, albedo=0.9, order_split=4),
    dict(scene="pencil", g=-0.5, albedo=0.8, estimator="track-length", order_split=3,
         grid_phi="legacy"),
    dict(scene="point", g=0.3, albedo=0.9, orders=True, order_split=5),
    dict(scene="point", g=0.9, albedo=0.7, orders=True, estimator="track-length"),
], ids=["pencil-split", "pencil-track-legacy", "point-split", "point-track"])
def test_same_seed_order_tallies_as_numba(kw, opencl_backend):
    """tests/statistical/test_opencl.py's same-seed comparison (every tally to 1e-8, the same bins
    non-empty, scalars to 1e-11) on the order tallies, mean_scatterings included."""
    from tests.statistical.test_opencl import _assert_same_tallies

    kw = dict(kw)
    if kw["scene"] == "pencil":
        grid = {"n_rho": 6, "n_z": 10, "n_theta": 6, "n_phi": 4,
                "phi_edges": kw.pop("grid_phi", "centred")}
    else:
        grid = {"n_r": 20, "r_max": 5.0}
    nb = _assert_same_tallies(kw, grid, 3000)
    assert "fluence_single" in nb.tallies
    if kw.get("order_split"):
        assert "fluence_order" in nb.tallies


@pytest.mark.opencl
@pytest.mark.parametrize("g,albedo", [(0.9, 0.5), (-0.7, 0.99)])
def test_point_order_tallies_agree_with_other_seeds(g, albedo, opencl_backend):
    """tests/statistical/test_opencl_chi2.py's chi-square (both tails, dof x F(dof, 31), 1e-4 per
    tail; bins with signal in one run only checked as in tests/helpers/compare.py) on the point
    scene's order tallies (its own cases run the pencil ones: on by default)."""
    from tests.statistical.test_opencl_chi2 import PHOTONS, chi2_both_tails

    kw = dict(scene="point", g=g, albedo=albedo, photons=PHOTONS[albedo], batches=NBATCH,
              orders=True, grid={"n_r": 20})
    nb = simulate(backend="numba", seed=41, **kw)
    cl = simulate(backend="opencl", seed=42, **kw)
    names = [n for n in nb.tallies if n.endswith(("_single", "_multiple", "_uncollided"))]
    assert len(names) == 5
    rows = [(n, *chi2_both_tails(nb, cl, n)) for n in names]
    report = "; ".join(f"{n}: {c.describe()}, chi2 in [{lo:.1f}, {hi:.1f}]" for n, c, lo, hi in rows)
    print(report)
    assert all(c.dof > 0 and lo < c.chi2 < hi and c.one_sided_ok() for _, c, lo, hi in rows), report


def test_inspect_prints_mean_scatterings_against_exact(tmp_path, capsys):
    from scatterlib.cli import main
    from scatterlib.io import read_result

    out = tmp_path / "o.h5"
    assert main(["simulate", "--photons", "2000", "--albedo", "0.8", "-o", str(out),
                 "--quiet", "--set", "grid.n_theta=2", "--set", "grid.n_phi=2"]) == 0
    capsys.readouterr()
    assert main(["inspect", str(out)]) == 0
    text = capsys.readouterr().out
    a = read_result(out).attrs
    z = (a["mean_scatterings"] - 4.0) / a["mean_scatterings_err"]
    line = next(x for x in text.splitlines() if x.strip().startswith("mean_scatterings"))
    assert "exact albedo/(1 - albedo) = 4" in line and f"({z:+.1f} sigma)" in line, line
    assert "phi 2 bins in [-1.571, 4.712] rad (centred)" in text
