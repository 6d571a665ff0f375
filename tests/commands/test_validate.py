"""scatterlib validate: CLI plumbing on synthetic files, and real simulations against the
exact solution with stated false-alarm rates."""

from __future__ import annotations

import csv

import h5py
import numpy as np
import pytest

from scatterlib import theory as th
from scatterlib.cli import main
from scatterlib.grid import Axis
from scatterlib.io import write_result
from scatterlib.tally import Result, Tally


def _point_file(path, albedo, g, rel_err=1e-3, seed=0):
    """Synthetic point file: exact shell averages + Gaussian noise of rel_err."""
    edges = np.linspace(0, 5, 21)
    exact = th.shell_average(lambda r: th.fluence_exact(r, albedo, g), edges)
    rng = np.random.default_rng(seed)
    err = rel_err * exact
    vals = exact + err * rng.standard_normal(exact.size)
    t = {"fluence": Tally(vals, err, ("r",), "mfp^-2", "fluence"),
         "irradiance_r": Tally(0 * vals, 0 * vals + 1e-9, ("r",), "mfp^-2", "E.r")}
    res = Result(t, {"r": Axis("r", edges, "mfp", "radius")},
                 {"scene": "point", "g": g, "albedo": albedo, "photons": 1e6})
    write_result(path, res)
    return path


def _pencil_file(path, albedo=0.9, g=0.9):
    re, ze = np.linspace(0, 1.5, 7), np.linspace(-1, 3, 9)
    phi = th.fluence_pencil_diffusion_bins(re, ze, albedo, g) * 1.3
    er, ez = th.irradiance_pencil_diffusion_bins(re, ze, albedo, g)
    u = th.pencil_uncollided_bin_average(re, ze)
    dims = ("rho", "z")
    t = {"fluence": Tally(phi, 0.01 * phi, dims, "mfp^-2", "fluence"),
         "fluence_uncollided": Tally(u, 0 * u, dims, "mfp^-2", "uncollided"),
         "irradiance_rho": Tally(er, 0 * er + 1e-6, dims, "mfp^-2", "E_rho"),
         "irradiance_z": Tally(ez + u, 0 * ez + 1e-6, dims, "mfp^-2", "E_z")}
    axes = {"rho": Axis("rho", re, "mfp", "rho"), "z": Axis("z", ze, "mfp", "z")}
    write_result(path, Result(t, axes, {"scene": "pencil", "g": g, "albedo": albedo, "photons": 1e6}))
    return path


def test_validate_writes_figures_and_table(tmp_path, capsys):
    files = [str(_point_file(tmp_path / f"p{a}.h5", a, 0.0, seed=i)) for i, a in enumerate((0.5, 0.9))]
    files.append(str(_point_file(tmp_path / "q.h5", 0.9, 0.5)))
    files.append(str(_pencil_file(tmp_path / "pen.h5")))
    out = tmp_path / "out"
    assert main(["validate", *files, "--out-dir", str(out)]) == 0
    err = capsys.readouterr().err
    assert "validate:" in err and "chi2/dof" in err
    for name in ("point_fluence_g0", "point_fluence_g0.5", "pencil_irradiance_g0.9_a0.9",
                 "pencil_fluence_ratio_g0.9_a0.9"):
        for ext in ("png", "pdf"):
            assert (out / f"{name}.{ext}").stat().st_size > 1000
    with open(out / "validation_table.csv") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    assert len(rows) == 3 * 4  # three files x (3 models + simulation)
    sim = [r for r in rows if r["model"] == "simulation"]
    for r in sim:  # synthetic noise is independent Gaussian: chi2/dof ~ 1
        assert 0.2 < float(r["chi2_per_dof"]) < 2.5 and int(r["dof"]) == 20
    diff = [r for r in rows if r["model"] == "diffusion" and r["albedo"] == "0.5"][0]
    assert float(diff["max_abs_rel_err_near"]) > 0.3  # diffusion fails near the source
    with h5py.File(out / "validation_table.h5") as f:
        assert f["model"].shape == (12,) and "description" in f.attrs


def test_validate_user_errors(tmp_path, capsys):
    out = str(tmp_path / "o")
    assert main(["validate", str(tmp_path / "missing.h5"), "--out-dir", out]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5")
    assert main(["validate", str(bad), "--out-dir", out]) == 2
    assert "not an HDF5 file" in capsys.readouterr().err
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    assert main(["validate", str(other), "--out-dir", out]) == 2
    line = capsys.readouterr().err.strip()
    assert "not a scatterlib simulation file" in line and "\n" not in line
    assert main(["validate", "--out-dir", out]) == 2  # no files at all


# --------------------------------------------------------------------------- #
# science: real simulations against the exact curve
# --------------------------------------------------------------------------- #
FALSE_ALARM = 1e-3  # per test, for each of the two statistics


def _chunks(albedo, g, photons, K, estimator="track-length"):
    """K independent runs (chunks of one seed): shell averages, shape (K, n_r), and the edges."""
    from scatterlib.config import make_config
    from scatterlib.simulate import run_simulation

    vals = []
    for chunk in range(K):
        cfg = make_config(scene="point", g=g, albedo=albedo, photons=photons, seed=20240,
                          chunk=chunk, estimator=estimator, batches=4,
                          grid={"r_max": 5.0, "n_r": 20})
        res = run_simulation(cfg)
        vals.append(res.tallies["fluence"].values)
        edges = res.axes["r"].edges
    return np.array(vals), edges


@pytest.mark.slow
@pytest.mark.parametrize("albedo,g,photons", [(0.5, 0.0, 12_000), (0.9, 0.9, 8_000)])
def test_simulation_matches_exact(albedo, g, photons):
    """Hotelling T^2 on 5 aggregated shell groups (exact F law, any correlation) and
    chi^2/dof over the 20 shells with a Satterthwaite reference (approximate), both at
    false-alarm rate 1e-3.  16 chunks; the exact curve is shell-averaged."""
    from scatterlib.validate.stats import aggregate_shells, chi2_per_dof_test, hotelling_test

    K = 16
    x, edges = _chunks(albedo, g, photons, K)
    exact = th.shell_average(lambda r: th.fluence_exact(r, albedo, g), edges)
    _, _, p_t2 = hotelling_test(aggregate_shells(x, edges, 5), aggregate_shells(exact, edges, 5))
    c2, nu, p_c2 = chi2_per_dof_test(x, exact)
    assert p_t2 > FALSE_ALARM, (p_t2, c2, nu)
    assert p_c2 > FALSE_ALARM, (p_t2, c2, nu)
    # power: the same data reject classical diffusion
    wrong = th.shell_average(lambda r: th.fluence_diffusion(r, albedo, g), edges)
    assert hotelling_test(aggregate_shells(x, edges, 5), aggregate_shells(wrong, edges, 5))[2] < 1e-6


def test_pencil_order_shares(tmp_path):
    """The order shares of the fluence: the uncollided, once, twice, ..., >= K times scattered
    parts divided by the total sum to 1 in every bin with light (the tallies' order sums, to
    float64 rounding), the rows are the files' data sets divided by the fluence, and validate
    draws their figure for a pencil file with order tallies. Deterministic (fixed seed)."""
    from scatterlib.errors import ScatterlibError
    from scatterlib.validate import order_shares
    from tests.conftest import simulate

    grid = {"n_rho": 4, "n_z": 6, "n_theta": 6, "n_phi": 4}
    res = simulate(scene="pencil", g=0.9, albedo=0.5, photons=20_000, seed=3, order_split=3, grid=grid)
    labels, sh = order_shares(res)
    assert labels == ["uncollided", "once scattered", "2 times", "3 or more times"]
    t = res.tallies
    lit = t["fluence"].values > 0
    assert np.abs(np.sum(sh, axis=0)[lit] - 1).max() < 1e-12
    np.testing.assert_allclose(sh[1][lit], (t["fluence_single"].values / t["fluence"].values)[lit], rtol=1e-14)
    np.testing.assert_allclose(np.sum(sh[2:], axis=0)[lit],
                               (t["fluence_multiple"].values / t["fluence"].values)[lit], rtol=1e-9, atol=1e-14)
    coarse = simulate(scene="pencil", g=0.9, albedo=0.5, photons=20_000, seed=3, grid=grid)
    assert order_shares(coarse)[0] == ["uncollided", "once scattered", "twice or more"]
    with pytest.raises(ScatterlibError):
        order_shares(simulate(scene="pencil", g=0.9, albedo=0.5, photons=2_000, seed=3, orders=False, grid=grid))
    path = tmp_path / "pen.h5"
    write_result(path, res)
    out = tmp_path / "out"
    assert main(["validate", str(path), "--out-dir", str(out), "--quiet"]) == 0
    for ext in ("png", "pdf"):
        assert (out / f"pencil_order_shares_g0.9_a0.5.{ext}").stat().st_size > 1000
    # the region tables: the rows of scatterlib.validate.shares, written with %.6g
    import csv

    from scatterlib.validate import region_share_rows, single_dominance_rows

    for name, expected in (("order_shares.csv", region_share_rows(res, str(path))),
                           ("single_dominance.csv", single_dominance_rows(res, str(path)))):
        with open(out / name, newline="") as fh:
            got = list(csv.DictReader(line for line in fh if not line.startswith("#")))
        assert len(got) == len(expected) > 0, name
        for row, exp in zip(got, expected):
            for key, value in exp.items():
                if isinstance(value, float):
                    assert float(row[key]) == pytest.approx(value, rel=5e-6, nan_ok=True), (name, key)
                else:
                    assert row[key] == str(value), (name, key)
    # the shares of each region sum to 1, and the grid's total is the fluence integral
    rows = region_share_rows(res)
    for region in ("near", "axis", "grid"):
        assert sum(r["share"] for r in rows if r["region"] == region) == pytest.approx(1, abs=1e-9)
